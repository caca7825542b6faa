"""Planners: value iteration, policy iteration, prioritized sweeping, UCT and its variants."""
