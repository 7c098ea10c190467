"""cosim: a co-simulation harness for fault-tolerant flight control.

The controller (integral sliding modes on an unknown-input-observer estimate with a fixed control
allocation) is designed offline on a linear B747 model and flown against a nonlinear JSBSim
airframe.
"""

import os
from pathlib import Path

# One BLAS/OpenMP thread, set before anything imports numpy (it reads these once, when it loads
# OpenBLAS). Every matrix in cosim is at most ~20 x 20, so extra BLAS threads never help; and an
# idle OpenBLAS helper thread keeps spinning after a threaded call (e.g. scipy's expm), burning a
# core beside the stepping loop: on the 2-core machine the loop's wall ratio to bare JSBSim went
# 0.31 -> 0.44 with one thread (benchmarks/README.md). setdefault: a user's own setting wins, and
# worker processes inherit it (forked ones the loaded library itself). No effect if numpy was
# imported before cosim.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
del _var

__version__ = "0.1.0"

#: The checkout's root folder (aircraft/, scenarios/ live here).
PROJECT_ROOT = Path(__file__).resolve().parent.parent
