"""Numerical core of pidlab: plants, controllers, the closed-loop engine, probe, learner, metrics."""
