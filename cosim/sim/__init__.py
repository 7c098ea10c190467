"""Simulation: the fixed-step loop that owns time, its recorder, fault hooks and references."""
