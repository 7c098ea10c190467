"""The nightly suite: run every scenario, judge it against thresholds and the accepted baseline,
keep a SQLite history of every night, and write a self-contained index page.

Modules: ``history`` (the SQLite store), ``baseline`` (accepted results and golden series),
``judge`` (pure verdicts), ``night`` (one night, on the local pool or a Dask cluster); the fault
coverage it reports is cosim/analysis/coverage.py.
"""
