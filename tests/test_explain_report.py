"""The "Explaining the gap" report section, its hook in report.html and the nightly index's column,
on an explain.json and explain.parquet built here in their documented format (a report test needs
the outputs, not the ladder's flights)."""

import math
import re

import numpy as np
import pandas as pd
import pytest
from test_report import LIMITS, manifest_for, pngs, scenario, synthetic_table  # noqa: F401 (scenario: fixture)

from cosim.analysis.metrics import compute_metrics
from cosim.infra.units import RAD_PER_DEG
from cosim.report.explain_report import (
    GAP_COLUMNS,
    explain_section,
    reinitialized_figure,
    rungs_figure,
)
from cosim.report.nightly_index import render_index
from cosim.report.run_report import render_run_report, write_run_report

# Not in `make test-fast` (issue 22): the explain section's figures.
pytestmark = pytest.mark.slow

EFFECTS = (
    "actuator_dynamics",
    "actuator_limits",
    "rigid_body",
    "atmosphere",
    "aero_nonlinearity",
    "fault_model",
)
LOCK_STEP_EFFECTS = EFFECTS[2:]
SIGNALS = ("fpa_rad", "alpha_rad", "vtas_mps", "elevator_rad", "stabilizer_rad")
REINIT_KEYS = (
    "fpa_max_gap_deg",
    "fpa_rms_gap_deg",
    "alpha_max_gap_deg",
    "alpha_rms_gap_deg",
    "vtas_max_gap_mps",
    "vtas_rms_gap_mps",
)


def gaps(fpa_max, scale=0.5, keys=tuple(GAP_COLUMNS)):
    """Gap keys with values derived from the FPA max gap (NaN stays NaN in every key)."""
    return {k: fpa_max * scale**i for i, k in enumerate(keys)}


def rung(name, status="ok", reason="", stop_time_s=4.0):
    return {
        "name": name,
        "plant": "linear" if name == "design_model" else "jsbsim",
        "status": status,
        "reason": reason,
        "stop_time_s": stop_time_s,
    }


def explain_fixture():
    """explain.json as `cosim explain` writes it. Closed loop: actuator_limits diverged at 2.5 s and
    dominates (55 %); atmosphere stopped at t = 0 (its and the next effect's gaps NaN or null);
    aero_nonlinearity dominates one at a time. Lock-step: fault_model dominates (80 %). Effects are
    listed out of ladder order on purpose."""
    cl_fpa = {
        "actuator_dynamics": 0.0101,
        "actuator_limits": 1.234,
        "rigid_body": 0.0303,
        "atmosphere": math.nan,
        "aero_nonlinearity": math.nan,
        "fault_model": 0.0606,
    }
    cl_share = {
        "actuator_dynamics": 0.05,
        "actuator_limits": 0.55,
        "rigid_body": 0.3,
        "atmosphere": None,
        "aero_nonlinearity": None,
        "fault_model": 0.1,
    }
    closed_effects = [dict(gaps(cl_fpa[e]), name=e, share=cl_share[e]) for e in reversed(EFFECTS)]
    closed_effects[0]["alpha_max_gap_deg"] = None  # fault_model's: the JSON form of NaN, too
    ls_share = {
        "rigid_body": 0.1,
        "atmosphere": 0.04,
        "aero_nonlinearity": 0.06,
        "fault_model": 0.8,
    }
    lock_effects = [
        dict(gaps(0.01 + i), name=e, share=ls_share[e]) for i, e in enumerate(LOCK_STEP_EFFECTS)
    ]
    return {
        "schema": 1,
        "scenario": "loe_like",
        "scenario_hash": "h" * 16,
        "share_basis": "fpa_rms_gap_deg",
        "closed_loop": {
            "rungs": [
                rung("design_model"),
                rung("actuator_dynamics"),
                rung("actuator_limits", "diverged", "FPA beyond 30 deg at t = 2.50 s", 2.5),
                rung("rigid_body"),
                rung("atmosphere", "failed", "trim did not converge", 0.0),
                rung("aero_nonlinearity"),
                rung("fault_model"),
            ],
            "effects": closed_effects,
            "dominant": "actuator_limits",
            "total": gaps(2.345),
            "one_at_a_time": [
                dict(gaps(0.2 + 0.1 * i), name=e, share=0.1 + 0.05 * i)
                for i, e in enumerate(EFFECTS)
            ],
            "one_at_a_time_dominant": "aero_nonlinearity",
        },
        "lock_step": {
            "rungs": [rung(n) for n in ("design_model",) + LOCK_STEP_EFFECTS],
            "effects": lock_effects,
            "dominant": "fault_model",
            "total": gaps(6.789),
            "not_applicable": ["actuator_dynamics", "actuator_limits"],
            "one_at_a_time": [dict(gaps(0.5), name=e, share=0.25) for e in LOCK_STEP_EFFECTS],
            "one_at_a_time_dominant": None,
        },
        "reinitialized": dict(
            gaps(0.0432, keys=REINIT_KEYS),
            horizon_s=1.0,
            segments=4,
            open_loop=gaps(5.678, keys=REINIT_KEYS),
        ),
        "timing": {"wall_s": 12.3, "flights": 14, "executor": {"kind": "local", "workers": 2}},
        "provenance": {"git_revision": "abc123"},
    }


def series_fixture(duration_s=4.0, rate_hz=20):
    """explain.parquet's table: every column of the format, NaN where a flight stopped early."""
    t = np.arange(int(duration_s * rate_hz) + 1) / rate_hz
    cols = {"time_s": t}

    def flight(prefix, bias_deg, stop_s=None):
        values = {
            "fpa_rad": (1.0 - np.exp(-t) + bias_deg) * RAD_PER_DEG,
            "alpha_rad": (2.0 + 0.1 * t) * RAD_PER_DEG,
            "vtas_mps": 92.6 + 0.1 * t,
            "elevator_rad": -0.5 * RAD_PER_DEG * np.ones_like(t),
            "stabilizer_rad": -2.0 * RAD_PER_DEG + 0.01 * t,
        }
        for signal in SIGNALS:
            column = np.array(values[signal], dtype=float)
            if stop_s is not None:
                column[t > stop_s] = np.nan
            cols[f"{prefix}.{signal}"] = column

    for i, name in enumerate(("design_model",) + EFFECTS):
        stop = {"actuator_limits": 2.5, "atmosphere": -1.0}.get(name)
        flight(f"closed_loop.{name}", 0.05 * i, stop)
    for effect in EFFECTS:
        flight(f"closed_loop_without.{effect}", -0.02)
    for i, name in enumerate(("design_model",) + LOCK_STEP_EFFECTS):
        flight(f"lock_step.{name}", 0.1 * i)
    for effect in LOCK_STEP_EFFECTS:
        flight(f"lock_step_without.{effect}", 0.03)
    for signal, value in (("fpa_rad", 1.0 - np.exp(-t)), ("alpha_rad", 2.0 + 0.1 * t)):
        cols[f"reinitialized.{signal}"] = (value + 0.01) * RAD_PER_DEG
    cols["reinitialized.vtas_mps"] = 92.6 + 0.1 * t
    return pd.DataFrame(cols)


@pytest.fixture(scope="module")
def explain():
    return explain_fixture()


@pytest.fixture(scope="module")
def series():
    return series_fixture()


@pytest.fixture(scope="module")
def section(explain, series):
    return explain_section(explain, series)


def table_of(section, cls):
    match = re.search(rf"<table class='{cls}'[^>]*>(.*?)</table>", section, re.S)
    assert match, cls
    return match.group(1)


def tables_of(section, cls):
    return re.findall(rf"<table class='{cls}'[^>]*>(.*?)</table>", section, re.S)


def row_cells(table, name):
    """The cells of the row whose first cell starts with ``name``."""
    match = re.search(rf"<tr[^>]*><td>{re.escape(name)}[^<]*</td>(.*?)</tr>", table, re.S)
    assert match, name
    return re.findall(r"<td[^>]*>(.*?)</td>", match.group(1), re.S)


def test_reading_names_each_view_s_dominant_effect_its_share_and_the_reinitialized_gap(section):
    assert section.startswith('<section id="explain"><h2>Explaining the gap</h2>')
    assert section.rstrip().endswith("</section>")
    reading = re.search(r"<p>(.*?)</p>", section, re.S).group(1)
    assert re.search(
        r"Closed loop: the dominant effect is <b>actuator_limits</b>, 55.0 % of the FPA RMS gap",
        reading,
    )
    assert re.search(r"Lock-step: the dominant effect is <b>fault_model</b>, 80.0 %", reading)
    assert (
        "<b>aero_nonlinearity</b> changes it most (30.0 %)" in reading
    )  # one at a time, closed loop
    assert "2.345 deg max" in reading and "6.789 deg max" in reading  # the totals
    # The re-initialized prediction beside the open-loop one: 0.0216 vs 2.839 deg RMS, i.e. 0.8 %.
    assert re.search(
        r"every H = 1 s \(4 segments\).*0\.0216 deg RMS.*0\.0432 deg max.*2\.839 deg RMS.*"
        r"5\.678 deg max.*0\.8 % of the open loop",
        reading,
    )
    assert "2 rung(s) did not finish" in reading


def test_ladder_tables_list_every_gap_in_ladder_order_with_the_dominant_marked(section):
    closed, lock = tables_of(section, "explain-effects")
    names = re.findall(r"<tr[^>]*><td>([a-z_]+)", closed)
    assert names == [*EFFECTS, "total"]
    headings = re.findall(r"<th>(.*?)</th>", closed)
    assert headings == ["effect", *GAP_COLUMNS.values(), "share"]
    assert re.search(r"<tr class='dominant'[^>]*><td>actuator_limits ◀ dominant</td>", closed)
    assert closed.count("◀ dominant") == 1 and lock.count("◀ dominant") == 1
    assert re.search(r"<tr class='dominant'[^>]*><td>fault_model ◀ dominant</td>", lock)
    cells = row_cells(closed, "actuator_limits")
    assert cells[:2] == ["1.234", "0.617"] and "55.0 %" in cells[-1] and "width:33px" in cells[-1]
    total = row_cells(closed, "total (design model vs full airframe)")
    assert total[0] == "2.345" and total[-1] == ""
    # Lock-step: its effects in order, the actuator effects as not applicable, no share bar for
    # them.
    lock_names = re.findall(r"<tr[^>]*><td>([a-z_]+)", lock)
    assert lock_names == [*EFFECTS, "total"]
    for effect in ("actuator_dynamics", "actuator_limits"):
        (cell,) = row_cells(lock, effect)
        assert cell.startswith("not applicable")


def test_nan_and_null_values_are_n_a(section):
    closed = tables_of(section, "explain-effects")[0]
    atmosphere = row_cells(closed, "atmosphere")
    assert atmosphere == ["n/a"] * (len(GAP_COLUMNS) + 1)
    aero = row_cells(closed, "aero_nonlinearity")
    assert aero[-1] == "n/a"
    fault = row_cells(closed, "fault_model")
    assert fault[2] == "n/a" and fault[0] == "0.0606"  # alpha max given as null
    assert not re.search(r">\s*nan|None\s*<", section, re.I)


def test_one_at_a_time_tables_and_rungs_that_did_not_finish(section):
    closed, lock = tables_of(section, "explain-one-at-a-time")
    assert re.search(r"<td>aero_nonlinearity ◀ dominant</td>", closed) and "◀ dominant" not in lock
    assert row_cells(closed, "actuator_dynamics")[0] == "0.2"
    assert row_cells(lock, "actuator_limits") == ["not applicable"]
    rungs = table_of(section, "explain-rungs")
    diverged = row_cells(rungs, "actuator_limits")
    assert diverged == ["jsbsim", "diverged", "2.5", "FPA beyond 30 deg at t = 2.50 s"]
    assert row_cells(rungs, "atmosphere")[1:] == ["failed", "0", "trim did not converge"]
    assert "design_model" not in rungs  # only the rungs that did not finish
    assert "All 5 rungs flew to the end." in section  # the lock-step view's
    assert "14 flights in 12.3 s (local, 2 workers)" in section


def test_figures_are_drawn_from_the_series_and_skipped_cleanly_without_it(explain, series, section):
    images = pngs(section)
    assert len(images) == 3 and all(img.shape[0] > 150 and img.shape[1] > 400 for img in images)
    assert "not drawn" not in section and "could not be drawn" not in section
    bare = explain_section(explain, None)
    assert pngs(bare) == [] and bare.count("not drawn: no explain.parquet") == 3
    no_reinit = explain_section(
        explain, series.drop(columns=[c for c in series if c.startswith("reinitialized.")])
    )
    assert (
        len(pngs(no_reinit)) == 2
        and no_reinit.count("not drawn: explain.parquet lacks its columns") == 1
    )
    assert "2.345" in bare  # the tables do not need the series


def test_figure_curves_titles_and_stops(explain, series):
    import matplotlib.pyplot as plt

    fig = reinitialized_figure(series, 1.0)
    ax = fig.axes[0]
    assert "H = 1 s" in ax.get_title()
    assert [
        line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")
    ] == ["airframe (JSBSim)", "linear, open loop (lock-step)", "linear, re-initialized every H"]
    assert sum(line.get_linestyle() == ":" for line in ax.get_lines()) == 3  # restarts at 1, 2, 3 s
    plt.close(fig)
    fig = rungs_figure(series, "closed_loop", explain["closed_loop"]["rungs"])
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    # atmosphere stopped at t = 0 (no data): not drawn; actuator_limits drawn with its status
    assert labels == [
        "design_model",
        "actuator_dynamics",
        "actuator_limits (diverged)",
        "rigid_body",
        "aero_nonlinearity",
        "fault_model",
    ]
    plt.close(fig)
    assert rungs_figure(series, "lock_step", None) is not None
    assert (
        rungs_figure(
            series.drop(columns=[c for c in series if c.startswith("lock_step.")]), "lock_step"
        )
        is None
    )


def small_run(scenario):  # noqa: F811 (the fixture from test_report)
    table = synthetic_table(duration_s=4.0, rate_hz=20)
    metrics = compute_metrics(
        table, scenario, {"status": "ok", "reason": "", "time_s": 4.0}, LIMITS
    )
    return table, metrics, manifest_for(scenario)


def test_report_html_carries_the_section_only_when_explained(
    tmp_path,
    scenario,  # noqa: F811 (the fixture from test_report)
    explain,
    series,  # noqa: F811
    monkeypatch,
):
    table, metrics, manifest = small_run(scenario)
    out = tmp_path / "run" / "report.html"
    write_run_report(out, table, metrics, manifest, explain=explain, explain_series=series)
    page = out.read_text()
    assert page.count('id="explain"') == 1 and "Explaining the gap" in page
    assert "could not be drawn" not in page
    # after the linearization-validity material, before the metrics
    assert (
        page.index("Linearization validity")
        < page.index('id="explain"')
        < page.index("<h2>All metrics</h2>")
    )
    start = page.index('<section id="explain">')
    section = page[start : page.index("</section>", start)]
    assert len(pngs(section)) == 3 and "actuator_limits ◀ dominant" in section
    # Without explain the page has no such section. The run report's own figures cost ~10 s a page
    # on this machine and test_report.py draws them; here they are left out of the second page.
    monkeypatch.setattr("cosim.report.run_report._figure", lambda make, title: "")
    for plain in (
        render_run_report(table, metrics, manifest),
        render_run_report(table, metrics, manifest, explain=None, explain_series=series),
    ):
        assert (
            'id="explain"' not in plain
            and "Explaining the gap" not in plain
            and "<h2>All metrics</h2>" in plain
        )


def night_summary(explained):
    """A night's summary as cosim nightly writes it, with or without the explain entries."""

    def entry(name, explain):
        item = {
            "name": name,
            "status": "pass",
            "reasons": [],
            "notes": [],
            "run_status": "ok",
            "verifies": "v",
            "metrics": {"fpa_max_error_deg": 0.1},
            "report": f"runs/{name}/report.html",
            "coverage": None,
            "validity": None,
        }
        if explain is not None:
            item["explain"] = explain
        return item

    scenarios = [
        entry(
            "alpha",
            {
                "closed_loop": {"dominant": "aero_nonlinearity", "share": 0.623},
                "lock_step": {"dominant": "fault_model", "share": 0.8},
            }
            if explained
            else None,
        ),
        entry(
            "beta",
            {
                "closed_loop": {"dominant": None, "share": None},
                "lock_step": {"dominant": "atmosphere", "share": math.nan},
            }
            if explained
            else None,
        ),
        entry("gamma", None),
    ]
    return {
        "night": {
            "id": 1,
            "date": "2024-01-01",
            "started_at": "2024-01-01T00:00Z",
            "state": "complete",
            "git_revision": "abc",
            "baseline": None,
        },
        "exit_status": 0,
        "counts": {"pass": 3},
        "changes": None,
        "scenarios": scenarios,
        "validity_sweep": None,
    }


def test_nightly_index_shows_the_dominant_effect_only_when_explained():
    page = render_index(night_summary(True), [])
    assert "<th>Dominant effect (closed loop / lock-step)</th>" in page
    rows = {
        m.group(1): m.group(2)
        for m in re.finditer(r'<tr class="scenario"[^>]*><td[^>]*>(\w+)</td>(.*?)</tr>', page)
    }
    assert (
        '<td class="explain"><a href="runs/alpha/report.html#explain">aero_nonlinearity (62 %) / '
        "fault_model (80 %)</a></td>"
    ) in rows["alpha"]
    assert ">none / atmosphere (share n/a)</a>" in rows["beta"]
    assert '<td class="explain">—</td>' in rows["gamma"]
    plain = render_index(night_summary(False), [])
    assert (
        "Dominant effect" not in plain
        and "#explain" not in plain
        and 'class="explain"' not in plain
    )
    assert 'href="runs/alpha/report.html"' in plain
