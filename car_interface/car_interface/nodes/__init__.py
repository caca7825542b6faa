"""The ROS 2 nodes of car_interface: the interface and the simulated car."""
