"""The "Explaining the gap" section of a run's report: which effect carries the gap between the
linear prediction and the nonlinear flight (``cosim explain``'s ``explain.json`` and
``explain.parquet``).

The section reads, top to bottom: one paragraph naming the dominant effect and its share in each
view (closed loop, lock-step) and the re-initialized prediction's gap beside the open-loop one; per
view, the ladder table (one row per effect, in ladder order, every gap and the share), the
one-at-a-time table and the rungs that did not finish; the figures (FPA of every rung, per view; the
airframe against the open-loop and the re-initialized linear predictions). Figures are matplotlib
PNGs embedded as base64 like the rest of the report. A value that is null or NaN is shown as "n/a";
a rung that diverged is data, shown with its reason.
"""

from __future__ import annotations

import html
import math
import numbers

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cosim.infra.units import DEG_PER_RAD  # noqa: E402
from cosim.report.figures import img_tag, png_bytes  # noqa: E402

__all__ = ["explain_section", "rungs_figure", "reinitialized_figure", "LADDER", "GAP_COLUMNS"]

#: The rungs in ladder order, design model to full airframe; each rung after the first is named by
#: the effect it adds (issue 14's ladder).
LADDER = (
    "design_model",
    "actuator_dynamics",
    "actuator_limits",
    "rigid_body",
    "atmosphere",
    "aero_nonlinearity",
    "fault_model",
)

#: The gap columns of an effect, its total and its one-at-a-time row: key -> column heading.
GAP_COLUMNS = {
    "fpa_max_gap_deg": "FPA max (deg)",
    "fpa_rms_gap_deg": "FPA RMS (deg)",
    "alpha_max_gap_deg": "α max (deg)",
    "alpha_rms_gap_deg": "α RMS (deg)",
    "vtas_max_gap_mps": "V_tas max (m/s)",
    "vtas_rms_gap_mps": "V_tas RMS (m/s)",
    "elevator_max_gap_deg": "elevator max (deg)",
    "elevator_rms_gap_deg": "elevator RMS (deg)",
    "stabilizer_max_gap_deg": "stabilizer max (deg)",
    "stabilizer_rms_gap_deg": "stabilizer RMS (deg)",
}

#: Words for a share basis in the reading paragraph.
_BASIS_WORDS = {"fpa_rms_gap_deg": "the FPA RMS gap", "fpa_max_gap_deg": "the FPA max gap"}

_VIEWS = {
    "closed_loop": (
        "Closed loop",
        "each rung flown by the run's controller with the same reference, faults "
        "and noise seeds (the gap the closed-loop linear twin shows)",
    ),
    "lock_step": (
        "Lock-step",
        "each rung driven open loop by the airframe's recorded surface positions and "
        "EPR (the gap the lock-step linear prediction shows); the actuator effects do not apply",
    ),
}

_DOMINANT_STYLE = "background:#fff3c4;font-weight:bold"
_FAIL_STYLE = "color:#b00020;font-weight:bold"
_DPI = 80


def explain_section(explain, series=None):
    """The report's "Explaining the gap" section.

    Parameters
    ----------
    explain : dict
        ``explain.json`` as read (schema 1): ``closed_loop``, ``lock_step`` (``rungs``, ``effects``,
        ``dominant``, ``total``, ``one_at_a_time``, ``one_at_a_time_dominant``, lock-step also
        ``not_applicable``), ``reinitialized``, ``share_basis``, ``timing``. Any value may be null
        or NaN.
    series : pandas.DataFrame, optional
        ``explain.parquet``: one row per controller tick, ``time_s`` (s) and
        ``<view>.<rung>.<signal>`` columns (rad, m/s, absolute), ``reinitialized.<signal>``. Without
        it (or without a figure's columns) the figures are left out with a note saying so.

    Returns
    -------
    str
        HTML: ``<section id="explain"><h2>Explaining the gap</h2>...</section>``.
    """
    explain = explain or {}
    basis = explain.get("share_basis") or "fpa_rms_gap_deg"
    parts = [
        '<section id="explain"><h2>Explaining the gap</h2>',
        f"<p>{_reading(explain, basis)}</p>",
        "<p class='muted'>The ladder steps from the design model (the paper's linear model, no "
        "actuator "
        "dynamics or limits) to the full airframe (the run's own flight), each rung adding one "
        "effect; an "
        "effect's gap is its rung against the rung before, over the span both flights cover, and "
        "its share "
        f"is its part of {_e(_BASIS_WORDS.get(basis, basis))}. Gaps are max and RMS of |a − "
        "b|.</p>",
    ]
    for view, (title, caption) in _VIEWS.items():
        data = explain.get(view)
        parts.append(f"<h3>{_e(title)}</h3><p class='muted'>{_e(caption)}.</p>")
        if not isinstance(data, dict):
            parts.append("<p class='muted'>Not in explain.json.</p>")
            continue
        parts.append(_rungs_html(data.get("rungs") or []))
        parts.append(_effects_table(data, view))
        parts.append(
            "<p class='muted'>One at a time: the full airframe against the full airframe without "
            "that effect, a view that does not depend on the ladder's order.</p>"
        )
        parts.append(_one_at_a_time_table(data))
        parts.append(
            _figure_html(
                lambda view=view, data=data: rungs_figure(series, view, data.get("rungs")),
                f"FPA of every {title.lower()} rung",
                series,
            )
        )
    parts.append("<h3>Open-loop and re-initialized linear predictions</h3>")
    parts.append(_reinitialized_table(explain.get("reinitialized")))
    reinit = explain.get("reinitialized") or {}
    airframe = _last_rung((explain.get("lock_step") or {}).get("rungs"))
    parts.append(
        _figure_html(
            lambda: reinitialized_figure(series, reinit.get("horizon_s"), airframe),
            "airframe against the open-loop and re-initialized linear predictions",
            series,
        )
    )
    parts.append(_timing_html(explain.get("timing")))
    parts.append("</section>")
    return "\n".join(parts)


def rungs_figure(series, view, rungs=None):
    """FPA (deg) against time of every rung of one view, or None when the series lacks them.

    Parameters
    ----------
    series : pandas.DataFrame or None
        ``explain.parquet`` (``time_s`` in s, ``<view>.<rung>.fpa_rad`` in rad).
    view : str
        ``"closed_loop"`` or ``"lock_step"``.
    rungs : list of dict, optional
        The view's rungs from ``explain.json`` (their order and status); default: the ladder's rungs
        the series has.

    Returns
    -------
    matplotlib.figure.Figure or None
    """
    if series is None or "time_s" not in series.columns:
        return None
    names = [r.get("name") for r in rungs] if rungs else list(LADDER)
    status = {r.get("name"): r.get("status", "ok") for r in (rungs or [])}
    present = [n for n in names if _finite_column(series, f"{view}.{n}.fpa_rad") is not None]
    if not present:
        return None
    t = np.asarray(series["time_s"], dtype=float)
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    for name in present:
        fpa = _finite_column(series, f"{view}.{name}.fpa_rad") * DEG_PER_RAD
        airframe = name == names[-1]
        label = name + ("" if status.get(name, "ok") == "ok" else f" ({status[name]})")
        (line,) = ax.plot(
            t,
            fpa,
            lw=1.6 if airframe else 1.0,
            label=label,
            color="k" if airframe else _colour(name),
        )
        ok = np.isfinite(fpa)
        if status.get(name, "ok") != "ok" and ok.any():  # where a rung that did not finish stopped
            last = np.nonzero(ok)[0][-1]
            ax.plot(t[last], fpa[last], "x", color=line.get_color(), ms=8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("FPA (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best", ncol=2)
    ax.set_title(
        f"{_VIEWS.get(view, (view,))[0]}: FPA of every rung (black: full airframe; x: a rung "
        "stopped)",
        fontsize=9,
    )
    return fig


def reinitialized_figure(series, horizon_s, airframe_rung="fault_model"):
    """The airframe's FPA, the open-loop lock-step linear prediction and the re-initialized one
    (deg), against time, or None when the series lacks any of them.

    Parameters
    ----------
    series : pandas.DataFrame or None
        ``explain.parquet``: ``time_s`` (s), ``lock_step.<airframe_rung>.fpa_rad``,
        ``lock_step.design_model.fpa_rad``, ``reinitialized.fpa_rad`` (rad).
    horizon_s : float or None
        H, the re-initialization period (s): stated in the title, restarts drawn as dotted lines.
    airframe_rung : str
        The lock-step rung that is the full airframe (the ladder's last).

    Returns
    -------
    matplotlib.figure.Figure or None
    """
    if series is None or "time_s" not in series.columns:
        return None
    curves = (
        (f"lock_step.{airframe_rung}.fpa_rad", "airframe (JSBSim)", "k", 1.4),
        ("lock_step.design_model.fpa_rad", "linear, open loop (lock-step)", "C1", 1.1),
        ("reinitialized.fpa_rad", "linear, re-initialized every H", "C2", 1.1),
    )
    columns = [(_finite_column(series, c), label, colour, lw) for c, label, colour, lw in curves]
    if any(c is None for c, *_ in columns):
        return None
    t = np.asarray(series["time_s"], dtype=float)
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    h = _number(horizon_s)
    if h is not None and h > 0 and len(t):
        for restart in np.arange(t[0] + h, t[-1], h):
            ax.axvline(restart, color="C4", alpha=0.6, lw=0.9, ls=":")
    for values, label, colour, lw in columns:
        ax.plot(t, values * DEG_PER_RAD, color=colour, lw=lw, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("FPA (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(
        f"Airframe vs linear predictions: open loop and re-initialized every H = {_fmt(h)} s "
        "(dotted: restarts)",
        fontsize=9,
    )
    return fig


def _reading(explain, basis):
    """The one-paragraph reading: dominant effect and share per view, re-initialized vs open
    loop."""
    words = _BASIS_WORDS.get(basis, basis)
    sentences = []
    for view, (title, _) in _VIEWS.items():
        data = explain.get(view)
        if not isinstance(data, dict):
            sentences.append(f"{title}: not explained.")
            continue
        dominant = data.get("dominant")
        total = data.get("total") or {}
        gap = (
            f"design model against full airframe: FPA {_fmt(total.get('fpa_rms_gap_deg'))} deg "
            "RMS, "
            f"{_fmt(total.get('fpa_max_gap_deg'))} deg max"
        )
        if dominant:
            share = _effect(data.get("effects"), dominant).get("share")
            text = (
                f"{title}: the dominant effect is <b>{_e(dominant)}</b>, {_pct(share)} of "
                f"{_e(words)} ({gap})."
            )
        else:
            text = f"{title}: no dominant effect (the shares are not defined; {gap})."
        alone = data.get("one_at_a_time_dominant")
        if alone:
            share = _effect(data.get("one_at_a_time"), alone).get("share")
            text += f" Removed one at a time, <b>{_e(alone)}</b> changes it most ({_pct(share)})."
        bad = [r for r in data.get("rungs") or [] if r.get("status", "ok") != "ok"]
        if bad:
            text += (
                f" <span style='{_FAIL_STYLE}'>{len(bad)} rung(s) did not finish:</span> "
                + "; ".join(f"{_e(r.get('name'))} ({_e(r.get('status'))})" for r in bad)
                + "."
            )
        sentences.append(text)
    reinit = explain.get("reinitialized")
    if isinstance(reinit, dict):
        open_loop = reinit.get("open_loop") or {}
        re_rms, ol_rms = (
            _number(reinit.get("fpa_rms_gap_deg")),
            _number(open_loop.get("fpa_rms_gap_deg")),
        )
        ratio = (
            f"; the re-initialized RMS is {_pct(re_rms / ol_rms)} of the open loop's"
            if re_rms is not None and ol_rms is not None and ol_rms > 0
            else ""
        )
        sentences.append(
            f"Restarted from the airframe's state every H = {_fmt(reinit.get('horizon_s'))} s "
            f"({_fmt(reinit.get('segments'))} segments), the linear prediction's FPA gap is "
            f"{_fmt(re_rms)} deg RMS "
            f"({_fmt(reinit.get('fpa_max_gap_deg'))} deg max), against {_fmt(ol_rms)} deg RMS "
            f"({_fmt(open_loop.get('fpa_max_gap_deg'))} deg max) for the open-loop lock-step "
            f"prediction{ratio}. "
            "The re-initialized gap is the model's local error over H; what the open-loop gap has "
            "beyond it is "
            "drift accumulated since the start."
        )
    else:
        sentences.append("No re-initialized prediction in explain.json.")
    return " ".join(sentences)


def _effects_table(data, view):
    """The ladder table of one view: effects in ladder order, every gap, the share, the total."""
    rows = [_head("effect")]
    rows += _effect_rows(
        data.get("effects") or [],
        data.get("dominant"),
        data.get("not_applicable"),
        "not applicable: the lock-step rungs are driven by the airframe's recorded surface "
        "positions, so they hold no actuator",
    )
    rows.append(
        _gap_row(
            dict(data.get("total") or {}, name="total (design model vs full airframe)"),
            False,
            share=False,
            bold=True,
        )
    )
    return f"<table class='explain-effects' data-view='{_e(view)}'>" + "".join(rows) + "</table>"


def _one_at_a_time_table(data):
    rows = data.get("one_at_a_time") or []
    if not rows:
        return "<p class='muted'>No one-at-a-time flights.</p>"
    body = [_head("effect removed")]
    body += _effect_rows(
        rows, data.get("one_at_a_time_dominant"), data.get("not_applicable"), "not applicable"
    )
    return "<table class='explain-one-at-a-time'>" + "".join(body) + "</table>"


def _effect_rows(effects, dominant, not_applicable, why):
    """Table rows of ``effects`` and of the ``not_applicable`` names (stated as such, with ``why``),
    together in ladder order; the ``dominant`` effect's row marked."""
    known = {e.get("name") for e in effects}
    missing = [{"name": n, "_na": True} for n in not_applicable or [] if n not in known]
    rows = []
    for effect in _ladder_order(missing + list(effects)):
        if effect.get("_na"):
            rows.append(
                f"<tr><td>{_e(effect['name'])}</td><td colspan='{len(GAP_COLUMNS) + 1}' "
                "class='muted'>"
                f"{_e(why)}</td></tr>"
            )
        else:
            rows.append(_gap_row(effect, effect.get("name") == dominant))
    return rows


def _head(first):
    return (
        f"<tr><th>{_e(first)}</th>"
        + "".join(f"<th>{_e(h)}</th>" for h in GAP_COLUMNS.values())
        + "<th>share</th></tr>"
    )


def _gap_row(row, dominant, share=True, bold=False):
    name = _e(row.get("name"))
    if dominant:
        name += " ◀ dominant"
    style = (
        f" style='{_DOMINANT_STYLE}'" if dominant else (" style='font-weight:bold'" if bold else "")
    )
    cells = "".join(f"<td class='num'>{_fmt(row.get(k))}</td>" for k in GAP_COLUMNS)
    tail = (
        f"<td style='white-space:nowrap'>{_share_bar(row.get('share'))}</td>"
        if share
        else "<td></td>"
    )
    cls = " class='dominant'" if dominant else ""
    return f"<tr{cls}{style}><td>{name}</td>{cells}{tail}</tr>"


def _share_bar(share):
    """The share as a percentage and an inline bar 0..60 px (clipped to 0..1 for the bar only)."""
    value = _number(share)
    if value is None:
        return "n/a"
    width = round(60 * min(max(value, 0.0), 1.0))
    return (
        "<span style='display:inline-block;width:60px;height:0.7em;background:#eee;"
        "vertical-align:middle'>"
        f"<span style='display:block;width:{width}px;height:100%;background:#3b73b9'>"
        "</span></span> "
        f"{_pct(value)}"
    )


def _rungs_html(rungs):
    """The rungs that did not finish, with their reasons (a diverged rung is data, not an error)."""
    bad = [r for r in rungs if r.get("status", "ok") != "ok"]
    if not rungs:
        return "<p class='muted'>No rungs listed.</p>"
    if not bad:
        return f"<p class='muted'>All {len(rungs)} rungs flew to the end.</p>"
    rows = [
        "<table class='explain-rungs'><tr><th>rung</th><th>plant</th><th>status</th><th>stopped "
        "at (s)</th>"
        "<th>reason</th></tr>"
    ]
    for r in bad:
        rows.append(
            f"<tr><td>{_e(r.get('name'))}</td><td>{_e(r.get('plant', ''))}</td>"
            f"<td style='{_FAIL_STYLE}'>{_e(r.get('status'))}</td>"
            f"<td class='num'>{_fmt(r.get('stop_time_s'))}</td>"
            f"<td>{_e(r.get('reason') or '')}</td></tr>"
        )
    rows.append("</table>")
    return (
        f"<p>{len(bad)} of {len(rungs)} rungs did not finish; their gaps cover the span up to "
        "where they "
        "stopped (n/a when that is t = 0):</p>" + "".join(rows)
    )


def _reinitialized_table(reinit):
    if not isinstance(reinit, dict):
        return "<p class='muted'>No re-initialized prediction in explain.json.</p>"
    keys = (
        "fpa_max_gap_deg",
        "fpa_rms_gap_deg",
        "alpha_max_gap_deg",
        "alpha_rms_gap_deg",
        "vtas_max_gap_mps",
        "vtas_rms_gap_mps",
    )
    open_loop = reinit.get("open_loop") or {}
    head = "<tr><th>prediction (against the airframe)</th>" + "".join(
        f"<th>{_e(GAP_COLUMNS[k])}</th>" for k in keys
    )
    rows = [
        (
            f"re-initialized every H = {_fmt(reinit.get('horizon_s'))} s "
            f"({_fmt(reinit.get('segments'))} "
            "segments): local model error",
            reinit,
        ),
        ("open loop (lock-step): local error and accumulated drift", open_loop),
    ]
    body = "".join(
        f"<tr><td>{_e(label)}</td>"
        + "".join(f"<td class='num'>{_fmt(r.get(k))}</td>" for k in keys)
        + "</tr>"
        for label, r in rows
    )
    return f"<table class='explain-reinitialized'>{head}</tr>{body}</table>"


def _timing_html(timing):
    if not isinstance(timing, dict):
        return ""
    executor = timing.get("executor") or {}
    workers = (
        f", {_fmt(executor.get('workers'))} workers" if executor.get("workers") is not None else ""
    )
    return (
        f"<p class='muted'>cosim explain flew {_fmt(timing.get('flights'))} flights in "
        f"{_fmt(timing.get('wall_s'))} s ({_e(executor.get('kind', '?'))}{workers}).</p>"
    )


def _figure_html(make, title, series):
    """A figure as an inline PNG; a note when the series lacks it; the error when drawing failed."""
    try:
        fig = make()
        if fig is None:
            why = "no explain.parquet" if series is None else "explain.parquet lacks its columns"
            return f"<p class='muted'>Figure '{_e(title)}' not drawn: {why}.</p>"
        return img_tag(png_bytes(fig, dpi=_DPI), title)
    except Exception as exc:  # a figure must not cost the report its section; say what went wrong
        plt.close("all")
        return (
            f"<p class='fail'>figure '{_e(title)}' could not be drawn: {_e(type(exc).__name__)}: "
            f"{_e(exc)}</p>"
        )


def _ladder_order(rows):
    """Rows sorted by their name's place on the ladder; names not on it keep their order, last."""
    place = {name: i for i, name in enumerate(LADDER)}
    return sorted(rows, key=lambda r: place.get(r.get("name"), len(LADDER)))


def _effect(rows, name):
    return next((r for r in rows or [] if r.get("name") == name), {})


def _last_rung(rungs):
    return (rungs or [{}])[-1].get("name") or LADDER[-1]


def _finite_column(series, name):
    """The column as floats, or None when missing or all NaN."""
    if name not in series.columns:
        return None
    values = np.asarray(series[name], dtype=float)
    return values if np.isfinite(values).any() else None


def _colour(name):
    return f"C{LADDER.index(name) % 10}" if name in LADDER else None


def _number(value):
    """A finite float, or None for null, NaN, infinity and anything not a number."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _fmt(value):
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        number = _number(value)
        return "n/a" if number is None else f"{number:.4g}"
    return "n/a" if value is None else _e(value)


def _pct(share):
    value = _number(share)
    return "n/a" if value is None else f"{100 * value:.1f} %"


def _e(value):
    return html.escape(str(value), quote=True)
