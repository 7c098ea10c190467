"""The offline design pipeline of the paper's Sections 2-4, from the design-model file to a
:class:`~cosim.design.artifact.Design`. See ``docs/design.md`` for the readings."""

import copy
import dataclasses
import functools
from pathlib import Path

import numpy as np

from cosim.design import cache as disk_cache
from cosim.design import lmi as lmi_mod
from cosim.design.artifact import Design
from cosim.design.assumptions import check_assumptions, pairs
from cosim.design.autothrottle import autothrottle_record
from cosim.design.compare import comparison_rows, option_rows
from cosim.design.model import (
    DEFAULT_MODEL_PATH,
    PAPER_F_READING,
    augment,
    design_coordinates,
    load_design_model,
    printed_F_readings,
    to_design,
)
from cosim.design.options import (
    DEFAULT_ENGINE_LAG_S,
    feedthrough,
    feedthrough_direction,
    normalise_design_options,
)
from cosim.design.robustness import (
    adaptive_gains,
    closed_loop,
    gamma_2,
    gamma_a,
    lambda_0_single_failure,
)
from cosim.design.split import split_record
from cosim.design.uio import build_observer, gain_G, normalise_E
from cosim.design.weights import normalise_allocation_weights, normalise_gain_bound
from cosim.infra.errors import DesignModelError
from cosim.infra.provenance import hash_file, stamp

GAIN_SETS = ("paper", "synthesized", "lqr")
#: The printed E must give E C B = I at least this closely (it is printed to four decimals).
ECB_MAX_ERROR = 1e-2
#: The synthesized set is solved at this multiple of the smallest feasible gamma_2 when (37) is :
# infeasible at the small-gain bound 1/gamma_a (at the boundary itself the solution is
# ill-conditioned).
GAMMA_SLACK = 1.05
#: Relative precision of the gamma_2 bisection (the fallback when the min gamma_2 SDP is not
# solved).
GAMMA_BISECTION_RTOL = 1e-2
#: Reachability constant eta of (50); a design choice, the paper does not print one.
ETA = 0.1


def _L_r(dp, G, F):
    """(63): ``L_r = -(C_c (A - B_v F - B_v G C A)^-1 B_v)^-1``."""
    Acl = dp.A - dp.B_v @ F - dp.B_v @ G @ dp.C @ dp.A
    return -np.linalg.inv(dp.C_c @ np.linalg.solve(Acl, dp.B_v))


#: In-process results keyed by (gains, model file, its SHA-256, allocation weights, gain bound):
#: campaigns build the same design for every run, and the synthesis is about a second of SDP solves.
_CACHE = {}
#: The same keys for designs the solver could not solve: their reasons.
_FAILED = {}


def build_design(
    gains="paper",
    model_path=None,
    allocation_weights=None,
    use_cache=True,
    gain_bound=None,
    gamma_slack=None,
    airspeed_gain_bound=None,
    autothrottle=None,
    engine_lag_s=None,
    allocation=None,
    split_tau_s=None,
    cross_checks=True,
):
    """Run the design pipeline and return a :class:`Design` (a fresh copy on every call).

    Parameters
    ----------
    gains : {"paper", "synthesized"}
        ``paper``: the printed F (reading (a), see :func:`printed_F_readings`) and the printed E,
        ``L1 = beta B E`` with ``beta = lmi.BETA_MAX``. ``synthesized``: F and beta from the LMI
        problem (37), (41), (42), (43) with the printed E normalised to ``E C B = I``.
    model_path : path-like, optional
        Design-model TOML; defaults to ``aircraft/b747_ftc/design_model.toml``.
    allocation_weights : sequence of two floats, optional
        ``[w_elevator, w_stabilizer] > 0``: the design is made on the input-weighted ``B W^(1/2)``
        (``u_phys = W^(1/2) ũ``, recorded as ``coordinates.T_u``), so that the fixed allocation
        ``B2 B2ᵀ = I`` holds for ``ũ``; every figure is computed for that model and the artifact
        records ``allocation_weights``. None or ``[1, 1]`` is the paper's ``W = I`` and gives the
        unweighted artifact exactly (no ``allocation_weights`` key). Refused with ``gains="paper"``
        (:data:`cosim.design.weights.PAPER_REFUSAL`).
    use_cache : bool
        Reuse an earlier result for the same gains, weights, bound and byte-identical model file:
        from this process (:func:`cosim.design.weights.design_key` names it), else from the disk
        cache of designs by their design hash (:mod:`cosim.design.cache`, which a new result is
        written to). False: build it, and leave both caches alone.
    gain_bound : float, optional
        ``b > 0``: the synthesis is solved with the extra constraint ``||F||_2 <= b`` (spectral norm
        of the state-feedback gain in design coordinates, rad of virtual control per unit of design
        state; :mod:`cosim.design.lmi`), in the min ``gamma_2**2`` SDP and in min trace(Z) alike;
        the LQR-only cross-check stays unbounded. The artifact records ``gain_bound`` (the bound and
        the achieved norm); None (the default) gives the unbounded artifact exactly. Refused with
        ``gains="paper"``.
    gamma_slack : float, optional
        Synthesized gains: the multiple of the smallest feasible ``gamma_2`` the synthesis is solved
        at (default :data:`GAMMA_SLACK`); recorded as ``design_options.gamma_slack``.
    airspeed_gain_bound : float, optional
        Synthesized gains: ``b > 0`` adds the convex bound ``|(F + G C A) H e_V| <= b`` on the
        airspeed feed-through (rad of virtual control per m/s; :mod:`cosim.design.lmi`).
    autothrottle : {"paper", "matched"}, optional
        The speed loop's PI: the paper's printed Kp, Ki (default) or the PI designed for the
        engine lag ``engine_lag_s`` (:mod:`cosim.design.autothrottle`); the design model is
        augmented with the gains flown.
    engine_lag_s : float, optional
        The engine's EPR lag (s) the speed loop is designed and judged on (needed by "matched";
        with "paper" it only adds the loop's eigenvalues on that engine to the record).
    cross_checks : bool
        Synthesized gains: also solve the synthesis' cross-checks, which do not change F (the
        feasibility at the paper's printed bound, the LQR inequalities alone against
        ``control.lqr``, SCS's second opinion where CLARABEL gives up). False skips them, records
        ``solver.synthesis.cross_checks = false``, and neither reads nor writes the caches (they
        hold complete designs).

    Raises
    ------
    InputError
        Bad allocation weights or gain bound, or paper gains with ``W != I`` or with a bound.
    DesignModelError
        Malformed design-model data or a violated assumption A1-A3.
    lmi.SynthesisError
        The solver never returned an accurate ("optimal") solution.
    """
    if gains not in GAIN_SETS:
        raise ValueError(f"gains must be one of {GAIN_SETS}, got {gains!r}")
    path = Path(model_path) if model_path is not None else DEFAULT_MODEL_PATH
    weights = normalise_allocation_weights(
        allocation_weights, gains=gains, source=path, key="allocation_weights"
    )
    bound = normalise_gain_bound(gain_bound, gains=gains, source=path, key="gain_bound")
    options = normalise_design_options(
        gains,
        gamma_slack=gamma_slack,
        airspeed_gain_bound=airspeed_gain_bound,
        autothrottle=autothrottle,
        engine_lag_s=engine_lag_s,
        allocation=allocation,
        split_tau_s=split_tau_s,
        source=path,
    )
    key = None
    if use_cache and cross_checks and path.is_file():
        key = (gains, str(path.resolve()), hash_file(path), weights)
        key = key if bound is None else key + (("gain_bound", bound),)
        key = key + tuple(sorted(options.items()))
        if key in _CACHE:
            return copy.deepcopy(_CACHE[key])
    if key in _FAILED:
        raise lmi_mod.SynthesisError(_FAILED[key])
    digest = design = None
    if key is not None and disk_cache.enabled():  # built before, by this code: read it
        digest = disk_cache.design_hash(gains, key[2], weights, bound, options)
        design = disk_cache.load(digest)
        failure = None if design is not None else disk_cache.load_failure(digest)
        if failure is not None:
            _FAILED[key] = failure
            raise lmi_mod.SynthesisError(failure)
    if design is None:
        try:
            design = _build(gains, path, weights, bound, options, cross_checks)
        except lmi_mod.SynthesisError as exc:  # as deterministic as a solution: kept like one
            if key is not None:
                _FAILED[key] = str(exc)
            if digest is not None:
                disk_cache.store_failure(digest, str(exc))
            raise
        if digest is not None:
            disk_cache.store(digest, design)
    if key is not None:
        _CACHE[key] = copy.deepcopy(design)
    return design


def _build(gains, model_path, weights=None, gain_bound=None, options=None, cross_checks=True):
    """The design of one gain set from the design model file: coordinates, G, E, the gains, the
    observer, the robustness figures and the comparison with the paper's printed figures.
    ``weights``: normalised allocation weights (None for ``W = I``); ``gain_bound``: the bound on
    ``||F||_2`` of the synthesis (None: unbounded); ``options``: the design options of
    :func:`normalise_design_options` (empty: the paper's choices); ``cross_checks``: as
    :func:`build_design`."""
    options = dict(options or {})
    model = load_design_model(model_path)
    speed_loop = None
    if "autothrottle" in options or "engine_lag_s" in options:
        lag = options.get("engine_lag_s", DEFAULT_ENGINE_LAG_S)
        speed_loop = autothrottle_record(model, options.get("autothrottle", "paper"), lag)
        model = dataclasses.replace(model, Kp=speed_loop["Kp"], Ki=speed_loop["Ki"])
    phys = augment(model)
    coords = design_coordinates(model, phys, weights)
    dp = to_design(phys, coords, model.A_delta, model.l)
    assumptions, inv_zeros = check_assumptions(dp, model.source)
    m, l = dp.B.shape[1], dp.l
    Ti = np.linalg.inv(coords.T_x)

    G = gain_G(dp.B2, dp.C, dp.B)
    E_printed = model.E @ np.linalg.inv(coords.T_y)
    # The printed E is checked against the unweighted inputs it was printed for; for the weighted
    # inputs u~ = W^(-1/2) u it becomes W^(-1/2) E (same output combination, E C B W^(1/2) ~ I).
    w_sqrt = np.diag(coords.T_u)
    ecb_error = float(np.abs(E_printed @ dp.C @ (dp.B / w_sqrt[None, :]) - np.eye(m)).max())
    if ecb_error > ECB_MAX_ERROR:
        raise DesignModelError(
            model.source,
            "observer.E",
            f"E C B differs from I by {ecb_error:.3g} (> {ECB_MAX_ERROR:g})",
        )
    E_printed = E_printed / w_sqrt[:, None]
    E_norm = normalise_E(E_printed, dp.C, dp.B)
    Q = Ti.T @ model.Q @ Ti  # x_physᵀ Q x_phys = x_designᵀ Q_design x_design
    R = model.R

    ga = gamma_a(dp, G)
    ga_as_printed = gamma_a(dp, G, A_delta=model.A_delta)
    gamma_bound = 1.0 / ga["value"]

    F, E, beta, solver, synthesis = _choose_gains(
        gains,
        model,
        coords,
        dp,
        G,
        E_printed,
        E_norm,
        Q,
        R,
        gamma_bound,
        gain_bound,
        options,
        cross_checks,
    )
    lmi_solution = None
    if synthesis is not None:
        sol = synthesis["solution"]
        lmi_solution = {
            "X1": sol.X1,
            "X11": sol.X11,
            "X12": sol.X12,
            "X2": sol.X2,
            "Y": sol.Y,
            "Z": sol.Z,
            "N": sol.N,
            "beta": sol.beta,
            "kappa": sol.kappa,
            "gamma_2": sol.gamma_2,
        }
    obs = build_observer(dp.A, dp.B, dp.C, E, beta)
    g2, w_peak = gamma_2(dp, obs, G, F)
    Aa, _, _, A_c = closed_loop(dp, obs, G, F)
    lam0, lam_worst = lambda_0_single_failure(dp)
    adaptive = adaptive_gains(dp, obs, G, lambda_0=lam0, eta=ETA)
    adaptive["lambda_max_single_failure"] = lam_worst
    K_lqr, _, _ = lmi_mod.lqr_cross_check(dp, Q, R)

    data = {
        "gains": gains,
        "A": dp.A,
        "B": dp.B,
        "C": dp.C,
        "B_r": dp.B_r,
        "C_c": dp.C_c,
        "B_v": dp.B_v,
        "B1": dp.B1,
        "B2": dp.B2,
        "state_names": list(coords.state_names),
        "output_names": list(coords.output_names),
        "input_names": list(model.surface_inputs),
        "l": l,
        "G": G,
        "H": obs.H,
        "A_h": obs.A_h,
        "E": E,
        "beta": beta,
        "L1": obs.L1,
        "L2": obs.L2,
        "L": obs.L,
        "A0": obs.A0,
        "F": F,
        "L_r": _L_r(dp, G, F),
        "Q": Q,
        "R": R,
        "gamma_a": ga["value"],
        "gamma_a_search": ga,
        "gamma_a_A_delta_as_printed": ga_as_printed,
        "gamma_2": g2,
        "gamma_2_peak_rad_s": w_peak,
        "gamma_2_bound": gamma_bound,
        "small_gain_product": g2 * ga["value"],
        "proposition_1_holds": bool(g2 * ga["value"] < 1.0),
        "invariant_zeros": pairs(inv_zeros),
        "observer_zeros": pairs(obs.zeros),
        "closed_loop_eigenvalues": pairs(np.linalg.eigvals(A_c - dp.B_v @ F)),
        "observer_eigenvalues": pairs(np.linalg.eigvals(obs.A0)),
        "augmented_eigenvalues": pairs(np.linalg.eigvals(Aa)),
        "assumptions": assumptions,
        "solver": solver,
        "lmi_solution": lmi_solution,
        "lqr": {"K": K_lqr, "source": "control.lqr(A, B_v, Q, R), design coordinates, v = -K x"},
        **_model_record(model, coords, dp, adaptive),
    }
    if weights is not None:
        data["allocation_weights"] = list(weights)
    if options or gains == "lqr":
        data["design_options"] = {
            **options,
            "airspeed_feedthrough_rad_per_mps": feedthrough(dp, obs.H, G, F, coords).tolist(),
        }
        if speed_loop is not None:
            data["autothrottle"]["speed_loop"] = speed_loop
        if options.get("allocation") == "split":
            data["allocation_split"] = split_record(model, dp, G, options["split_tau_s"])
    if gain_bound is not None:
        data["gain_bound"] = {
            "bound": gain_bound,
            "F_norm_2": float(np.linalg.norm(F, 2)),
            "norm": "spectral norm ||F||_2 of the state-feedback gain in design coordinates "
            "(v = -F x_hat; rad of virtual control per unit of each design state)",
        }
    table = comparison_rows(model, coords, dp, data, synthesis)
    if "design_options" in data:
        table += option_rows(data)
    return Design(data=data, table=table)


def _choose_gains(
    gains,
    model,
    coords,
    dp,
    G,
    E_printed,
    E_norm,
    Q,
    R,
    gamma_bound,
    gain_bound=None,
    options=None,
    cross_checks=True,
):
    """The gain set: the paper's printed F and E (with beta at the synthesis' cap), or the LMI
    synthesis.

    Returns
    -------
    F, E, beta, solver, synthesis
        The gains in design coordinates, the solver record of the artifact, and the synthesis (None
        for the printed gains).
    """
    if gains == "paper":
        if "F" not in model.printed:
            raise DesignModelError(
                model.source, "printed.F", "missing: the paper gain set flies the printed F"
            )
        F = printed_F_readings(model, coords)[PAPER_F_READING]
        E, beta = E_printed, lmi_mod.BETA_MAX
        solver = {
            "name": None,
            "status": "not solved: printed gains",
            "solve_time_s": 0.0,
            "synthesis": None,
            "beta_choice": _beta_evidence(dp, G, E, F),
        }
        return F, E, beta, solver, None
    if gains == "lqr":
        # (42) alone with the paper's Q and R: the LQR gain of (A, B_v) in design coordinates
        # (python-control's care solution, the same K as the LMI (42)-(43) at its optimum);
        # Proposition 1 is checked afterwards, on the artifact's gamma_2 and gamma_a.
        K, _, _ = lmi_mod.lqr_cross_check(dp, Q, R)
        solver = {
            "name": "control.lqr",
            "status": "solved: (42) with the paper's Q and R, (37) not imposed",
            "solve_time_s": 0.0,
            "synthesis": None,
            "beta_choice": _beta_evidence(dp, G, E_norm, K),
        }
        return K, E_norm, lmi_mod.BETA_MAX, solver, None
    options = options or {}
    synthesis = _synthesize(
        dp,
        G,
        E_norm,
        Q,
        R,
        gamma_bound,
        model.printed.get("gamma_2_bound"),
        gain_bound,
        slack=options.get("gamma_slack", GAMMA_SLACK),
        feedthrough_bound=options.get("airspeed_gain_bound"),
        feedthrough_direction=feedthrough_direction(dp, coords),
        cross_checks=cross_checks,
    )
    sol = synthesis["solution"]
    solver = {
        "name": lmi_mod.SOLVER,
        "status": sol.status,
        "solve_time_s": sol.solve_time_s,
        "gamma_2_lmi": sol.gamma_2,
        "objective_trace_Z": sol.objective,
        "kappa": sol.kappa,
        "margin": lmi_mod.MARGIN,
        "beta_max": lmi_mod.BETA_MAX,
        "synthesis": {k: v for k, v in synthesis.items() if k != "solution"},
    }
    return sol.F, E_norm, sol.beta, solver, synthesis


def _model_record(model, coords, dp, adaptive):
    """The artifact's record of the design model it came from: coordinates, autothrottle, ISM
    settings,
    the adaptive gains, the plant matrices and the provenance (in the artifact's key order)."""
    return {
        "coordinates": {
            "T_x": coords.T_x,
            "T_y": coords.T_y,
            "T_u": coords.T_u,
            "x_phys_names": list(model.state_names),
            "y_phys_names": list(model.output_names),
            "u_phys_names": list(model.surface_inputs),
            "channel_states": list(coords.channel_states),
            "note": "x_design = T_x x_phys, y_design = T_y y_phys, u_phys = T_u u_design; physical "
            "values are "
            "deviations from trim. The l channel state (largest row norm of B) is moved last and "
            "scaled "
            "by (B2 B2^T)^(-1/2) so that B2 B2^T = I.",
        },
        "autothrottle": {
            "Kp": model.Kp,
            "Ki": model.Ki,
            "C_1": model.C_1.tolist(),
            "law": "delta_epr = Kp (r1 - V) + Ki x_r, d x_r/dt = r1 - V (physical deviations)",
        },
        "ism": {"rho": model.rho, "delta": model.delta},
        "x0_obs": coords.T_x @ model.x0_obs,
        "adaptive": adaptive,
        "A_p": model.A_p,
        "B_p": model.B_p,
        "C_p": model.C_p,
        "plant_state_names": list(model.plant_state_names),
        "plant_input_names": list(model.plant_input_names),
        "A_delta": model.A_delta,
        "A_delta_design": dp.A_delta,
        "operating_point": model.operating_point,
        "provenance": {
            "design_model_file": model.source,
            "design_model_sha256": hash_file(model.source),
            **_stamp(),
        },
    }


@functools.lru_cache(maxsize=1)
def _process_stamp():
    return stamp()


def _stamp():
    """The provenance stamp (package versions, git revision), taken at the first design of the
    process: the code a process runs and its packages do not change under it, and the stamp costs
    0.03-0.1 s
    of importlib.metadata look-ups and two git calls."""
    return copy.deepcopy(_process_stamp())


def _beta_evidence(dp, G, E, F):
    """The paper prints no beta. The paper set uses lmi.BETA_MAX, the value the synthesis itself
    settles on (its optimum sits at that cap); this records gamma_2 of the printed F over beta to
    show that the choice does not move the paper set's robustness figure once beta >~ 3."""
    out = {
        "beta": lmi_mod.BETA_MAX,
        "reason": "beta is not printed; the synthesis drives beta to its cap "
        "lmi.BETA_MAX, and gamma_2 of the printed F is flat in beta above ~3",
        "gamma_2_by_beta": {},
    }
    for beta in (1.0, 10.0, lmi_mod.BETA_MAX, 1000.0):
        g2, _ = gamma_2(dp, build_observer(dp.A, dp.B, dp.C, E, beta), G, F)
        out["gamma_2_by_beta"][f"{beta:g}"] = g2
    return out


def _synthesize(
    dp,
    G,
    E,
    Q,
    R,
    gamma_bound,
    gamma_printed=None,
    gain_bound=None,
    slack=GAMMA_SLACK,
    feedthrough_bound=None,
    feedthrough_direction=None,
    cross_checks=True,
):
    """The synthesis of Section 3.2.

    Feasibility of (37), (41)-(43) is tested at the small-gain bound ``1/gamma_a`` (and at the
    paper's printed bound, for the comparison). When CLARABEL does not solve it there, the
    smallest feasible ``gamma_2`` is found by one SDP, min ``gamma_2**2`` subject to the same
    constraints (they are affine in ``gamma_2**2``), and trace(Z) is then minimised at
    ``GAMMA_SLACK`` times it. Should CLARABEL not solve that SDP, a bisection on the feasibility
    problem (relative precision ``GAMMA_BISECTION_RTOL``) takes its place. When CLARABEL gives up
    (rather than certifying infeasibility) at a bound, SCS is asked for a second opinion at the
    larger such bound (an infeasible gamma_2 makes every smaller one infeasible).
    The LQR inequalities (42), (43) are also solved alone for the cross-check with control.lqr.
    ``gain_bound`` (or None) adds ``||F||_2 <= gain_bound`` to every problem but that cross-check,
    ``feedthrough_bound`` (or None) the airspeed feed-through bound along
    ``feedthrough_direction``; ``slack`` is the multiple of the smallest feasible gamma_2.
    ``cross_checks=False`` skips what does not decide F: the printed bound's feasibility, the LQR
    inequalities alone and SCS's second opinion.
    """
    extra = {"gain_bound": gain_bound}
    nu_search = None
    if feedthrough_bound is not None:
        nu, nu_search = _feedthrough_nu(
            dp, G, E, Q, R, gain_bound, feedthrough_bound, feedthrough_direction
        )
        extra.update(
            feedthrough_bound=feedthrough_bound,
            feedthrough_direction=feedthrough_direction,
            feedthrough_nu=nu,
        )
    synth = lmi_mod.Synthesis(dp, G, E, Q, R, **extra)
    ok = lmi_mod.ACCEPTED_STATUS
    # Only the statuses of the feasibility checks are recorded, so they solve in a background thread
    # while this one compiles the other problems (cvxpy compiles in this thread only): the min
    # gamma_2 SDP, needed unless (37) is solved at the computed bound (compiled in any case,
    # ~0.1-0.3 s), and the LQR-only problem.
    pending = {"computed_bound": (gamma_bound, synth.start_status(gamma_bound))}
    if gamma_printed is not None and cross_checks:
        pending["printed_bound"] = (float(gamma_printed), synth.start_status(gamma_printed))
    smallest = lmi_mod.Synthesis(dp, G, E, Q, R, gamma_free=True, **extra)
    smallest.compile()
    lqr_only = None
    if cross_checks:
        lqr_only = lmi_mod.Synthesis(dp, G, E, Q, R, include_37=False)
        lqr_only.compile()
    checks = {name: (g, job.result()) for name, (g, job) in pending.items()}
    # Feasibility is monotone in gamma_2, so one second opinion at the largest unsolved bound covers
    # both; it too solves in the background while CLARABEL goes on below.
    second_opinion = None
    unsolved = [
        (g, name) for name, (g, status) in checks.items() if status not in (ok, "infeasible")
    ]
    if unsolved and cross_checks:
        g, name = max(unsolved)
        second_opinion = (name, synth.start_status(g, solver="SCS"))
    trail = [[g, st] for g, st in checks.values()]
    gamma_min, method = None, None
    if checks["computed_bound"][1] == ok:
        target = gamma_bound
    else:
        status, gamma_min = smallest.smallest_gamma_2()
        trail.append([gamma_min, f"{status} (min gamma_2)"])
        method = "min gamma_2 SDP"
        if (
            status == "infeasible"
        ):  # a certificate: no gamma_2 at all (only seen with a tight gain bound)
            bound = "" if gain_bound is None else f" with ||F||_2 <= {gain_bound:g}"
            if feedthrough_bound is not None:
                bound += f" with |(F + GCA) H e_V| <= {feedthrough_bound:g}"
            raise lmi_mod.SynthesisError(
                f"(37), (41)-(43){bound} are infeasible for every gamma_2 "
                "(min gamma_2 SDP: infeasible)"
            )
        if gamma_min is None:
            lo = max(
                g for g, status in checks.values() if status != ok
            )  # unsolved there, so below too
            gamma_min = _bisect(synth, lo, trail)
            method = f"bisection rtol {GAMMA_BISECTION_RTOL:g}"
        target = slack * gamma_min
    status, sol = synth.solve(target)
    regularized = (
        ""
        if synth.regularization is None
        else f", CLARABEL static regularization {synth.regularization:g} after its default gave up"
    )
    trail.append([target, f"{status} (min trace Z{regularized})"])
    if sol is None:
        raise lmi_mod.SynthesisError(
            f"min trace(Z) subject to (37), (42), (43) at gamma_2 = {target:.4g}: status {status}"
        )
    status_lqr, sol_lqr = lqr_only.solve(1.0) if cross_checks else (None, None)
    if cross_checks and sol_lqr is None:
        raise lmi_mod.SynthesisError(
            f"the LQR inequalities (42), (43) alone were not solved: status {status_lqr}"
        )
    second = {} if second_opinion is None else {second_opinion[0]: second_opinion[1].result()}
    return {
        "gamma_2_bound": gamma_bound,
        "status_at_bound": checks["computed_bound"][1],
        "feasible_at_bound": checks["computed_bound"][1] == ok,
        "gamma_2_printed_bound": checks.get("printed_bound", (None, None))[0],
        "status_at_printed_bound": checks.get("printed_bound", (None, None))[1],
        "scs_second_opinion": second,
        "smallest_feasible_gamma_2": gamma_min,
        "smallest_gamma_method": method,
        "gamma_slack": slack,
        "solved_at_gamma_2": sol.gamma_2,
        "trail": trail,
        **({} if nu_search is None else {"feedthrough_nu_search": nu_search}),
        "F_lqr_lmi": None if sol_lqr is None else sol_lqr.F,
        # recorded only when skipped, so a complete design's artifact is what it always was
        **({} if cross_checks else {"cross_checks": False}),
        "solution": sol,
    }


#: The grid of nu searched for the airspeed feed-through bound (``wᵀ X2⁻¹ w <= nu``, lmi).
FEEDTHROUGH_NU_GRID = tuple(10.0**k for k in (-1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0))


def _feedthrough_nu(dp, G, E, Q, R, gain_bound, bound, direction):
    """The nu of :data:`FEEDTHROUGH_NU_GRID` with the smallest feasible gamma_2 under the
    feed-through bound, and the search's record ``[[nu, status, gamma_2], ...]``.

    Raises
    ------
    SynthesisError
        No nu of the grid gives a feasible problem (or the bound is below ``|G C A w|``, which no
        F can undo).
    """
    record = []
    for nu in FEEDTHROUGH_NU_GRID:
        try:
            problem = lmi_mod.Synthesis(
                dp,
                G,
                E,
                Q,
                R,
                gamma_free=True,
                gain_bound=gain_bound,
                feedthrough_bound=bound,
                feedthrough_direction=direction,
                feedthrough_nu=nu,
            )
        except ValueError as exc:
            raise lmi_mod.SynthesisError(str(exc)) from None
        status, g = problem.smallest_gamma_2()
        record.append([nu, status, g])
    solved = [(g, nu) for nu, status, g in record if g is not None]
    if not solved:
        raise lmi_mod.SynthesisError(
            f"(37), (41)-(43) with |(F + GCA) H e_V| <= {bound:g}: no nu of the grid solved "
            f"(statuses {[r[1] for r in record]})"
        )
    return min(solved)[1], record


def _bisect(synth, lo, trail):
    """Smallest gamma_2 at which CLARABEL solves the feasibility problem, to GAMMA_BISECTION_RTOL:
    bracketed by doubling from ``lo`` (not solved there), then bisected. Appends to ``trail``."""
    hi = 2.0 * lo
    for _ in range(12):
        status = synth.status(hi)
        trail.append([hi, status])
        if status == lmi_mod.ACCEPTED_STATUS:
            break
        lo, hi = hi, 2.0 * hi
    else:
        raise lmi_mod.SynthesisError(
            f"(37), (42), (43) not solved for gamma_2 up to {hi:.4g}; statuses {trail}"
        )
    while hi - lo > GAMMA_BISECTION_RTOL * hi:
        mid = 0.5 * (lo + hi)
        status = synth.status(mid)
        trail.append([mid, status])
        if status == lmi_mod.ACCEPTED_STATUS:
            hi = mid
        else:
            lo = mid
    return hi
