"""The SQLite history: rows per scenario per night, complete/partial nights, trends, baselines."""

import subprocess
import sys

import pytest

from cosim.nightly.history import History, numeric_metrics

# Not in `make test-fast` (issue 22): real nights.
pytestmark = pytest.mark.slow


def _night(history, values, state="complete"):
    night = history.begin_night("rev", {"numpy": "1"}, baseline=None)
    for name, value in values.items():
        history.add_result(
            night,
            name,
            f"hash-{name}",
            "pass",
            "ok",
            [],
            {"fpa_max_error_deg": value, "thresholds": {"x": 1}},
            None,
        )
    if state is not None:
        history.finish_night(night, state)
    return night


def test_rows_and_metrics_are_recorded_per_scenario_per_night(tmp_path):
    with History(tmp_path / "h.sqlite") as h:
        night = _night(h, {"a": 0.1, "b": 0.2})
        rows = h.results(night)
        assert [r["name"] for r in rows] == ["a", "b"]
        assert rows[0]["metrics"]["fpa_max_error_deg"] == 0.1
        assert h.night(night)["state"] == "complete"


def test_partial_and_abandoned_nights_are_excluded_from_trends(tmp_path):
    path = tmp_path / "h.sqlite"
    with History(path) as h:
        first = _night(h, {"a": 0.1})
        partial = _night(h, {"a": 9.0}, state="partial")
        last = _night(h, {"a": 0.3})
        assert {r["night_id"] for r in h.trends()} == {first, last}
        assert h.previous_complete_night(last)["id"] == first
    # A night whose process was killed never closes: the next opener marks it partial.
    code = (
        "from cosim.nightly.history import History\n"
        f"h = History({str(path)!r})\n"
        "n = h.begin_night('rev', {})\n"
        "h.add_result(n, 'a', 'x', 'pass', 'ok', [], {'fpa_max_error_deg': 5.0}, None)\n"
        "import os; os._exit(0)\n"
    )  # dies without finish_night, like a kill
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    with History(path) as h:
        killed = h.nights()[-1]
        assert killed["state"] == "running"
        _night(h, {"a": 0.2})  # the next night opens the history
        assert h.night(killed["id"])["state"] == "partial"
        assert 5.0 not in [r["value"] for r in h.trends()]
        assert partial not in {r["night_id"] for r in h.trends()}


def test_baseline_acceptance_is_recorded_with_when_and_why(tmp_path):
    with History(tmp_path / "h.sqlite") as h:
        h.record_baseline("default", "new gains", tmp_path, 1, "rev", tmp_path / "b", ["a"])
        (b,) = h.baselines("default")
        assert b["reason"] == "new gains" and b["scenarios"] == ["a"] and b["accepted_at"]


def test_flatten_keeps_numbers_and_names_nested_ones():
    flat = numeric_metrics(
        {"a": 1, "b": {"c": 2.5, "d": "text"}, "e": True, "thresholds": {"a": 1}, "f": None}
    )
    assert flat == {"a": 1.0, "b.c": 2.5}
