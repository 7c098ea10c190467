"""The campaign report's envelope map: a lost run's metric does not stand for the cell.

A run lost before its fault reads 0 deviation from its fault-free twin when both are lost together,
which a map of the worst value would show as the best cell; the map shows the runs flown to the end
and how many of each cell were lost.
"""

import math

import numpy as np
import pandas as pd
import pytest

from cosim.report.campaign_report import _seed_key, map_cells, seed_cells, write_campaign_report

# Not in `make test-fast` (issue 22): the campaign report's figures.
pytestmark = pytest.mark.slow


def _table():
    return pd.DataFrame(
        {
            "a": [1, 1, 2, 2, 1, 2],
            "b": ["x", "x", "x", "x", "y", "y"],
            "status": ["ok", "diverged", "diverged", "diverged", "ok", "failed"],
            "dev": [0.3, 0.0, 0.0, 0.0, 0.7, 5.0],
        }
    )


def test_cells_show_the_runs_flown_and_count_the_lost():
    xs, ys, worst, n_lost, n_runs = map_cells(_table(), "a", "b", _table()["dev"])
    assert xs == [1, 2] and ys == ["x", "y"]
    assert worst[0, 0] == 0.3  # the diverged run's 0.0 is not the cell's value
    assert math.isnan(worst[0, 1])  # every run of (a=2, b=x) lost
    assert worst[1, 0] == 0.7 and math.isnan(worst[1, 1])
    np.testing.assert_array_equal(n_lost, [[1, 2], [0, 1]])
    np.testing.assert_array_equal(n_runs, [[2, 2], [1, 1]])


def test_the_report_renders_a_map_with_lost_cells(tmp_path):
    campaign = {
        "name": "t",
        "description": "",
        "scenario": "s.toml",
        "sampler": {"kind": "grid"},
        "keys": ["a", "b"],
        "overrides": {},
        "campaign_hash": "h",
        "report": {"x": "a", "y": "b", "metric": "dev"},
    }
    table = _table().assign(
        run_id=[f"r{i}" for i in range(6)], reason="", failure_reasons="[]", passed=False
    )
    write_campaign_report(tmp_path / "report.html", table, campaign, {})
    text = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "dev over a × b" in text and text.count("data:image/png;base64,") == 2


def _seeded():
    """Two configurations (a) on three seeds; one run lost."""
    return pd.DataFrame(
        {
            "a": [1, 1, 1, 2, 2, 2],
            "turbulence.seed+noise.seed": [1, 2, 3, 1, 2, 3],
            "status": ["ok", "ok", "diverged", "ok", "ok", "ok"],
            "dev": [0.1, 0.2, 0.0, 0.4, 0.5, 0.6],
        }
    )


def test_the_seed_cells_keep_every_run_and_mark_the_lost():
    labels, seeds, values, lost = seed_cells(_seeded(), "turbulence.seed+noise.seed", ["a"], "dev")
    assert labels == ["a=1", "a=2"] and seeds == [1, 2, 3]
    np.testing.assert_array_equal(values[1], [0.4, 0.5, 0.6])
    assert values[0, 1] == 0.2 and math.isnan(values[0, 2]) and lost[0, 2] is True
    assert _seed_key(["a", "turbulence.seed+noise.seed"]) == "turbulence.seed+noise.seed"
    assert _seed_key(["a", "b"]) is None


def test_the_report_draws_a_per_seed_figure_when_a_seed_is_swept(tmp_path):
    campaign = {
        "name": "t",
        "description": "",
        "scenario": "s.toml",
        "sampler": {"kind": "grid"},
        "keys": ["a", "turbulence.seed+noise.seed"],
        "overrides": {},
        "campaign_hash": "h",
        "report": {"x": "a", "y": "turbulence.seed+noise.seed", "metric": "dev"},
    }
    table = _seeded().assign(
        run_id=[f"r{i}" for i in range(6)], reason="", failure_reasons="[]", passed=False
    )
    write_campaign_report(tmp_path / "report.html", table, campaign, {})
    text = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "per seed: dev of every configuration" in text
    assert text.count("data:image/png;base64,") == 3
