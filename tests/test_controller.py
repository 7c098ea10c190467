"""The runtime controller: its folded fast path against a plain evaluation of the paper's equations.

The plain evaluation below writes (10), (11), (64), (65), (47), (50) and the autothrottle out term
by term, and integrates the continuous dynamics between samples with an adaptive Runge-Kutta solver
(measurements held), so it shares nothing with the controller's expm folding.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.controllers.ism_uio import IsmUioController
from cosim.design import build_design

RATE_HZ = 60
TRIM = SimpleNamespace(
    mass_kg=263000.0,
    vtas_mps=92.6,
    altitude_m=600.0,
    alpha_rad=0.071,
    theta_rad=0.071,
    fpa_rad=0.0,
    elevator_rad=-0.012,
    stabilizer_rad=0.031,
    epr=1.21,
)


@pytest.fixture(scope="module")
def design():
    return build_design("paper").data


def _signals(n):
    """Measurements (q, V, theta absolute) and an FPA reference that exercise every term."""
    k = np.arange(n)
    ys = np.column_stack(
        [
            0.02 * np.sin(0.11 * k),
            TRIM.vtas_mps + 0.8 * np.cos(0.05 * k),
            TRIM.theta_rad + 0.03 * np.sin(0.03 * k + 0.4),
        ]
    )
    refs = np.where(k > n // 4, 0.05, 0.0) + 0.01 * np.sin(0.07 * k)
    return ys, refs


def _plain(design, ys, refs, rho, delta, adaptive=False):
    d = {
        k: np.atleast_2d(np.asarray(design[k], float))
        for k in ("A", "C", "A0", "L", "H", "F", "G", "L_r", "B2")
    }
    A, C, A0, L, H, F, G, L_r, B2 = (
        d[k] for k in ("A", "C", "A0", "L", "H", "F", "G", "L_r", "B2")
    )
    T_y = np.asarray(design["coordinates"]["T_y"], float)
    T_u = np.asarray(design["coordinates"]["T_u"], float)
    Kp, Ki = design["autothrottle"]["Kp"], design["autothrottle"]["Ki"]
    n, dt = A.shape[0], 1.0 / RATE_HZ
    ad = design.get("adaptive", {})

    def y_design(x_r, y):
        return T_y @ np.array([x_r, y[0], y[1] - TRIM.vtas_mps, y[2] - TRIM.theta_rad])

    x0_obs = np.asarray(design["x0_obs"], float).reshape(n)
    z = x0_obs - H @ y_design(0.0, ys[0])
    s = -G @ y_design(0.0, ys[0])  # sigma(0) = 0: -G y(0) in (65)
    x_r = 0.0
    P0 = np.asarray(ad["P0"], float) if adaptive else None
    eps = 1.1 * np.sqrt(x0_obs @ P0 @ x0_obs) + 1e-6 if adaptive else 0.0
    us, sigmas = [], []
    for y, r in zip(ys, refs):
        r2 = np.atleast_1d(r - TRIM.fpa_rad)
        yd = y_design(x_r, y)
        x_hat = z + H @ yd  # (11)
        sigma = G @ yd + s  # (65)
        v_l = -F @ x_hat - G @ C @ A @ x_hat + L_r @ r2  # linear part of (64)
        if adaptive:  # (50)
            rho = (
                ad["delta_a"] * ad["norm_GC"] * np.linalg.norm(x_hat)
                + np.linalg.norm(v_l)
                + eps * (ad["norm_GCA"] + ad["delta_a"] * ad["norm_GC"]) / ad["p0"]
                + ad["eta"]
            ) / (1.0 - ad["lambda_0"])
        v = v_l - rho * sigma / (np.linalg.norm(sigma) + delta)  # (64), smoothed
        u_surf = T_u @ (B2.T @ v)  # (6)
        dV = y[1] - TRIM.vtas_mps
        epr = TRIM.epr + Kp * (0.0 - dV) + Ki * x_r  # autothrottle, text after (61)
        us.append([TRIM.elevator_rad + u_surf[0], TRIM.stabilizer_rad + u_surf[1], epr])
        sigmas.append(sigma.copy())

        def rhs(t, w):
            z_, xr_ = w[:n], w[n + 1]
            yd_ = y_design(xr_, y)
            return np.concatenate(
                [
                    A0 @ z_ + L @ yd_,  # (10)
                    F @ (z_ + H @ yd_) - L_r @ r2,  # integrand of (65)
                    [-dV],
                ]
            )  # x_r' = r1 - V

        w = solve_ivp(
            rhs, (0.0, dt), np.concatenate([z, s, [x_r]]), method="RK45", rtol=1e-11, atol=1e-13
        ).y[:, -1]
        z, s, x_r = w[:n], w[n : n + 1], w[n + 1]
        if adaptive:  # (47), ||x_hat|| held
            eps = np.exp(-ad["m0"] * dt) * eps + ad["m1"] * (1.0 - np.exp(-ad["m0"] * dt)) / ad[
                "m0"
            ] * np.linalg.norm(x_hat)
    return np.array(us), np.array(sigmas)


def _fast(ctrl, ys, refs):
    x = ctrl.initial_state(ys[0])
    us, sigmas, rhos = [], [], []
    for k, (y, r) in enumerate(zip(ys, refs)):
        x, out = ctrl.step(k / RATE_HZ, x, y, r)
        us.append(out.u.copy())
        sigmas.append(out.sigma.copy())
        rhos.append(out.rho)
    return np.array(us), np.array(sigmas), np.array(rhos)


# The plain path integrates with RK45 at rtol 1e-11 over 120 samples; the commands are O(0.1-1),
# so agreement to 1e-8 leaves three orders of margin over the integrator's error and is still far
# below any physically meaningful deflection (1e-8 rad).
AGREE = 1e-8


@pytest.mark.parametrize("rho, delta", [(2.0, 0.05), (2.0, 0.01), (0.0, 0.05)])
def test_fast_path_equals_plain_equations(design, rho, delta):
    ys, refs = _signals(120)
    mode = "linear" if rho == 0.0 else "fixed"
    ctrl = IsmUioController.from_design(design, TRIM, RATE_HZ, rho=rho, delta=delta, mode=mode)
    u_fast, s_fast, _ = _fast(ctrl, ys, refs)
    u_plain, s_plain = _plain(design, ys, refs, rho, delta)
    assert np.abs(u_fast).max() > 1e-3  # the test signals really drive the law
    np.testing.assert_allclose(u_fast, u_plain, atol=AGREE, rtol=0)
    np.testing.assert_allclose(s_fast, s_plain, atol=AGREE, rtol=0)


def test_adaptive_gain_equals_plain_equations(design):
    ys, refs = _signals(120)
    ctrl = IsmUioController.from_design(design, TRIM, RATE_HZ, delta=0.05, mode="adaptive")
    u_fast, s_fast, rho = _fast(ctrl, ys, refs)
    u_plain, s_plain = _plain(design, ys, refs, None, 0.05, adaptive=True)
    assert np.all(rho > 0) and np.ptp(rho) > 0  # the gain is state dependent
    np.testing.assert_allclose(u_fast, u_plain, atol=AGREE, rtol=0)


def test_surface_commands_follow_the_fixed_allocation(design):
    """u = B2^T v: every surface deviation is a multiple of T_u B2^T, whatever v is (6)."""
    ys, refs = _signals(200)
    ctrl = IsmUioController.from_design(design, TRIM, RATE_HZ, rho=2.0, delta=0.05)
    u, _, _ = _fast(ctrl, ys, refs)
    dev = u[:, :2] - [TRIM.elevator_rad, TRIM.stabilizer_rad]
    direction = np.asarray(design["coordinates"]["T_u"], float) @ np.asarray(
        design["B2"], float
    ).reshape(-1)
    cross = dev[:, 0] * direction[1] - dev[:, 1] * direction[0]
    # Round-off of O(1) products only: 1e-12 relative to the deviations' size.
    assert np.abs(cross).max() <= 1e-12 * max(1.0, np.abs(dev).max())
    assert np.abs(dev).max() > 1e-3


def test_linear_mode_drops_only_the_sliding_term(design):
    ys, refs = _signals(50)
    fixed = IsmUioController.from_design(design, TRIM, RATE_HZ, rho=2.0, delta=0.05)
    linear = IsmUioController.from_design(design, TRIM, RATE_HZ, rho=2.0, delta=0.05, mode="linear")
    assert linear.rho == 0.0
    xf, xl = fixed.initial_state(ys[0]), linear.initial_state(ys[0])
    direction = fixed.u_nl[:, 0]
    for k in range(50):
        xf, of = fixed.step(k / RATE_HZ, xf, ys[k], refs[k])
        xl, ol = linear.step(k / RATE_HZ, xl, ys[k], refs[k])
        # Same state update (the law does not feed back into the controller's own dynamics).
        np.testing.assert_allclose(xf, xl, atol=1e-14, rtol=0)
        sig = float(of.sigma[0])
        expected = -2.0 * sig / (abs(sig) + 0.05) * direction
        np.testing.assert_allclose(of.u - ol.u, expected, atol=1e-12, rtol=0)


def test_zero_deviation_holds_trim(design):
    """At trim with a perfect observer start the commands stay at trim (an equilibrium of the
    law)."""
    d = dict(design)
    d["x0_obs"] = np.zeros(np.asarray(design["A"]).shape[0])
    ctrl = IsmUioController.from_design(d, TRIM, RATE_HZ, rho=2.0, delta=0.05)
    y = np.array([0.0, TRIM.vtas_mps, TRIM.theta_rad])
    x = ctrl.initial_state(y)
    for k in range(100):
        x, out = ctrl.step(k / RATE_HZ, x, y, TRIM.fpa_rad)
    # Exactly representable zeros propagate; only round-off of the trim subtraction remains.
    np.testing.assert_allclose(
        out.u, [TRIM.elevator_rad, TRIM.stabilizer_rad, TRIM.epr], atol=1e-12
    )
    assert abs(float(out.sigma[0])) < 1e-12


@pytest.mark.parametrize("mode", ["fixed", "linear", "adaptive"])
def test_stepper_is_step_to_the_last_bit(design, mode):
    """The loop's stepper (state in a context the caller owns, result written into a caller's
    buffer, commands returned as floats) is the plain ``step`` recursion, bit for bit, in every
    mode."""
    ys, refs = _signals(150)
    ctrl = IsmUioController.from_design(
        design, TRIM, RATE_HZ, rho=None if mode == "adaptive" else 2.0, delta=0.05, mode=mode
    )
    big = np.full(ctrl.result_size + 7, np.nan)
    result = big[5 : 5 + ctrl.result_size]  # a view inside a larger row, as the loop's
    x = ctrl.initial_state(ys[0])
    context = ctrl.flight_context(state=x, result=result)
    step = ctrl.stepper(context)
    for k, (y, r) in enumerate(zip(ys, refs)):
        x_next, out = ctrl.step(k / RATE_HZ, x, y, r)
        u = step(float(y[0]), float(y[1]), float(y[2]), float(r))
        assert type(u) is tuple and u == tuple(out.u.tolist())
        assert result[: len(x_next)].tobytes() == x_next.tobytes()
        assert (
            result.tobytes()
            == np.concatenate(
                [x_next, out.record, result[len(x_next) + len(out.record) :]]
            ).tobytes()
        )
        assert context.state.tobytes() == x_next.tobytes()
        assert context.rho == out.rho
        x = x_next
    assert (
        np.isnan(big[:5]).all() and np.isnan(big[5 + ctrl.result_size :]).all()
    )  # nothing outside


@pytest.mark.parametrize("mode", ["fixed", "adaptive"])
def test_the_controller_holds_no_flight_state(design, mode):
    """Parameters only: two flights interleaved tick by tick on one controller, each in its own
    context, give the numbers of each flown alone; step() leaves every context as it was."""
    ys, refs = _signals(80)
    ctrl = IsmUioController.from_design(
        design, TRIM, RATE_HZ, rho=None if mode == "adaptive" else 2.0, delta=0.05, mode=mode
    )
    other_ys = ys[::-1].copy()  # a second, different flight
    alone = []
    for signals in (ys, other_ys):
        context = ctrl.flight_context(signals[0])
        step = ctrl.stepper(context)
        alone.append([step(*map(float, y), float(r)) for y, r in zip(signals, refs)])
    a, b = ctrl.flight_context(ys[0]), ctrl.flight_context(other_ys[0])
    step_a, step_b = ctrl.stepper(a), ctrl.stepper(b)
    together = ([], [])
    for k in range(len(refs)):
        together[0].append(step_a(*map(float, ys[k]), float(refs[k])))
        held = a.state.copy(), b.state.copy()
        ctrl.step(0.0, held[0] + 1.0, ys[k] * 1.5, 0.2)  # a pure step in between changes nothing
        assert a.state.tobytes() == held[0].tobytes() and b.state.tobytes() == held[1].tobytes()
        together[1].append(step_b(*map(float, other_ys[k]), float(refs[k])))
    assert together[0] == alone[0] and together[1] == alone[1]
    assert alone[0] != alone[1]  # the two flights really differ


def test_a_context_refuses_a_result_buffer_it_cannot_fill(design):
    ctrl = IsmUioController.from_design(design, TRIM, RATE_HZ, rho=2.0, delta=0.05)
    with pytest.raises(ValueError, match="contiguous"):
        ctrl.flight_context(result=np.empty(ctrl.result_size + 1))
    with pytest.raises(ValueError, match="contiguous"):
        ctrl.flight_context(result=np.empty(2 * ctrl.result_size)[::2])
