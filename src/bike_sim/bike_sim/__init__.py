"""Simulated bike for the graph and the in-process closed-loop simulation."""
