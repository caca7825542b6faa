"""One module per agent; each class is an :class:`rl_common.Agent`."""
