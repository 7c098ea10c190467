"""Where the harness keeps what it computed once and reuses: designs by their design hash
(:mod:`cosim.design.cache`) and zero-order-hold discretizations (:mod:`cosim.infra.discretize`).

The folder is ``.cache/cosim/designs/`` under the checkout (git-ignored), or the one
``COSIM_CACHE_DIR`` names; ``COSIM_DESIGN_CACHE=off`` turns both caches off.
"""

import os
from pathlib import Path

from cosim import PROJECT_ROOT


def cache_dir():
    """The cache folder (``COSIM_CACHE_DIR`` or ``.cache/cosim/designs`` under the checkout)."""
    named = os.environ.get("COSIM_CACHE_DIR")
    return Path(named) if named else PROJECT_ROOT / ".cache" / "cosim" / "designs"


def enabled():
    """False when ``COSIM_DESIGN_CACHE`` is ``off`` (or ``0``, ``no``)."""
    return os.environ.get("COSIM_DESIGN_CACHE", "on").strip().lower() not in ("off", "0", "no")
