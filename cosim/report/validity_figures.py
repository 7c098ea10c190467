"""Linearization-validity figures and an HTML section for run reports and the nightly index.

Figures are matplotlib (Agg) PNGs embedded as base64, so every page stays one self-contained file.
"""

import html
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cosim.infra.units import DEG_PER_RAD  # noqa: E402
from cosim.report import decimate  # noqa: E402
from cosim.report.figures import DPI, fixed_layout, img_tag, png_bytes  # noqa: E402

__all__ = [
    "departure_figure",
    "envelope_figure",
    "departure_table_html",
    "robustness_section_html",
    "envelope_html",
    "validity_section_html",
]


def departure_figure(table, result):
    """FPA of the airframe against the lock-step linear prediction with its band, and the error.

    Parameters
    ----------
    table : pandas.DataFrame
        Run table (``time_s``, ``plant.fpa_rad``, ``linear.fpa_rad``).
    result : dict
        :func:`cosim.analysis.validity.departure` of the same table.

    Returns
    -------
    str
        The figure as PNG bytes.
    """
    t = np.asarray(table["time_s"], dtype=float)
    plant = np.asarray(table["plant.fpa_rad"], dtype=float) * DEG_PER_RAD
    linear = np.asarray(table["linear.fpa_rad"], dtype=float) * DEG_PER_RAD
    band = result["signals"]["fpa"]["band"]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 4.8), sharex=True)
    ax1.set_title("Linearization validity: FPA against the lock-step linear prediction", fontsize=9)
    # A fixed layout, drawn once (a "tight" bounding box drew it twice to measure it); laid out
    # first, so the lines are thinned to the axes' final width.
    fixed_layout(fig, (ax1, ax2))
    ax1.fill_between(
        t, linear - band, linear + band, color="tab:blue", alpha=0.15, label=f"linear ± {band:.2g}°"
    )
    # The lines at the figure's pixel resolution, every extremum kept (cosim.report.decimate).
    decimate.plot(ax1, t, linear, dpi=DPI, color="tab:blue", lw=1.2, label="lock-step linear")
    decimate.plot(ax1, t, plant, dpi=DPI, color="black", lw=1.0, label="JSBSim airframe")
    ax1.set_ylabel("FPA [deg]")
    decimate.plot(ax2, t, plant - linear, dpi=DPI, color="black", lw=1.0)
    ax2.axhline(band, color="tab:red", ls="--", lw=0.8)
    ax2.axhline(-band, color="tab:red", ls="--", lw=0.8, label="band")
    fpa = result["signals"]["fpa"]
    if fpa["first_exit_time_s"] is not None:
        for ax in (ax1, ax2):
            ax.axvline(fpa["first_exit_time_s"], color="tab:red", lw=0.8)
        ax2.annotate(
            f"leaves at {fpa['first_exit_time_s']:.2f} s",
            (fpa["first_exit_time_s"], fpa["error_at_exit"]),
            textcoords="offset points",
            xytext=(6, 6),
            fontsize=8,
            color="tab:red",
        )
    ax2.set_ylabel("airframe − linear [deg]")
    ax2.set_xlabel("time [s]")
    ax1.legend(fontsize=7, loc="best")
    return png_bytes(fig, fixed=True)


def envelope_figure(sweep):
    """Prediction error against amplitude, the stated bound and the validity envelope (PNG bytes).

    ``sweep`` is :func:`cosim.runs.sweep.run_sweep`'s result (``points``, ``bound_deg``,
    ``envelope``, ``key``).
    """
    pts = sweep["points"]  # in order of increasing severity, as swept
    a = np.array([p["amplitude"] for p in pts], dtype=float)
    e = np.array(
        [np.nan if p["max_error_deg"] is None else p["max_error_deg"] for p in pts], dtype=float
    )
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    ax.plot(a, e, "o-", color="black", label="max |airframe − linear| FPA")
    lost = ~np.isfinite(e)
    if lost.any():
        ax.plot(
            a[lost],
            np.full(lost.sum(), np.nanmax(e[~lost]) if (~lost).any() else 1.0),
            "x",
            color="tab:red",
            ms=9,
            label="run diverged / failed",
        )
    ax.axhline(
        sweep["bound_deg"], color="tab:red", ls="--", lw=1.0, label=f"bound {sweep['bound_deg']:g}°"
    )
    env = sweep["envelope"]
    if env.get("envelope") is not None:
        ax.axvspan(
            a[0],
            env["envelope"],
            color="tab:green",
            alpha=0.12,
            label=f"valid up to {env['envelope']:.3g}",
        )
        ax.axvline(env["envelope"], color="tab:green", lw=1.0)
    else:
        ax.axvspan(a[0], a[-1], color="tab:green", alpha=0.12, label="valid over the whole sweep")
    ax.set_xlabel(sweep["key"])
    ax.set_ylabel("FPA prediction error [deg]")
    ax.set_title("Validity envelope of the linear design model", fontsize=9)
    ax.legend(fontsize=7)
    return png_bytes(fig)


def _num(value, fmt="{:.3g}"):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return fmt.format(value)


def _flag(value):
    return "—" if value is None else ("yes" if value else "no")


def departure_table_html(result):
    """A table of each signal's departure and the flight condition at the first one."""
    units = result.get("units", {})
    rows = []
    for signal, dep in result["signals"].items():
        unit = units.get(signal, "")
        rows.append(
            f"<tr><td>{signal}</td><td>±{_num(dep['band'])} "
            f"{unit}</td><td>{_num(dep['first_exit_time_s'])}</td>"
            f"<td>{_num(dep['error_at_exit'])}</td><td>{_num(dep['max_abs_error'])}</td>"
            f"<td>{_num(dep['time_of_max_s'])}</td><td>{_num(dep['rms_error'])}</td></tr>"
        )
    out = [
        '<table class="validity"><tr><th>signal</th><th>band</th><th>first exit [s]</th><th>error '
        "then</th>"
        "<th>max |error|</th><th>at [s]</th><th>RMS error</th></tr>",
        *rows,
        "</table>",
    ]
    cond = result.get("condition")
    if cond is None:
        out.append(
            "<p>The airframe stays inside every band around the lock-step linear prediction for "
            "the whole run.</p>"
        )
    else:
        first = result["first"]
        parts = [
            f"{first['signal']} leaves its band first, at t = {cond['time_s']:.2f} s, by "
            f"{_num(first['error_at_exit'])} {units.get(first['signal'], '')}. Flight condition "
            "then: "
            f"ΔV = {_num(cond.get('dV_mps'))} m/s, Δh = {_num(cond.get('dh_m'))} m, "
            f"Δα = {_num(cond.get('dalpha_deg'))}°, ΔEPR = {_num(cond.get('depr'))}."
        ]
        for surface in ("elevator", "stabilizer"):
            s = cond.get(surface)
            if s is None:
                continue
            parts.append(
                f" {surface}: {s['position_deg']:.2f}° moving {s['rate_deg_s']:.2f}°/s; "
                "rate-saturated "
                f"{_flag(s['rate_saturated'])} (in the second before: "
                f"{_flag(s['rate_saturated_in_window'])}), "
                f"at a stop {_flag(s['position_saturated'])} "
                f"(in the second before: {_flag(s['position_saturated_in_window'])})."
            )
        out.append("<p>" + html.escape("".join(parts)) + "</p>")
    return "\n".join(out)


def envelope_html(sweep):
    """The sweep's envelope figure with a sentence stating the envelope."""
    env = sweep["envelope"]
    if env["kind"] == "crossed":
        text = (
            f"The FPA prediction error exceeds the stated bound of {sweep['bound_deg']:g}° at "
            f"{sweep['key']} ≈ {env['envelope']:.3g} (between sweep points {env['between'][0]:g} "
            "and "
            f"{env['between'][1]:g})."
        )
    elif env["kind"] == "below_range":
        text = (
            f"The FPA prediction error already exceeds the bound of {sweep['bound_deg']:g}° at "
            "the least "
            f"severe amplitude swept ({env['envelope']:g})."
        )
    else:
        text = (
            f"The FPA prediction error stays within {sweep['bound_deg']:g}° over the whole sweep "
            f"(up to {env['at_least']:g})."
        )
    return (
        img_tag(envelope_figure(sweep), f"validity envelope over {sweep['key']}")
        + f"<p>{html.escape(text)}</p>"
    )


def validity_section_html(table, bands=None, limits=None, sweep=None, result=None):
    """An HTML section on linearization validity for one run, ready to embed in a report.

    Parameters
    ----------
    table : pandas.DataFrame
        Run table with ``plant.*`` and lock-step ``linear.*`` columns.
    bands, limits : dict, optional
        Passed to :func:`cosim.analysis.validity.departure` (tolerance bands; surface limits for
        saturation flags).
    sweep : dict, optional
        A :func:`cosim.runs.sweep.run_sweep` result to show its envelope figure too.
    result : dict, optional
        A precomputed departure result (computed from ``table`` when None).

    Returns
    -------
    str
        ``<section>`` HTML with figures embedded as base64 PNG.
    """
    from cosim.analysis.validity import departure

    if result is None:
        try:
            result = departure(table, bands=bands, limits=limits)
        except KeyError as exc:
            return (
                '<section class="validity"><h2>Linearization '
                f"validity</h2><p>{html.escape(str(exc))}</p>"
                "</section>"
            )
    parts = [
        '<section class="validity"><h2>Linearization validity</h2>',
        "<p>Lock-step comparison: the paper's linear model driven by the airframe's own surface "
        "positions "
        "and EPR from the same start, so the gap is model error and nonlinearity alone.</p>",
        img_tag(departure_figure(table, result), "FPA against the lock-step linear prediction"),
        departure_table_html(result),
    ]
    if sweep is not None:
        parts.append(envelope_html(sweep))
    parts.append("</section>")
    return "\n".join(parts)


def robustness_section_html(design, faults):
    """The design's robustness figures next to the faults flown, as an HTML section for a run
    report.

    Parameters
    ----------
    design : dict
        The design artifact the run flew (``design.json``: ``B2``, ``adaptive.lambda_0``,
        ``gamma_a``, ``gamma_2``, ``small_gain_product``).
    faults : sequence
        The scenario's fault specs.
    """
    from cosim.analysis.coverage import fault_coverage

    cov = fault_coverage(design, faults)
    k = cov["k"]
    inside = {None: "not stated (the design gives no λ0)", True: "inside D", False: "OUTSIDE D"}[
        cov["inside_D"]
    ]
    dmg = cov["damage"]
    rows = [
        (
            "k (elevator, stabilizer), paper convention 0 healthy, 1 failed",
            f"{_num(k.get('elevator'))}, {_num(k.get('stabilizer'))}",
        ),
        ("λmax(B2 K B2ᵀ)", _num(cov["lambda_max"])),
        ("λ0 (Proposition 2)", _num(cov["lambda_0"])),
        ("flown faults vs D = {λmax(B2 K B2ᵀ) < λ0 < 1}", inside),
        (
            "airframe damage flown / designed (γa computed for it)",
            "none"
            if dmg is None
            else f"{dmg['flown_fraction']:g} / {dmg['design_fraction']:g}"
            + ("" if dmg["inside"] else " (OUTSIDE)"),
        ),
        ("γa (25)(31)", _num(cov["gamma_a"])),
        ("γ2 (32)", _num(cov["gamma_2"])),
        ("γ2·γa (34), stable when < 1", _num(cov["small_gain_product"])),
    ]
    body = "".join(f"<tr><th>{html.escape(a)}</th><td>{html.escape(b)}</td></tr>" for a, b in rows)
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in cov["notes"])
    return (
        '<section class="robustness"><h2>Design robustness and the faults '
        f"flown</h2><table>{body}</table>" + (f"<ul>{notes}</ul>" if notes else "") + "</section>"
    )
