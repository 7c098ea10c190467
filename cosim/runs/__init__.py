"""Runs: one scenario flown with its twins into a run folder."""
