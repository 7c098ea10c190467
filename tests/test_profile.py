"""Flight profiles (``[scenario] profile``) and sensor bias (``[noise] bias_<signal>``).

A profile's tables sit below the scenario's (a scenario key wins, key by key; ``--set`` wins over
both); a bad profile is one line naming its file and key, exit 2; the hash covers the merged values
and every shipped scenario keeps the hash it had before profiles existed; a bias is added where the
noise is drawn, and a scenario without one measures what it measured before.
"""

import contextlib
import io
import os
import subprocess
import sys
import tomllib

import numpy as np
import pytest
from shortened import copy_shortened

from cosim import PROJECT_ROOT
from cosim.config import scenario as scenario_module
from cosim.config.scenario import MEASURED_SIGNALS, NOISE_BIASES, load_scenario
from cosim.infra.errors import ScenarioError
from cosim.infra.provenance import hash_file

# Not in `make test-fast` (issue 22): cosim run processes and shipped scenarios.
pytestmark = pytest.mark.slow

SCENARIOS = PROJECT_ROOT / "scenarios"
REALISTIC = PROJECT_ROOT / "profiles" / "b747_realistic.toml"

#: Every shipped scenario's hash, computed on main at a8a5199, before profiles and biases existed.
HASHES_BEFORE_PROFILES = {
    "airframe_damage.toml": "1f540f2005b5e64aa5affbdde135b922d253283711779195a24e9c1ada94de61",
    "elev_jam.toml": "6759f1ee31eb5a1d518f00dbedd2574bbf79ab15ae60ba75b6f747f2196a9192",
    "elev_jam_slow_stab.toml": "4a8d46a345c4f799c6c9b849d67c01eddccf25442f04ed313e05d912772245c2",
    "loe.toml": "d5835356cf93163dc412d2916edef97df2b66cdf46be6290f077187734c89dbf",
    "long_climb.toml": "6b87c8879bc34e8009c6c15bf93c243dcd28044fce0ae84bf95eb4d359042e1e",
    "long_climb_slow_engine.toml": (
        "fef8976c73e6d1dd2ec1f31382d0799f763140fb4718ceb7b37c5e99417cb494"
    ),
    "lqr_elev_jam.toml": "0b932482440cac8b3d8624faf9235f590bbae3c056a919a9aaf22bcebaf1a16b",
    "lqr_nominal.toml": "07b5781e5745b6677e6a94623a3b98573f6dffef80a76d5a47c1bbb3788207b7",
    "lqr_stab_runaway.toml": "3c16b3dc06967927b0de04f5bfa1cd0d7aad7c07b3717d4d85a40c147f2a25cf",
    "nominal.toml": "c8cd6d4d19127ac9ac88e42691bdf37a4c53f7de81a78b0bba3a4d01da09c4fe",
    "nominal_paper_delta.toml": "de54ee7ad37979f5a3c5677f5aa93f539a4580e9dad8252808123f7fd37fb515",
    "stab_runaway.toml": "dc68946015a35f778236853ab52154041e85f6aa1f54f096b7f3cc5039109855",
    "stab_runaway_long.toml": "b9951855155191a84b7d833719e31689e33459273b146ca3cd87a95071817a77",
    "stab_runaway_rho0.toml": "90f2267c41a25cb90dd9de97a6d07710c8d9404b49afab9078ffebe87fd3e330",
    # issue 20: the paper's autothrottle on the realistic profile's engine (new, not a paper case)
    "slow_engine_paper_autothrottle.toml": (
        "bc0c43273f3d238530d1736b1a2ab0010a03db846370fe8f74c65e97aa025a4f"
    ),
}

PROFILE = """[profile]
description = "a test profile"

[actuators.stabilizer]
rate_limit_deg_s = 0.25
lag_s = 0.2

[engine]
lag_s = 1.5

[noise]
seed = 5
vtas_mps = 0.03
bias_vtas_mps = 0.04

[turbulence]
kind = "milspec"
severity = 3
seed = 2
"""


@pytest.fixture
def profiles(tmp_path, monkeypatch):
    """An empty profiles folder the loader reads instead of the project's; returns a writer."""
    folder = tmp_path / "profiles"
    folder.mkdir()
    monkeypatch.setattr(scenario_module, "PROFILES_DIR", folder)

    def write(name, text):
        path = folder / f"{name}.toml"
        path.write_text(text, encoding="utf-8")
        return path

    return write


def _scenario(tmp_path, profile="test", extra=""):
    text = (SCENARIOS / "stab_runaway.toml").read_text(encoding="utf-8")
    head = "[scenario]\n" + ("" if profile is None else f'profile = "{profile}"\n')
    text = text.replace("[scenario]\n", head, 1) + extra
    path = tmp_path / "x.toml"
    path.write_text(text, encoding="utf-8")
    return path


# ----------------------------------------------------------------------------------------------
# Merging and precedence


def test_profile_tables_sit_below_the_scenarios_key_by_key(tmp_path, profiles):
    profile_path = profiles("test", PROFILE)
    s = load_scenario(_scenario(tmp_path, extra="\n[noise]\nvtas_mps = 0.01\n"))
    # stab_runaway.toml sets the stabilizer's rate (15 deg/s): it wins; the profile's lag fills in.
    assert s.actuator_overrides()["stabilizer"] == {"rate_limit_deg_s": 15.0, "lag_s": 0.2}
    # The scenario's noise key wins, the profile's other noise keys (seed, bias) fill in.
    assert (s.noise.vtas_mps, s.noise.bias_vtas_mps, s.noise.seed) == (0.01, 0.04, 5)
    # Tables the scenario does not have come whole from the profile.
    assert s.engine_lag_s == 1.5
    assert s.turbulence.as_plant_dict() == {"kind": "milspec", "seed": 2, "severity": 3}
    assert (s.profile.name, s.profile.sha256) == ("test", hash_file(profile_path))


def test_an_override_wins_over_the_profile_and_can_choose_it(tmp_path, profiles):
    profiles("test", PROFILE)
    profiles("other", PROFILE.replace("lag_s = 1.5", "lag_s = 2.5"))
    path = _scenario(tmp_path)
    s = load_scenario(path, {"engine.lag_s": 0.7, "turbulence.severity": 4})
    assert (s.engine_lag_s, s.turbulence.severity, s.turbulence.seed) == (0.7, 4, 2)
    chosen = load_scenario(path, {"scenario.profile": "other"})
    assert (chosen.profile.name, chosen.engine_lag_s) == ("other", 2.5)


def test_the_hash_covers_the_merged_values_not_where_they_came_from(tmp_path, profiles):
    profiles("test", PROFILE)
    via_profile = load_scenario(_scenario(tmp_path))
    inline = tomllib.loads(PROFILE)
    del inline["profile"]
    extra = (
        "\n[engine]\nlag_s = 1.5\n[noise]\nseed = 5\nvtas_mps = 0.03\nbias_vtas_mps = 0.04\n"
        '[turbulence]\nkind = "milspec"\nseverity = 3\nseed = 2\n'
    )
    text = (
        _scenario(tmp_path, profile=None, extra=extra)
        .read_text()
        .replace("rate_limit_deg_s = 15.0\n", "rate_limit_deg_s = 15.0\nlag_s = 0.2\n", 1)
    )
    (tmp_path / "inline.toml").write_text(text)
    written_out = load_scenario(tmp_path / "inline.toml")
    assert written_out.profile is None and via_profile.profile is not None
    assert via_profile.hash == written_out.hash
    # A different value in the profile is a different scenario.
    profiles("test", PROFILE.replace("lag_s = 1.5", "lag_s = 1.6"))
    assert load_scenario(_scenario(tmp_path)).hash != via_profile.hash


def test_the_manifest_scenario_records_the_profile(tmp_path, profiles):
    path = profiles("test", PROFILE)
    d = load_scenario(_scenario(tmp_path)).as_dict()
    assert d["profile"] == {"name": "test", "path": str(path), "sha256": hash_file(path)}
    assert load_scenario(SCENARIOS / "stab_runaway.toml").as_dict()["profile"] is None


def test_every_shipped_scenario_keeps_its_hash():
    shipped = sorted(p.name for p in SCENARIOS.glob("*.toml"))
    assert shipped == sorted(HASHES_BEFORE_PROFILES)
    for name in shipped:
        assert load_scenario(SCENARIOS / name).hash == HASHES_BEFORE_PROFILES[name], name


# ----------------------------------------------------------------------------------------------
# The realistic profile and its cases


def test_a_realistic_scenario_flies_the_profiles_values():
    profile = tomllib.loads(REALISTIC.read_text(encoding="utf-8"))
    for path in sorted((SCENARIOS / "realistic").glob("*.toml")):
        s = load_scenario(path)
        assert (
            s.profile.name == "b747_realistic" and s.profile.path == "profiles/b747_realistic.toml"
        )
        assert s.profile.sha256 == hash_file(REALISTIC)
        for surface in ("elevator", "stabilizer"):
            assert s.actuator_overrides()[surface] == profile["actuators"][surface], (
                path.name,
                surface,
            )
        assert s.actuator_overrides()["stabilizer"]["rate_limit_deg_s"] == 0.25  # MM 22-22-00
        assert s.engine_lag_s == profile["engine"]["lag_s"]
        assert s.turbulence.as_plant_dict() == profile["turbulence"]
        assert {k: getattr(s.noise, k) for k in profile["noise"]} == profile["noise"]
        assert s.noise.biased and s.expect == "fail" and "measured" in s.expect_reason


def test_the_realistic_cases_mirror_the_paper_cases():
    """Same references, faults and thresholds as scenarios/<case>.toml; the LQR ones fly the LQR."""
    for path in sorted((SCENARIOS / "realistic").glob("*.toml")):
        case = path.stem.removeprefix("lqr_")
        realistic, paper = load_scenario(path), load_scenario(SCENARIOS / f"{case}.toml")
        assert realistic.reference == paper.reference, path.name
        assert [
            (f.kind, f.surface, f.start_s, f.rate_deg_s, f.position_deg, f.effectiveness, f.stop)
            for f in realistic.faults
        ] == [
            (f.kind, f.surface, f.start_s, f.rate_deg_s, f.position_deg, f.effectiveness, f.stop)
            for f in paper.faults
        ], path.name
        assert realistic.thresholds == paper.thresholds, path.name
        assert realistic.controller.kind == (
            "statespace" if path.stem.startswith("lqr_") else "ism_uio"
        )


# ----------------------------------------------------------------------------------------------
# Bad profiles: one line naming the file and the key


@pytest.mark.parametrize(
    "value, reason",
    [
        ('"no_such_profile"', "no profile"),
        ('"../escape"', "plain name"),
        ("3", "plain name"),
    ],
)
def test_an_unknown_or_unnameable_profile_names_the_scenario_key(tmp_path, profiles, value, reason):
    profiles("test", PROFILE)
    text = _scenario(tmp_path).read_text().replace('profile = "test"', f"profile = {value}")
    (tmp_path / "x.toml").write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "x.toml")
    err = info.value
    assert (err.source, err.key) == (
        str(tmp_path / "x.toml"),
        "scenario.profile",
    ) and reason in err.reason
    assert "\n" not in str(err)
    if reason == "no profile":
        assert "known: test" in err.reason


@pytest.mark.parametrize(
    "text, key, reason",
    [
        ("[profile\n", "", "not valid TOML"),
        (PROFILE.replace('[profile]\ndescription = "a test profile"\n', ""), "profile", "missing"),
        (
            PROFILE + '\n[[faults]]\nkind = "jam"\nsurface = "elevator"\nstart_s = 1.0\n',
            "faults",
            "not a table a profile holds",
        ),
        (PROFILE.replace("vtas_mps = 0.03", "vtas_mps = 11.0"), "noise.vtas_mps", "failed sensor"),
        (
            PROFILE.replace("bias_vtas_mps = 0.04", "bias_vtas_mps = -12.0"),
            "noise.bias_vtas_mps",
            "25.1323",
        ),
        (
            PROFILE.replace("[actuators.stabilizer]", "[actuators.rudder]"),
            "actuators.rudder",
            "unknown surface",
        ),
        (PROFILE.replace("seed = 2\n", ""), "turbulence.seed", "missing"),
    ],
)
def test_a_bad_profile_file_names_the_profile_and_its_key(tmp_path, profiles, text, key, reason):
    path = profiles("test", text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(_scenario(tmp_path))
    err = info.value
    assert err.source == str(path) and err.key == key, str(err)
    assert reason in err.reason and "(the profile of " in err.reason and "\n" not in str(err)


def test_a_profile_value_refused_once_merged_names_the_profile(tmp_path, profiles):
    """A lag valid alone but below half the scenario's plant period is found after the merge; it is
    the
    profile's value, so the profile's file is named."""
    path = profiles("test", PROFILE.replace("lag_s = 0.2", "lag_s = 0.005"))
    scenario = _scenario(tmp_path)
    assert (
        load_scenario(scenario).actuator_overrides()["stabilizer"]["lag_s"] == 0.005
    )  # 120 Hz: >= 1/240 s
    with pytest.raises(ScenarioError) as info:  # 60 Hz: < 1/120 s
        load_scenario(scenario, {"timing.plant_rate_hz": 60, "timing.controller_rate_hz": 60})
    err = info.value
    assert (err.source, err.key) == (
        str(path),
        "actuators.stabilizer.lag_s",
    ) and "half a plant period" in err.reason


def _cli_run(scenario, out):
    env = dict(os.environ, PYTHONPATH=str(PROJECT_ROOT))
    return subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(scenario), "--out", str(out)],
        cwd=PROJECT_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_cli_refuses_a_bad_profile_with_one_line_and_exit_2(tmp_path):
    """Through ``python -m cosim run``: an unknown name, then a bad file in the project's
    profiles/."""
    path = _scenario(tmp_path, profile="b747_realistc")
    proc = _cli_run(path, tmp_path / "out")
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert str(path) in lines[0] and "scenario.profile" in lines[0] and "known: " in lines[0]
    assert "b747_realistic" in lines[0] and not (tmp_path / "out").exists()

    name = f"_test_bad_{os.getpid()}"
    bad = PROJECT_ROOT / "profiles" / f"{name}.toml"
    bad.write_text(PROFILE.replace('kind = "milspec"', 'kind = "gusty"'), encoding="utf-8")
    try:
        proc = _cli_run(_scenario(tmp_path, profile=name), tmp_path / "out")
    finally:
        bad.unlink()
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert (
        f"Error: profiles/{name}.toml: turbulence.kind: " in lines[0]
        and not (tmp_path / "out").exists()
    )


# ----------------------------------------------------------------------------------------------
# Sensor bias


def test_bias_keys_are_one_per_measured_signal():
    assert NOISE_BIASES == tuple(f"bias_{name}" for name in MEASURED_SIGNALS)


def test_a_short_flight_measures_plant_plus_bias(tmp_path):
    """Real JSBSim, 2 s of nominal.toml: with biases and no noise every recorded measurement is the
    plant output plus its bias; with noise as well the bias is the mean offset on top of it."""
    from cosim.runs.runner import fly_scenario

    folder = copy_shortened(["nominal"], tmp_path, 2.0)
    bias = {"q_rad_s": 2e-4, "vtas_mps": 0.05, "theta_rad": -1e-3}
    overrides = {f"noise.bias_{k}": v for k, v in bias.items()}
    scenario = load_scenario(folder / "nominal.toml", overrides)
    assert scenario.noise.enabled and scenario.noise.biased
    with contextlib.redirect_stdout(io.StringIO()):
        table = fly_scenario(scenario, progress=False).table
    assert len(table) > 100
    for name, b in bias.items():
        offset = (table[f"meas.{name}"] - table[f"plant.{name}"]).to_numpy()
        np.testing.assert_allclose(
            offset, b, rtol=0, atol=1e-12 * max(1.0, table[f"plant.{name}"].abs().max())
        )

    noisy = load_scenario(
        folder / "nominal.toml", {**overrides, "noise.vtas_mps": 0.01, "noise.seed": 3}
    )
    with contextlib.redirect_stdout(io.StringIO()):
        table = fly_scenario(noisy, progress=False).table
    offset = (table["meas.vtas_mps"] - table["plant.vtas_mps"]).to_numpy()
    draws = (
        np.random.default_rng(3).standard_normal((len(table), 3))[:, 1] * 0.01
    )  # [q, V, theta] per tick
    np.testing.assert_allclose(offset, draws + 0.05, rtol=0, atol=1e-9)


def test_without_a_bias_the_measurement_is_the_noisy_one_bit_for_bit():
    """The loop's measurement without a bias is the sum it was before biases existed."""
    from types import SimpleNamespace

    from cosim.sim.loop import _OUT, _sensor

    measured = ("q_rad_s", "vtas_mps", "theta_rad")
    out = np.linspace(0.1, 100.0, len(_OUT))
    noise = SimpleNamespace(
        enabled=True, seed=9, q_rad_s=1e-3, vtas_mps=0.05, theta_rad=0.0, bias_vtas_mps=0.0
    )
    measure = _sensor(noise, measured)
    rng = np.random.default_rng(9)
    idx = np.array([_OUT[m] for m in measured])
    for _ in range(5):
        expected = out[idx] + np.array([1e-3, 0.05, 0.0]) * rng.standard_normal(3)
        assert measure(out).tobytes() == expected.tobytes()


def test_the_realistic_cases_satisfy_the_printed_schema():
    from test_schema import conforms, printed_schema

    schema = printed_schema("scenario")
    files = sorted((SCENARIOS / "realistic").glob("*.toml"))
    assert len(files) == 8
    for path in files:
        assert conforms(tomllib.loads(path.read_text(encoding="utf-8")), schema, schema) == [], (
            path.name
        )


# ---------------------------------------------------------------------------------------------
# Still air and a noise level: how a scenario or a campaign turns a profile's turbulence off and
# scales its noise (the robustness map's axes, docs/robustness.md)


def _realistic(tmp_path, extra=""):
    path = tmp_path / "r.toml"
    path.write_text(
        '[scenario]\nname = "r"\nverifies = "x"\nduration_s = 5.0\nprofile = "b747_realistic"\n'
        + extra,
        encoding="utf-8",
    )
    return path


def test_turbulence_kind_none_turns_the_profiles_turbulence_off(tmp_path):
    profiled = load_scenario(_realistic(tmp_path))
    assert profiled.turbulence is not None and profiled.turbulence.severity == 3
    still = load_scenario(_realistic(tmp_path), overrides={"turbulence.kind": "none"})
    assert still.turbulence is None
    assert still.hash != profiled.hash
    # The same still air as a scenario that never had turbulence.
    assert still.as_dict()["turbulence"] is None


def test_noise_scale_multiplies_every_standard_deviation_not_the_biases(tmp_path):
    one = load_scenario(_realistic(tmp_path))
    two = load_scenario(_realistic(tmp_path), overrides={"noise.scale": 2.0})
    zero = load_scenario(_realistic(tmp_path), overrides={"noise.scale": 0.0})
    for name in MEASURED_SIGNALS:
        assert getattr(two.noise, name) == 2.0 * getattr(one.noise, name)
        assert getattr(zero.noise, name) == 0.0
    for name in NOISE_BIASES:
        assert getattr(two.noise, name) == getattr(one.noise, name) == getattr(zero.noise, name)
    assert "scale" not in one.as_dict()["noise"]  # the scaled values are what is kept and hashed
    assert load_scenario(_realistic(tmp_path), overrides={"noise.scale": 1.0}).hash == one.hash


def test_a_noise_scale_beyond_a_signals_bound_names_the_scale(tmp_path):
    with pytest.raises(ScenarioError) as err:
        load_scenario(_realistic(tmp_path), overrides={"noise.scale": 50.0})
    assert err.value.key == "noise.scale (override)" and "noise.q_rad_s" in err.value.reason
