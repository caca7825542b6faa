"""Runs an agent against an environment in one process, without message passing.

The runner, result files and plots are not written yet (see the project issues).
"""
