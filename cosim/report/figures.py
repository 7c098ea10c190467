"""Figures of one run, from its time-series table (matplotlib, Agg backend; PNG bytes out).

Like the seed paper's figures: states and switching function (Figures 2a, 3a), control-surface
deflections commanded vs actual (2b, 3b), observer error (Figure 1); plus the
nonlinear-versus-linear overlays, the oscillation evidence and the chatter evidence. Angles are
shown in degrees; the table holds radians. A column the table does not have is left out of its
panel.
"""

from __future__ import annotations

import base64
import html
import io
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cosim.analysis.metrics import (
    CHATTER_RATE_THRESHOLD_RAD_S,
    CHATTER_WINDOW_S,
    OSC_FLOOR_FRACTION,  # noqa: E402
    OSC_SIGNALS,
    chatter_reversals,
    oscillation_signal,
)
from cosim.analysis.oscillation import sustained_oscillation  # noqa: E402
from cosim.infra.units import DEG_PER_RAD, RAD_PER_DEG  # noqa: E402
from cosim.plants.interface import SURFACES
from cosim.report import decimate

DPI = 90
# One colour per source, the same in every figure.
COLOURS = {
    "ref": "0.35",
    "plant": "C0",
    "nominal": "C2",
    "linear": "C1",
    "linear_cl": "C3",
    "cmd": "C1",
    "ctrl": "C4",
}
LABELS = {
    "ref": "reference (prefiltered)",
    "plant": "airframe (JSBSim)",
    "nominal": "fault-free twin",
    "linear": "linear, lock-step",
    "linear_cl": "linear, closed loop",
    "cmd": "command to actuator",
    "ctrl": "controller output",
}


def png_bytes(fig, dpi=DPI, fixed=False):
    """Render and close a figure; PNG bytes.

    ``fixed``: the figure was laid out by :func:`fixed_layout` and keeps its size, drawn once and
    written with light compression (the same pixels; a "tight" bounding box would draw it twice to
    measure it, and zlib's default level took ~15 % of a run report's drawing). Otherwise (figures
    laid out by ``tight_layout``, legends outside the axes) the tight bounding box is kept.
    """
    buf = io.BytesIO()
    if fixed:
        fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    else:
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def img_tag(png, alt):
    """An <img> element holding ``png`` (PNG bytes) inline as base64, for a self-contained page."""
    data = base64.b64encode(png).decode("ascii")
    return f'<img class="figure" alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _has(table, name):
    return name in table.columns and np.isfinite(np.asarray(table[name], dtype=float)).any()


def _column(table, name):
    return np.asarray(table[name], dtype=float)


def _time(table):
    return np.asarray(table["time_s"], dtype=float)


def _shade_faults(ax, table):
    if "fault.active" not in table.columns:
        return
    active = np.asarray(table["fault.active"], dtype=bool)
    if not active.any():
        return
    t = _time(table)
    edges = np.diff(np.concatenate(([0], active.astype(int), [0])))
    for start, stop in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
        ax.axvspan(t[start], t[stop - 1], color="C3", alpha=0.08, lw=0)


def _plot(ax, table, column, source, scale=1.0, **kw):
    if not _has(table, column):
        return False
    style = {"color": COLOURS.get(source), "label": LABELS.get(source, source), "lw": 1.2}
    style.update(kw)
    decimate.plot(
        ax, _time(table), np.asarray(table[column], dtype=float) * scale, dpi=DPI, **style
    )
    return True


def _finish(ax, ylabel, legend=False):
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="best")


#: Tick intervals at most on a linear x and y axis (matplotlib's default locator, fewer bins: its
#: "auto" gave 7-10 ticks an axis). A run report's figures have 27 axes; each tick is two lines and
#: two texts matplotlib creates and lays out, about a fifth of their drawing (issue 22).
TICK_BINS = {"x": 5, "y": 4}
_TICK_STEPS = (1, 2, 2.5, 5, 10)  # matplotlib's AutoLocator's


def few_ticks(axes):
    """Give the linear axes of ``axes`` at most :data:`TICK_BINS` tick intervals (the same nice
    numbers as matplotlib's default), and a log axis its decades labelled without mathtext
    (``10⁻³`` in the text font: the same label; mathtext's parser costs ~0.2 s a process)."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator, NullFormatter

    for ax in np.ravel(axes):
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            if axis.get_scale() == "linear":
                axis.set_major_locator(MaxNLocator(nbins=TICK_BINS[name], steps=_TICK_STEPS))
            elif axis.get_scale() == "log":
                axis.set_major_formatter(FuncFormatter(_decade_label))
                axis.set_minor_formatter(NullFormatter())


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _decade_label(value, _pos=None):
    """``10ⁿ`` for a power of ten, else nothing (a log axis's major ticks are its decades)."""
    if not value > 0:
        return ""
    exponent = np.log10(value)
    if abs(exponent - round(exponent)) > 1e-9:
        return ""
    return "10" + str(int(round(exponent))).translate(_SUPERSCRIPT)


#: Fixed margins (inches) of every figure, room for what tight_layout used to measure: tick labels
#: and an axis label left of and below each axes, the figure's title on top.
MARGIN_IN = {"left": 0.9, "right": 0.2, "bottom": 0.6, "top": 0.45}
#: Between columns (the right column's tick labels and axis label); between rows whose x axis is
#: shared (no tick labels between them) and whose x axis is not.
GAP_IN = {"columns": 1.0, "rows": 0.25, "rows_labelled": 0.65}


def _title_in(axes):
    """Height (inches) the axes' titles need: their lines at their font size, and a pad."""
    heights = [
        (ax.get_title().count("\n") + 1) * ax.title.get_fontsize() * 1.25 / 72.0 + 0.1
        for ax in axes
        if ax.get_title()
    ]
    return max(heights, default=0.0)


def fixed_layout(fig, axes):
    """Place the axes of ``fig`` (one grid, from ``plt.subplots``) by fixed margins in inches.

    Costs nothing at draw time, unlike ``tight_layout``, which draws every label to measure it
    (about half of a report's figure time), and keeps the figure's size (a "tight" bounding box
    would draw it twice). The gaps allow for the labels each axes has: x tick labels and label
    between rows unless the x axis is shared, the titles above each row when there are any. The
    axes get :func:`few_ticks`.
    """
    axes = np.ravel(axes)
    few_ticks(axes)
    rows, cols = axes[0].get_subplotspec().get_gridspec().get_geometry()
    width, height = fig.get_size_inches()
    title = _title_in(axes)
    shared = axes.size > 1 and axes[0].get_shared_x_axes().joined(axes[0], axes[-1])
    top = MARGIN_IN["top"] + title
    row_gap = (GAP_IN["rows"] if shared else GAP_IN["rows_labelled"]) + title
    axes_w = (
        width - MARGIN_IN["left"] - MARGIN_IN["right"] - (cols - 1) * GAP_IN["columns"]
    ) / cols
    axes_h = (height - top - MARGIN_IN["bottom"] - (rows - 1) * row_gap) / rows
    fig.subplots_adjust(
        left=MARGIN_IN["left"] / width,
        right=1.0 - MARGIN_IN["right"] / width,
        bottom=MARGIN_IN["bottom"] / height,
        top=1.0 - top / height,
        wspace=GAP_IN["columns"] / axes_w,
        hspace=row_gap / axes_h,
    )


def _finish_figure(fig, axes, table, title):
    """Shade the fault-active span on every axis, title the figure, lay it out; return it."""
    for ax in np.ravel(axes):
        _shade_faults(ax, table)
    fig.suptitle(title)
    fixed_layout(fig, axes)
    return fig


def _limits(limits, surface):
    """A surface's limits as a dict (from a manifest's dicts or from SurfaceLimits objects), or
    None."""
    lim = (limits or {}).get(surface)
    if lim is None:
        return None
    keys = ("min_rad", "max_rad", "rate_limit_rad_s")
    return {k: float(lim[k] if isinstance(lim, dict) else getattr(lim, k)) for k in keys}


def states_figure(table):
    """FPA, switching function, q, V_tas, alpha, theta, altitude, EPR (like the paper's Figures 2a,
    3a)."""
    fig, axes = plt.subplots(4, 2, figsize=(12, 9), sharex=True)
    ax = axes[0, 0]
    for source in ("ref", "nominal", "plant"):
        _plot(
            ax, table, f"{source}.fpa_rad", source, DEG_PER_RAD, ls="--" if source == "ref" else "-"
        )
    _finish(ax, "FPA (deg)", legend=True)
    ax = axes[0, 1]
    sigma_cols = [c for c in table.columns if c.startswith("ctrl.sigma")]
    if sigma_cols:
        for c in sigma_cols:
            _plot(ax, table, c, "plant", label=c)
        _plot(ax, table, "nominal.sigma", "nominal")
        _finish(ax, "switching function σ", legend=True)
    else:  # a controller kind without one: the FPA tracking error instead
        for source in ("nominal", "plant"):
            if _has(table, f"{source}.fpa_rad"):
                error = _column(table, "ref.fpa_rad") - _column(table, f"{source}.fpa_rad")
                decimate.plot(
                    ax,
                    _time(table),
                    error * DEG_PER_RAD,
                    dpi=DPI,
                    color=COLOURS.get(source),
                    label=LABELS.get(source, source),
                    lw=1.2,
                )
        _finish(ax, "FPA error ref − fpa (deg)", legend=True)
    panels = (
        ("q_rad_s", "q (deg/s)", DEG_PER_RAD),
        ("vtas_mps", "V_tas (m/s)", 1.0),
        ("alpha_rad", "α (deg)", DEG_PER_RAD),
        ("theta_rad", "θ (deg)", DEG_PER_RAD),
        ("altitude_m", "altitude (m)", 1.0),
    )
    for ax, (name, label, scale) in zip(axes.flat[2:], panels):
        _plot(ax, table, f"nominal.{name}", "nominal", scale)
        _plot(ax, table, f"plant.{name}", "plant", scale)
        _finish(ax, label)
    ax = axes[3, 1]
    _plot(ax, table, "cmd.epr", "cmd")
    _plot(ax, table, "plant.epr", "plant")
    _finish(ax, "EPR", legend=True)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    title = "States and switching function" if sigma_cols else "States and FPA tracking error"
    return _finish_figure(fig, axes, table, f"{title} (shaded: fault active)")


def surfaces_figure(table, limits=None):
    """Elevator and stabilizer: commanded vs actual position, and the surface rate against its limit
    (like the paper's Figures 2b, 3b). ``limits``: surface -> {min_rad, max_rad,
    rate_limit_rad_s}."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.5), sharex=True)
    t = _time(table)
    for col, surface in enumerate(SURFACES):
        ax = axes[0, col]
        _plot(ax, table, f"ctrl.{surface}_rad", "ctrl", DEG_PER_RAD, lw=0.9, ls=":")
        _plot(ax, table, f"cmd.{surface}_rad", "cmd", DEG_PER_RAD, lw=1.0, ls="--")
        _plot(ax, table, f"nominal.{surface}_rad", "nominal", DEG_PER_RAD, lw=0.9)
        _plot(ax, table, f"plant.{surface}_rad", "plant", DEG_PER_RAD)
        lim = _limits(limits, surface)
        if lim:
            for key in ("min_rad", "max_rad"):
                ax.axhline(lim[key] * DEG_PER_RAD, color="k", lw=0.8, ls="-.")
        ax.set_title(surface)
        _finish(ax, f"{surface} (deg)", legend=True)
        ax = axes[1, col]
        if _has(table, f"plant.{surface}_rad") and len(t) > 1:
            pos = np.asarray(table[f"plant.{surface}_rad"], dtype=float)
            decimate.plot(
                ax,
                t[1:],
                np.diff(pos) / np.diff(t) * DEG_PER_RAD,
                dpi=DPI,
                color=COLOURS["plant"],
                lw=0.8,
                label="actual rate",
            )
        if lim:
            for sign in (-1, 1):
                ax.axhline(sign * lim["rate_limit_rad_s"] * DEG_PER_RAD, color="k", lw=0.8, ls="-.")
        _finish(ax, f"{surface} rate (deg/s)", legend=True)
        ax.set_xlabel("time (s)")
    return _finish_figure(
        fig,
        axes,
        table,
        "Control surface deflections: command vs actual (dash-dot: actuator limits)",
    )


def observer_figure(table):
    """Observer estimation error (like the paper's Figure 1): the norm in design coordinates and the
    physical components x - x_hat."""
    err_cols = [c for c in table.columns if c.startswith("obs.err.")]
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
    ax = axes[0]
    if _has(table, "obs.error_norm"):
        e = np.asarray(table["obs.error_norm"], dtype=float)
        decimate.plot(ax, _time(table), np.maximum(e, 1e-12), dpi=DPI, color=COLOURS["plant"])
        ax.set_yscale("log")
    _finish(ax, "‖x − x̂‖ (design coordinates)")
    ax.set_xlabel("time (s)")
    ax = axes[1]
    for c in err_cols:
        name = c.removeprefix("obs.err.")
        scale = DEG_PER_RAD if name.endswith("_rad") or name.endswith("_rad_s") else 1.0
        unit = " (deg)" if name.endswith("_rad") else " (deg/s)" if name.endswith("_rad_s") else ""
        _plot(ax, table, c, name, scale, color=None, label=name + unit, lw=1.0)
    _finish(ax, "x − x̂ (physical)", legend=True)
    ax.set_xlabel("time (s)")
    return _finish_figure(fig, axes, table, "Observer estimation error")


def linear_figure(table):
    """The airframe against the linear predictions: lock-step (same surface positions), closed loop
    (same controller on the linear model) and the fault-free twin; and the gaps."""
    fig, axes = plt.subplots(3, 1, figsize=(12, 9), sharex=True)
    ax = axes[0]
    for source in ("ref", "linear", "linear_cl", "nominal", "plant"):
        _plot(
            ax, table, f"{source}.fpa_rad", source, DEG_PER_RAD, ls="--" if source == "ref" else "-"
        )
    _finish(ax, "FPA (deg)", legend=True)
    ax = axes[1]
    if _has(table, "plant.fpa_rad"):
        plant = np.asarray(table["plant.fpa_rad"], dtype=float)
        for source in ("linear", "linear_cl", "nominal", "ref"):
            if _has(table, f"{source}.fpa_rad"):
                gap = (plant - np.asarray(table[f"{source}.fpa_rad"], dtype=float)) * DEG_PER_RAD
                decimate.plot(
                    ax,
                    _time(table),
                    gap,
                    dpi=DPI,
                    color=COLOURS[source],
                    lw=1.0,
                    label=f"airframe − {LABELS[source]}",
                )
    ax.axhline(0.0, color="k", lw=0.6)
    _finish(ax, "FPA gap (deg)", legend=True)
    ax = axes[2]
    for source in ("linear", "linear_cl", "nominal", "plant"):
        _plot(ax, table, f"{source}.alpha_rad", source, DEG_PER_RAD)
    _finish(ax, "α (deg)", legend=True)
    ax.set_xlabel("time (s)")
    return _finish_figure(fig, axes, table, "Nonlinear airframe vs linear predictions")


def chatter_figure(table, chatter):
    """Per surface: the rate with the chatter threshold, and a zoom on the densest reversal window.

    ``chatter`` is the metrics' chatter verdict (per surface: detected, peak, threshold; the same
    for the command).
    """
    fig, axes = plt.subplots(2, 2, figsize=(12, 5.5))
    t = _time(table)
    for col, surface in enumerate(SURFACES):
        ax_rate, ax_zoom = axes[0, col], axes[1, col]
        verdict = (chatter or {}).get(surface, {})
        thr = verdict.get("rate_threshold_deg_s", CHATTER_RATE_THRESHOLD_RAD_S * DEG_PER_RAD)
        detected = verdict.get("detected", False)
        cmd_detected = verdict.get("command_detected", False)
        colour = "C3" if detected else COLOURS["plant"]
        if not _has(table, f"plant.{surface}_rad") or len(t) < 3:
            ax_rate.set_title(f"{surface}: no data")
            continue
        pos = np.asarray(table[f"plant.{surface}_rad"], dtype=float)
        rate = np.diff(pos) / np.diff(t) * DEG_PER_RAD
        decimate.plot(ax_rate, t[1:], rate, dpi=DPI, color=colour, lw=0.7)
        for sign in (-1, 1):
            ax_rate.axhline(sign * thr, color="k", lw=0.7, ls=":")
        peak = verdict.get("peak_reversals_per_s")
        cmd_peak = verdict.get("command_peak_reversals_per_s")
        shown = "n/a" if peak is None else f"{peak:.1f}/s"
        cmd_shown = "n/a" if cmd_peak is None else f"{cmd_peak:.1f}/s"
        ax_rate.set_title(
            f"{surface}: {'CHATTER' if detected else 'no chatter'} (peak {shown}); "
            f"command: {'CHATTER' if cmd_detected else 'no chatter'} (peak {cmd_shown})",
            color="C3" if (detected or cmd_detected) else "k",
            fontsize=9,
        )
        _finish(ax_rate, f"rate (deg/s), threshold ±{thr:.3g}")
        ax_rate.set_xlabel("time (s)")
        events = chatter_reversals(t, pos, thr * RAD_PER_DEG)
        if not events.size and _has(table, f"cmd.{surface}_rad"):
            events = chatter_reversals(t, np.asarray(table[f"cmd.{surface}_rad"], dtype=float))
        if events.size:
            counts = np.searchsorted(events, events + CHATTER_WINDOW_S, side="left") - np.arange(
                events.size
            )
            t0 = events[int(np.argmax(counts))]
        else:
            t0 = t[0]
        window = (t >= t0 - 0.25 * CHATTER_WINDOW_S) & (t <= t0 + 1.25 * CHATTER_WINDOW_S)
        ax_zoom.plot(
            t[window], pos[window] * DEG_PER_RAD, ".-", color=colour, lw=0.8, ms=2.5, label="actual"
        )
        if _has(table, f"cmd.{surface}_rad"):
            cmd = np.asarray(table[f"cmd.{surface}_rad"], dtype=float)
            ax_zoom.plot(
                t[window],
                cmd[window] * DEG_PER_RAD,
                color=COLOURS["cmd"],
                lw=0.8,
                ls="--",
                label="command",
            )
        ax_zoom.set_title(
            f"{surface}: densest {CHATTER_WINDOW_S:g} s of reversals, zoomed", fontsize=9
        )
        _finish(ax_zoom, f"{surface} (deg)", legend=True)
        ax_zoom.set_xlabel("time (s)")
    fig.suptitle("Chatter check: sign reversals of the surface rate beyond the dotted threshold")
    fixed_layout(fig, axes)
    return fig


#: The oscillation figure shows at least the last 20 s (the shortest window the measure tries).
OSC_FIGURE_MIN_S = 20.0


def oscillation_figure(table, metrics):
    """Per oscillation signal (FPA error, q, each surface and command): the end of the run, airframe
    and fault-free twin, over the window the measure found an oscillation in (at least the last
    ``OSC_FIGURE_MIN_S``), titled with the verdict's sentence, red where a limit failed.

    ``metrics``: the run's metrics (``oscillation`` sentences, ``thresholds``, ``<signal>_osc_*``).
    """
    summary = (metrics or {}).get("oscillation") or {}
    judged = (metrics or {}).get("thresholds") or {}
    t = _time(table)
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    for ax, (sig, (unit, limit, _)) in zip(axes.ravel(), OSC_SIGNALS.items()):
        text = summary.get(sig, "not measured")
        span = OSC_FIGURE_MIN_S
        x = oscillation_signal(table, sig, "")
        if x is not None and len(t) > 2:
            found = sustained_oscillation(
                x, 1.0 / float(np.median(np.diff(t))), OSC_FLOOR_FRACTION * limit
            )
            span = max(span, found.window_s) if found is not None else span
        shown = t >= (t[-1] - span if len(t) else 0.0)
        for prefix, source in (("", "plant"), ("nominal_", "nominal")):
            x = oscillation_signal(table, sig, prefix)
            if x is not None:
                decimate.plot(
                    ax,
                    t[shown],
                    x[shown],
                    dpi=DPI,
                    color=COLOURS[source],
                    lw=0.8,
                    label=LABELS[source],
                )
        bad = any(not judged[n]["pass"] for n in judged if n.startswith(sig + "_osc_"))
        # wrapped to the panel's width (about 80 characters at 8 pt), so no sentence is cut
        ax.set_title(textwrap.fill(f"{sig}: {text}", 80), fontsize=8, color="C3" if bad else "k")
        _finish(ax, f"{sig} ({'deg/s' if unit == 'deg_s' else 'deg'})", legend=sig == "fpa_error")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Oscillation check: the end of the run, where a sustained oscillation is measured")
    fixed_layout(fig, axes)
    return fig
