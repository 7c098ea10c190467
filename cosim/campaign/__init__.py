"""Campaigns: many runs of one base scenario over a grid or a seeded sample of scenario keys.

``load_campaign`` (cosim/config/campaign.py) parses and validates a campaign file;
``run_campaign`` (flights.py) flies it on a local process pool or a Dask cluster
(cosim.infra.executors), one run per task (worker.py), storing one result per completed run
(store.py) and merging them into ``results.parquet``; ``report.html`` shows the envelope.
"""
