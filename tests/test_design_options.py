"""Issue 20's design options and airspeed source: the matched speed loop, the LQR gain set of the
paper's (42), the gamma_2 slack, the airspeed feed-through bound, rho sized to the surfaces'
travel, the frequency-split allocation, the regularized solves of small allocation weights, the
linear gust prediction, the complementary airspeed filter, and campaigns over list-valued and
linked keys.

Budget: a handful of CLARABEL syntheses (module fixtures), short JSBSim flights (2 s).
"""

import json
import math
import re
import subprocess
import sys
from dataclasses import asdict

import control
import numpy as np
import pytest

from cosim import PROJECT_ROOT
from cosim.config.campaign import load_campaign
from cosim.config.controller_specs import _tuples
from cosim.config.fields import DEFAULT_ENGINE_LAG_S
from cosim.config.scenario import load_scenario
from cosim.design import build_design
from cosim.design import options as design_options
from cosim.design.autothrottle import matched_pi, speed_loop_eigenvalues
from cosim.design.gust import command_rms_in_turbulence, dryden_u, dryden_w, rms
from cosim.design.lmi import SynthesisError, lmi_matrices, solution_from_artifact
from cosim.design.model import augment, design_coordinates, load_design_model, to_design
from cosim.design.robustness import gamma_a
from cosim.design.split import gamma_a_allocation
from cosim.design.uio import gain_G
from cosim.infra.errors import InputError, ScenarioError
from cosim.infra.outcomes import RunStatus
from cosim.plants import actuators
from cosim.runs import assemble, runner
from cosim.sim.loop import _airspeed_filter
from tests.shortened import copy_shortened

A_V, B_EPR = -0.0149, 5.7071  # the design model's speed equation (A_p, B_p, V row)
MAP_RUNAWAY = PROJECT_ROOT / "campaigns" / "base" / "map_stab_runaway.toml"
STAB_RUNAWAY = PROJECT_ROOT / "scenarios" / "stab_runaway.toml"


@pytest.fixture(scope="module")
def lqr():
    return build_design("lqr").data


@pytest.fixture(scope="module")
def lqr_matched():
    return build_design("lqr", autothrottle="matched", engine_lag_s=1.67).data


@pytest.fixture(scope="module")
def synthesized():
    return build_design("synthesized").data


@pytest.fixture(scope="module")
def slack_2():
    return build_design("synthesized", gamma_slack=2.0).data


# ----------------------------------------------------------------------------------------------
# the speed loop


def test_the_papers_speed_loop_loses_stability_with_the_engine_lag():
    def worst(lag):
        return speed_loop_eigenvalues(A_V, B_EPR, 0.6, 0.9, lag)[0]

    np.testing.assert_allclose(worst(0.0), -1.7196 + 1.4763j, atol=1e-3)  # issue 20's figures
    np.testing.assert_allclose(worst(0.5), -0.1874 + 2.4957j, atol=1e-3)
    np.testing.assert_allclose(worst(1.0), 0.1580 + 1.9582j, atol=1e-3)
    np.testing.assert_allclose(worst(1.67), 0.2679 + 1.6136j, atol=1e-3)
    assert speed_loop_eigenvalues(A_V, B_EPR, 0.3, 0.15, 1.67)[0].real == pytest.approx(
        -0.0468, abs=1e-3
    )


@pytest.mark.parametrize("lag", [0.5, 1.67, 3.0])
def test_the_matched_pi_puts_every_pole_at_a_third_of_the_engines_sum(lag):
    gains = matched_pi(A_V, B_EPR, lag)
    ev = speed_loop_eigenvalues(A_V, B_EPR, gains["Kp"], gains["Ki"], lag)
    np.testing.assert_allclose(ev.real, -(1.0 / lag - A_V) / 3.0, rtol=1e-9)
    pair = ev[np.abs(ev.imag) > 0][0]
    assert -pair.real / abs(pair) == pytest.approx(0.7, rel=1e-9)  # the pair's damping


def test_the_matched_autothrottle_is_recorded_and_flown_by_the_design(lqr_matched):
    at = lqr_matched["autothrottle"]
    loop = at["speed_loop"]
    assert loop["choice"] == "matched" and loop["engine_lag_s"] == 1.67 and loop["stable"]
    assert (at["Kp"], at["Ki"]) == (loop["Kp"], loop["Ki"])
    assert max(re for re, _ in loop["paper_gains"]["eigenvalues"]) == pytest.approx(0.268, abs=1e-3)
    # the design model is augmented with the gains flown: (62)'s x_r column carries B_e Ki
    model = load_design_model()
    B_e_Ki = augment(model).A[1:, 0] * (at["Ki"] / model.Ki)  # (62): column x_r is B_e Ki
    T_x = np.asarray(lqr_matched["coordinates"]["T_x"])
    A_phys = np.linalg.solve(T_x, np.asarray(lqr_matched["A"]) @ T_x)
    np.testing.assert_allclose(A_phys[1:, 0], B_e_Ki, rtol=1e-9, atol=1e-12)
    assert lqr_matched["design_options"]["autothrottle"] == "matched"
    assert DEFAULT_ENGINE_LAG_S == actuators.EPR_LAG_S == design_options.DEFAULT_ENGINE_LAG_S


def test_the_default_design_carries_no_options(synthesized):
    assert "design_options" not in synthesized
    assert "speed_loop" not in synthesized["autothrottle"]


# ----------------------------------------------------------------------------------------------
# gain sets


def test_the_lqr_gain_set_is_the_papers_42_with_proposition_1_checked(lqr):
    dp_Q = np.asarray(lqr["Q"])
    K, _, _ = control.lqr(np.asarray(lqr["A"]), np.asarray(lqr["B_v"]), dp_Q, np.asarray(lqr["R"]))
    np.testing.assert_allclose(lqr["F"], K, rtol=1e-9, atol=1e-12)
    F_phys = np.asarray(lqr["F"]) @ np.asarray(lqr["coordinates"]["T_x"])
    # issue 20: F = [-0.043, 1.83, -0.011, -0.331, 3.33] on [x_r, q, V, alpha, theta]
    np.testing.assert_allclose(F_phys[0], [-0.043, 1.83, -0.011, -0.331, 3.33], atol=6e-3)
    assert lqr["gamma_2"] == pytest.approx(8.75, abs=0.01)
    assert lqr["small_gain_product"] == pytest.approx(lqr["gamma_2"] * lqr["gamma_a"])
    assert lqr["proposition_1_holds"] is False
    assert max(re for re, _ in lqr["closed_loop_eigenvalues"]) < 0.0


def test_a_larger_slack_lowers_the_airspeed_feed_through(synthesized, slack_2):
    ft_default = abs(
        design_options.feedthrough(
            _dp(synthesized),
            np.asarray(synthesized["H"]),
            np.asarray(synthesized["G"]),
            np.asarray(synthesized["F"]),
            _coords(),
        )[0]
    )
    ft_2 = abs(slack_2["design_options"]["airspeed_feedthrough_rad_per_mps"][0])
    assert slack_2["solver"]["synthesis"]["gamma_slack"] == 2.0
    assert slack_2["gamma_2"] > synthesized["gamma_2"]
    assert ft_2 < ft_default / 10.0  # 0.027 against 0.80 rad per m/s (measured)
    # the slack's solution still satisfies (37), (42), (43)
    dp = _dp(slack_2)
    sol = solution_from_artifact(slack_2["lmi_solution"], slack_2["F"])
    for name, M in lmi_matrices(
        dp,
        np.asarray(slack_2["G"]),
        np.asarray(slack_2["E"]),
        np.asarray(slack_2["Q"]),
        np.asarray(slack_2["R"]),
        sol,
    ).items():
        assert np.linalg.eigvalsh(0.5 * (M + M.T)).max() < 1e-7 * np.linalg.norm(M, 2), name


def test_the_feed_through_is_what_the_flown_law_passes_from_the_airspeed(lqr):
    """Two flights started from the same measurement; the first step reads the airspeed 1 m/s apart:
    the virtual control differs by -(F + GCA) H e_V (l = 1), the surface commands by T_u B2ᵀ times
    that (rho = 0: the linear law)."""
    from cosim.controllers.ism_uio import IsmUioController

    trim = actuators.TrimPoint(263000.0, 92.6, 600.0, 0.07, 0.07, 0.0, 0.0, 0.01, 1.2, 0.25)
    ctrl = IsmUioController.from_design(lqr, trim, 120, mode="linear")
    u = []
    for vtas in (92.6, 93.6):
        ctx = ctrl.flight_context((0.0, 92.6, 0.07, 0.0))
        u.append(np.array(ctrl.stepper(ctx)(0.0, vtas, 0.07, 0.0)[:2]))
    ft = lqr["design_options"]["airspeed_feedthrough_rad_per_mps"][0]
    per_v = np.asarray(lqr["coordinates"]["T_u"]) @ np.atleast_2d(lqr["B2"]).T
    np.testing.assert_allclose(u[1] - u[0], -ft * per_v[:, 0], rtol=1e-6, atol=1e-12)


@pytest.mark.slow  # a full synthesis with its LMI checks, ~4 s
def test_the_feed_through_bound_holds_and_the_solution_satisfies_the_lmis():
    d = build_design("synthesized", airspeed_gain_bound=0.3).data
    assert abs(d["design_options"]["airspeed_feedthrough_rad_per_mps"][0]) <= 0.3 * (1 + 1e-6)
    search = d["solver"]["synthesis"]["feedthrough_nu_search"]
    assert any(g is not None for _, _, g in search)
    assert max(re for re, _ in d["closed_loop_eigenvalues"]) < 0.0
    sol = solution_from_artifact(d["lmi_solution"], d["F"])
    for M in lmi_matrices(
        _dp(d), np.asarray(d["G"]), np.asarray(d["E"]), np.asarray(d["Q"]), np.asarray(d["R"]), sol
    ).values():
        assert np.linalg.eigvalsh(0.5 * (M + M.T)).max() < 1e-7 * np.linalg.norm(M, 2)
    # a bound below |G C A H e_V| no F can meet: one message, no design
    with pytest.raises(SynthesisError, match=re.escape("b > |G C A w|")):
        build_design("synthesized", airspeed_gain_bound=0.01)


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"gains": "paper", "gamma_slack": 2.0}, "gamma_slack"),
        ({"gains": "synthesized", "gamma_slack": 1.0}, "gamma_slack"),
        ({"gains": "lqr", "airspeed_gain_bound": 0.1}, "airspeed_gain_bound"),
        ({"gains": "synthesized", "airspeed_gain_bound": -1.0}, "airspeed_gain_bound"),
        ({"gains": "paper", "autothrottle": "fast"}, "autothrottle"),
        ({"gains": "paper", "split_tau_s": 5.0}, "split_tau_s"),
        ({"gains": "paper", "allocation": "dynamic"}, "allocation"),
    ],
)
def test_bad_design_options_are_refused(kwargs, key):
    with pytest.raises(InputError) as info:
        build_design(**kwargs)
    assert info.value.key == key


# ----------------------------------------------------------------------------------------------
# rho, allocation


def test_rho_authority_is_the_nearer_stop_over_each_surfaces_share():
    rho = design_options.rho_authority(
        [[0.417], [0.909]], [0.0, math.radians(-2.0)], [(-0.349, 0.297), (-0.209, 0.0524)]
    )
    assert rho == pytest.approx((0.0524 + math.radians(2.0)) / 0.909, rel=1e-9)


def test_the_flown_rho_is_sized_to_travel_and_recorded(tmp_path):
    scenario = load_scenario(
        _short(tmp_path), {"controller.gains": "lqr", "controller.rho_authority": 0.5}
    )
    result = runner.run_scenario(scenario, tmp_path / "run", progress=False, write_report=False)
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    rho = manifest["controller"]["rho"]
    # the stabilizer, -2 deg trim, +3 deg stop, 0.909 rad per unit v: (5 deg / 0.909) / 2
    assert rho == pytest.approx(0.5 * math.radians(5.0) / 0.909, rel=0.02)
    assert manifest["controller"]["rho_authority"]["fraction"] == 0.5
    assert result.status is RunStatus.OK


def test_the_split_allocations_gamma_a_reduces_to_the_papers_for_b2_transposed():
    model = load_design_model()
    phys = augment(model)
    coords = design_coordinates(model, phys)
    dp = to_design(phys, coords, model.A_delta, model.l)
    G = gain_G(dp.B2, dp.C, dp.B)
    assert gamma_a_allocation(dp, G, np.atleast_2d(dp.B2).T)["value"] == pytest.approx(
        gamma_a(dp, G)["value"], rel=1e-12
    )


def test_the_split_flies_the_slow_part_on_the_stabilizer(tmp_path):
    design = build_design("lqr", allocation="split", split_tau_s=5.0).data
    split = design["allocation_split"]
    assert split["k_stabilizer_to_elevator"] == pytest.approx(-1.3578 / -0.6228, rel=1e-9)
    assert split["gamma_a"] >= split["gamma_a_slow"]
    fixed = _fly(tmp_path / "a", {"controller.gains": "lqr"})
    flown = _fly(
        tmp_path / "b",
        {
            "controller.gains": "lqr",
            "controller.allocation": "split",
            "controller.allocation_split_tau_s": 5.0,
        },
    )
    stab_fixed = fixed["cmd.stabilizer_rad"].to_numpy()
    stab_split = flown["cmd.stabilizer_rad"].to_numpy()
    # the split's stabilizer command moves less in the first 2 s (a 5 s low-pass on its share)
    assert np.ptp(stab_split) < 0.6 * np.ptp(stab_fixed)


def test_small_weights_solve_with_the_regularized_retry():
    d = build_design("synthesized", allocation_weights=[1.0, 0.01]).data
    assert d["solver"]["status"] == "optimal"
    assert max(re for re, _ in d["closed_loop_eigenvalues"]) < 0.0
    dp = _dp(d)
    sol = solution_from_artifact(d["lmi_solution"], d["F"])
    for M in lmi_matrices(
        dp, np.asarray(d["G"]), np.asarray(d["E"]), np.asarray(d["Q"]), np.asarray(d["R"]), sol
    ).values():
        assert np.linalg.eigvalsh(0.5 * (M + M.T)).max() < 1e-7 * np.linalg.norm(M, 2)


# ----------------------------------------------------------------------------------------------
# airspeed and gusts


def test_the_dryden_filters_give_the_intensity_and_the_complementary_filter_cuts_the_gusts(lqr):
    assert rms(dryden_u(2.05, 526.0, 92.6))[0] == pytest.approx(2.05, rel=1e-9)
    assert rms(dryden_w(2.05, 526.0, 92.6))[0] == pytest.approx(2.05, rel=1e-9)
    air = command_rms_in_turbulence(lqr, 2.05, 526.0, engine_lag_s=0.5)
    cf = command_rms_in_turbulence(lqr, 2.05, 526.0, engine_lag_s=0.5, airspeed_tau_s=10.0)
    assert cf["stabilizer_deg"] < air["stabilizer_deg"] / 5.0  # 0.26 against 2.46 deg (measured)


def test_the_complementary_filter_is_the_air_data_in_still_air_and_the_inertial_in_gusts():
    period, tau = 1.0 / 120.0, 10.0
    vi = [92.6]
    cf = _airspeed_filter(tau, period, ("q_rad_s", "vtas_mps", "theta_rad"), lambda: vi[0])
    y = np.array([0.0, 92.6, 0.07])
    assert cf(y)[1] == 92.6
    vi[0] = 93.0
    assert cf(np.array([0.0, 93.0, 0.07]))[1] == pytest.approx(93.0, abs=1e-12)  # still air
    # a 1 m/s gust step in the air data: the filter passes (1 - a) of it per tick
    a = math.exp(-period / tau)
    out = cf(np.array([0.0, 94.0, 0.07]))[1]
    assert out == pytest.approx(93.0 + (1.0 - a) * 1.0, rel=1e-12)
    assert _airspeed_filter(tau, period, ("q_rad_s",), lambda: 0.0) is None


def test_any_kind_flies_the_complementary_airspeed_on_the_airframe(tmp_path):
    table = _fly(
        tmp_path / "cf",
        {
            "controller.gains": "lqr",
            "controller.airspeed": "complementary",
            "controller.airspeed_filter_tau_s": 10.0,
        },
        turbulence=True,
    )
    meas, read = table["meas.vtas_mps"].to_numpy(), table["filt.vtas_mps"].to_numpy()
    # in turbulence the air data move by the gusts; the filtered airspeed much less
    assert np.std(np.diff(read)) < 0.5 * np.std(np.diff(meas))
    lqr_table = _fly(
        tmp_path / "lqr",
        {"controller.airspeed": "complementary"},
        scenario=PROJECT_ROOT / "scenarios" / "realistic" / "lqr_nominal.toml",
    )
    assert "filt.vtas_mps" in lqr_table.columns


@pytest.mark.parametrize(
    "overrides, key, reason",
    [
        ({"controller.airspeed": "gps"}, "controller.airspeed", "complementary"),
        ({"controller.airspeed_filter_tau_s": 5.0}, "controller.airspeed_filter_tau_s", "needs"),
        (
            {"controller.airspeed": "complementary", "controller.airspeed_filter_tau_s": 0.1},
            "controller.airspeed_filter_tau_s",
            "must be in [0.5, 300] s",
        ),
        ({"controller.gamma_slack": 2.0}, "controller.gamma_slack", 'needs gains = "synthesized"'),
        ({"controller.rho_authority": 1.5}, "controller.rho_authority", "must be in (0, 1]"),
        ({"controller.rho_authority": 0.5}, "controller.rho_authority", "not both"),
        ({"controller.autothrottle": "fast"}, "controller.autothrottle", "paper"),
        ({"controller.allocation_split_tau_s": 5.0}, "controller.allocation_split_tau_s", "split"),
        ({"noise.along_track_accel_mps2": 1.0}, "noise.along_track_accel_mps2", "must be in"),
    ],
)
def test_bad_keys_are_refused_naming_the_key(overrides, key, reason):
    with pytest.raises(ScenarioError) as info:
        load_scenario(STAB_RUNAWAY, overrides)
    assert info.value.key.startswith(key), str(info.value)
    assert reason in info.value.reason, str(info.value)


def test_a_bad_key_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(STAB_RUNAWAY),
            "--out",
            str(tmp_path / "x"),
            "--set",
            "controller.airspeed_filter_tau_s=5.0",
        ],
        capture_output=True,
        text=True,
        cwd=PROJECT_ROOT,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "airspeed_filter_tau_s" in proc.stderr
    assert not (tmp_path / "x").exists()


def test_the_new_keys_stay_out_of_the_hash_at_their_defaults_and_the_spec_round_trips():
    plain = load_scenario(STAB_RUNAWAY)
    explicit = load_scenario(
        STAB_RUNAWAY, {"controller.autothrottle": "paper", "controller.airspeed": "air_data"}
    )
    assert plain.design_options == {}
    assert explicit.design_options == {"autothrottle": "paper", "engine_lag_s": 0.5}
    # explicit defaults are new values in the file, so they hash; absent keys do not
    assert plain.hash == load_scenario(STAB_RUNAWAY, {}).hash
    set_ = load_scenario(
        STAB_RUNAWAY,
        {
            "controller.gains": "synthesized",
            "controller.gamma_slack": 2.0,
            "controller.airspeed": "complementary",
            "controller.allocation": "split",
        },
    )
    c = asdict(set_.controller)
    assert type(set_.controller)(**{k: _tuples(v) for k, v in c.items()}) == set_.controller
    assert assemble.design_key(set_) != assemble.design_key(plain)


# ----------------------------------------------------------------------------------------------
# campaigns


def test_a_campaign_sweeps_a_list_valued_key_and_linked_seeds(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        f'scenario = "{MAP_RUNAWAY}"\n[overrides]\n"controller.gains" = "lqr"\n'
        '[parameters]\n"controller.allocation_weights" = [[1.0, 1.0], [1.0, 0.01]]\n'
        '"turbulence.seed+noise.seed" = [3, 4]\n'
    )
    campaign = load_campaign(path)
    assert len(campaign.runs) == 4
    values = campaign.runs[-1].values
    scenario = load_scenario(MAP_RUNAWAY, {**campaign.overrides, **values})
    assert scenario.allocation_weights == (1.0, 0.01)
    assert scenario.turbulence.seed == scenario.noise.seed == 4
    bad = tmp_path / "bad.toml"
    bad.write_text(
        f'scenario = "{MAP_RUNAWAY}"\n[parameters]\n"controller.allocation_weights" = [["a"]]\n'
    )
    with pytest.raises(ScenarioError):
        load_campaign(bad)


# ----------------------------------------------------------------------------------------------
# helpers


def _coords():
    model = load_design_model()
    return design_coordinates(model, augment(model))


def _dp(d):
    """A design plant from an artifact (its A, B, C, B_v, l, B1, B2)."""
    from types import SimpleNamespace

    return SimpleNamespace(
        A=np.asarray(d["A"]),
        B=np.asarray(d["B"]),
        C=np.asarray(d["C"]),
        B_v=np.asarray(d["B_v"]),
        l=int(d["l"]),
        B1=np.asarray(d["B1"]),
        B2=np.atleast_2d(d["B2"]),
        A_delta=np.asarray(d["A_delta_design"]),
        B_r=np.asarray(d["B_r"]),
        C_c=np.asarray(d["C_c"]),
    )


def _short(tmp_path, scenario=PROJECT_ROOT / "scenarios" / "realistic" / "nominal.toml"):
    """``scenario`` copied into ``tmp_path`` flying 2 s, its controller file made absolute and its
    own rho dropped (so that a test may size it)."""
    name = scenario.relative_to(PROJECT_ROOT / "scenarios").with_suffix("").as_posix()
    folder = tmp_path / "short"
    (folder / name).parent.mkdir(parents=True, exist_ok=True)
    copy_shortened([name], folder, 2.0)
    path = folder / f"{name}.toml"
    text = path.read_text()
    text = text.replace("../../controllers/", str(PROJECT_ROOT / "controllers") + "/")
    text = text.replace("rho = 2.0                    # Section 4.1\n", "")
    path.write_text(text)
    return path


def _fly(folder, overrides, turbulence=False, scenario=None):
    """A 2 s flight of the realistic nominal (or ``scenario``) with ``overrides``; still air and
    no noise unless ``turbulence``. Returns the time series."""
    folder.mkdir(parents=True, exist_ok=True)
    path = _short(folder, scenario or PROJECT_ROOT / "scenarios" / "realistic" / "nominal.toml")
    extra = {} if turbulence else {"turbulence.kind": "none", "noise.scale": 0.0}
    scenario = load_scenario(path, {**extra, **overrides})
    flown, _ = runner.fly_and_score(scenario, progress=False)
    assert flown.outcome.status is RunStatus.OK, flown.outcome.reason
    return flown.table


def test_cosim_design_writes_and_prints_the_options(tmp_path):
    out = tmp_path / "d.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "design",
            "--gains",
            "lqr",
            "--autothrottle",
            "matched",
            "--engine-lag",
            "1.67",
            "--allocation",
            "split",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=PROJECT_ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    artifact = json.loads(out.read_text())
    assert artifact["gains"] == "lqr" and artifact["design_options"]["allocation"] == "split"
    assert artifact["autothrottle"]["speed_loop"]["engine_lag_s"] == 1.67
    assert "allocation_split" in artifact
    # the table has the lqr column and the options' rows; each set's feed-through is printed
    assert "computed (lqr)" in proc.stdout and "speed loop max Re eig" in proc.stdout
    assert "lqr: airspeed feed-through (F + GCA) H e_V = -0.4954" in proc.stdout
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "design",
            "--gains",
            "paper",
            "--gamma-slack",
            "2",
            "--out",
            str(tmp_path / "x.json"),
        ],
        capture_output=True,
        text=True,
        cwd=PROJECT_ROOT,
    )
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "gamma_slack" in bad.stderr and not (tmp_path / "x.json").exists()


@pytest.mark.slow  # a full synthesis with its LMI checks, ~4 s
def test_a_design_the_options_leave_without_solution_is_one_line_and_exit_2(tmp_path):
    """Synthesized gains with the matched loop and W = (1, 0.1) at slack 1.05: CLARABEL gives up
    even with the regularized retries (measured); the run names the key and writes nothing."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(MAP_RUNAWAY),
            "--no-report",
            "--out",
            str(tmp_path / "x"),
            "--set",
            'controller.gains="synthesized"',
            "--set",
            "controller.allocation_weights=[1.0, 0.1]",
        ],
        capture_output=True,
        text=True,
        cwd=PROJECT_ROOT,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "controller.allocation_weights" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "x").exists()
