"""The fixed-step loop on the linear twin: time, step order, lock-step timing, the monitor."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.controllers.ism_uio import IsmUioController
from cosim.infra.errors import PlantFailure
from cosim.plants.linear_plant import LinearPlant
from cosim.sim.loop import Monitor, fly

TRIM = SimpleNamespace(
    mass_kg=263000.0,
    vtas_mps=92.6,
    altitude_m=600.0,
    alpha_rad=0.07,
    theta_rad=0.07,
    fpa_rad=0.0,
    elevator_rad=0.0,
    stabilizer_rad=0.01,
    epr=1.2,
)


@pytest.fixture(scope="module")
def design():
    from cosim.design import build_design

    return build_design("paper").data


def _climb(duration_s, rate_hz, fpa_deg=3.0, start_s=1.0, tau_s=2.0):
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz
    return np.where(
        t >= start_s, math.radians(fpa_deg) * (1.0 - np.exp(-(t - start_s) / tau_s)), 0.0
    )


def _wide_limits():
    """Actuators that never saturate, without lag: these tests are about the loop, not the
    actuators (the shipped actuator model is tested in test_linear_plant.py and the run tests)."""
    from cosim.plants.actuators import DEFAULT_ACTUATORS

    lim = type(DEFAULT_ACTUATORS["elevator"])
    wide = lim(math.radians(-30.0), math.radians(30.0), math.radians(200.0), 0.0)
    return {"elevator": wide, "stabilizer": wide}


def _plant(design, plant_rate=120, cls=LinearPlant):
    return cls(design, TRIM, plant_rate, surface_limits=_wide_limits(), epr_lag_s=0.0)


def _fly(design, ctrl_rate=120, plant_rate=120, duration_s=10.0, **kw):
    plant = _plant(design, plant_rate)
    ctrl = IsmUioController.from_design(design, TRIM, ctrl_rate, rho=2.0, delta=0.05)
    return fly(plant, ctrl, _climb(duration_s, ctrl_rate), TRIM, controller_rate_hz=ctrl_rate, **kw)


def test_time_comes_from_the_frame_counter(design):
    flight = _fly(design, ctrl_rate=40, duration_s=5.0)
    assert flight.status == "ok"
    t = flight.table["time_s"].to_numpy()
    # Exactly k / rate (integer counter divided once), never an accumulated sum.
    assert np.array_equal(t, np.arange(201) * 3 / 120)


def test_rate_that_does_not_divide_is_refused(design):
    with pytest.raises(ValueError, match="divide"):
        _fly(design, ctrl_rate=50)


# The lock-step model is computed after the flight by one modal filter per mode; against the plant's
# frame-by-frame recursion that differs by round-off only: ~1e-14 rad in angles, ~1e-12 m/s in
# airspeed and ~1e-11 m in altitude (a 960-term cumulative sum at 600 m) over these runs.
LOCKSTEP_ATOL = {"fpa_rad": 1e-12, "q_rad_s": 1e-12, "vtas_mps": 1e-10, "altitude_m": 1e-9}


@pytest.mark.parametrize("ctrl_rate", [120, 40])
def test_lockstep_twin_of_the_linear_plant_is_exact(design, ctrl_rate):
    """Driven by the plant's own positions, the lock-step model must reproduce the plant exactly:
    this pins the frame timing (positions read at a frame's start drive that frame), also when the
    controller runs every third frame."""
    flight = _fly(design, ctrl_rate=ctrl_rate, lockstep=_plant(design), duration_s=8.0)
    table = flight.table
    for name, atol in LOCKSTEP_ATOL.items():
        np.testing.assert_allclose(
            table[f"linear.{name}"], table[f"plant.{name}"], atol=atol, rtol=0
        )
    assert np.ptp(table["plant.fpa_rad"]) > math.radians(1.0)  # it really climbed


def test_closed_loop_tracks_and_observer_converges(design):
    """On its own design model the law tracks the prefiltered command and the UIO error decays."""
    flight = _fly(design, duration_s=40.0)
    table = flight.table
    err_deg = np.degrees(np.abs(table["plant.fpa_rad"] - table["ref.fpa_rad"]))
    # The design has a steady-state tracking feedforward (63); 30 s after the step the error is a
    # small fraction of the 3 deg command.
    assert err_deg[table["time_s"] > 30.0].max() < 0.1
    e = table["obs.error_norm"].to_numpy()
    assert e[0] > 1e-3  # x0_obs starts 0.5 deg off (Section 4.1)
    assert e[-1] < 0.05 * e[0]  # A0 is Hurwitz: it has decayed
    # Sliding from t = 0: sigma stays inside the smoothing layer delta (0.05).
    assert table["ctrl.sigma"].abs().max() < 0.05


class _AlwaysRunaway:
    """A stand-in fault block for the order test: overrides the stabilizer command."""

    def apply(self, t_s, u, positions, plant, out):
        out[:] = u
        out[1] = 0.04
        return out, t_s >= 0.0


def test_faults_sit_between_controller_and_plant(design):
    flight = _fly(design, duration_s=3.0, faults=_AlwaysRunaway())
    table = flight.table
    assert (table["cmd.stabilizer_rad"] == 0.04).all()
    assert not np.allclose(
        table["ctrl.stabilizer_rad"], 0.04
    )  # the controller's own command differs
    assert table["fault.active"].all()
    assert table["plant.stabilizer_rad"].iloc[-1] > TRIM.stabilizer_rad + 0.02


def test_monitor_stops_and_keeps_the_data(design):
    low = Monitor(alpha_max_rad=TRIM.alpha_rad + math.radians(0.3))
    flight = _fly(design, duration_s=20.0, monitor=low)
    assert flight.status == "diverged"
    assert "alpha" in flight.reason and "t = " in flight.reason
    table = flight.table
    assert 1.0 < flight.stop_time_s < 20.0
    assert table["time_s"].iloc[-1] == flight.stop_time_s
    assert np.isfinite(table.drop(columns=["fault.active"]).to_numpy()).all()
    assert table["plant.alpha_rad"].iloc[-1] > low.alpha_max_rad  # the row that tripped it is kept
    assert (table["plant.alpha_rad"].iloc[:-1] <= low.alpha_max_rad).all()


class _FailingPlant(LinearPlant):
    def step(self):
        if self.time_s >= 2.0:
            raise PlantFailure("integrator blew up")
        super().step()


def test_plant_failure_ends_the_run_as_failed(design):
    plant = _plant(design, cls=_FailingPlant)
    ctrl = IsmUioController.from_design(design, TRIM, 60)
    flight = fly(plant, ctrl, _climb(5.0, 60), TRIM, controller_rate_hz=60)
    assert flight.status == "failed"
    assert "integrator blew up" in flight.reason
    assert flight.stop_time_s == pytest.approx(2.0)


def test_other_errors_are_bugs_and_propagate(design):
    class _Broken(LinearPlant):
        def step(self):
            raise ZeroDivisionError("bug")

    plant = _plant(design, cls=_Broken)
    ctrl = IsmUioController.from_design(design, TRIM, 60)
    with pytest.raises(ZeroDivisionError):
        fly(plant, ctrl, _climb(1.0, 60), TRIM, controller_rate_hz=60)


def test_noise_is_seeded(design):
    noise = SimpleNamespace(enabled=True, seed=7, q_rad_s=1e-3, vtas_mps=0.1, theta_rad=1e-3)
    a = _fly(design, duration_s=2.0, noise=noise).table
    b = _fly(design, duration_s=2.0, noise=noise).table
    c = _fly(design, duration_s=2.0).table
    assert np.array_equal(a["cmd.stabilizer_rad"], b["cmd.stabilizer_rad"])
    assert not np.allclose(a["cmd.stabilizer_rad"], c["cmd.stabilizer_rad"])
    # The measurements the controller saw are recorded: plant value + noise of the stated size.
    resid = a["meas.vtas_mps"] - a["plant.vtas_mps"]
    assert np.array_equal(c["meas.vtas_mps"], c["plant.vtas_mps"])
    # 241 samples of N(0, 0.1): the sample std lies within +-20 % of 0.1 with overwhelming
    # probability.
    assert 0.08 < resid.std() < 0.12


@pytest.mark.parametrize(
    "spec",
    [
        dict(kind="loss_of_effectiveness", surface="stabilizer", start_s=1.0, effectiveness=0.5),
        dict(kind="airframe_damage", start_s=1.0, damage_fraction=0.1),
    ],
)
def test_aerodynamic_faults_reach_the_lockstep_model(design, spec):
    """Effectiveness and damage change the aerodynamics, which positions do not carry: the lock-step
    model gets them too, so driven by a linear plant with the same fault it stays exact."""
    from cosim.config.scenario import FaultSpec
    from cosim.sim.faults import FaultHooks

    faults = FaultHooks([FaultSpec(**spec)])
    plant = _plant(design)
    faults.validate(plant)
    flight = _fly(design, duration_s=6.0, faults=faults, lockstep=_plant(design))
    table = flight.table
    assert table["fault.active"].any()
    np.testing.assert_allclose(table["linear.fpa_rad"], table["plant.fpa_rad"], atol=1e-12, rtol=0)


@pytest.mark.parametrize("mode", ["fixed", "adaptive"])
def test_loop_commands_equal_the_plain_controller_step(design, mode):
    """The loop's allocation-free path (IsmUioController.stepper on the flight's context) gives
    the numbers of the plain ``IsmUioController.step`` recursion on the recorded inputs, with noise,
    two plant frames per tick, and a fault overriding a command (which must not disturb the
    state)."""
    from cosim.config.scenario import FaultSpec
    from cosim.sim.faults import FaultHooks

    ctrl_rate, plant_rate = 60, 120
    noise = SimpleNamespace(enabled=True, seed=11, q_rad_s=1e-4, vtas_mps=0.05, theta_rad=1e-4)
    ctrl = IsmUioController.from_design(
        design, TRIM, ctrl_rate, rho=None if mode == "adaptive" else 2.0, delta=0.05, mode=mode
    )
    faults = FaultHooks(
        [
            FaultSpec(
                kind="runaway", surface="stabilizer", start_s=0.5, rate_deg_s=1.0, target_deg=3.0
            )
        ]
    )
    reference = _climb(3.0, ctrl_rate)
    flight = fly(
        _plant(design, plant_rate),
        ctrl,
        reference,
        TRIM,
        controller_rate_hz=ctrl_rate,
        faults=faults,
        noise=noise,
    )
    table = flight.table
    # Whatever the monitor decides, the runaway (from 0.5 s) has acted for a while.
    assert flight.stop_time_s > 1.0
    meas = table[["meas.q_rad_s", "meas.vtas_mps", "meas.theta_rad"]].to_numpy()
    # The noise on the recorded measurements is the seeded sequence, one draw of 3 per tick.
    draws = np.random.default_rng(11).standard_normal((len(table), 3)) * [1e-4, 0.05, 1e-4]
    plant_y = table[["plant.q_rad_s", "plant.vtas_mps", "plant.theta_rad"]].to_numpy()
    np.testing.assert_allclose(meas - plant_y, draws, atol=1e-12, rtol=0)  # O(100) m/s minus itself
    cols = [
        "ctrl.elevator_rad",
        "ctrl.stabilizer_rad",
        "ctrl.epr",
        "ctrl.sigma",
        "ctrl.x_r",
        "ctrl.rho",
    ]
    recorded = table[cols].to_numpy()
    plain = np.empty_like(recorded)
    x = ctrl.initial_state(meas[0])
    for j in range(len(table)):
        x_next, out = ctrl.step(j / ctrl_rate, x, meas[j], reference[j])
        plain[j] = [*out.u, out.sigma[0], x[ctrl.n + ctrl.l], out.rho]
        x = x_next
    # The same operations on the same inputs in the same order: equal to the last bit.
    assert np.array_equal(recorded, plain)
    assert np.abs(table["cmd.stabilizer_rad"] - table["ctrl.stabilizer_rad"]).max() > math.radians(
        0.5
    )
    if mode == "adaptive":
        assert np.ptp(table["ctrl.rho"]) > 0.0  # the adaptive gain really moved


class _AskedEveryTick(Monitor):
    """The stock limits through a compiled check of its own that counts the ticks it is asked."""

    def compile(self):
        stock = super().compile()

        def check(outputs, commands):
            self.calls.append(1)
            return stock(outputs, commands)

        return check


@pytest.mark.parametrize("alpha_max_deg", [None, 0.3])
def test_the_loop_asks_the_monitors_compiled_check_every_tick(design, alpha_max_deg):
    """A monitor's own compile() is what the loop asks, once per tick; wrapping the stock check
    changes nothing in where a flight stops, its words, or the table."""
    kw = (
        {}
        if alpha_max_deg is None
        else {"alpha_max_rad": TRIM.alpha_rad + math.radians(alpha_max_deg)}
    )
    asked = _AskedEveryTick(**kw)
    object.__setattr__(asked, "calls", [])
    a = _fly(design, duration_s=20.0, monitor=Monitor(**kw))
    b = _fly(design, duration_s=20.0, monitor=asked)
    assert len(asked.calls) == len(b.table)
    assert (a.status, a.reason, a.stop_time_s) == (b.status, b.reason, b.stop_time_s)
    assert a.status == ("ok" if alpha_max_deg is None else "diverged")
    assert list(a.table.columns) == list(b.table.columns)
    for name in a.table.columns:
        assert a.table[name].to_numpy().tobytes() == b.table[name].to_numpy().tobytes(), name


def test_monitor_check_is_its_envelope():
    """check() (the compiled check) stops exactly outside the limits, each reason in its words,
    on values at, just inside and just outside every limit, and on non-finite ones."""
    mon = Monitor()
    at_trim = [0.0, 92.6, 0.07, 0.07, 0.0, 600.0, 0.0, 0.01, 1.2]
    idx = {
        name: i
        for i, name in enumerate(("q", "vtas", "alpha", "theta", "fpa", "alt", "el", "st", "epr"))
    }
    cases = [
        ("alpha", mon.alpha_max_rad, "stall"),
        ("alpha", mon.alpha_min_rad, "below"),
        ("alt", mon.altitude_min_m, "floor"),
        ("vtas", mon.vtas_max_mps, "overspeed"),
        ("vtas", mon.vtas_min_mps, "airspeed"),
    ]
    for name, limit, word in cases:
        outward = 1.0 if word in ("stall", "overspeed") else -1.0
        for value, stops in (
            (limit, False),
            (limit - outward * 1e-9, False),
            (limit + outward * 1e-6, True),
        ):
            vals = list(at_trim)
            vals[idx[name]] = value
            why = mon.check(vals, [0.0, 0.01, 1.2])
            assert (why is not None) == stops, (name, value, why)
            if stops:
                assert word in why
    for bad in (math.nan, math.inf, -math.inf):
        assert mon.check(at_trim, [0.0, bad, 1.2]) == "non-finite plant output or command"
        vals = list(at_trim)
        vals[idx["q"]] = bad
        assert (
            mon.check(np.array(vals), np.array([0.0, 0.01, 1.2]))
            == "non-finite plant output or command"
        )
    assert mon.check(at_trim, [0.0, 0.01, 1.2]) is None


def test_non_finite_output_stops_the_run(design):
    class _NaNPlant(LinearPlant):
        def outputs(self, out=None):
            out = super().outputs(out)
            if self.time_s >= 1.0:
                out[0] = math.nan  # q: not one of the range-checked outputs
            return out

    plant = _plant(design, cls=_NaNPlant)
    ctrl = IsmUioController.from_design(design, TRIM, 60, rho=2.0, delta=0.05)
    flight = fly(plant, ctrl, _climb(3.0, 60), TRIM, controller_rate_hz=60)
    assert flight.status == "diverged" and flight.reason.startswith(
        "non-finite plant output or command"
    )
    assert flight.stop_time_s == pytest.approx(1.0)


def test_recorder_staging_row_and_internal_columns():
    from cosim.sim.record import Recorder

    rec = Recorder(3)
    a = rec.group("a", ["x", "y"])
    scratch = rec.group("s", ["z"], internal=True)
    flag = rec.group("f", ["on"], boolean=True)
    data = rec.allocate()
    buf, row = rec.staging_row(lead=2)
    assert buf.shape == (2 + 4,) and np.shares_memory(buf, row) and np.isnan(buf).all()
    for j in range(2):
        buf[:2] = -1.0  # the lead is not recorded
        buf[2 + a.start : 2 + a.stop] = [j, 10 * j]
        buf[2 + scratch.start] = 99.0
        buf[2 + flag.start] = j == 1
        data[j] = row
    rec.n = 2
    frame = rec.to_frame()
    assert list(frame.columns) == ["a.x", "a.y", "f.on"] and rec.internal_columns == {"s.z"}
    assert frame["a.y"].tolist() == [0.0, 10.0] and frame["f.on"].tolist() == [False, True]
