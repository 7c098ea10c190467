"""Small linear-system tools: numerical rank, invariant zeros, controllability, H-infinity norm."""

import numpy as np

#: Relative tolerance for rank decisions (singular value / largest singular value).
RANK_RTOL = 1e-9


def numerical_rank(M, rtol=RANK_RTOL):
    """Rank of ``M``: singular values above ``rtol`` times the largest."""
    s = np.linalg.svd(np.atleast_2d(M), compute_uv=False)
    return int(np.sum(s > rtol * max(s[0], 1e-300))) if s.size else 0


def rosenbrock(A, B, C, s):
    """The system matrix ``[[s I - A, -B], [C, 0]]`` at the complex frequency ``s``."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    return np.block([[s * np.eye(n) - A, -B], [C, np.zeros((p, m))]])


def invariant_zeros(A, B, C):
    """Invariant zeros of ``(A, B, C)`` (``D = 0``), sorted by real part.

    Square systems: the finite generalized eigenvalues of the Rosenbrock pencil. Tall systems
    (more outputs than inputs): the points where the system matrix loses rank are common to every
    square projection ``(A, B, M C)``; candidates from one random projection are kept when the
    full system matrix is rank deficient there (smallest singular value below ``1e-7`` of its
    largest).
    """
    m, p = B.shape[1], C.shape[0]
    if p == m:
        return _square_zeros(A, B, C)
    if p < m:
        raise ValueError("invariant_zeros: more inputs than outputs is not needed here")
    rng = np.random.default_rng(0)
    candidates = _square_zeros(A, B, rng.standard_normal((m, p)) @ C)
    keep = []
    for z in candidates:
        s = np.linalg.svd(rosenbrock(A, B, C, z), compute_uv=False)
        if s[-1] < 1e-7 * s[0]:
            keep.append(z)
    return np.array(sorted(keep, key=lambda z: (z.real, z.imag)), dtype=complex)


def _square_zeros(A, B, C):
    n, m = A.shape[0], B.shape[1]
    M = np.block([[A, B], [C, np.zeros((m, m))]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    import scipy.linalg as sla  # at use: a run reading a cached design needs none of it

    w = sla.eigvals(M, N)
    w = w[np.isfinite(w) & (np.abs(w) < 1e8)]
    return np.array(sorted(w, key=lambda z: (z.real, z.imag)), dtype=complex)


def controllability_margin(A, B):
    """PBH test: the smallest ``sigma_min([lambda I - A, B])`` over the eigenvalues of ``A``,
    relative to ``||[A, B]||``. Zero means uncontrollable."""
    n = A.shape[0]
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    worst = np.inf
    for lam in np.linalg.eigvals(A):
        s = np.linalg.svd(np.hstack([lam * np.eye(n) - A, B]), compute_uv=False)
        worst = min(worst, s[-1] / scale)
    return float(worst)


def hinf_norm(A, B, C, tol=1e-6):
    """``||C (sI - A)^-1 B||_inf`` of a stable system (``D = 0``), by a frequency sweep for a lower
    bound and bisection on the Hamiltonian's imaginary-axis eigenvalues (Boyd, Balakrishnan and
    Kabamba 1989). Returns ``(gamma, omega_peak_rad_s)``; ``inf`` when ``A`` is not Hurwitz."""
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return np.inf, np.nan
    n = A.shape[0]
    omegas = np.concatenate([[0.0], np.logspace(-4, 4, 400)])
    resolvents = np.linalg.solve(
        1j * omegas[:, None, None] * np.eye(n)[None] - A[None],
        np.broadcast_to(B, (omegas.size,) + B.shape),
    )
    gains = np.linalg.svd(C[None] @ resolvents, compute_uv=False)[:, 0]
    k = int(np.argmax(gains))
    lo, w_peak = float(gains[k]), float(omegas[k])
    hi = max(2.0 * lo, 1e-12)
    while _has_imag_eig(A, B, C, hi):
        hi *= 2.0
    while hi - lo > tol * max(hi, 1e-12):
        mid = 0.5 * (lo + hi)
        if _has_imag_eig(A, B, C, mid):
            lo = mid
        else:
            hi = mid
    return float(hi), float(w_peak)


def _has_imag_eig(A, B, C, gamma):
    Ham = np.block([[A, B @ B.T / gamma**2], [-C.T @ C, -A.T]])
    w = np.linalg.eigvals(Ham)
    scale = max(1.0, np.abs(w).max())
    return bool(np.any(np.abs(w.real) < 1e-8 * scale))
