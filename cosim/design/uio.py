"""The switching-function gain G (16) and the unknown input observer (10)-(14), (40), (41).

All matrices in design coordinates (see :mod:`cosim.design.model`).
"""

from dataclasses import dataclass

import numpy as np

from cosim.design.linalg import invariant_zeros


def pinv_left(M):
    """``(Mᵀ M)^-1 Mᵀ`` for a full-column-rank ``M`` (the left inverse used in (16) and for H)."""
    return np.linalg.solve(M.T @ M, M.T)


def gain_G(B2, C, B):
    """(16): ``G = B2 ((CB)ᵀ CB)^-1 (CB)ᵀ``, so that ``G C B = B2``."""
    return B2 @ pinv_left(C @ B)


def uio_H(B, C):
    """(12): ``H = B ((CB)ᵀ CB)^-1 (CB)ᵀ``, so that ``(I - H C) B = 0``."""
    return B @ pinv_left(C @ B)


def normalise_E(E, C, B):
    """``(E C B)^-1 E``: the same output combination (same zeros) with ``E C B = I`` exactly.

    The printed E has four digits, so its ``E C B`` is the identity only to about 2e-4; (41)
    needs the identity exactly.
    """
    return np.linalg.solve(E @ C @ B, E)


def canonical_N(B, EC):
    """The change of coordinates ``x~ = N x`` of (41) (Edwards et al. 2007) for ``(A_h, B, EC)``.

    The first ``n - m`` rows span the left null space of ``B`` (orthonormal), the last ``m`` rows
    are ``EC``. With ``EC B = I`` this gives ``N B = [0; I_m]`` and ``EC N^-1 = [0, I_m]``, so every
    ``P = Nᵀ diag(P1, P2) N`` with ``P2 = I_m`` satisfies ``P B = (EC)ᵀ``. ``P2`` is therefore not
    free: ``X12 = P2^-1 = I_m``; only ``X11 = P1^-1`` is a decision variable.
    """
    n, m = B.shape
    import scipy.linalg as sla  # at use: a run reading a cached design needs none of it

    N1 = sla.null_space(B.T).T  # (n - m) x n, N1 @ B = 0
    if N1.shape[0] != n - m:
        raise ValueError("B does not have full column rank")
    return np.vstack([N1, EC])


def x1_from_blocks(N, X11, X12):
    """(41): ``X1 = N^-1 diag(X11, X12) N^-T``."""
    Ni = np.linalg.inv(N)
    k = X11.shape[0]
    D = np.zeros((N.shape[0], N.shape[0]))
    D[:k, :k] = X11
    D[k:, k:] = X12
    return Ni @ D @ Ni.T


@dataclass(frozen=True)
class Observer:
    """The UIO of (10)-(14) with ``L1 = beta B E`` (40)."""

    H: np.ndarray
    A_h: np.ndarray
    E: np.ndarray
    beta: float
    L1: np.ndarray
    A0: np.ndarray
    L2: np.ndarray
    L: np.ndarray
    zeros: np.ndarray  # invariant zeros of (A_h, B, E C)


def build_observer(A, B, C, E, beta):
    """``H``, ``A_h = A - H C A`` (13), ``L1 = beta B E`` (40), ``A0 = A_h - L1 C`` (13),
    ``L2 = A0 H`` (14), ``L = L1 + L2``; and the zeros of ``(A_h, B, E C)``."""
    H = uio_H(B, C)
    A_h = A - H @ C @ A
    L1 = beta * B @ E
    A0 = A_h - L1 @ C
    L2 = A0 @ H
    return Observer(
        H=H,
        A_h=A_h,
        E=E,
        beta=float(beta),
        L1=L1,
        A0=A0,
        L2=L2,
        L=L1 + L2,
        zeros=invariant_zeros(A_h, B, E @ C),
    )
