"""Exact zero-order-hold discretization, the one used by the controller, the linear plant and the
reference prefilter.

The matrix exponential of the augmented matrix ``[[A, B], [0, 0]] * dt`` (``scipy.linalg.expm``),
whose top blocks are ``Phi = e^{A dt}`` and ``Gam = int_0^dt e^{A s} ds B``: the same matrix and
the same ``expm`` as ``scipy.signal.cont2discrete(..., method="zoh")``, which this used until
issue 22 (importing ``scipy.signal`` costs 1-1.7 s, more than a flight), so the discretized
matrices, and every time series flown with them, are the same to the last bit
(``tests/test_spectral.py`` compares the two; every shipped scenario was checked).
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
    import scipy.linalg

    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n, m = b.shape
    augmented = np.vstack((np.hstack((a, b)), np.zeros((m, n + m))))
    exp = scipy.linalg.expm(dt_s * augmented)[:n, :]
    return exp[:, :n], exp[:, n:]
