"""Measurements of the harness's own speed (``python -m cosim bench``)."""
