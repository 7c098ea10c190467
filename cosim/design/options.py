"""Design options beyond the gain set and the allocation weights, checked cheaply (no cvxpy), and
the design figures they are judged by: the airspeed feed-through and the sliding term's authority.

The airspeed feed-through. The UIO's estimate is ``x_hat = z + H y`` with ``(I - H C) B = 0``
(the paper's (12)), so the measured airspeed enters the estimate with gain ``H e_V`` (``e_V`` the
airspeed's output column) and the linear law ``v = -(F + G C A) x_hat + ...`` of (64) passes
``-(F + G C A) H e_V`` of virtual control per m/s of measured airspeed straight through to the
surfaces. Gusts reach the surfaces by that path (docs/robustness.md).

The sliding term's authority. ``-rho sigma / (|sigma| + delta)`` alone commands up to ``rho`` of
virtual control, i.e. ``rho |T_u B2ᵀ|_i`` of surface ``i``. :func:`rho_authority` is the largest
``rho`` for which that stays within every surface's travel from trim (the nearer stop).
"""

import math

import numpy as np

from cosim.design.autothrottle import AUTOTHROTTLES
from cosim.infra.errors import InputError

#: The airframe's default EPR lag (s), ``cosim.plants.actuators.EPR_LAG_S`` (the design layer cannot
#: import the plants; a test keeps the two equal).
DEFAULT_ENGINE_LAG_S = 0.5
#: gamma_slack: at 1 the synthesis sits on the boundary of feasibility, where it is
#: ill-conditioned; above 100 the gamma_2 solved at is no longer a robustness figure of interest.
GAMMA_SLACK_LOW, GAMMA_SLACK_HIGH = 1.0, 100.0
#: Time constant (s) of the frequency-split allocation when none is given. Engineering choice: a
#: 1° stabilizer command at 1/tau = 0.1 rad/s asks 0.1°/s, inside the B747 jackscrew's 0.25°/s.
DEFAULT_SPLIT_TAU_S = 10.0


def normalise_design_options(
    gains,
    gamma_slack=None,
    airspeed_gain_bound=None,
    autothrottle=None,
    engine_lag_s=None,
    allocation=None,
    split_tau_s=None,
    source="design",
    error=InputError,
):
    """Check the design options and return those set, as a plain dict (empty: the paper's).

    Parameters
    ----------
    gains : {"paper", "synthesized", "lqr"}
    gamma_slack : float, optional
        In ``(1, 100]``; synthesized gains only.
    airspeed_gain_bound : float, optional
        ``> 0`` rad of virtual control per m/s; synthesized gains only.
    autothrottle : {"paper", "matched"}, optional
        "paper" is the default and is dropped from the result.
    engine_lag_s : float, optional
        ``> 0`` s; kept only with an autothrottle choice given.
    allocation : {"fixed", "split"}, optional
        "fixed" (the paper's, the default, dropped from the result) or the frequency split of
        :mod:`cosim.design.split`.
    split_tau_s : float, optional
        The split's time constant (s, > 0; default :data:`DEFAULT_SPLIT_TAU_S`); "split" only.
    source : str
        Named in errors.

    Raises
    ------
    error
        One message naming the option and the reason.
    """
    out = {}
    if gamma_slack is not None:
        slack = _number(gamma_slack, source, "gamma_slack", error)
        if not GAMMA_SLACK_LOW < slack <= GAMMA_SLACK_HIGH:
            raise error(
                source,
                "gamma_slack",
                f"must be in ({GAMMA_SLACK_LOW:g}, {GAMMA_SLACK_HIGH:g}] (a multiple of the "
                f"smallest feasible gamma_2), got {gamma_slack!r}",
            )
        out["gamma_slack"] = slack
    if airspeed_gain_bound is not None:
        bound = _number(airspeed_gain_bound, source, "airspeed_gain_bound", error)
        if bound <= 0.0:
            raise error(source, "airspeed_gain_bound", f"must be > 0, got {airspeed_gain_bound!r}")
        out["airspeed_gain_bound"] = bound
    for key in ("gamma_slack", "airspeed_gain_bound"):
        if key in out and gains != "synthesized":
            raise error(
                source,
                key,
                'needs gains = "synthesized": it is an option of the LMI synthesis',
            )
    if autothrottle is not None:
        if autothrottle not in AUTOTHROTTLES:
            raise error(
                source, "autothrottle", f"must be one of {AUTOTHROTTLES}, got {autothrottle!r}"
            )
        if autothrottle != "paper":
            out["autothrottle"] = autothrottle
    if engine_lag_s is not None and "autothrottle" in out:
        lag = _number(engine_lag_s, source, "engine_lag_s", error)
        if lag <= 0.0:
            raise error(source, "engine_lag_s", f"must be > 0 s, got {engine_lag_s!r}")
        out["engine_lag_s"] = lag
    if allocation is not None:
        from cosim.design.split import ALLOCATIONS

        if allocation not in ALLOCATIONS:
            raise error(source, "allocation", f"must be one of {ALLOCATIONS}, got {allocation!r}")
        if allocation == "split":
            out["allocation"] = "split"
            tau = DEFAULT_SPLIT_TAU_S if split_tau_s is None else split_tau_s
            tau = _number(tau, source, "split_tau_s", error)
            if tau <= 0.0:
                raise error(source, "split_tau_s", f"must be > 0 s, got {split_tau_s!r}")
            out["split_tau_s"] = tau
    if split_tau_s is not None and out.get("allocation") != "split":
        raise error(source, "split_tau_s", 'needs allocation = "split"')
    return out


def _number(value, source, key, error):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise error(source, key, f"must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise error(source, key, f"must be finite, got {value!r}")
    return value


def airspeed_output_index(output_names):
    """Index of the airspeed among the design outputs."""
    return list(output_names).index("vtas_mps")


def feedthrough_direction(dp, coords):
    """``w = H e_V`` (design coordinates): where one m/s of measured airspeed puts the estimate.

    ``H`` of (12) depends on ``B`` and ``C`` only (not on ``E`` or ``beta``)."""
    from cosim.design.uio import uio_H

    H = uio_H(dp.B, dp.C)
    return H[:, airspeed_output_index(coords.output_names)].copy()


def feedthrough(dp, H, G, F, coords):
    """``(F + G C A) H e_V``: virtual control per m/s of measured airspeed (``l`` values; the law
    commands minus this)."""
    GCA = G @ dp.C @ dp.A
    return (np.atleast_2d(F) + GCA) @ H[:, airspeed_output_index(coords.output_names)]


def surface_authority(trim_positions_rad, limits):
    """Travel (rad) of each surface from trim to its nearer stop.

    Parameters
    ----------
    trim_positions_rad : sequence of float
        Trimmed position of each surface (rad, absolute).
    limits : sequence of (min_rad, max_rad)
    """
    return np.array(
        [min(hi - p, p - lo) for p, (lo, hi) in zip(trim_positions_rad, limits)], dtype=float
    )


def rho_authority(u_per_v, trim_positions_rad, limits):
    """The largest ``rho`` (rad of virtual control) whose sliding term alone stays within every
    surface's travel from trim.

    Parameters
    ----------
    u_per_v : array (surfaces x l)
        ``T_u B2ᵀ``: rad of each surface per unit of virtual control.
    trim_positions_rad, limits
        As :func:`surface_authority`.

    Returns
    -------
    float
        ``min_i travel_i / |u_per_v_i|`` (the 2-norm of each row for ``l > 1``); ``inf`` if no
        surface takes any virtual control.
    """
    gain = np.linalg.norm(np.atleast_2d(np.asarray(u_per_v, dtype=float)), axis=1)
    travel = surface_authority(trim_positions_rad, limits)
    ratios = [t / g for t, g in zip(travel, gain) if g > 0.0]
    return float(min(ratios)) if ratios else math.inf
