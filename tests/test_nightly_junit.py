"""The night for CI servers: its JUnit XML (valid against the Jenkins xunit plugin's junit-10.xsd,
tests/data/junit-10.xsd, source cited there) read back to the night's verdicts, ``--junit FILE``,
and ``summary.md``; and the deciding reason and figure every page names.

The night is the session's shared short night (tests/conftest.py, ``short_night``: a broken
threshold, two passes, an expected failure and a "fixed?"); the other cases are hand-made summaries
of verdicts the short night does not have (a regression, a crashed run, a lost run and twin).
Budget: well under a second beside the shared night.
"""

import filecmp
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from lxml import etree
from test_nightly_helpers import cosim, summary

from cosim.analysis.metrics import failure_reasons, judge_thresholds
from cosim.nightly.junit import junit_xml, read_verdicts, write_junit
from cosim.nightly.summary_markdown import summary_markdown
from cosim.report.deciding import (
    BOTH_LOST,
    deciding_figure,
    headline_figures,
    night_reasons,
    short_reason,
)
from cosim.report.index_table import sparkline

SCHEMA = Path(__file__).parent / "data" / "junit-10.xsd"


def validate(path):
    """Validate a JUnit file against junit-10.xsd: ``(valid, the schema's error messages)``."""
    schema = etree.XMLSchema(etree.parse(str(SCHEMA)))
    ok = schema.validate(etree.parse(str(path)))
    return ok, [str(e) for e in schema.error_log]


@pytest.fixture(scope="module")
def night(short_night):
    assert short_night["proc"].returncode == 1, short_night["proc"].stderr
    return short_night


def test_junit_of_the_night_validates_against_the_schema(night):
    path = night["out"] / "junit.xml"
    ok, errors = validate(path)
    assert ok, errors
    # The schema is not vacuous: a case without its required name fails it.
    broken = path.read_text(encoding="utf-8").replace('name="clean_a"', "", 1)
    bad = night["root"].parent / "invalid_junit.xml"
    bad.write_text(broken, encoding="utf-8")
    assert validate(bad)[0] is False


def test_junit_parses_back_to_the_nights_verdicts(night):
    data, by_name = summary(night["out"])
    assert read_verdicts(night["out"] / "junit.xml") == {n: s["status"] for n, s in by_name.items()}
    root = ET.parse(night["out"] / "junit.xml").getroot()
    (suite,) = root.findall("testsuite")
    assert suite.get("name") == "scenarios" == night["scen"].name  # the scenario folder
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert set(cases) == set(by_name) and all(
        c.get("classname") == "scenarios" for c in cases.values()
    )
    assert (
        suite.get("tests") == "5" and suite.get("failures") == "1" and suite.get("skipped") == "1"
    )
    broken = cases["broken"].find("failure")
    assert broken.get("type") == "fail"
    assert broken.get("message") == by_name["broken"]["reasons"][0]
    assert broken.text.splitlines() == by_name["broken"]["reasons"]
    skipped = cases["known_limit"].find("skipped")
    assert skipped.get("type") == "xfail" and "fpa_max_error_deg" in skipped.get("message")
    for name in ("clean_a", "clean_b", "maybe_fixed"):
        assert cases[name].find("failure") is None and cases[name].find("skipped") is None
    assert "verdict: fixed?" in cases["maybe_fixed"].find("system-out").text
    # Each case's time is its run's wall time; the suite's the night's.
    for name, case in cases.items():
        assert math.isclose(float(case.get("time")), by_name[name]["wall_time_s"], abs_tol=1e-3)
        assert by_name[name]["wall_time_s"] > 0
    assert float(suite.get("time")) >= max(s["wall_time_s"] for s in data["scenarios"])
    # Properties: the key metrics and the report's path, relative to the file's folder.
    props = {p.get("name"): p.get("value") for p in suite.iter("property")}
    assert props["night.exit_status"] == "1" and props["night.state"] == "complete"
    assert float(props["clean_a.fpa_max_error_deg"]) == pytest.approx(
        by_name["clean_a"]["metrics"]["fpa_max_error_deg"], rel=1e-5
    )
    assert props["broken.deciding.metric"] == "fpa_max_error_deg"
    for name in by_name:
        assert (night["out"] / props[f"{name}.report"]).is_file()


def test_junit_option_writes_the_same_report_where_it_is_named(night):
    extra = night["junit"]
    assert validate(extra)[0]
    assert read_verdicts(extra) == read_verdicts(night["out"] / "junit.xml")
    props = {p.get("name"): p.get("value") for p in ET.parse(extra).getroot().iter("property")}
    # its paths resolve from its own folder
    assert (extra.parent / props["clean_a.report"]).resolve() == (
        night["out"] / summary(night["out"])[1]["clean_a"]["report"]
    ).resolve()
    assert not filecmp.cmp(extra, night["out"] / "junit.xml", shallow=False)  # paths differ


def test_junit_option_naming_a_folder_is_bad_input_and_nothing_is_written(tmp_path, night):
    out = tmp_path / "night"
    proc = cosim(
        "nightly",
        night["scen"],
        "--out",
        out,
        "--history",
        tmp_path / "h.sqlite",
        "--junit",
        tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "--junit" in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()


def test_summary_markdown_lists_failures_first_with_the_deciding_reason(night):
    text = (night["out"] / "summary.md").read_text(encoding="utf-8")
    _, by_name = summary(night["out"])
    assert text.startswith("## cosim nightly: **failed**")
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    assert [r.split("`")[1] for r in rows][0] == "broken" and len(rows) == 5
    assert short_reason(by_name["broken"]["reasons"]) in rows[0]


# -- hand-made verdicts the short night does not have ---------------------------------------


def _entry(name, status, run_status="ok", metrics=None, reasons=(), **extra):
    return {
        "name": name,
        "status": status,
        "run_status": run_status,
        "reasons": list(reasons),
        "notes": [],
        "metrics": metrics or {},
        "report": None,
        "wall_time_s": 1.5,
        **extra,
    }


def _summary(entries):
    return {
        "night": {
            "id": 7,
            "state": "complete",
            "started_at": "2026-12-22T01:00:00+00:00",
            "finished_at": "2026-12-22T01:02:03+00:00",
            "git_revision": "abc",
            "scenario_dir": "/x/my_cases",
        },
        "exit_status": 1,
        "counts": {},
        "scenarios": entries,
    }


def _lost_metrics():
    status = {"status": "diverged", "reason": "stall: alpha 15.0 deg above 15 deg at t = 6.083 s"}
    twins = {"nominal": {**status, "time_s": 6.083}}
    values = {"fpa_max_dev_from_nominal_deg": 0.0, "fpa_max_error_deg": 5.2}
    judged = judge_thresholds(values, {"fpa_max_dev_from_nominal_deg": 0.5})
    return {
        "status": "diverged",
        "status_time_s": 6.083,
        "twins": twins,
        "thresholds": judged,
        "failure_reasons": failure_reasons(status, judged, values, twins=twins),
        **values,
    }


def test_regressed_crashed_and_lost_cases_validate_and_read_back(tmp_path):
    entries = [
        _entry("slower", "regressed", reasons=["metric fpa_max_error_deg regressed: 0.3 vs 0.2"]),
        _entry("crashed", "fail", run_status="error", reasons=["run error: <boom> & \x07bell"]),
        _entry("lost", "fail", run_status="diverged", metrics=_lost_metrics()),
    ]
    entries[2]["reasons"] = list(entries[2]["metrics"]["failure_reasons"])
    path = tmp_path / "junit.xml"
    write_junit(path, _summary(entries), tmp_path)
    ok, errors = validate(path)
    assert ok, errors
    assert read_verdicts(path) == {"slower": "regressed", "crashed": "fail", "lost": "fail"}
    root = ET.parse(path).getroot()
    assert root.find("testsuite").get("name") == "my_cases"
    assert root.find("testsuite").get("time") == "123.000"
    props = {p.get("name"): p.get("value") for p in root.iter("property")}
    assert props["lost.fpa_max_dev_from_nominal_deg"] == BOTH_LOST
    assert props["lost.deciding.metric"] == "status_time_s"
    failure = root.find(".//testcase[@name='crashed']/failure")
    assert failure.get("message") == "run error: <boom> & bell"  # a control character dropped


def test_a_lost_run_with_its_twin_shows_no_deviation_and_decides_by_when():
    metrics = _lost_metrics()
    reasons = metrics["failure_reasons"]
    assert short_reason(reasons) == (
        "diverged at 6.08 s: stall: alpha 15.0 deg above 15 deg; fault-free twin too"
    )
    figure = deciding_figure(metrics, reasons)
    assert figure["metric"] == "status_time_s" and figure["failed"]
    dev = headline_figures(metrics)[1]
    assert dev["text"] == BOTH_LOST and dev["value"] is None
    # With only the run lost, the deviation is a measured number again.
    metrics["twins"]["nominal"]["status"] = "ok"
    assert headline_figures(metrics)[1]["text"] == "0"


def test_deciding_figure_follows_the_first_reason_of_every_kind():
    values = {
        "fpa_max_error_deg": 0.4,
        "elevator_osc_amplitude_deg": 1.4,
        "elevator_osc_freq_hz": 0.8,
        "elevator_osc_growth": 0.01,
        "nominal_stabilizer_cmd_beyond_travel_fraction": 0.3,
        "nominal_stabilizer_cmd_beyond_travel_max_deg": 2.0,
    }
    limits = {
        "fpa_max_error_deg": 0.5,
        "elevator_osc_amplitude_deg": 0.5,
        "nominal_stabilizer_cmd_beyond_travel_fraction": 0.01,
    }
    judged = judge_thresholds(values, limits)
    reasons = failure_reasons({"status": "ok"}, judged, values)
    metrics = {"status": "ok", "thresholds": judged, **values}
    assert len(reasons) == 2
    for order in (reasons, reasons[::-1]):
        figure = deciding_figure(metrics, order)
        expected = (
            "elevator_osc_amplitude_deg"
            if order[0].startswith("elevator")
            else "nominal_stabilizer_cmd_beyond_travel_fraction"
        )
        assert figure["metric"] == expected and figure["failed"], (order[0], figure)
    # A pass: the threshold closest to its limit decides.
    ok = {"status": "ok", "thresholds": judge_thresholds(values, {"fpa_max_error_deg": 0.5})}
    ok.update(values)
    figure = deciding_figure(ok, [])
    assert figure["metric"] == "fpa_max_error_deg" and not figure["failed"]
    assert figure["text"] == "0.4 ≤ 0.5"


def test_expected_failure_reasons_come_from_the_verdict():
    from cosim.nightly.judge import judge

    verdict = judge("s", "diverged", "lost control", {}, {}, expect="fail").to_dict()
    entry = {**verdict, "run_status": "diverged", "metrics": {}}
    assert night_reasons(entry) == ["run diverged: lost control"] == verdict["known_failures"]


def test_sparkline_draws_every_night_and_the_limit():
    svg = sparkline([(1, 0.2), (2, 0.3), (3, 0.25)], limit=0.5)
    assert svg.startswith("<svg") and svg.count(",") >= 3 and "<line" in svg and "<polyline" in svg
    assert "night 3: 0.25" in svg
    assert "no history" in sparkline([])


def test_markdown_escapes_pipes_and_folds_the_other_reasons():
    entries = [_entry("a|b", "fail", reasons=["x | y", "second"])]
    text = summary_markdown(_summary(entries))
    assert "x \\| y" in text and "<details><summary>a|b: 2 reasons</summary>" in text
    assert junit_xml(_summary(entries), "/tmp").count("<testcase") == 1
