"""The answer a run report opens with: did it pass, by how much, where does it go wrong.

One box, first on the page: the verdict (passed or failed, and whether that was expected), one line
of run and twin status, the deciding reason (the first of the run's ``failure_reasons``), a small
table of the deciding figures against their limits (the deciding figure of
:mod:`cosim.report.deciding`, then the headline FPA figures; "n/a: both flights lost" for the
deviation between two lost flights), and every other reason folded in a ``<details>``.
"""

import html

from cosim.report.deciding import (
    BOTH_LOST,
    deciding_figure,
    fmt,
    headline_figures,
    run_lost,
    short_reason,
    twin_lost,
)

ANSWER_STYLE = """
#answer { border: 3px solid; padding: 0.5em 1em; margin: 0.6em 0 1em 0; border-radius: 5px; }
#answer.ok { border-color: #176f2c; background: #eef8f0; }
#answer.bad { border-color: #b00020; background: #fdeeee; }
#answer.known { border-color: #777; background: #f2f2f2; }
#answer .word { font-size: 1.6em; font-weight: bold; margin: 0.1em 0; }
#answer .word.pass { color: #176f2c; } #answer .word.fail { color: #b00020; }
#answer .deciding-reason { font-size: 1.1em; margin: 0.3em 0; }
#answer table.deciding { background: #fff; margin: 0.4em 0; }
#answer table.deciding td.failed { color: #b00020; font-weight: bold; }
.verdict-parts details { margin: 0.25em 0; } .verdict-parts summary { cursor: pointer; }
"""


def _e(value):
    return html.escape("" if value is None else str(value), quote=True)


def _status_line(metrics, scenario):
    parts = []
    status = metrics.get("status", "?")
    at = metrics.get("status_time_s")
    duration = scenario.get("duration_s")
    if run_lost(metrics):
        parts.append(
            f"run <b>{_e(status)}</b> at t = {fmt(at, 4)} s"
            + (f" of {fmt(duration, 4)} s" if duration else "")
        )
    else:
        parts.append(
            f"run <b>{_e(status)}</b>" + (f", {fmt(duration, 4)} s flown" if duration else "")
        )
    twin = (metrics.get("twins") or {}).get("nominal")
    if isinstance(twin, dict):
        if twin_lost(metrics):
            parts.append(
                f"fault-free twin <b>{_e(twin.get('status'))}</b> at t = "
                f"{fmt(twin.get('time_s'), 4)} s"
            )
        else:
            parts.append("fault-free twin flew to the end")
    expect = metrics.get("expect", scenario.get("expect", "pass"))
    parts.append(f"expected to {_e(expect)}")
    return " · ".join(parts)


def _figures_table(metrics, reasons, duration_s=None):
    figure = deciding_figure(metrics, reasons)
    rows = []
    if figure is not None:
        limit = "—" if figure["limit"] is None else fmt(figure["limit"])
        if figure["metric"] == "status_time_s" and duration_s:
            limit = f"flies to {fmt(duration_s)} s"
        value = figure["text"] if figure["metric"] == "status_time_s" else fmt(figure["value"])
        role = "deciding" if figure["failed"] else "closest to its limit"
        rows.append(
            (f"{figure['label']} ({role})", value, limit, figure["failed"], figure["metric"])
        )
    for f in headline_figures(metrics):
        if figure is not None and f["metric"] == figure["metric"]:
            continue
        limit = "—" if f["limit"] is None else fmt(f["limit"])
        # n/a: both flights lost, nothing to compare; "" when the figure has no limit to meet
        bad = None if f["text"] == BOTH_LOST else "" if f["limit"] is None else f["failed"]
        rows.append((f"{f['label']} [{f['unit']}]", f["text"], limit, bad, f["metric"]))
    body = "".join(
        f"<tr><td title='{_e(metric)}'>{_e(label)}</td><td class='num{' failed' if bad else ''}'>"
        f"{_e(value)}</td><td class='num'>{_e(limit)}</td>"
        f"<td class='{'failed' if bad else ''}'>"
        f"{'FAIL' if bad else 'n/a' if bad is None else '' if bad == '' else 'ok'}</td></tr>"
        for label, value, limit, bad, metric in rows
    )
    return (
        "<table class='deciding' id='deciding-figures'><tr><th>deciding figures</th><th>value</th>"
        f"<th>limit (≤)</th><th></th></tr>{body}</table>"
    )


def answer_html(metrics, scenario):
    """The answer box (``id="answer"``) for a run's metrics (``metrics.json``) and its scenario as
    parsed (the manifest's ``scenario``)."""
    metrics = metrics or {}
    scenario = scenario or {}
    passed = bool(metrics.get("passed"))
    as_expected = bool(metrics.get("as_expected"))
    reasons = list(metrics.get("failure_reasons") or [])
    if passed:
        word, cls = ("PASSED", "ok") if as_expected else ("PASSED — but expected to fail", "bad")
    else:
        word, cls = (
            ("FAILED — as expected (known limit)", "known")
            if as_expected
            else (
                "FAILED",
                "bad",
            )
        )
    parts = [
        f"<div id='answer' class='{cls}'>",
        f"<div class='word {'pass' if passed else 'fail'}' id='verdict'>{_e(word)}</div>",
        f"<div class='muted'>{_status_line(metrics, scenario)}</div>",
    ]
    if reasons:
        parts.append(
            f"<div class='deciding-reason' id='deciding-reason' title='{_e(reasons[0])}'>"
            f"<b>Deciding reason:</b> {_e(short_reason(reasons))}</div>"
        )
    parts.append(_figures_table(metrics, reasons, scenario.get("duration_s")))
    expect_reason = scenario.get("expect_reason")
    if metrics.get("expect", scenario.get("expect")) == "fail" and expect_reason:
        parts.append(
            f"<details><summary>Why it is expected to fail</summary><p>{_e(expect_reason)}</p>"
            "</details>"
        )
    if len(reasons) > 1:
        parts.append(
            f"<details><summary>All {len(reasons)} reasons it failed</summary><ol>"
            + "".join(f"<li>{_e(r)}</li>" for r in reasons)
            + "</ol></details>"
        )
    warnings = metrics.get("warnings") or []
    if warnings:
        parts.append(
            "<details><summary>"
            f"{len(warnings)} warning{'s' if len(warnings) > 1 else ''}</summary><ul>"
            + "".join(f"<li>{_e(w)}</li>" for w in warnings)
            + "</ul></details>"
        )
    parts.append("</div>")
    return "".join(parts)
