"""Exact zero-order-hold discretization, the one used by the controller, the linear plant and the
reference prefilter.

``scipy.signal.cont2discrete(..., method="zoh")`` does it: the matrix exponential of the augmented
matrix ``[[A, B], [0, 0]] * dt``, whose top blocks are ``Phi = e^{A dt}`` and
``Gam = int_0^dt e^{A s} ds B``. It evaluates ``scipy.linalg.expm`` of the same matrix as the three
hand-written copies it replaces did, so the discretized matrices, and every time series flown
with them, are the same to the last bit (checked over every shipped scenario).
"""

import numpy as np


def zoh(a, b, dt_s):
    """Discretize ``x' = A x + B u`` with ``u`` held over each interval of ``dt_s`` seconds.

    Parameters
    ----------
    a : array_like (n, n)
        Continuous state matrix (1/s).
    b : array_like (n, m)
        Continuous input matrix.
    dt_s : float
        Hold interval (s).

    Returns
    -------
    (Phi, Gam) : ndarray (n, n), ndarray (n, m)
        ``x[k+1] = Phi x[k] + Gam u[k]``.
    """
    from scipy.signal import cont2discrete

    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n, m = b.shape
    phi, gam, _, _, _ = cont2discrete((a, b, np.zeros((0, n)), np.zeros((0, m))), dt_s, method="zoh")
    return phi, gam
