"""A run's report.html: one self-contained page (figures embedded as base64 PNG), written
atomically.

Top to bottom: the answer (:mod:`cosim.report.run_answer`: verdict, the deciding figures with their
limits, the deciding reason, the other reasons folded), then, collapsed (``<details>``), the verdict
in full: every threshold and default limit (failures first), the windowed oscillation and
command-authority verdict per signal, the chatter verdict, the run and twin status; then the
figures (states and switching function, surface deflections, observer error, nonlinear vs linear,
oscillation evidence, chatter evidence), the linearization validity, the explanation of the gap when
``cosim explain`` has run (cosim/report/explain_report.py), every metric, and the provenance
(scenario hash, git revision, versions, design).
"""

from __future__ import annotations

import html
import json
import math

from cosim.infra.outputs import write_text_atomic
from cosim.infra.units import DEG_PER_RAD
from cosim.report.run_answer import ANSWER_STYLE, answer_html

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1150px; color: #222; }
h1 { margin-bottom: 0.1em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; }
td.num { text-align: right; font-family: monospace; }
.pass { color: #176f2c; font-weight: bold; } .fail { color: #b00020; font-weight: bold; }
.box { border: 2px solid; padding: 0.6em 1em; margin: 0.8em 0; border-radius: 4px; }
.box.ok { border-color: #176f2c; background: #eef8f0; } .box.bad { border-color: #b00020; background: #fdeeee; }
img { max-width: 100%; display: block; margin: 0.6em 0; }
.muted { color: #666; } pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
"""  # noqa: E501 (CSS rules, one per line as the page carries them)


def write_run_report(
    path, table, metrics, manifest, design=None, explain=None, explain_series=None
):
    """Write the run's report page.

    Parameters
    ----------
    path : path
        The HTML file; written through a temporary file and a rename.
    table : pandas.DataFrame
        The run's time series (radians; column names as in ``timeseries.parquet``).
    metrics : dict
        ``compute_metrics`` output (``metrics.json``).
    manifest : dict
        The run's ``manifest.json`` (scenario, hash, versions, design, surface limits, ...).
    design : dict, optional
        The design artifact flown (``design.json``), for the robustness section.
    explain : dict, optional
        The run's ``explain.json``: adds the "Explaining the gap" section (``id="explain"``).
    explain_series : pandas.DataFrame, optional
        The run's ``explain.parquet``, for that section's figures.
    """
    write_text_atomic(
        path, render_run_report(table, metrics, manifest, design, explain, explain_series)
    )


def render_run_report(table, metrics, manifest, design=None, explain=None, explain_series=None):
    """The report page as a string (parameters as :func:`write_run_report`)."""
    from cosim.report import figures, two_cores
    from cosim.report.validity_figures import robustness_section_html, validity_section_html

    manifest = manifest or {}
    scenario = manifest.get("scenario") or {}
    limits = manifest.get("surface_limits")
    name = scenario.get("name", "run")
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{_e(name)}: cosim run "
        "report</title>",
        f"<style>{_STYLE}{ANSWER_STYLE}</style></head><body>",
        f"<h1>{_e(name)}</h1>",
        f"<p class='muted'><b>Verifies:</b> {_e(scenario.get('verifies', ''))}</p>",
        answer_html(metrics, scenario),
        _collapsed_details(metrics, scenario),
    ]
    # The paper's law's sections (switching function, observer, design robustness) appear only for
    # a run that has them: another controller kind records neither sigma nor an estimate.
    has_sigma = any(c.startswith("ctrl.sigma") for c in table.columns)
    has_observer = "obs.error_norm" in table.columns
    ism = (manifest.get("controller") or {}).get("kind", "ism_uio") == "ism_uio"
    plots = (
        (
            "States and switching function" if has_sigma else "States and tracking error",
            "like the paper's Figures 2(a), 3(a)"
            if has_sigma
            else f"controller kind {(manifest.get('controller') or {}).get('kind', '?')}: no "
            "switching function",
            lambda: figures.states_figure(table),
        ),
        (
            "Control surface deflections",
            "like the paper's Figures 2(b), 3(b): command vs actual",
            lambda: figures.surfaces_figure(table, limits),
        ),
        ("Observer error", "like the paper's Figure 1", lambda: figures.observer_figure(table))
        if has_observer
        else None,
        (
            "Nonlinear airframe vs linear predictions",
            "lock-step: the paper's linear model driven by the airframe's surface positions and "
            "EPR; "
            "closed loop: the same controller and faults on the linear model; fault-free twin: "
            "the airframe "
            "without the faults",
            lambda: figures.linear_figure(table),
        ),
        (
            "Oscillation evidence",
            "the end of the run, airframe and fault-free twin, per signal the "
            "oscillation verdict measures",
            lambda: figures.oscillation_figure(table, metrics),
        ),
        (
            "Chatter evidence",
            "surface rate and the densest window of rate reversals",
            lambda: figures.chatter_figure(table, metrics.get("chatter")),
        ),
    )
    drawers = [
        _titled(title, caption, lambda make=make, title=title: _figure(make, title))
        for title, caption, make in filter(None, plots)
    ]
    drawers.append(
        lambda: _section(
            lambda: validity_section_html(table, limits=limits), "Linearization validity"
        )
    )
    parts += two_cores.draw_all(drawers)
    parts.append(_explain_slot(explain, explain_series))
    if design is not None and ism:
        parts.append(
            _section(
                lambda: robustness_section_html(design, scenario.get("faults") or []),
                "Design robustness",
            )
        )
    parts += [
        "<h2>All metrics</h2>",
        _metrics_table(metrics),
        "<h2>Provenance</h2>",
        _manifest_summary(manifest),
        "<details><summary>Scenario as parsed</summary><pre>",
        _e(json.dumps(scenario, indent=2, default=str)),
        "</pre></details>",
        "</body></html>",
    ]
    return "\n".join(parts)


#: The comments around the "Explaining the gap" slot (empty until ``cosim explain`` fills it), so
#: explaining a finished run replaces the slot instead of drawing every other figure again.
EXPLAIN_BEGIN, EXPLAIN_END = "<!-- cosim:explain:begin -->", "<!-- cosim:explain:end -->"


def _explain_slot(explain, explain_series):
    body = ""
    if explain is not None:
        from cosim.report.explain_report import explain_section

        body = _section(lambda: explain_section(explain, explain_series), "Explaining the gap")
    return f"{EXPLAIN_BEGIN}{body}{EXPLAIN_END}"


def with_explain_section(page, explain, explain_series=None):
    """A rendered report page (``page``, str) with its explain slot filled from ``explain``
    (``explain.json``'s content) and ``explain_series`` (``explain.parquet``); None when the page
    has
    no slot (written before it existed): then render the page again."""
    begin, end = page.find(EXPLAIN_BEGIN), page.find(EXPLAIN_END)
    if begin < 0 or end < begin or page.count(EXPLAIN_BEGIN) != 1:
        return None
    return page[:begin] + _explain_slot(explain, explain_series) + page[end + len(EXPLAIN_END) :]


def _e(value):
    return html.escape(str(value), quote=True)


def _fmt(value):
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "n/a" if not math.isfinite(value) else f"{value:.4g}"
    return str(value)


def _collapsed_details(metrics, scenario):
    """The verdict in full, each part one click away: every threshold (failures first), the
    oscillation and command-authority lines per signal (failures first), the chatter verdict and
    the run's own status box. A part that fails says so in its summary line."""
    judged = metrics.get("thresholds") or {}
    failing = sum(not j.get("pass") for j in judged.values())
    osc_failing = [n for n, j in judged.items() if not j.get("pass") and "_osc_" in n]
    authority_failing = [
        n for n, j in judged.items() if not j.get("pass") and "_cmd_beyond_travel_" in n
    ]
    chatter = metrics.get("chatter") or {}
    chatter_found = any(v.get("detected") or v.get("command_detected") for v in chatter.values())

    def part(anchor, head, bad, body, open_=False):
        cls = "fail" if bad else "pass"
        return (
            f"<details id='{anchor}' class='verdict-part'{' open' if open_ else ''}>"
            f"<summary><span class='{cls}'>{head}</span></summary>{body}</details>"
        )

    return (
        "<div class='verdict-parts'>"
        + part(
            "thresholds",
            f"Thresholds: {len(judged)} judged, {failing} failing",
            failing > 0,
            _thresholds_table(judged),
        )
        + part(
            "oscillation",
            "Oscillation and command authority per signal: "
            + (
                f"{len(osc_failing)} oscillation and {len(authority_failing)} authority limits "
                "failing"
                if osc_failing or authority_failing
                else "within limits"
            ),
            bool(osc_failing or authority_failing),
            _oscillation_box(metrics),
        )
        + part(
            "chatter",
            "Chatter: " + ("detected" if chatter_found else "none"),
            chatter_found,
            _chatter_box(chatter),
        )
        + part(
            "status",
            "Run status and expectation: "
            + ("as expected" if metrics.get("as_expected") else "NOT as expected"),
            not metrics.get("as_expected"),
            _verdict(metrics, scenario),
        )
        + "</div>"
    )


def _verdict(metrics, scenario):
    status = metrics.get("status", "?")
    passed = metrics.get("passed")
    expect = metrics.get("expect", scenario.get("expect", "pass"))
    as_expected = metrics.get("as_expected")
    lines = [
        f"run status: <b>{_e(status)}</b>"
        + (f" — {_e(metrics.get('reason'))}" if metrics.get("reason") else "")
        + (f" (at t = {_fmt(metrics.get('status_time_s'))} s)" if status != "ok" else ""),
        f"verdict (status, the scenario's thresholds, the default limits, the fault-free twin): "
        f"<span class='{'pass' if passed else 'fail'}'>{'PASSED' if passed else 'FAILED'}</span>",
        f"expected: <b>{_e(expect)}</b>"
        + (
            f" — {_e(scenario.get('expect_reason'))}"
            if expect == "fail" and scenario.get("expect_reason")
            else ""
        ),
        "outcome as expected: <span "
        f"class='{'pass' if as_expected else 'fail'}'>{_fmt(as_expected)}</span>",
    ]
    twins = metrics.get("twins") or {}
    for twin, st in twins.items():
        if isinstance(st, dict) and st.get("status") != "ok":
            lines.append(
                f"<span class='fail'>{_e(twin)} flight: {_e(st.get('status'))}</span> "
                f"{_e(st.get('reason', ''))}"
            )
    reasons = metrics.get("failure_reasons") or []
    if reasons:
        lines.append(
            "failed because:<ul>" + "".join(f"<li>{_e(r)}</li>" for r in reasons) + "</ul>"
        )
    lines += [
        f"<span class='fail'>warning:</span> {_e(text)}" for text in metrics.get("warnings", [])
    ]
    ok = bool(as_expected)
    return f"<div class='box {'ok' if ok else 'bad'}'>" + "<br>".join(lines) + "</div>"


def _oscillation_box(metrics):
    """The windowed oscillation verdict: per signal, what was found at the end of the run (or not),
    bad when any oscillation or command-authority limit failed, so the box can never say "no
    oscillation" while the run fails for one."""
    summary = metrics.get("oscillation") or {}
    if not summary:
        return "<div class='box bad'>Oscillation: not measured.</div>"
    judged = metrics.get("thresholds") or {}
    failing = [
        n
        for n, j in judged.items()
        if not j.get("pass") and ("_osc_" in n or "_cmd_beyond_travel_" in n)
    ]
    lines, bad_lines = [], []
    for sig, text in summary.items():
        bad = any(n.startswith(sig + "_osc_") for n in failing)
        cls = "fail" if bad else ("pass" if text == "no sustained oscillation" else "")
        (bad_lines if bad else lines).append(f"{_e(sig)}: <span class='{cls}'>{_e(text)}</span>")
    for prefix in ("", "nominal_"):
        for surface in ("elevator", "stabilizer"):
            frac = metrics.get(f"{prefix}{surface}_cmd_beyond_travel_fraction")
            big = metrics.get(f"{prefix}{surface}_cmd_beyond_travel_max_deg")
            bad = f"{prefix}{surface}_cmd_beyond_travel_fraction" in failing
            shown = (
                "n/a"
                if frac is None
                else f"{100 * frac:.1f} % of the flight, by up to {_fmt(big)} deg"
            )
            (bad_lines if bad else lines).append(
                f"{_e(prefix)}{_e(surface)} command beyond travel: "
                f"<span class='{'fail' if bad else 'pass'}'>{_e(shown)}</span>"
            )
    lines = bad_lines + lines  # failures first
    osc_failed = any("_osc_" in n for n in failing)
    authority_failed = any("_cmd_beyond_travel_" in n for n in failing)
    if osc_failed:
        head = "<b>Sustained oscillation beyond its limit: the run fails for it.</b>"
    elif any(text != "no sustained oscillation" for text in summary.values()):
        head = "<b>A sustained oscillation within its limits.</b>"
    else:
        head = "<b>No sustained oscillation at the end of the run.</b>"
    if authority_failed:
        head += " <b>Commands beyond surface travel: the run fails for it.</b>"
    note = (
        "<br><span class='muted'>Measured on detrended windows at the end of the run (the last 20 "
        "s, "
        "40 s, ... and the whole run): four cycles of consistent period and swing, at any "
        "frequency the "
        "window holds four cycles of, up to the controller's Nyquist rate; nominal_* is the "
        "fault-free "
        "twin. Limits in the thresholds table (source default or scenario).</span>"
    )
    bad = osc_failed or authority_failed
    return (
        f"<div class='box {'bad' if bad else 'ok'}'>{head}<br>"
        + "<br>".join(lines)
        + note
        + "</div>"
    )


def _chatter_box(chatter):
    if not chatter:
        return (
            "<div class='box bad'>Chatter: not measured (no surface positions in the table).</div>"
        )

    def word(flag, text):
        return (
            f"<span class='fail'>{text.upper()}</span>"
            if flag
            else f"<span class='pass'>no {text}</span>"
        )

    lines, any_chatter = [], False
    for surface, v in chatter.items():
        detected, cmd_detected = bool(v.get("detected")), bool(v.get("command_detected"))
        any_chatter |= detected or cmd_detected
        lines.append(
            f"{_e(surface)}: {word(detected, 'chatter')} — {_fmt(v.get('peak_reversals_per_s'))} "
            "rate reversals "
            f"per second in the worst {_fmt(v.get('window_s'))} s window (limit "
            f"{_fmt(v.get('peak_limit_per_s'))}; "
            f"rates beyond ±{_fmt(v.get('rate_threshold_deg_s'))} deg/s); its command: "
            f"{word(cmd_detected, 'chatter')} (peak "
            f"{_fmt(v.get('command_peak_reversals_per_s'))}/s)"
        )
    head = "<b>Chatter detected.</b>" if any_chatter else "<b>No chatter.</b>"
    note = (
        "<br><span class='muted'>Counted: sign reversals of the rate of the surface (and of its "
        "command) "
        "beyond the stated threshold; a sustained f Hz oscillation scores 2f. Slower "
        "oscillations: the "
        "oscillation verdict above.</span>"
    )
    return (
        f"<div class='box {'bad' if any_chatter else 'ok'}'>{head}<br>"
        + "<br>".join(lines)
        + note
        + "</div>"
    )


def _thresholds_table(thresholds):
    if not thresholds:
        return "<p class='muted'>The scenario sets no thresholds.</p>"
    rows = [
        "<table><tr><th>metric</th><th>value</th><th>limit "
        "(≤)</th><th>source</th><th>result</th></tr>"
    ]
    # Failures first; in each group the scenario's own limits, then the defaults
    # (scenarios/README.md).
    order = sorted(
        thresholds.items(),
        key=lambda kv: (bool(kv[1].get("pass")), kv[1].get("source") == "default"),
    )
    for name, j in order:
        ok = j.get("pass")
        rows.append(
            f"<tr><td>{_e(name)}</td><td class='num'>{_fmt(j.get('value'))}</td>"
            f"<td class='num'>{_fmt(j.get('limit'))}</td><td>{_e(j.get('source', 'scenario'))}</td>"
            f"<td class='{'pass' if ok else 'fail'}'>{'pass' if ok else 'FAIL'}</td></tr>"
        )
    rows.append("</table>")
    return "\n".join(rows)


def _metrics_table(metrics):
    rows = ["<table><tr><th>metric</th><th>value</th></tr>"]
    for name, value in metrics.items():
        if isinstance(value, (dict, list)):
            continue
        rows.append(f"<tr><td>{_e(name)}</td><td class='num'>{_e(_fmt(value))}</td></tr>")
    rows.append("</table>")
    return "\n".join(rows)


def _titled(title, caption, draw):
    return lambda: f"<h2>{_e(title)}</h2><p class='muted'>{_e(caption)}</p>\n{draw()}"


def _figure(make, title):
    from cosim.report.figures import img_tag, png_bytes

    try:
        png = png_bytes(make(), fixed=True)  # the run's figures: fixed layouts (figures.py)
    except Exception as exc:  # a figure must not cost the run its folder; say what went wrong
        return (
            f"<p class='fail'>figure '{_e(title)}' could not be drawn: {_e(type(exc).__name__)}: "
            f"{_e(exc)}</p>"
        )
    return img_tag(png, title)


def _section(make, title):
    try:
        return make()
    except Exception as exc:  # as for figures: the page says what could not be shown
        return (
            f"<p class='fail'>section '{_e(title)}' could not be drawn: {_e(type(exc).__name__)}: "
            f"{_e(exc)}</p>"
        )


def _kv_table(items):
    rows = ["<table>"]
    for key, value in items:
        rows.append(f"<tr><th>{_e(key)}</th><td>{_e(_fmt(value))}</td></tr>")
    rows.append("</table>")
    return "\n".join(rows)


def _manifest_summary(manifest):
    design = manifest.get("design") or {}
    controller = manifest.get("controller") or {}
    timing = manifest.get("timing") or {}
    seeds = manifest.get("seeds") or {}
    items = [
        ("scenario hash", manifest.get("scenario_hash")),
        ("scenario file", (manifest.get("scenario") or {}).get("source")),
        ("git revision", manifest.get("git_revision")),
        ("design", design.get("source")),
        ("design hash", design.get("hash")),
        ("gains", design.get("gains")),
        ("controller", ", ".join(f"{k} = {_fmt(v)}" for k, v in controller.items())),
        ("timing", ", ".join(f"{k} = {v}" for k, v in timing.items())),
        ("seeds", ", ".join(f"{k} = {v}" for k, v in seeds.items())),
    ]
    profile = (manifest.get("scenario") or {}).get("profile")
    if profile:  # shown only when the scenario flies one (older manifests have none)
        items.insert(
            2,
            (
                "profile",
                f"{profile.get('name')} ({profile.get('path')}, sha256 {profile.get('sha256')})",
            ),
        )
    parts = [_kv_table(items)]
    trim = manifest.get("trim")
    if trim:
        parts.append(
            "<h3>Trim point</h3>"
            + _kv_table((k, v * DEG_PER_RAD if k.endswith("_rad") else v) for k, v in trim.items())
        )
        parts[-1] = parts[-1].replace("_rad</th>", "_rad (shown in deg)</th>")
    limits = manifest.get("surface_limits")
    if limits:
        rows = [
            "<h3>Surface limits</h3><table><tr><th>surface</th><th>min (deg)</th><th>max (deg)</th>"
            "<th>rate limit (deg/s)</th><th>lag (s)</th></tr>"
        ]
        for surface, lim in limits.items():
            rows.append(
                f"<tr><td>{_e(surface)}</td>"
                + "".join(
                    f"<td class='num'>{_fmt(None if lim.get(k) is None else lim.get(k) * s)}</td>"
                    for k, s in (
                        ("min_rad", DEG_PER_RAD),
                        ("max_rad", DEG_PER_RAD),
                        ("rate_limit_rad_s", DEG_PER_RAD),
                        ("lag_s", 1.0),
                    )
                )
                + "</tr>"
            )
        rows.append("</table>")
        parts.append("\n".join(rows))
    packages = manifest.get("packages")
    if packages:
        parts.append("<h3>Versions</h3>" + _kv_table(sorted(packages.items())))
    airframe = manifest.get("airframe_info")
    if airframe:
        parts.append(
            "<details><summary>Airframe</summary><pre>"
            + _e(json.dumps(airframe, indent=2, default=str))
            + "</pre></details>"
        )
    return "\n".join(parts)
