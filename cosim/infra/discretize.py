"""Exact zero-order-hold discretization, the one used by the controller, the linear plant and the
reference prefilter.

The matrix exponential of the augmented matrix ``[[A, B], [0, 0]] * dt`` (``scipy.linalg.expm``),
whose top blocks are ``Phi = e^{A dt}`` and ``Gam = int_0^dt e^{A s} ds B``: the same matrix and
the same ``expm`` as ``scipy.signal.cont2discrete(..., method="zoh")``, which this used until
issue 22 (importing ``scipy.signal`` costs 1-1.7 s, more than a flight), so the discretized
matrices, and every time series flown with them, are the same to the last bit
(``tests/test_spectral.py`` compares the two; every shipped scenario was checked).

Importing ``scipy.linalg`` costs about a sixth of a ``cosim run`` process (issue 22), so each result
is kept on disk, as the designs are (:mod:`cosim.design.cache`: its folder, ``zoh/<key>.npy``, and
its ``COSIM_DESIGN_CACHE=off``), keyed by the SHA-256 of the exact input bits, the scipy and numpy
versions and the processor (OpenBLAS picks its kernels by processor): a later run reads the same
bits ``expm`` gave, without importing scipy.linalg. An entry is written through a temporary file and
a rename; one that cannot be read, or has another shape, is computed again.
"""

import hashlib
import os

import numpy as np

#: Bump when the entry's layout changes.
FORMAT = 1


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
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n, m = b.shape
    exp = _cached(a, b, float(dt_s))
    if exp is None:
        exp = _expm_block(a, b, dt_s)
        _store(a, b, float(dt_s), exp)
    return exp[:, :n], exp[:, n:]


def _expm_block(a, b, dt_s):
    """The top ``n`` rows of ``expm(dt [[A, B], [0, 0]])``, (n, n + m)."""
    import scipy.linalg

    n, m = b.shape
    augmented = np.vstack((np.hstack((a, b)), np.zeros((m, n + m))))
    return scipy.linalg.expm(dt_s * augmented)[:n, :]


def _processor():
    """The processor's model name (``/proc/cpuinfo``), or the empty string."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


def _path(a, b, dt_s):
    """The cache entry of one discretization, or None when the cache is off."""
    from cosim.infra import cache_folder

    if not cache_folder.enabled():
        return None
    import scipy  # the package's version alone (its linear algebra is not imported)

    digest = hashlib.sha256()
    for part in (FORMAT, a.shape, b.shape, scipy.__version__, np.__version__, _processor()):
        digest.update(repr(part).encode())
        digest.update(b"\0")
    for array in (a, b, np.float64(dt_s)):
        digest.update(np.ascontiguousarray(array, dtype="<f8").tobytes())
    return cache_folder.cache_dir() / "zoh" / f"{digest.hexdigest()}.npy"


def _cached(a, b, dt_s):
    path = _path(a, b, dt_s)
    if path is None:
        return None
    n, m = b.shape
    try:
        exp = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None
    if exp.shape != (n, n + m) or exp.dtype != np.float64:
        return None
    return exp


def _store(a, b, dt_s, exp):
    path = _path(a, b, dt_s)
    if path is None:
        return
    from cosim.infra.outputs import atomic_path

    try:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.save(fh, np.ascontiguousarray(exp))
                fh.flush()
                os.fsync(fh.fileno())
    except OSError:  # a read-only checkout computes its matrices every time
        pass
