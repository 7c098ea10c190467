"""Assumptions A1-A3 of the paper (Sections 2 and 3), checked with their numbers."""

import numpy as np

from cosim.design.linalg import controllability_margin, invariant_zeros, numerical_rank
from cosim.infra.errors import DesignModelError

#: PBH margin below which (A, B_v) counts as uncontrollable (relative to ||[A, B_v]||).
CONTROLLABILITY_MIN = 1e-8
#: Invariant zeros with real part above -this are not counted as stable.
ZERO_STABILITY_MARGIN = 1e-9


def check_assumptions(dplant, source):
    """Check A1 (``(A, B_v)`` controllable), A2 (``rank CB = rank B = m``), A3 (invariant zeros of
    ``(A, B, C)`` in the open left half plane).

    Returns a dict ``{"A1": True, "A2": True, "A3": True, "details": {...}}``.

    Raises
    ------
    DesignModelError
        Naming the first violated assumption and showing the numbers.
    """
    A, B, C, B_v = dplant.A, dplant.B, dplant.C, dplant.B_v
    m = B.shape[1]
    margin = controllability_margin(A, B_v)
    if not margin > CONTROLLABILITY_MIN:
        raise DesignModelError(
            source,
            "assumptions.A1",
            f"(A, B_v) is not controllable: PBH margin {margin:.3g} <= {CONTROLLABILITY_MIN:g}",
        )
    rank_cb, rank_b = numerical_rank(C @ B), numerical_rank(B)
    if not rank_cb == rank_b == m:
        raise DesignModelError(
            source,
            "assumptions.A2",
            f"rank(CB) = {rank_cb}, rank(B) = {rank_b}, m = {m}: need all equal",
        )
    zeros = invariant_zeros(A, B, C)
    unstable = [z for z in zeros if z.real > -ZERO_STABILITY_MARGIN]
    if unstable:
        shown = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in zeros)
        raise DesignModelError(
            source, "assumptions.A3", f"(A, B, C) is not minimum phase: invariant zeros {shown}"
        )
    return {
        "A1": True,
        "A2": True,
        "A3": True,
        "details": {
            "A1_pbh_margin": margin,
            "A2_rank_CB": rank_cb,
            "A2_rank_B": rank_b,
            "m": m,
            "A3_invariant_zeros": [[float(z.real), float(z.imag)] for z in zeros],
        },
    }, zeros


def pairs(values):
    """Complex numbers as ``[re, im]`` pairs (JSON-ready)."""
    return [[float(np.real(v)), float(np.imag(v))] for v in values]
