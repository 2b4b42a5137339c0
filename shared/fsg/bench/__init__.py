"""Benchmarks: closed-loop grasping (Table I), height (Table II), model and service latency."""
