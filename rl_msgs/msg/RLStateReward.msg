# What the environment reports after each action (and at the start of each episode),
# published on rl_env/rl_state_reward.

# The state's feature vector, in the order and ranges of RLEnvDescription.
float32[] state
# Reward received for the action that led to this state (0 for the start state of an episode).
float32 reward
# True when this state ends the episode; the agent then answers with RLExperimentInfo.
bool terminal
# Our addition (not in the release's message): true when a time limit ended the episode in a
# state that is not terminal (terminal is then true as well, so agents that ignore this field
# still end the episode). Agents must not learn the state as terminal: the episode could
# have gone on.
bool truncated
