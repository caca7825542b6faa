"""ROS 2 nodes: thin adapters between rl_msgs topics and the agents."""
