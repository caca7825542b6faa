# Summary the agent sends at the end of each episode, published on rl_agent/rl_experiment_info;
# on receiving it the environment resets and publishes a fresh start state.

# Number of the episode that just ended, starting at 0.
int32 episode_number
# Sum of the rewards received during the episode.
float32 episode_reward
# Number of actions taken during the episode.
int32 number_actions
