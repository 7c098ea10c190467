"""Campaign files: grids and seeded samples expand as specified; bad keys and ranges are refused up
front.

Budget: ~3 s (no run is flown; the base scenario is only loaded).
"""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from cosim import PROJECT_ROOT
from cosim.config.campaign import load_campaign, run_id
from cosim.infra.errors import ScenarioError

BASE = PROJECT_ROOT / "campaigns" / "base" / "stabilizer_runaway.toml"


def write_campaign(tmp_path, body, name="c.toml"):
    path = tmp_path / name
    path.write_text(f'scenario = "{BASE}"\n' + textwrap.dedent(body), encoding="utf-8")
    return path


def test_grid_is_the_full_product_in_file_order(tmp_path):
    path = write_campaign(
        tmp_path,
        """
        [parameters]
        "faults[0].rate_deg_s" = [0.25, 0.5, 1.0]
        "faults[0].start_s" = { min = 4.0, max = 16.0, num = 4 }
    """,
    )
    c = load_campaign(path)
    assert c.sampler == "grid" and len(c.runs) == 12
    assert [r.values["faults[0].start_s"] for r in c.runs[:4]] == [4.0, 8.0, 12.0, 16.0]
    assert [r.values["faults[0].rate_deg_s"] for r in c.runs[::4]] == [0.25, 0.5, 1.0]
    assert len({r.run_id for r in c.runs}) == 12
    # The id is a function of the values alone: same values, same id; the file's path plays no part.
    assert all(r.run_id == run_id(r.values) for r in c.runs)
    again = load_campaign(
        write_campaign(tmp_path, path.read_text().split("\n", 1)[1], "other.toml")
    )
    assert [r.run_id for r in again.runs] == [r.run_id for r in c.runs]


def test_shipped_runaway_envelope_is_at_least_4_by_4():
    c = load_campaign(PROJECT_ROOT / "campaigns" / "runaway_envelope.toml")
    sizes = [len(p.values) for p in c.parameters]
    assert len(sizes) == 2 and min(sizes) >= 4 and len(c.runs) == sizes[0] * sizes[1]
    assert set(c.keys) == {"faults[0].rate_deg_s", "faults[0].start_s"}


@pytest.mark.parametrize("kind", ["random", "lhs", "sobol"])
def test_samples_are_in_range_and_reproducible(tmp_path, kind):
    body = f"""
        [sampler]
        kind = "{kind}"
        n = 16
        seed = 3
        [parameters]
        "faults[0].rate_deg_s" = {{ min = 0.2, max = 2.0 }}
        "initial.mass_kg" = {{ min = 240000, max = 270000, integer = true }}
        "controller.gains" = ["paper", "synthesized"]
    """
    c = load_campaign(write_campaign(tmp_path, body))
    assert len(c.runs) == 16
    rates = np.array([r.values["faults[0].rate_deg_s"] for r in c.runs])
    masses = [r.values["initial.mass_kg"] for r in c.runs]
    assert np.all((rates >= 0.2) & (rates <= 2.0))
    assert all(isinstance(m, int) and 240000 <= m <= 270000 for m in masses)
    assert {r.values["controller.gains"] for r in c.runs} <= {"paper", "synthesized"}
    assert [r.values for r in load_campaign(write_campaign(tmp_path, body)).runs] == [
        r.values for r in c.runs
    ]
    other = load_campaign(write_campaign(tmp_path, body.replace("seed = 3", "seed = 4")))
    assert [r.values for r in other.runs] != [r.values for r in c.runs]
    if kind in ("lhs", "sobol"):
        # Both put exactly one of 16 points in each of 16 equal strata of every axis (the LHS
        # construction; for a scrambled Sobol set, a property of 2^m points of a (0, m, s)-net).
        strata = np.floor((rates - 0.2) / (2.0 - 0.2) * 16).astype(int)
        assert sorted(strata) == list(range(16))


def test_parse_errors_name_file_key_reason(tmp_path):
    cases = [
        ('scenario_x = 1\n[parameters]\n"faults[0].rate_deg_s" = [1.0]\n', "scenario_x"),
        ("[parameters]\n", "parameters"),
        ('[parameters]\n"faults[0].rate_deg_s" = []\n', 'parameters."faults[0].rate_deg_s"'),
        (
            '[parameters]\n"faults[0].rate_deg_s" = { min = 2.0, max = 1.0, num = 3 }\n',
            'parameters."faults[0].rate_deg_s"',
        ),
        (
            '[parameters]\n"faults[0].rate_deg_s" = { min = 1.0, max = 2.0 }\n',
            'parameters."faults[0].rate_deg_s".num',
        ),
        (
            '[sampler]\nkind = "halton"\n[parameters]\n"faults[0].rate_deg_s" = [1.0]\n',
            "sampler.kind",
        ),
        (
            '[sampler]\nkind = "sobol"\nn = 10\nseed = 1\n[parameters]\n"faults[0].rate_deg_s" = '
            "{ min = 1.0, max = 2.0 }\n",
            "sampler.n",
        ),
        (
            '[sampler]\nkind = "lhs"\nn = 8\n[parameters]\n"faults[0].rate_deg_s" = { min = 1.0, '
            "max = 2.0 }\n",
            "sampler.seed",
        ),
        (
            '[overrides]\n"faults[0].rate_deg_s" = 1.0\n[parameters]\n"faults[0].rate_deg_s" = '
            "[1.0, 2.0]\n",
            'parameters."faults[0].rate_deg_s"',
        ),
        (
            '[report]\nx = "initial.mass_kg"\n[parameters]\n"faults[0].rate_deg_s" = [1.0, 2.0]\n',
            "report.x",
        ),
    ]
    for body, key in cases:
        path = write_campaign(tmp_path, body)
        with pytest.raises(ScenarioError) as info:
            load_campaign(path)
        assert info.value.source == str(path) and info.value.key == key, (body, str(info.value))
        assert info.value.reason


def test_bad_scenario_key_or_value_is_refused_before_anything_runs(tmp_path):
    bad_key = write_campaign(tmp_path, '[parameters]\n"faults[0].rate_dps" = [1.0, 2.0]\n')
    with pytest.raises(ScenarioError) as info:
        load_campaign(bad_key)
    assert info.value.source == str(bad_key) and info.value.key == 'parameters."faults[0].rate_dps"'
    # A value valid at one end of a range and invalid at the other: the corner check finds it.
    bad_range = write_campaign(
        tmp_path, '[parameters]\n"faults[0].rate_deg_s" = { min = -1.0, max = 2.0, num = 4 }\n'
    )
    with pytest.raises(ScenarioError) as info:
        load_campaign(bad_range)
    assert info.value.key == 'parameters."faults[0].rate_deg_s"' and "-1.0" in info.value.reason


def test_cli_bad_campaign_exits_2_and_writes_nothing(tmp_path):
    path = write_campaign(tmp_path, '[parameters]\n"faults[0].start_s" = [2.0, 1000.0]\n')
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "campaign", str(path), "--out", str(out)],
        cwd=PROJECT_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert (
        len(lines) == 1 and str(path) in lines[0] and 'parameters."faults[0].start_s"' in lines[0]
    )
    assert not out.exists()


def test_bad_fixed_override_is_blamed_on_the_override(tmp_path):
    path = write_campaign(
        tmp_path,
        '[overrides]\n"scenario.durration_s" = 5.0\n'
        '[parameters]\n"faults[0].rate_deg_s" = [1.0, 2.0]\n',
    )
    with pytest.raises(ScenarioError) as info:
        load_campaign(path)
    assert info.value.key == 'overrides."scenario.durration_s"'


def test_campaign_hash_follows_the_base_content_not_the_grid(tmp_path):
    grid = '[parameters]\n"faults[0].rate_deg_s" = [0.5, 1.0]\n'
    bigger = '[parameters]\n"faults[0].rate_deg_s" = [0.5, 1.0, 0.75]\n'
    a = load_campaign(write_campaign(tmp_path, grid, "a.toml"))
    b = load_campaign(write_campaign(tmp_path, bigger, "b.toml"))
    assert a.campaign_hash == b.campaign_hash  # growing a grid reuses the runs already done
    c = load_campaign(
        write_campaign(tmp_path, '[overrides]\n"scenario.duration_s" = 12.0\n' + grid, "c.toml")
    )
    assert c.campaign_hash != a.campaign_hash  # a different fixed override: nothing reused


@pytest.mark.parametrize(
    "path", sorted((PROJECT_ROOT / "campaigns").glob("*.toml")), ids=lambda p: p.name
)
def test_every_shipped_campaign_loads(path):
    c = load_campaign(path)
    assert c.runs and c.report["x"] in c.keys


def test_every_point_is_validated_not_only_the_corners(tmp_path):
    """50 Hz lies between the 30 and 60 Hz corners, both valid, and does not divide the 120 Hz plant
    rate; the old corner check let it through to fly (and fail) in a worker."""
    path = write_campaign(tmp_path, '[parameters]\n"timing.controller_rate_hz" = [30, 50, 60]\n')
    with pytest.raises(ScenarioError) as info:
        load_campaign(path)
    assert (
        info.value.key == 'parameters."timing.controller_rate_hz"'
        and "value 50" in info.value.reason
    )
    # Without validation the campaign still expands (the runner's own checks come later).
    assert len(load_campaign(path, validate=False).runs) == 3


def test_sampled_points_and_fixed_overrides_obey_the_scenario_bounds(tmp_path):
    sampled = write_campaign(
        tmp_path,
        '[sampler]\nkind = "random"\nn = 4\nseed = 1\n'
        '[parameters]\n"initial.mass_kg" = { min = 200000.0, max = 1e7 }\n',
    )
    with pytest.raises(ScenarioError) as info:
        load_campaign(sampled)
    assert (
        info.value.key == 'parameters."initial.mass_kg"'
        and "maximum take-off mass" in info.value.reason
    )
    fixed = write_campaign(
        tmp_path,
        '[overrides]\n"engine.lag_s" = 1e300\n[parameters]\n"faults[0].rate_deg_s" = [1.0]\n',
    )
    with pytest.raises(ScenarioError) as info:
        load_campaign(fixed)
    assert info.value.key == 'overrides."engine.lag_s"' and "14 CFR 33.73" in info.value.reason


@pytest.mark.parametrize(
    "content,reason", [(b"\x00\xff\xfe", "not a UTF-8 text file"), (b"[x", "not valid TOML")]
)
def test_unreadable_base_scenario_names_the_campaign_key(tmp_path, content, reason):
    base = tmp_path / "base.toml"
    base.write_bytes(content)
    path = tmp_path / "c.toml"
    path.write_text(f'scenario = "{base}"\n[parameters]\n"faults[0].rate_deg_s" = [1.0]\n')
    for validate in (True, False):  # refused by the point check, or by the base hash without it
        with pytest.raises(ScenarioError) as info:
            load_campaign(path, validate=validate)
        assert info.value.source == str(path) and info.value.key == "scenario"
        assert str(base) in info.value.reason and reason in info.value.reason
