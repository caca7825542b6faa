# Describes the environment to the agent, published once on rl_env/rl_env_description
# with transient_local durability, so an agent that starts later still receives it.

# Number of discrete actions; valid actions are 0 .. num_actions - 1.
int32 num_actions
# Number of state features (the length of every state vector).
int32 num_states
# Minimum value of each state feature (length num_states).
float32[] min_state_range
# Maximum value of each state feature (length num_states).
float32[] max_state_range
# Largest reward a single step can give.
float32 max_reward
# Largest reward minus smallest reward of a single step.
float32 reward_range
# True if the task is divided into episodes that end in terminal states.
bool episodic
# True if transitions or rewards are random.
bool stochastic
# Human-readable name of the environment and its options.
string title
