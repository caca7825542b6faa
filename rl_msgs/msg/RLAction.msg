# An action chosen by the agent, published on rl_agent/rl_action.

# Index of the action, in [0, num_actions) of the environment's RLEnvDescription.
int32 action
