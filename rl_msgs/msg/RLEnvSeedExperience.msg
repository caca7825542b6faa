# One seed experience (s, a, s', r, terminal) that the environment gives the agent before
# learning starts, published on rl_env/rl_seed.

# State before the action (length num_states).
float32[] from_state
# Action taken, in [0, num_actions).
int32 action
# State after the action (length num_states).
float32[] to_state
# Reward received for the action.
float32 reward
# True if to_state ends the episode.
bool terminal
