"""Issue 15's remedies as scenario keys: the first-order filter on the controller's measured inputs
(``[controller] input_filter_hz``, ``input_filter_signals``) and the bound on the synthesized gain's
size (``[controller] gain_bound``, ``cosim design --gain-bound``).

Budget: two syntheses with a bound and one without (module fixtures), a few seconds of flights on
the linear plant and on the JSBSim airframe.
"""

import math
from dataclasses import asdict

import numpy as np
import pytest

from cosim import PROJECT_ROOT
from cosim.config.controller_specs import _tuples
from cosim.config.scenario import NoiseSpec, load_scenario
from cosim.controllers.ism_uio import IsmUioController
from cosim.controllers.kinds import build_controller
from cosim.design import build_design
from cosim.design import weights as design_weights
from cosim.design.lmi import MARGIN, lmi_matrices, solution_from_artifact
from cosim.design.model import augment, design_coordinates, load_design_model, to_design
from cosim.infra.errors import InputError, ScenarioError
from cosim.infra.outcomes import RunStatus
from cosim.plants.actuators import TrimPoint
from cosim.plants.linear_plant import LinearPlant
from cosim.runs import assemble, runner
from cosim.sim.loop import _input_filter, fly
from tests.shortened import copy_shortened

# Not in `make test-fast` (issue 22): flights and cosim run processes.
pytestmark = pytest.mark.slow

TRIM = TrimPoint(
    mass_kg=263000.0,
    vtas_mps=92.6,
    altitude_m=600.0,
    alpha_rad=0.07,
    theta_rad=0.07,
    fpa_rad=0.0,
    elevator_rad=0.0,
    stabilizer_rad=0.01,
    epr=1.2,
    thrust_fraction=0.25,
)
RATE_HZ = 120
STAB_RUNAWAY = PROJECT_ROOT / "scenarios" / "stab_runaway.toml"
BOUND = 10.0  # below the unbounded synthesis' ||F||_2 = 35.8: the constraint must act


@pytest.fixture(scope="module")
def paper():
    return build_design("paper").data


@pytest.fixture(scope="module")
def unbounded():
    return build_design("synthesized").data


@pytest.fixture(scope="module")
def bounded():
    return build_design("synthesized", gain_bound=BOUND).data


# ----------------------------------------------------------------------------------------------
# the input filter


def test_the_filter_step_response_is_the_exact_first_order():
    cutoff_hz, period_s = 2.0, 1.0 / RATE_HZ
    a = math.exp(-2.0 * math.pi * cutoff_hz * period_s)  # exp(-T / tau), tau = 1 / (2 pi f_c)
    measured = ("q_rad_s", "vtas_mps", "theta_rad")
    filt = _input_filter(cutoff_hz, period_s, measured)
    y_old, y_new = np.array([0.01, 92.6, 0.07]), np.array([0.03, 93.6, 0.05])
    out = [filt(y_old).copy() for _ in range(3)]
    out += [filt(y_new).copy() for _ in range(200)]
    assert np.array_equal(out[0], y_old)  # started at the first measurement
    np.testing.assert_allclose(out[1:3], [y_old, y_old], rtol=0, atol=1e-15)
    j = np.arange(200)[:, None]
    # Step at tick 3: y_f[3 + j] = y_new + (y_old - y_new) a^(j + 1), the continuous response at (j
    # + 1) T.
    exact = y_new + (y_old - y_new) * a ** (j + 1)
    np.testing.assert_allclose(out[3:], exact, rtol=0, atol=1e-12)
    # 63 % of the step after one time constant tau = 1 / (2 pi f_c), as the continuous filter
    tau_ticks = 1.0 / (2.0 * math.pi * cutoff_hz) / period_s
    k = int(round(tau_ticks)) - 1
    assert abs((out[3 + k][1] - 92.6) - (1.0 - math.exp(-(k + 1) / tau_ticks))) < 1e-12


def test_no_cutoff_is_no_filter_and_unselected_signals_pass_unchanged():
    assert _input_filter(None, 1.0 / RATE_HZ, ("q_rad_s",)) is None
    filt = _input_filter(
        1.0, 1.0 / RATE_HZ, ("q_rad_s", "vtas_mps", "theta_rad"), signals=("vtas_mps",)
    )
    rng = np.random.default_rng(0)
    ys = rng.normal(size=(50, 3)) + [0.0, 92.6, 0.07]
    out = np.array([filt(y).copy() for y in ys])
    assert np.array_equal(out[:, [0, 2]], ys[:, [0, 2]])  # bit for bit: a = 0 on q and theta
    assert np.std(np.diff(out[:, 1])) < 0.2 * np.std(np.diff(ys[:, 1]))


def _linear_plant(design):
    return LinearPlant(design, TRIM, RATE_HZ, epr_lag_s=0.0)


def _climb(duration_s=3.0, fpa_deg=1.0):
    t = np.arange(round(duration_s * RATE_HZ) + 1) / RATE_HZ
    return np.where(t >= 0.5, math.radians(fpa_deg) * (1.0 - np.exp(-(t - 0.5) / 1.0)), 0.0)


def _check_recursion(table, names, cutoff_hz, source="meas"):
    """``filt.*`` is the filter of ``source.*`` (the sensor's output) and starts at its first
    value."""
    a = math.exp(-2.0 * math.pi * cutoff_hz / RATE_HZ)
    for name in names:
        y, y_f = table[f"{source}.{name}"].to_numpy(), table[f"filt.{name}"].to_numpy()
        assert y_f[0] == y[0]
        np.testing.assert_allclose(y_f[1:], a * y_f[:-1] + (1.0 - a) * y[1:], rtol=0, atol=1e-12)


def test_the_papers_law_reads_the_filtered_measurements(paper):
    """The zero-copy path: the commands recorded are those of a fresh context stepped by hand with
    the recorded ``filt.*`` values, and tick 0 is the unfiltered flight's."""
    noise = NoiseSpec(seed=3, vtas_mps=0.05, q_rad_s=0.001)
    law = IsmUioController.from_design(paper, TRIM, RATE_HZ)
    ref = _climb()
    filtered = fly(
        _linear_plant(paper),
        law,
        ref,
        TRIM,
        controller_rate_hz=RATE_HZ,
        noise=noise,
        input_filter_hz=5.0,
    ).table
    plain = fly(_linear_plant(paper), law, ref, TRIM, controller_rate_hz=RATE_HZ, noise=noise).table
    assert "filt.q_rad_s" not in plain and "filt.vtas_mps" in filtered
    _check_recursion(filtered, ("q_rad_s", "vtas_mps", "theta_rad"), 5.0)
    # the same noise draws (the flights part, so compare the noise itself)
    np.testing.assert_allclose(
        filtered["meas.vtas_mps"] - filtered["plant.vtas_mps"],
        plain["meas.vtas_mps"] - plain["plant.vtas_mps"],
        rtol=0,
        atol=1e-12,
    )
    cmds = ["ctrl.elevator_rad", "ctrl.stabilizer_rad", "ctrl.epr"]
    assert np.array_equal(filtered[cmds].iloc[0], plain[cmds].iloc[0])
    assert np.abs(filtered["ctrl.stabilizer_rad"] - plain["ctrl.stabilizer_rad"]).max() > 1e-3
    inputs = np.column_stack(
        [filtered[f"filt.{n}"] for n in ("q_rad_s", "vtas_mps", "theta_rad")] + [ref]
    )
    ctx = law.new_context(list(inputs[0]))
    by_hand = np.array([list(ctx.step(k / RATE_HZ, list(row))[:3]) for k, row in enumerate(inputs)])
    np.testing.assert_allclose(filtered[cmds].to_numpy(), by_hand, rtol=0, atol=1e-12)


def test_a_statespace_controller_reads_the_filtered_signal_it_selects(tmp_path, paper):
    """The copying path (every other kind): elevator = -1 x q deviation, stabilizer = 0.01 x
    airspeed
    deviation, only the (noisy) airspeed filtered."""
    path = tmp_path / "ss.toml"
    path.write_text(
        '[scenario]\nname = "ss"\nverifies = "a filtered statespace law"\nduration_s = 3.0\n'
        '[controller]\nkind = "statespace"\ninputs = ["q_rad_s", "vtas_mps"]\n'
        'outputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]\n'
        "D = [[-1.0, 0.0], [0.0, 0.01], [0.0, 0.0]]\ninput_filter_hz = 1.0\ninput_filter_signals "
        '= ["vtas_mps"]\n'
    )
    spec = load_scenario(path).controller
    assert (spec.input_filter_hz, spec.input_filter_signals) == (1.0, ("vtas_mps",))
    law = build_controller(spec, paper, TRIM, RATE_HZ)
    table = fly(
        _linear_plant(paper),
        law,
        _climb(),
        TRIM,
        controller_rate_hz=RATE_HZ,
        noise=NoiseSpec(seed=2, vtas_mps=0.1),
        input_filter_hz=spec.input_filter_hz,
        input_filter_signals=spec.input_filter_signals,
    ).table
    _check_recursion(table, ("vtas_mps",), 1.0)
    assert np.array_equal(table["filt.q_rad_s"], table["meas.q_rad_s"])
    np.testing.assert_allclose(
        table["ctrl.elevator_rad"], TRIM.elevator_rad - table["filt.q_rad_s"], rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        table["ctrl.stabilizer_rad"],
        TRIM.stabilizer_rad + 0.01 * (table["filt.vtas_mps"] - TRIM.vtas_mps),
        rtol=0,
        atol=1e-12,
    )
    # the 1 Hz filter takes the 120 Hz noise's standard deviation from 0.1 m/s down by ~sqrt(2 pi
    # f_c T / 2)
    assert np.std(table["filt.vtas_mps"] - table["plant.vtas_mps"]) < 0.3 * np.std(
        table["meas.vtas_mps"] - table["plant.vtas_mps"]
    )


def test_a_scenario_flies_its_filter_on_the_airframe(tmp_path):
    folder = copy_shortened(["stab_runaway"], tmp_path, 2.0)
    # copy_shortened keeps the fault at 15 s, beyond 2 s: drop it (the filter, not the fault, is
    # tested)
    path = folder / "stab_runaway.toml"
    text = path.read_text()
    path.write_text(text[: text.index("[[faults]]")] + text[text.index("[thresholds]") :])
    scenario = load_scenario(
        path, {"controller.input_filter_hz": 20.0, "noise.vtas_mps": 0.01, "noise.seed": 4}
    )
    flown, _ = runner.fly_and_score(scenario, progress=False)
    assert flown.outcome.status is RunStatus.OK
    _check_recursion(flown.table, ("q_rad_s", "vtas_mps", "theta_rad"), 20.0)


@pytest.mark.parametrize(
    "overrides, key, reason",
    [
        (
            {"controller.input_filter_hz": 0.001},
            "controller.input_filter_hz",
            "must be in [0.01, 600] Hz",
        ),
        (
            {"controller.input_filter_hz": 61.0},
            "controller.input_filter_hz",
            "Nyquist frequency of the controller rate",
        ),
        (
            {"controller.input_filter_signals": ["vtas_mps"]},
            "controller.input_filter_signals",
            "needs input_filter_hz",
        ),
        (
            {
                "controller.input_filter_hz": 5.0,
                "controller.input_filter_signals": ["vtas_mps", "vtas_mps"],
            },
            "controller.input_filter_signals",
            "twice",
        ),
        (
            {"controller.input_filter_hz": 5.0, "controller.input_filter_signals": ["fpa_ref_rad"]},
            "controller.input_filter_signals[0]",
            "must be one of",
        ),
        ({"controller.gain_bound": 5.0}, "controller.gain_bound", 'needs gains = "synthesized"'),
        (
            {"controller.gains": "synthesized", "controller.gain_bound": 0.0},
            "controller.gain_bound",
            "must be in (0, 1000]",
        ),
    ],
)
def test_bad_remedy_values_are_refused_naming_the_key(overrides, key, reason):
    with pytest.raises(ScenarioError) as info:
        load_scenario(STAB_RUNAWAY, overrides)
    assert info.value.key.startswith(key), str(info.value)
    assert reason in info.value.reason, str(info.value)


def test_a_filtered_signal_the_controller_does_not_read_is_refused_before_flying():
    scenario = load_scenario(
        STAB_RUNAWAY,
        {"controller.input_filter_hz": 5.0, "controller.input_filter_signals": ["alpha_rad"]},
    )
    with pytest.raises(ScenarioError) as info:
        runner.fly_scenario(scenario, progress=False)
    assert info.value.key == "controller.input_filter_signals"
    assert (
        "'alpha_rad' is not a measured signal this controller reads (q_rad_s, vtas_mps, theta_rad)"
        in info.value.reason
    )


def test_the_new_keys_enter_the_hash_only_when_set_and_the_spec_round_trips():
    plain = load_scenario(STAB_RUNAWAY)
    assert (plain.input_filter_hz, plain.input_filter_signals, plain.gain_bound) == (
        None,
        None,
        None,
    )
    set_ = load_scenario(
        STAB_RUNAWAY,
        {
            "controller.gains": "synthesized",
            "controller.gain_bound": 5.0,
            "controller.input_filter_hz": 2.0,
            "controller.input_filter_signals": ["vtas_mps"],
        },
    )
    only_gains = load_scenario(STAB_RUNAWAY, {"controller.gains": "synthesized"})
    assert len({plain.hash, only_gains.hash, set_.hash}) == 3
    # what the manifest rebuilds a scenario from (asdict, then the spec class on its fields)
    c = asdict(set_.controller)
    assert type(set_.controller)(**{k: _tuples(v) for k, v in c.items()}) == set_.controller


# ----------------------------------------------------------------------------------------------
# the gain bound


def test_the_gain_bound_holds_and_acts(unbounded, bounded):
    F, F0 = np.asarray(bounded["F"]), np.asarray(unbounded["F"])
    assert np.linalg.norm(F0, 2) > 3 * BOUND  # without it the synthesis exceeds the bound
    assert np.linalg.norm(F, 2) <= BOUND * (1 + 1e-6)  # the solver's tolerance
    assert bounded["gain_bound"]["bound"] == BOUND
    assert bounded["gain_bound"]["F_norm_2"] == pytest.approx(np.linalg.norm(F, 2), rel=1e-12)
    assert "gain_bound" not in unbounded  # the unbounded artifact is unchanged
    # A stabilizing design all the same: the closed loops are Hurwitz.
    for key in ("closed_loop_eigenvalues", "augmented_eigenvalues", "observer_eigenvalues"):
        assert max(re for re, _ in bounded[key]) < 0, key
    # The airspeed entry of F (design coordinates [x_r, V, alpha, theta, q scaled]) shrank.
    i_v = bounded["state_names"].index("vtas_mps")
    assert abs(F[0, i_v]) < abs(F0[0, i_v])


def test_the_bounded_solution_satisfies_the_papers_inequalities(bounded):
    model = load_design_model()
    phys = augment(model)
    coords = design_coordinates(model, phys)
    dp = to_design(phys, coords, model.A_delta, model.l)
    s = solution_from_artifact(bounded["lmi_solution"], bounded["F"])
    Ti = np.linalg.inv(coords.T_x)
    for name, M in lmi_matrices(
        dp, bounded["G"], bounded["E"], Ti.T @ model.Q @ Ti, model.R, s
    ).items():
        assert np.linalg.eigvalsh(0.5 * (M + M.T)).max() < -0.5 * MARGIN, name


def test_the_gain_bound_is_refused_with_the_paper_gains_and_when_not_positive():
    with pytest.raises(InputError, match='needs gains = "synthesized"'):
        build_design("paper", gain_bound=5.0)
    for bad in (0.0, -1.0, math.inf, math.nan, "5"):
        with pytest.raises(InputError, match="must be"):
            build_design("synthesized", gain_bound=bad)


def test_the_design_key_names_the_bound():
    keys = {
        assemble.design_key(load_scenario(STAB_RUNAWAY, ov))
        for ov in (
            {},
            {"controller.gains": "synthesized"},
            {"controller.gains": "synthesized", "controller.gain_bound": 5.0},
            {"controller.gains": "synthesized", "controller.gain_bound": 10.0},
            {
                "controller.gains": "synthesized",
                "controller.gain_bound": 10.0,
                "controller.allocation_weights": [1.0, 0.3],
            },
        )
    }
    assert len(keys) == 5
    assert design_weights.design_key("synthesized") != design_weights.design_key(
        "synthesized", gain_bound=5.0
    )
    assert design_weights.design_key("synthesized", gain_bound=None) == design_weights.design_key(
        "synthesized"
    )


def test_a_bounded_design_flies_where_the_unbounded_synthesis_is_lost(tmp_path, bounded):
    """Measured (docs/design.md, "Bounding the gains"): with the 15 deg/s stabilizer the unbounded
    synthesized gains stall the fault-free airframe at 4.4 s; ||F||_2 <= 10 flies the first 3 deg
    step."""
    path = copy_shortened(["nominal"], tmp_path, 12.0) / "nominal.toml"
    lost = runner.fly_scenario(
        load_scenario(path, {"controller.gains": "synthesized"}), progress=False
    )
    scenario = load_scenario(
        path, {"controller.gains": "synthesized", "controller.gain_bound": BOUND}
    )
    flown = runner.fly_scenario(scenario, progress=False)
    assert lost.outcome.status is RunStatus.DIVERGED and lost.outcome.time_s < 6.0
    assert flown.outcome.status is RunStatus.OK
    assert flown.design["gain_bound"]["bound"] == BOUND
    assert f"gain_bound={BOUND!r}" in flown.design_source
    climbed = np.degrees(flown.table["plant.fpa_rad"].iloc[-1] - flown.trim.fpa_rad)
    print(
        f"bounded design: FPA {climbed:.2f} deg above trim at 12 s; unbounded lost at "
        f"{lost.outcome.time_s:.2f} s"
    )
    assert climbed > 1.0, climbed
