"""The speed loop: the paper's PI autothrottle on the speed equation with a first-order engine, its
eigenvalues, and a PI designed for the engine's lag.

The loop (physical deviations from trim, SI): the speed equation of the design model alone,
``V' = a V + b e`` (``a`` the ``V`` entry of the ``V`` row of ``A_p``, 1/s; ``b`` its EPR entry,
m/s² per unit EPR), the engine ``e' = (c - e) / tau`` (``tau`` the EPR lag, s), and the PI of the
text after the paper's (61), ``c = Kp (r - V) + Ki x_r``, ``x_r' = r - V``. The pitch loop is left
out: this is the loop the autothrottle is designed on, as the paper designs it (on ``V`` alone).

Characteristic polynomial with the lag (``tau > 0``)::

    s³ + (1/tau - a) s² + (b Kp - a)/tau s + b Ki / tau

The sum of the three poles is ``-(1/tau - a)`` whatever ``Kp`` and ``Ki``: the engine fixes it.
The fastest uniform decay two gains can give is then every pole's real part at ``-(1/tau - a)/3``.
:func:`matched_pi` puts the complex pair and the real pole there, with damping ``zeta`` on the pair.
That is the design rule of ``autothrottle = "matched"``.
"""

import math

import numpy as np

#: Damping ratio of the matched loop's complex pair: 0.7, the classical choice for a second-order
#: pair (about 5 % overshoot, the fastest settling to 2 % for a given natural frequency).
MATCHED_DAMPING = 0.7
AUTOTHROTTLES = ("paper", "matched")


def speed_equation(model):
    """``(a, b)`` of ``V' = a V + b e`` from the design model's ``A_p`` and ``B_p`` (1/s, m/s²)."""
    iv = model.plant_state_names.index("vtas_mps")
    ie = model.plant_input_names.index(model.engine_input)
    return float(model.A_p[iv, iv]), float(model.B_p[iv, ie])


def speed_loop_matrix(a, b, Kp, Ki, lag_s):
    """The closed speed loop's state matrix on ``[V, e, x_r]`` (``[V, x_r]`` for ``lag_s`` 0)."""
    if lag_s == 0.0:
        return np.array([[a - b * Kp, b * Ki], [-1.0, 0.0]])
    return np.array([[a, b, 0.0], [-Kp / lag_s, -1.0 / lag_s, Ki / lag_s], [-1.0, 0.0, 0.0]])


def speed_loop_eigenvalues(a, b, Kp, Ki, lag_s):
    """Eigenvalues (1/s) of :func:`speed_loop_matrix`, sorted by decreasing real part."""
    ev = np.linalg.eigvals(speed_loop_matrix(a, b, Kp, Ki, lag_s))
    return ev[np.argsort(-ev.real, kind="stable")]


def matched_pi(a, b, lag_s, zeta=MATCHED_DAMPING):
    """PI gains placing the speed loop's poles at ``-sigma`` and ``-sigma ± j omega_d``, where
    ``sigma = (1/tau - a)/3`` and the pair has damping ``zeta``.

    Matching ``(s² + 2 zeta w s + w²)(s + p)`` with the characteristic polynomial above:
    ``2 zeta w + p = 1/tau - a`` and ``p = zeta w`` give ``w = (1/tau - a) / (3 zeta)``; then
    ``Kp = (tau (w² + 2 zeta w p) + a) / b`` and ``Ki = tau w² p / b``.

    Returns
    -------
    dict
        ``Kp`` (EPR per m/s), ``Ki`` (EPR per m), ``omega_rad_s``, ``zeta``, ``decay_rad_s``.
    """
    if not lag_s > 0.0:
        raise ValueError(f"the matched autothrottle needs an engine lag > 0 s, got {lag_s!r}")
    if not 0.0 < zeta <= 1.0:
        raise ValueError(f"zeta must be in (0, 1], got {zeta!r}")
    total = 1.0 / lag_s - a
    w = total / (3.0 * zeta)
    p = zeta * w
    Kp = (lag_s * (w * w + 2.0 * zeta * w * p) + a) / b
    Ki = lag_s * w * w * p / b
    return {"Kp": Kp, "Ki": Ki, "omega_rad_s": w, "zeta": zeta, "decay_rad_s": p}


def autothrottle_record(model, choice, lag_s):
    """The artifact's record of the speed loop: the gains flown and the eigenvalues of the speed
    loop with them, with and without the engine lag, beside the paper's gains on the same engine.

    Parameters
    ----------
    model : DesignModel
        Its ``Kp``, ``Ki`` are the paper's (printed) gains.
    choice : {"paper", "matched"}
    lag_s : float
        The engine's EPR lag (s) the loop is judged (and, for "matched", designed) on.

    Returns
    -------
    dict
        ``Kp``, ``Ki`` (the gains flown), ``choice``, ``engine_lag_s``, ``speed_equation``, the
        eigenvalues ``[[re, im], ...]`` of both gain sets, and ``stable`` for the gains flown.
    """
    a, b = speed_equation(model)
    paper = {"Kp": float(model.Kp), "Ki": float(model.Ki)}
    gains = dict(paper) if choice == "paper" else matched_pi(a, b, lag_s)

    def ev(k, lag):
        return [[float(e.real), float(e.imag)] for e in speed_loop_eigenvalues(a, b, *k, lag)]

    flown = (gains["Kp"], gains["Ki"])
    eig = ev(flown, lag_s)
    out = {
        "choice": choice,
        "Kp": float(gains["Kp"]),
        "Ki": float(gains["Ki"]),
        "engine_lag_s": float(lag_s),
        "speed_equation": {"a_1_s": a, "b_mps2_per_epr": b},
        "eigenvalues": eig,
        "eigenvalues_no_lag": ev(flown, 0.0),
        "stable": bool(max(e[0] for e in eig) < 0.0),
        "paper_gains": {
            **paper,
            "eigenvalues": ev((paper["Kp"], paper["Ki"]), lag_s),
            "eigenvalues_no_lag": ev((paper["Kp"], paper["Ki"]), 0.0),
        },
    }
    if choice == "matched":
        out["rule"] = (
            f"poles at -(1/tau - a)/3 = {-(1.0 / lag_s - a) / 3.0:.4g} 1/s (the fastest uniform "
            f"decay two gains give: the engine fixes the poles' sum), pair damping {gains['zeta']}"
        )
    return out


def check_lag(lag_s):
    """``lag_s`` as a float, refused unless finite and > 0 (ValueError)."""
    lag = float(lag_s)
    if not math.isfinite(lag) or lag <= 0.0:
        raise ValueError(f"engine lag must be finite and > 0 s, got {lag_s!r}")
    return lag
