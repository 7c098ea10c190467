"""A night as a JUnit XML test report, the format Jenkins, GitLab and GitHub render natively.

Layout (valid against the Jenkins xunit plugin's ``junit-10.xsd``, the de facto schema of Ant's
JUnit XML; a copy is in ``tests/data/junit-10.xsd``):

- ``<testsuites>``: the night (its wall time, counts);
- one ``<testsuite>`` named after the scenario folder, with ``<properties>``: the night's id, state,
  git revision, exit status, the index and summary paths, and per scenario ``<scenario>.verdict``,
  ``<scenario>.report``, the deciding figure and the headline metrics;
- one ``<testcase>`` per scenario (``classname`` the scenario folder, ``name`` the scenario,
  ``time`` the run's wall time in s):

  - ``fail`` or ``regressed``: a ``<failure>`` (``type`` the verdict, ``message`` the first reason,
    text every reason, one a line);
  - ``xfail`` (an expected failure that failed): ``<skipped type="xfail">`` with the known limit's
    first reason as message. JUnit has no "expected failure"; pytest's own JUnit writer reports an
    xfail as ``skipped`` the same way, and CI servers show skipped cases apart from passes and
    failures, neither green nor red, which is what a known limit is;
  - ``pass``, ``improved`` and ``fixed?``: no child result element (they pass the night); the
    verdict is in ``<system-out>`` and the properties, so a ``fixed?`` is still read as such.

  Every case's ``<system-out>`` holds its verdict, deciding reason and figures and its report path,
  since the schema allows ``<properties>`` on a suite only and CI servers show a case's output.

Paths in the file are relative to the folder the file is written in (so they resolve when the CI
server keeps the night folder as an artifact beside it).
"""

import os
import re
import xml.etree.ElementTree as ET
from datetime import datetime
from pathlib import Path

from cosim.infra.outputs import write_text_atomic
from cosim.report.deciding import (
    BOTH_LOST,
    both_lost,
    deciding_figure,
    fmt,
    headline_figures,
    night_reasons,
)

#: Verdicts reported as a <failure>.
FAILED = ("fail", "regressed")

#: Metrics given as properties for each scenario (beside the deciding figure).
PROPERTY_METRICS = (
    "fpa_max_error_deg",
    "fpa_max_dev_from_nominal_deg",
    "lin_vs_nonlin_fpa_rms_deg",
    "duration_flown_s",
)


#: Characters XML 1.0 cannot hold (control characters but tab and newlines): dropped from the text.
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _x(text):
    """``text`` as a string XML can hold."""
    return _NOT_XML.sub("", "" if text is None else str(text))


def _seconds(start, end):
    try:
        return max(
            0.0, (datetime.fromisoformat(end) - datetime.fromisoformat(start)).total_seconds()
        )
    except (TypeError, ValueError):
        return None


def _path(out_dir, relative, base):
    """A night-relative path as seen from ``base`` (the JUnit file's folder)."""
    if relative is None:
        return ""
    return os.path.relpath(Path(out_dir).resolve() / relative, Path(base).resolve())


def _suite_name(summary):
    folder = (summary.get("night") or {}).get("scenario_dir")
    return Path(folder).name if folder else "scenarios"


def junit_xml(summary, out_dir, base=None):
    """The night's JUnit XML as a string.

    Parameters
    ----------
    summary : dict
        The night's summary (``summary.json``'s content).
    out_dir : path
        The night folder (the summary's paths are relative to it).
    base : path, optional
        Folder the file is written in, for its relative paths (default: ``out_dir``).
    """
    base = out_dir if base is None else base
    night = summary["night"]
    scenarios = summary["scenarios"]
    suite_name = _suite_name(summary)
    wall = _seconds(night.get("started_at"), night.get("finished_at"))
    failures = sum(s["status"] in FAILED for s in scenarios)
    skipped = sum(s["status"] == "xfail" for s in scenarios)
    root = ET.Element(
        "testsuites",
        name=f"cosim nightly {suite_name}",
        tests=str(len(scenarios)),
        failures=str(failures),
        errors="0",
        time=_time(wall),
    )
    suite = ET.SubElement(
        root,
        "testsuite",
        name=_x(suite_name),
        tests=str(len(scenarios)),
        failures=str(failures),
        errors="0",
        skipped=str(skipped),
        time=_time(wall),
        timestamp=str(night.get("started_at") or ""),
        hostname=str(night.get("host") or ""),
    )
    props = ET.SubElement(suite, "properties")
    night_props = [
        ("night.id", night.get("id")),
        ("night.state", night.get("state")),
        ("night.git_revision", night.get("git_revision")),
        ("night.exit_status", summary.get("exit_status")),
        ("night.index", _path(out_dir, "index.html", base)),
        ("night.summary", _path(out_dir, "summary.json", base)),
        ("night.baseline", night.get("baseline")),
    ]
    for name, value in night_props:
        ET.SubElement(props, "property", name=name, value=_x(value))
    for s in scenarios:
        for name, value in _scenario_properties(s, out_dir, base):
            ET.SubElement(props, "property", name=_x(f"{s['name']}.{name}"), value=_x(value))
    for s in scenarios:
        _testcase(suite, s, suite_name, out_dir, base)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _time(seconds):
    return f"{seconds:.3f}" if seconds is not None else "0"


def _scenario_properties(s, out_dir, base):
    metrics = s.get("metrics") or {}
    reasons = night_reasons(s)
    out = [
        ("verdict", s["status"]),
        ("run_status", str(s.get("run_status"))),
        ("report", _path(out_dir, s.get("report"), base)),
    ]
    figure = deciding_figure(metrics, reasons, s.get("run_status"))
    if figure is not None:
        out += [
            ("deciding.metric", figure["metric"]),
            ("deciding.value", fmt(figure["value"], 6)),
            ("deciding.limit", fmt(figure["limit"], 6)),
        ]
    lost = both_lost(metrics, s.get("run_status"))
    for metric in PROPERTY_METRICS:
        if lost and metric == "fpa_max_dev_from_nominal_deg":
            out.append((metric, BOTH_LOST))
        else:
            out.append((metric, fmt(metrics.get(metric), 6)))
    return out


def _testcase(suite, s, classname, out_dir, base):
    wall = s.get("wall_time_s")
    case = ET.SubElement(
        suite,
        "testcase",
        classname=_x(classname),
        name=_x(s["name"]),
        time=_time(wall if isinstance(wall, (int, float)) else None),
    )
    reasons = night_reasons(s)
    if s["status"] in FAILED:
        failure = ET.SubElement(
            case, "failure", type=s["status"], message=_x(reasons[0] if reasons else s["status"])
        )
        failure.text = _x("\n".join(reasons))
    elif s["status"] == "xfail":
        skipped = ET.SubElement(
            case,
            "skipped",
            type="xfail",
            message=_x("expected failure (known limit): " + (reasons[0] if reasons else "failed")),
        )
        skipped.text = _x(
            "\n".join(
                (
                    [f"expected to fail because: {s['expect_reason']}"]
                    if s.get("expect_reason")
                    else []
                )
                + reasons
            )
        )
    out = ET.SubElement(case, "system-out")
    out.text = _x("\n".join(_case_lines(s, reasons, out_dir, base)))


def _case_lines(s, reasons, out_dir, base):
    metrics = s.get("metrics") or {}
    lines = [f"verdict: {s['status']} (run {s.get('run_status')})"]
    if reasons:
        lines.append(f"deciding reason: {reasons[0]}")
    figure = deciding_figure(metrics, reasons, s.get("run_status"))
    if figure is not None:
        lines.append(f"deciding figure: {figure['label']} {figure['text']}")
    lines += [
        f"{f['label']} [{f['unit']}]: {f['text']}"
        for f in headline_figures(metrics, s.get("run_status"))
    ]
    lines += [f"note: {n}" for n in s.get("notes") or []]
    lines.append(f"report: {_path(out_dir, s.get('report'), base) or 'none'}")
    return lines


def write_junit(path, summary, out_dir):
    """Write the night's JUnit XML to ``path`` atomically (paths relative to its folder)."""
    path = Path(path)
    write_text_atomic(path, junit_xml(summary, out_dir, base=path.parent))


def read_verdicts(path):
    """A JUnit file of :func:`write_junit` read back: scenario name -> verdict.

    The verdict is the ``<scenario>.verdict`` property; the case's result element must agree with
    it (a failure for fail/regressed, skipped for xfail, none otherwise), else ValueError.
    """
    root = ET.parse(path).getroot()
    out = {}
    for suite in root.iter("testsuite"):
        props = {p.get("name"): p.get("value") for p in suite.iter("property")}
        for case in suite.iter("testcase"):
            name = case.get("name")
            verdict = props.get(f"{name}.verdict")
            result = (
                "failure"
                if case.find("failure") is not None
                else "skipped"
                if case.find("skipped") is not None
                else None
            )
            expected = "failure" if verdict in FAILED else "skipped" if verdict == "xfail" else None
            if verdict is None or result != expected:
                raise ValueError(
                    f"{path}: case {name!r} reports {result!r} for verdict {verdict!r}"
                )
            out[name] = verdict
    return out
