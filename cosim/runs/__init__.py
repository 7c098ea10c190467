"""Runs: one scenario assembled once (assemble.py), flown with its twins (runner.py) into a run
folder (run_folder.py)."""
