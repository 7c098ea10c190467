"""Scenario files: every shipped scenario loads; each kind of bad input is refused naming file, key,
reason."""

import json

import pytest

from cosim import PROJECT_ROOT
from cosim.analysis.metrics import METRIC_NAMES
from cosim.config.scenario import FpaStep, load_scenario
from cosim.infra.errors import ScenarioError

BASE = """
[scenario]
name = "t"
verifies = "a test scenario"
duration_s = 20.0

[timing]
plant_rate_hz = 120
controller_rate_hz = 60

[[reference.fpa]]
time_s = 2.0
fpa_deg = 3.0

[[faults]]
surface = "stabilizer"
kind = "runaway"
start_s = 5.0
rate_deg_s = 1.0
stop = "max"

[thresholds]
fpa_max_error_deg = 1.0
"""


def write(tmp_path, text, name="x.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def refused(tmp_path, text, key, reason_part, overrides=None):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides)
    err = info.value
    assert err.source == str(path)
    assert err.key == key, str(err)
    assert reason_part in err.reason, str(err)
    assert str(err).startswith(f"{path}: {key}: " if key else f"{path}: ")
    return err


def test_every_shipped_scenario_loads_and_says_what_it_verifies():
    files = sorted((PROJECT_ROOT / "scenarios").glob("*.toml"))
    names = {f.stem for f in files}
    assert {
        "nominal",
        "elev_jam",
        "stab_runaway",
        "loe",
        "airframe_damage",
        "stab_runaway_rho0",
        "elev_jam_slow_stab",
        "nominal_paper_delta",
    } <= names
    for f in files:
        s = load_scenario(f)
        assert s.name == f.stem
        assert s.verifies and "\n" not in s.verifies
        assert s.thresholds, f"{f.name} has no thresholds"
        json.dumps(s.as_dict())  # JSON-ready
        if s.expect == "fail":
            assert s.expect_reason


def test_shipped_cases_have_what_the_issue_asks():
    jam = load_scenario(PROJECT_ROOT / "scenarios/elev_jam.toml")
    assert [(f.surface, f.kind) for f in jam.faults] == [("elevator", "jam")]
    assert jam.faults[0].position_deg is not None and jam.faults[0].position_deg != 0.0
    run = load_scenario(PROJECT_ROOT / "scenarios/stab_runaway.toml")
    assert (run.faults[0].surface, run.faults[0].kind, run.faults[0].stop) == (
        "stabilizer",
        "runaway",
        "max",
    )
    rho0 = load_scenario(PROJECT_ROOT / "scenarios/stab_runaway_rho0.toml")
    assert rho0.controller.rho == 0.0 and rho0.faults == run.faults
    assert rho0.reference == run.reference and rho0.actuators == run.actuators
    assert (
        rho0.threshold_map()["fpa_max_dev_from_nominal_deg"]
        == run.threshold_map()["fpa_max_dev_from_nominal_deg"]
    )
    # The known limit is elev_jam with only the stabilizer's rate changed, below the 5-10 deg/s
    # limit.
    slow = load_scenario(PROJECT_ROOT / "scenarios/elev_jam_slow_stab.toml")
    assert slow.expect == "fail" and slow.faults == jam.faults and slow.controller == jam.controller
    assert slow.actuator_overrides()["stabilizer"]["rate_limit_deg_s"] < 5.0
    assert jam.actuator_overrides()["stabilizer"]["rate_limit_deg_s"] >= 5.0
    paper = load_scenario(PROJECT_ROOT / "scenarios/nominal_paper_delta.toml")
    assert paper.controller.delta == 0.01 and paper.expect == "fail"
    for name in ("nominal", "elev_jam", "stab_runaway", "loe"):
        assert load_scenario(PROJECT_ROOT / f"scenarios/{name}.toml").expect == "pass"
    for name in ("nominal", "elev_jam", "stab_runaway", "loe", "airframe_damage"):
        s = load_scenario(PROJECT_ROOT / f"scenarios/{name}.toml")
        assert s.reference == jam.reference  # same series, so the twin comparisons line up
        assert s.controller.rho == 2.0 and s.controller.gains == "paper"


def test_defaults_are_the_design_point(tmp_path):
    s = load_scenario(
        write(tmp_path, '[scenario]\nname = "d"\nverifies = "v"\nduration_s = 60.0\n')
    )
    assert (s.initial.mass_kg, s.initial.vtas_mps, s.initial.altitude_m) == (263000.0, 92.6, 600.0)
    assert (s.controller.gains, s.controller.rho, s.controller.delta) == (
        "paper",
        2.0,
        0.25,
    )  # 0.25: the shared configuration (scenarios/README.md)
    assert (s.timing.plant_rate_hz, s.timing.controller_rate_hz) == (120, 120)
    assert s.faults == () and s.turbulence is None and not s.noise.enabled
    # No [[reference.fpa]]: the paper's series of 3-deg climbs from level flight.
    assert s.reference.fpa[0] == FpaStep(5.0, 3.0)
    assert {step.fpa_deg for step in s.reference.fpa} == {0.0, 3.0}
    assert all(step.time_s < 60.0 for step in s.reference.fpa)
    assert s.n_control_steps == 7200


def test_hash_depends_on_content_not_location(tmp_path):
    a = load_scenario(write(tmp_path, BASE, "a.toml"))
    b = load_scenario(write(tmp_path, BASE, "b.toml"))
    c = load_scenario(
        write(tmp_path, BASE.replace("rate_deg_s = 1.0", "rate_deg_s = 2.0"), "c.toml")
    )
    assert a.hash == b.hash != c.hash
    assert len(a.hash) == 64


BAD_CASES = [
    # (replace this, with this, key, part of the reason)
    ("duration_s = 20.0", "duration_s = -1.0", "scenario.duration_s", "must be in (0, 54000] s"),
    ("duration_s = 20.0", 'duration_s = "long"', "scenario.duration_s", "must be a number"),
    (
        "duration_s = 20.0",
        "duration_s = 20.001",
        "scenario.duration_s",
        "whole number of controller periods",
    ),
    ('name = "t"\n', 'name = "t"\ncolour = "red"\n', "scenario.colour", "unknown key"),
    ('verifies = "a test scenario"\n', "", "scenario.verifies", "required key is missing"),
    (
        "controller_rate_hz = 60",
        "controller_rate_hz = 50",
        "timing.controller_rate_hz",
        "must divide plant_rate_hz",
    ),
    (
        "controller_rate_hz = 60",
        "controller_rate_hz = 60.0",
        "timing.controller_rate_hz",
        "must be an integer",
    ),
    ('surface = "stabilizer"', 'surface = "rudder"', "faults[0].surface", "must be one of"),
    ('kind = "runaway"', 'kind = "explode"', "faults[0].kind", "must be one of"),
    (
        "rate_deg_s = 1.0",
        "rate_deg_s = 0.0",
        "faults[0].rate_deg_s",
        "must be in [0.01, 100] deg/s",
    ),
    ("rate_deg_s = 1.0\n", "", "faults[0].rate_deg_s", "required key is missing"),
    ("start_s = 5.0", "start_s = 25.0", "faults[0].start_s", "must be < scenario.duration_s"),
    ("start_s = 5.0", "start_s = 5.0\nend_s = 4.0", "faults[0].end_s", "must be after start_s"),
    (
        "start_s = 5.0",
        "start_s = 5.0\nend_s = 30.0",
        "faults[0].end_s",
        "must be <= scenario.duration_s",
    ),
    ('stop = "max"', 'stop = "max"\ntarget_deg = 2.0', "faults[0].target_deg", "exactly one of"),
    (
        'stop = "max"',
        'stop = "max"\neffectiveness = 0.5',
        "faults[0].effectiveness",
        "not a parameter of a 'runaway'",
    ),
    ('stop = "max"', 'stop = "up"', "faults[0].stop", "must be one of"),
    (
        "fpa_max_error_deg = 1.0",
        "fpa_max_eror_deg = 1.0",
        "thresholds.fpa_max_eror_deg",
        "unknown metric",
    ),
    (
        "fpa_max_error_deg = 1.0",
        "fpa_max_error_deg = true",
        "thresholds.fpa_max_error_deg",
        "must be a number",
    ),
    ("time_s = 2.0", "time_s = 21.0", "reference.fpa[0].time_s", "must be < scenario.duration_s"),
    ("[timing]", "[timming]", "timming", "unknown key"),
]


@pytest.mark.parametrize(
    "old,new,key,reason", BAD_CASES, ids=[c[2] + ":" + c[3] for c in BAD_CASES]
)
def test_bad_values_are_refused_one_by_one(tmp_path, old, new, key, reason):
    assert old in BASE
    refused(tmp_path, BASE.replace(old, new, 1), key, reason)


FAULT_CASES = [
    (
        'surface = "elevator"\nkind = "loss_of_effectiveness"\nstart_s = 1.0\neffectiveness = 1.0',
        "faults[1].effectiveness",
        "must be in (0, 1)",
    ),
    (
        'surface = "elevator"\nkind = "loss_of_effectiveness"\nstart_s = 1.0\neffectiveness = 0.0',
        "faults[1].effectiveness",
        "must be in (0, 1)",
    ),
    (
        'surface = "elevator"\nkind = "hardover"\nstart_s = 1.0',
        "faults[1].stop",
        "required key is missing",
    ),
    (
        'kind = "airframe_damage"\nstart_s = 1.0\ndamage_fraction = 1.5',
        "faults[1].damage_fraction",
        "must be in (0, 0.5]",
    ),
    (
        'surface = "elevator"\nkind = "airframe_damage"\nstart_s = 1.0',
        "faults[1].surface",
        "not a parameter",
    ),
    (
        'surface = "elevator"\nkind = "jam"\nstart_s = 1.0\nrate_deg_s = 2.0',
        "faults[1].rate_deg_s",
        "not a parameter",
    ),
    # Two command faults on the stabilizer at once would fight over its command.
    (
        'surface = "stabilizer"\nkind = "hardover"\nstart_s = 8.0\nstop = "min"',
        "faults[1].start_s",
        "overlaps faults[0]",
    ),
]


@pytest.mark.parametrize(
    "fault,key,reason", FAULT_CASES, ids=[c[1] + ":" + c[2] for c in FAULT_CASES]
)
def test_bad_second_fault_is_refused(tmp_path, fault, key, reason):
    refused(tmp_path, BASE + "\n[[faults]]\n" + fault + "\n", key, reason)


def test_faults_on_different_channels_or_times_may_coexist(tmp_path):
    text = BASE.replace('stop = "max"', 'stop = "max"\nend_s = 8.0') + (
        '\n[[faults]]\nsurface = "stabilizer"\nkind = "hardover"\nstart_s = 8.0\nstop = "min"\n'
        '\n[[faults]]\nsurface = "stabilizer"\nkind = "loss_of_effectiveness"\nstart_s = '
        "6.0\neffectiveness = 0.5\n"
        '\n[[faults]]\nkind = "airframe_damage"\nstart_s = 6.0\n'
    )
    s = load_scenario(write(tmp_path, text))
    assert [f.kind for f in s.faults] == [
        "runaway",
        "hardover",
        "loss_of_effectiveness",
        "airframe_damage",
    ]
    assert s.faults[3].damage_fraction == 0.1  # the paper's 10 % (Section 4) by default


def test_fault_position_beyond_the_scenarios_own_limits_is_refused(tmp_path):
    text = (
        BASE.replace('stop = "max"', "target_deg = 4.0")
        + "\n[actuators.stabilizer]\nmax_deg = 3.0\n"
    )
    refused(tmp_path, text, "faults[0].target_deg", "above actuators.stabilizer.max_deg")


def test_actuator_and_environment_sections(tmp_path):
    text = (
        BASE
        + """
[actuators.stabilizer]
rate_limit_deg_s = 2.0
lag_s = 0.1
[turbulence]
kind = "milspec"
severity = 3
seed = 7
[noise]
seed = 3
q_rad_s = 0.001
"""
    )
    s = load_scenario(write(tmp_path, text))
    assert s.actuator_overrides() == {"stabilizer": {"rate_limit_deg_s": 2.0, "lag_s": 0.1}}
    assert s.turbulence.as_plant_dict() == {"kind": "milspec", "seed": 7, "severity": 3}
    assert s.noise.enabled and s.noise.seed == 3 and s.noise.vtas_mps == 0.0
    refused(
        tmp_path,
        BASE + "\n[actuators.rudder]\nlag_s = 0.1\n",
        "actuators.rudder",
        "unknown surface",
    )
    refused(
        tmp_path,
        BASE + "\n[actuators.elevator]\nlag_s = 0.0\n",
        "actuators.elevator.lag_s",
        "must be in (0, 1] s",
    )
    refused(
        tmp_path,
        BASE + "\n[actuators.elevator]\nmin_deg = 5.0\nmax_deg = 1.0\n",
        "actuators.elevator.max_deg",
        "must be > min_deg",
    )
    refused(
        tmp_path,
        BASE + '\n[turbulence]\nkind = "milspec"\nseed = 1\n',
        "turbulence.severity",
        "give severity",
    )
    refused(
        tmp_path,
        BASE + '\n[turbulence]\nkind = "milspec"\nseed = 1\nwind_speed_mps = 5.0\n',
        "turbulence.wind_speed_mps",
        "flies no turbulence",
    )
    refused(
        tmp_path,
        BASE + "\n[noise]\ntheta_rad = -0.1\n",
        "noise.theta_rad",
        "must be in [0, 0.1] rad",
    )


def test_engine_lag_is_a_scenario_setting(tmp_path):
    assert load_scenario(write(tmp_path, BASE)).engine_lag_s is None  # the airframe's default
    s = load_scenario(write(tmp_path, BASE + "\n[engine]\nlag_s = 1.5\n"))
    assert s.engine_lag_s == 1.5 and s.as_dict()["engine_lag_s"] == 1.5
    assert load_scenario(write(tmp_path, BASE), {"engine.lag_s": 1.0}).engine_lag_s == 1.0
    refused(tmp_path, BASE + "\n[engine]\nlag_s = 0.0\n", "engine.lag_s", "must be in (0, 5] s")
    refused(tmp_path, BASE + "\n[engine]\nspool_s = 1.0\n", "engine.spool_s", "unknown key")
    refused(tmp_path, BASE + "\n[noise]\nbeta_rad = 0.1\n", "noise.beta_rad", "unknown key")


def test_expected_failure_needs_a_reason(tmp_path):
    refused(
        tmp_path,
        BASE.replace("duration_s = 20.0", 'duration_s = 20.0\nexpect = "fail"'),
        "scenario.reason",
        "required when expect = 'fail'",
    )
    s = load_scenario(
        write(
            tmp_path,
            BASE.replace(
                "duration_s = 20.0", 'duration_s = 20.0\nexpect = "fail"\nreason = "slow"'
            ),
        )
    )
    assert (s.expect, s.expect_reason) == ("fail", "slow")


def test_controller_section(tmp_path):
    refused(
        tmp_path, BASE + '\n[controller]\ngains = "lucky"\n', "controller.gains", "must be one of"
    )
    refused(
        tmp_path,
        BASE + "\n[controller]\ndelta = 0.0\n",
        "controller.delta",
        "must be in [0.001, 10]",
    )
    refused(tmp_path, BASE + "\n[controller]\nrho = -1.0\n", "controller.rho", "must be in [0, 20]")
    refused(
        tmp_path,
        BASE + '\n[controller]\nartifact = "nope/design.json"\n',
        "controller.artifact",
        "no such design artifact",
    )
    s = load_scenario(write(tmp_path, BASE + "\n[controller]\nrho = 0.0\n"))
    assert s.controller.rho == 0.0  # rho = 0 is allowed: the linear law alone


def test_not_toml_and_missing_file(tmp_path):
    refused(tmp_path, "[scenario\n", "", "not valid TOML")
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "absent.toml")


def test_overrides_apply_and_are_validated_like_file_keys(tmp_path):
    path = write(tmp_path, BASE)
    s = load_scenario(
        path,
        {
            "faults[0].rate_deg_s": 2.5,
            "initial.mass_kg": 250000,
            "faults[0].start_s": 6.0,
            "turbulence.seed": 4,
            "turbulence.kind": "milspec",
            "turbulence.severity": 3,
        },
    )
    assert s.faults[0].rate_deg_s == 2.5 and s.faults[0].start_s == 6.0
    assert s.initial.mass_kg == 250000.0 and isinstance(s.initial.mass_kg, float)
    assert s.turbulence.seed == 4
    assert dict(s.overrides)["initial.mass_kg"] == 250000
    assert s.hash != load_scenario(path).hash
    # numpy scalars (what a campaign sweep produces) are accepted and stored as plain floats.
    import numpy as np

    s2 = load_scenario(
        path, {"faults[0].rate_deg_s": np.float64(2.5), "initial.mass_kg": np.int64(250000)}
    )
    json.dumps(s2.as_dict())


def test_override_inside_a_list_item(tmp_path):
    # The validity sweep varies the first FPA step's amplitude this way.
    s = load_scenario(write(tmp_path, BASE), {"reference.fpa[0].fpa_deg": 1.5})
    assert s.reference.fpa[0] == FpaStep(2.0, 1.5)
    refused(
        tmp_path,
        BASE,
        "reference.fpa[0].fpa_deg (override)",
        "must be in [-15, 15] deg",
        {"reference.fpa[0].fpa_deg": 45.0},
    )


OVERRIDE_CASES = [
    ({"faults[0].rate_deg_s": -1.0}, "faults[0].rate_deg_s (override)", "must be in [0.01, 100]"),
    ({"faults[0].rate_deg_s": "fast"}, "faults[0].rate_deg_s (override)", "must be a number"),
    ({"initial.mass_kgs": 1.0}, "initial.mass_kgs (override)", "unknown key"),
    (
        {"faults[3].start_s": 1.0},
        "faults[3].start_s (override)",
        "no faults[3] to override (the file has 1)",
    ),
    ({"bogus.key": 1.0}, "bogus.key (override)", "unknown key"),
    ({"faults[0].start_s": 30.0}, "faults[0].start_s (override)", "must be < scenario.duration_s"),
    ({"timing.controller_rate_hz": 7}, "timing.controller_rate_hz (override)", "must divide"),
    ({"faults..x": 1.0}, "faults..x (override)", "not a dotted scenario key"),
]


@pytest.mark.parametrize("overrides,key,reason", OVERRIDE_CASES, ids=[c[1] for c in OVERRIDE_CASES])
def test_bad_overrides_are_refused_naming_the_override(tmp_path, overrides, key, reason):
    refused(tmp_path, BASE, key, reason, overrides)


def test_metric_names_are_one_list():
    # scenario.py validates [thresholds] against this list; every name must be unique.
    assert len(set(METRIC_NAMES)) == len(METRIC_NAMES)
    for name in (
        "fpa_max_error_deg",
        "fpa_rms_error_deg",
        "fpa_max_dev_from_nominal_deg",
        "vtas_max_dev_mps",
        "max_abs_sigma",
        "lin_vs_nonlin_fpa_rms_deg",
        "stabilizer_rate_saturation_fraction",
        "elevator_position_saturation_fraction",
        "stabilizer_chatter_peak_reversals_per_s",
    ):
        assert name in METRIC_NAMES


def test_schema_document_names_every_key():
    doc = (PROJECT_ROOT / "scenarios" / "README.md").read_text()
    for key in (
        "name",
        "verifies",
        "duration_s",
        "expect",
        "reason",
        "airframe",
        "plant_rate_hz",
        "controller_rate_hz",
        "mass_kg",
        "vtas_mps",
        "altitude_m",
        "fpa_deg",
        "gains",
        "rho",
        "delta",
        "adaptive_rho",
        "artifact",
        "prefilter",
        "prefilter_tau_s",
        "time_s",
        "surface",
        "kind",
        "start_s",
        "end_s",
        "rate_deg_s",
        "target_deg",
        "position_deg",
        "stop",
        "effectiveness",
        "damage_fraction",
        "rate_limit_deg_s",
        "lag_s",
        "min_deg",
        "max_deg",
        "wind_speed_mps",
        "severity",
        "seed",
        "q_rad_s",
        "theta_rad",
        "gain_bound",
        "input_filter_hz",
        "input_filter_signals",
    ):
        assert f"`{key}`" in doc, key
    for name in METRIC_NAMES:
        surface, _, rest = name.partition("_")
        per_surface = f"`{rest}`" if surface in ("elevator", "stabilizer") else None
        assert f"`{name}`" in doc or (per_surface and per_surface in doc), name


# ----------------------------------------------------------------------------------------------
# Names, physical bounds, memory


@pytest.mark.parametrize(
    "name",
    [
        ".",
        "..",
        "../../../x",
        "a/b",
        "",
        " ",
        ".hidden",
        "a b",
        "x" * 101,
        "run\n2",
        "/abs",
        "caf\u00e9",
    ],
)
def test_scenario_name_must_be_a_plain_name(tmp_path, name):
    err = refused(tmp_path, BASE, "scenario.name (override)", "plain name", {"scenario.name": name})
    assert "letters, digits, '_', '-' and '.'" in err.reason  # the message states the rule


@pytest.mark.parametrize("name", ["t", "stab_runaway", "a.b-c_1", "1x", "-dash", "x" * 100])
def test_plain_names_are_accepted(tmp_path, name):
    assert load_scenario(write(tmp_path, BASE), {"scenario.name": name}).name == name


#: A key to override per entry of BOUNDS, with the unit the README tables give; the rate-dependent
#: lower bounds (lags, prefilter) and the integer rates are tested on their own below.
BOUNDED_KEYS = {
    "initial.mass_kg": "initial.mass_kg",
    "initial.vtas_mps": "initial.vtas_mps",
    "initial.altitude_m": "initial.altitude_m",
    "initial.fpa_deg": "initial.fpa_deg",
    "reference.fpa[0].fpa_deg": "reference.fpa.fpa_deg",
    "controller.rho": "controller.rho",
    "controller.delta": "controller.delta",
    "reference.prefilter_tau_s": "reference.prefilter_tau_s",
    "actuators.elevator.rate_limit_deg_s": "actuators.rate_limit_deg_s",
    "actuators.stabilizer.lag_s": "actuators.lag_s",
    "actuators.elevator.min_deg": "actuators.travel_deg",
    "engine.lag_s": "engine.lag_s",
    "faults[0].rate_deg_s": "faults.rate_deg_s",
    "noise.q_rad_s": "noise.q_rad_s",
    "noise.vtas_mps": "noise.vtas_mps",
    "noise.theta_rad": "noise.theta_rad",
    "noise.alpha_rad": "noise.alpha_rad",
    "noise.fpa_rad": "noise.fpa_rad",
    "noise.altitude_m": "noise.altitude_m",
    "scenario.duration_s": "scenario.duration_s",
}


@pytest.mark.parametrize("key", sorted(BOUNDED_KEYS))
def test_each_bound_refuses_just_outside_with_its_reason(tmp_path, key):
    from cosim.config.scenario import BOUNDS

    bound = BOUNDS[BOUNDED_KEYS[key]]
    path = write(tmp_path, BASE)
    # 1e-6 relative: well outside float rounding of the bound, well inside any physical meaning.
    for value, is_open in ((bound.low, bound.low_open), (bound.high, bound.high_open)):
        step = 1e-6 * max(1.0, abs(value))
        outside = value - step if value == bound.low else value + step
        with pytest.raises(ScenarioError) as info:
            load_scenario(path, {key: outside})
        assert info.value.key == f"{key} (override)" and bound.reason in info.value.reason, str(
            info.value
        )
        # The end itself is inside (the top of the duration range also needs the memory for it).
        if not is_open and not (key == "scenario.duration_s" and value == bound.high):
            load_scenario(path, {key: value})


def test_bounds_match_the_run_monitor(tmp_path):
    """A run starting outside the monitor's envelope would be stopped at t = 0: the loader's bounds
    on the initial condition are the monitor's limits (cosim/sim/loop.py)."""
    from cosim.config.scenario import BOUNDS
    from cosim.sim.loop import Monitor

    monitor = Monitor()
    assert (
        BOUNDS["initial.vtas_mps"].high == monitor.vtas_max_mps
        and BOUNDS["initial.vtas_mps"].high_open
    )
    assert BOUNDS["initial.vtas_mps"].low > monitor.vtas_min_mps
    assert (
        BOUNDS["initial.altitude_m"].low == monitor.altitude_min_m
        and BOUNDS["initial.altitude_m"].low_open
    )
    ceiling = BOUNDS["initial.altitude_m"].high
    assert (
        load_scenario(write(tmp_path, BASE), {"initial.altitude_m": ceiling}).initial.altitude_m
        == ceiling
    )


def test_rates_are_bounded(tmp_path):
    refused(
        tmp_path,
        BASE,
        "timing.plant_rate_hz (override)",
        "must be in [60, 1200] Hz",
        {"timing.plant_rate_hz": 1, "timing.controller_rate_hz": 1},
    )
    refused(
        tmp_path,
        BASE,
        "timing.plant_rate_hz (override)",
        "must be in [60, 1200] Hz",
        {"timing.plant_rate_hz": 1_000_000, "timing.controller_rate_hz": 1_000_000},
    )
    refused(
        tmp_path,
        BASE,
        "timing.controller_rate_hz (override)",
        "bandwidth",
        {"timing.controller_rate_hz": 20},
    )
    s = load_scenario(
        write(tmp_path, BASE), {"timing.plant_rate_hz": 1200, "timing.controller_rate_hz": 25 * 2}
    )
    assert s.timing.plant_steps_per_control == 24


def test_lag_lower_bound_is_half_a_plant_period(tmp_path):
    # 0.003 s: below half of 1/120 s (0.00417 s), above half of 1/240 s (0.00208 s).
    refused(
        tmp_path,
        BASE,
        "actuators.stabilizer.lag_s (override)",
        "half a plant period",
        {"actuators.stabilizer.lag_s": 0.003},
    )
    refused(
        tmp_path, BASE, "engine.lag_s (override)", "half a plant period", {"engine.lag_s": 0.003}
    )
    s = load_scenario(
        write(tmp_path, BASE),
        {"timing.plant_rate_hz": 240, "actuators.stabilizer.lag_s": 0.003, "engine.lag_s": 0.003},
    )
    assert s.actuator_overrides()["stabilizer"]["lag_s"] == 0.003 and s.engine_lag_s == 0.003


def test_prefilter_tau_at_least_one_controller_period(tmp_path):
    # BASE's controller runs at 60 Hz: 0.01 s is below its 0.0167 s period, 1/60 s is the period.
    refused(
        tmp_path,
        BASE,
        "reference.prefilter_tau_s (override)",
        "one controller period",
        {"reference.prefilter_tau_s": 0.01},
    )
    refused(
        tmp_path,
        BASE,
        "reference.prefilter_tau_s (override)",
        "one controller period",
        {"reference.prefilter_tau_s": 1e-300},
    )
    assert (
        load_scenario(
            write(tmp_path, BASE), {"reference.prefilter_tau_s": 1 / 60}
        ).reference.prefilter_tau_s
        > 0
    )


def test_turbulence_severity_agrees_with_the_airframe(tmp_path):
    """The loader and JSBSimPlant._check_turbulence accept the same severities, 1..7."""
    from cosim.infra.errors import InputError
    from cosim.plants.jsbsim_plant import JSBSimPlant

    text = BASE + '\n[turbulence]\nkind = "milspec"\nseed = 1\nseverity = 0\n'
    refused(tmp_path, text, "turbulence.severity", "must be in [1, 7]")
    for severity in (0, 8):
        with pytest.raises(InputError):
            JSBSimPlant._check_turbulence({"kind": "milspec", "severity": severity, "seed": 1})
    for severity in (1, 7):
        assert load_scenario(
            write(tmp_path, text.replace("severity = 0", f"severity = {severity}"))
        ).turbulence
        assert JSBSimPlant._check_turbulence({"kind": "milspec", "severity": severity, "seed": 1})


def test_memory_estimate_follows_the_recorder_layout(tmp_path):
    from cosim.runs.assemble import estimate_run_bytes

    path = write(tmp_path, BASE)
    short, long = (
        estimate_run_bytes(load_scenario(path, {"scenario.duration_s": d})) for d in (20.0, 200.0)
    )
    # Linear in the run's length: 10x the duration is 10x the rows (+1 row each), to 0.1 %.
    assert long / short == pytest.approx(10.0, rel=1e-3)
    noisy = estimate_run_bytes(load_scenario(path, {"noise.q_rad_s": 0.001}))
    assert noisy > short  # measured signals are recorded on their own when noisy
    faster = estimate_run_bytes(load_scenario(path, {"timing.plant_rate_hz": 1200}))
    assert faster > short  # the lock-step replay holds arrays per plant frame


def test_run_larger_than_memory_is_refused(tmp_path):
    from cosim.runs.assemble import RUN_MEMORY_FRACTION, estimate_run_bytes, physical_memory_bytes

    overrides = {
        "scenario.duration_s": 54000.0,
        "timing.plant_rate_hz": 1200,
        "timing.controller_rate_hz": 1200,
    }
    total = physical_memory_bytes()
    text = BASE.replace("controller_rate_hz = 60", "controller_rate_hz = 120")
    per_20_s = estimate_run_bytes(
        load_scenario(write(tmp_path, text), {**overrides, "scenario.duration_s": 20.0})
    )
    if total is None or per_20_s * 54000 / 20 < RUN_MEMORY_FRACTION * total:
        pytest.skip("this machine has the memory for 15 h at 1200 Hz")
    from cosim.runs.assemble import assemble

    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:  # the assembly refuses it, before anything flies
        assemble(load_scenario(path, overrides))
    assert info.value.key == "scenario.duration_s (override)", str(info.value)
    assert "GiB" in info.value.reason


def test_design_artifact_must_be_a_readable_design(tmp_path):
    artifact = tmp_path / "design.json"
    text = BASE + f'\n[controller]\nartifact = "{artifact}"\n'
    for content, reason in (
        (b"\x00\x01\xff", "not a UTF-8 text file"),
        (b"{", "not valid JSON"),
        (b"[]", "not a JSON object"),
        (b"{}", "no 'A' matrix"),
    ):
        artifact.write_bytes(content)
        err = refused(tmp_path, text, "controller.artifact", reason)
        assert str(artifact) in err.reason
