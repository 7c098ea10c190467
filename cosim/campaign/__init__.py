"""Campaigns: many runs of one base scenario over a grid or a seeded sample of scenario keys.

``load_campaign`` (cosim/config/campaign.py) parses and validates a campaign file; ``run_campaign`` (run.py) runs it
on a local process pool or a Dask cluster (executors.py), storing one result per completed run
(store.py) and merging them into ``results.parquet``; ``report.html`` shows the envelope.
"""
