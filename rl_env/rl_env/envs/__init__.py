"""One module per domain; each class is an :class:`rl_common.Environment`."""
