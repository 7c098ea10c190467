"""The frequency-split allocation: the stabilizer takes the slow part of its fixed-allocation
command, the elevator the fast part (issue 20: the B747's trim jackscrew moves at 0.25°/s, its
elevator at 37°/s).

With the fixed allocation ``u = T_u B2ᵀ v`` the stabilizer's command deviation is ``s``. The split
flies ``s_slow = s / (tau s + 1)`` on the stabilizer and adds ``k (s - s_slow)`` to the elevator,
``k = B_q,stabilizer / B_q,elevator`` (the ratio of the surfaces' pitch-acceleration
effectiveness, the ``q`` row of the design model's ``B_p``), so that the pitch moment commanded is
the fixed allocation's at every frequency. Below ``1/tau`` the allocation is the paper's, above it
the virtual control goes to the elevator alone (``N_fast = k_e e_elevator``, ``B2 N_fast = I``).

``gamma_a`` of the paper's (25), (31) is computed for a general allocation ``u = N v`` with
``B2 N = I`` (for ``N = B2ᵀ`` it is the paper's): ``Phi(W) = B1 N - B1 W N (B2 W N)^-1``.
"""

import math

import numpy as np

from cosim.design.robustness import DET_MIN, GAMMA_A_GRID

ALLOCATIONS = ("fixed", "split")


def pitch_ratio(model):
    """``k = B_q,stabilizer / B_q,elevator`` from the design model's ``B_p`` (dimensionless)."""
    iq = model.plant_state_names.index("q_rad_s")
    ie = model.plant_input_names.index("elevator_rad")
    i_s = model.plant_input_names.index("stabilizer_rad")
    return float(model.B_p[iq, i_s] / model.B_p[iq, ie])


def fast_allocation(dp, elevator_index=0):
    """``N_fast``: the allocation of the fast part, the elevator alone, scaled so ``B2 N = I``
    (design inputs; ``l = 1``)."""
    m = dp.B.shape[1]
    e = np.zeros((m, 1))
    e[elevator_index, 0] = 1.0
    scale = float((np.atleast_2d(dp.B2) @ e)[0, 0])
    if scale == 0.0:
        raise ValueError("the elevator takes no part of the virtual control: no fast allocation")
    return e / scale


def gamma_a_allocation(dp, G, N, A_delta=None):
    """``gamma_a`` of (25), (31) for the allocation ``u = N v`` (``B2 N = I``), over the same grid
    of effectiveness ``W`` as :func:`cosim.design.robustness.gamma_a`.

    Returns
    -------
    dict
        ``value``, the maximising ``w`` and ``max_norm_Phi``; ``grid_points`` counts the ``W`` with
        ``det(B2 W N) != 0`` (a ``W`` that removes every surface ``N`` uses is excluded, as in the
        paper).
    """
    A_delta = dp.A_delta if A_delta is None else A_delta
    m = dp.B.shape[1]
    B1, B2 = dp.B1, np.atleast_2d(dp.B2)
    grid = np.linspace(0.0, 1.0, GAMMA_A_GRID)
    ws = np.stack(np.meshgrid(*([grid] * m), indexing="ij"), axis=-1).reshape(-1, m)
    M = np.einsum("ki,ni,ij->nkj", B2, ws, N)  # B2 W N
    ok = np.abs(np.linalg.det(M)) > DET_MIN
    ws, M = ws[ok], M[ok]
    Phi = (B1 @ N)[None] - np.einsum("ki,ni,ij->nkj", B1, ws, N) @ np.linalg.inv(M)
    GCAd = G @ dp.C @ A_delta
    n_ad = float(np.linalg.norm(A_delta, 2))
    PtP = np.swapaxes(Phi, 1, 2) @ Phi
    n_phi = np.sqrt(np.clip(np.linalg.eigvalsh(PtP)[:, -1], 0.0, None))
    n_pg = np.sqrt(np.clip(np.linalg.eigvals(PtP @ (GCAd @ GCAd.T)).real.max(axis=1), 0.0, None))
    values = np.maximum(np.maximum(n_phi, n_pg), n_ad)
    k = int(np.argmax(values))
    return {
        "value": float(values[k]),
        "w": ws[k].tolist(),
        "max_norm_Phi": float(n_phi.max()),
        "grid_points": int(ok.sum()),
    }


def split_record(model, dp, G, tau_s):
    """The artifact's ``allocation_split`` block: the time constant, ``k``, and ``gamma_a`` of the
    slow (the paper's fixed allocation) and fast (elevator alone) parts."""
    if not (math.isfinite(tau_s) and tau_s > 0.0):
        raise ValueError(f"split time constant must be finite and > 0 s, got {tau_s!r}")
    ie = list(model.surface_inputs).index("elevator_rad")
    N_fast = fast_allocation(dp, ie)
    slow = gamma_a_allocation(dp, G, np.atleast_2d(dp.B2).T)
    fast = gamma_a_allocation(dp, G, N_fast)
    return {
        "tau_s": float(tau_s),
        "k_stabilizer_to_elevator": pitch_ratio(model),
        "form": "stabilizer: s_slow = s / (tau s + 1) of its fixed-allocation deviation s; "
        "elevator: its own + k (s - s_slow); sampled exactly (zero-order hold)",
        "gamma_a_slow": slow["value"],
        "gamma_a_fast": fast["value"],
        "gamma_a_fast_search": fast,
        "gamma_a": max(slow["value"], fast["value"]),
    }
