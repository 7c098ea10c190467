"""Offline design of the fault-tolerant controller (the seed paper's Sections 2-4).

The only package that imports cvxpy. Entry point: :func:`build_design`.

``build_design`` and ``GAIN_SETS`` are loaded on first use, so that a flight that only reads a
finished design (``cosim.design.artifact``) does not import cvxpy and python-control (~1 s):
campaign and nightly workers fly designs built once in the parent process.
"""

__all__ = ["GAIN_SETS", "build_design"]


def __getattr__(name):
    if name in __all__:
        from cosim.design import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module 'cosim.design' has no attribute {name!r}")
