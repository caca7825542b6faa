"""Connects a car's sensor and pedal topics to a TEXPLORE agent, with a simulated car.

The interface node and the simulated car are not written yet (see the project issues).
"""
