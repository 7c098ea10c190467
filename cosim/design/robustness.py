"""Robustness figures: gamma_a (25), (31); gamma_2 (32), (33); Proposition 1 (34); P0 (48);
m0, m1 (52)-(54) and the ingredients of the modulation gain (50). Design coordinates throughout."""

import numpy as np

from cosim.design.linalg import hinf_norm

#: Points per axis of the W = diag(w1, ..., wm) grid on [0, 1]^m searched for gamma_a.
GAMMA_A_GRID = 101
#: det(B2 W B2ᵀ) below this is treated as zero (W excluded, Proposition 1's hypothesis).
DET_MIN = 1e-9


def closed_loop(plant, obs, G, F):
    """(28)-(30): ``A~_a``, ``B~_a``, ``C~_a`` in the (e, x^) coordinates, and ``A_c = (I - B_v G C)
    A``."""
    A, C, B_v, n, l = plant.A, plant.C, plant.B_v, plant.A.shape[0], plant.l
    I = np.eye(n)
    A_c = (I - B_v @ G @ C) @ A
    A0 = obs.A0
    Aa = np.block([[A0, np.zeros((n, n))], [A_c - A0, A_c - B_v @ F]])
    Bt = np.vstack([np.eye(n - l), np.zeros((l, n - l))])  # B~ of (22)
    Ba = np.block(
        [
            [I - obs.H @ C, np.zeros((n, n - l)), np.zeros((n, n - l))],
            [obs.H @ C - B_v @ G @ C, Bt, Bt],
        ]
    )
    GCA = G @ C @ A
    Ca = np.block([[I, I], [GCA, GCA + F], [I, I]])
    return Aa, Ba, Ca, A_c


def phi(plant, w):
    """(23): ``Phi = B1 B2ᵀ - B1 W B2ᵀ (B2 W B2ᵀ)^-1`` for effectiveness ``w`` (1 = healthy)."""
    W = np.diag(w)
    B1, B2 = plant.B1, plant.B2
    return B1 @ B2.T - B1 @ W @ B2.T @ np.linalg.inv(B2 @ W @ B2.T)


def gamma_a(plant, G, A_delta=None):
    """(25), (31): ``sup ||Delta(W)||`` over ``W`` in ``[0, 1]^m`` with ``det(B2 W B2ᵀ) != 0``.

    ``Delta`` is block diagonal, so its norm is the largest block norm. Returns a dict with the
    value, the maximising ``w`` and the three block norms there.
    """
    A_delta = plant.A_delta if A_delta is None else A_delta
    m = plant.B.shape[1]
    B1, B2 = plant.B1, plant.B2
    grid = np.linspace(0.0, 1.0, GAMMA_A_GRID)
    ws = np.stack(np.meshgrid(*([grid] * m), indexing="ij"), axis=-1).reshape(-1, m)
    M = np.einsum("ki,ni,ji->nkj", B2, ws, B2)  # B2 W B2ᵀ for every W
    ok = np.linalg.det(M) > DET_MIN
    ws, M = ws[ok], M[ok]
    psi = np.einsum("ki,ni,ji->nkj", B1, ws, B2) @ np.linalg.inv(M)
    Phi = (B1 @ B2.T)[None] - psi
    GCAd = G @ plant.C @ A_delta
    n_ad = float(np.linalg.norm(A_delta, 2))
    # 2-norms through l x l matrices (Phi has l columns): ||Phi||^2 = lambda_max(Phiᵀ Phi) and
    # ||Phi M||^2 = lambda_max(Phiᵀ Phi M Mᵀ) (the same nonzero eigenvalues as (Phi M)ᵀ (Phi M)).
    PtP = np.swapaxes(Phi, 1, 2) @ Phi
    n_phi = np.sqrt(np.clip(np.linalg.eigvalsh(PtP)[:, -1], 0.0, None))
    n_pg = np.sqrt(np.clip(np.linalg.eigvals(PtP @ (GCAd @ GCAd.T)).real.max(axis=1), 0.0, None))
    values = np.maximum(np.maximum(n_phi, n_pg), n_ad)
    k = int(np.lexsort((n_phi, values))[-1])  # ties (A_delta block dominating): the largest Phi
    return {
        "value": float(values[k]),
        "w": ws[k].tolist(),
        "norm_A_delta": n_ad,
        "max_norm_Phi": float(n_phi.max()),
        "w_max_Phi": ws[int(np.argmax(n_phi))].tolist(),
        "max_norm_Phi_GC_A_delta": float(n_pg.max()),
        "grid_points": int(ok.sum()),
    }


def gamma_2(plant, obs, G, F):
    """(32): ``||G~_a||_inf`` (``inf`` when ``A~_a`` is not Hurwitz) and its peak frequency."""
    Aa, Ba, Ca, _ = closed_loop(plant, obs, G, F)
    return hinf_norm(Aa, Ba, Ca)


def adaptive_gains(plant, obs, G, lambda_0, eta, mu_fraction=0.9, delta_a_factor=1.01):
    """P0 (48) and the scalars of (47), (50), (52)-(54).

    ``mu_0`` is taken as ``mu_fraction`` of the largest value (49) allows,
    ``1 - 2 ||P0|| ||(I - HC) A_delta||``; ``delta_a = delta_a_factor * ||A_delta||`` (50 asks
    ``delta_a > ||A_delta||``). ``m0 = mu_0 / (2 p1)`` and ``m1 = (1 - mu_0) / (2 sqrt(p1))`` (53).
    """
    A0, n = obs.A0, obs.A0.shape[0]
    import scipy.linalg as sla  # at use: a run reading a cached design needs none of it

    P0 = sla.solve_continuous_lyapunov(A0.T, -np.eye(n))  # A0ᵀ P0 + P0 A0 = -I
    P0 = 0.5 * (P0 + P0.T)
    eig = np.linalg.eigvalsh(P0)
    p1 = float(eig[-1])
    coupling = (
        2.0
        * float(np.linalg.norm(P0, 2))
        * float(np.linalg.norm((np.eye(n) - obs.H @ plant.C) @ plant.A_delta, 2))
    )
    mu_max = 1.0 - coupling
    holds = bool(mu_max > 0.0)
    mu_0 = mu_fraction * mu_max if holds else float("nan")
    return {
        "P0": P0,
        "p0": float(np.sqrt(eig[0])),
        "p1": p1,
        "mu_0": mu_0,
        "mu_0_max": mu_max,
        "condition_49_holds": holds,
        "m0": mu_0 / (2.0 * p1) if holds else float("nan"),
        "m1": (1.0 - mu_0) / (2.0 * np.sqrt(p1)) if holds else float("nan"),
        "delta_a": delta_a_factor * float(np.linalg.norm(plant.A_delta, 2)),
        "lambda_0": float(lambda_0),
        "eta": float(eta),
        "norm_GC": float(np.linalg.norm(G @ plant.C, 2)),
        "norm_GCA": float(np.linalg.norm(G @ plant.C @ plant.A, 2)),
    }


def lambda_0_single_failure(plant):
    """A ``lambda_0`` for the fault set D of Proposition 2 that admits the total failure of any one
    surface: halfway between ``max_i lambda_max(B2 K_i B2ᵀ)`` (``K_i`` = surface i failed) and 1."""
    m = plant.B.shape[1]
    worst = max(
        float(np.linalg.eigvalsh(plant.B2 @ np.diag(np.eye(m)[i]) @ plant.B2.T).max())
        for i in range(m)
    )
    return 0.5 * (worst + 1.0), worst
