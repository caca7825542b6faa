"""Models of the environment: tree learners, forests, the factored model, R-MAX, exploration.

Trees live in flat numpy arrays (:mod:`rl_agent.models.flat_tree`) that numba-compiled code
builds and walks with the GIL released, so the model-learning and planning threads of the
real-time architecture run in parallel.
"""
