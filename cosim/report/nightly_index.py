"""The nightly index: one self-contained HTML page (figures as base64 PNG) for a night's summary.

Sections: the verdict table, one line per scenario (:mod:`cosim.report.index_table`: verdict,
deciding reason with the others folded, deciding figure and its trend, links to each run's report
and, on a night run with ``--explain``, each scenario's dominant effect in closed loop and
lock-step), what changed since the last complete
night, the design's robustness figures next to the faults flown, the linearization-validity summary,
and trend plots of every metric over the complete nights of the history.
"""

import html
import io
import math
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from cosim.infra.outputs import write_text_atomic  # noqa: E402
from cosim.report.figures import img_tag, png_bytes  # noqa: E402
from cosim.report.index_table import CSS as TABLE_CSS  # noqa: E402
from cosim.report.index_table import VERDICT_LABELS, verdict_table  # noqa: E402
from cosim.report.validity_figures import envelope_html  # noqa: E402

CSS = """
body { font-family: sans-serif; margin: 1.5em; max-width: 1400px; }
table { border-collapse: collapse; margin: 0.5em 0 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 3px 7px; text-align: left; vertical-align: top; }
th { background: #eee; }
.banner { background: #ffb3b3; padding: 0.6em; font-weight: bold; }
.trends { display: flex; flex-wrap: wrap; gap: 8px; }
img.figure { max-width: 100%; }
.small { font-size: 0.85em; color: #444; }
"""


def _e(value):
    return html.escape("" if value is None else str(value))


def _num(value, fmt="{:.4g}"):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return fmt.format(value) if isinstance(value, (int, float)) else _e(value)


def _explain_cell(scenario):
    """The dominant effect and its share in closed loop / lock-step, linked to the report's explain
    section; "—" for a scenario not explained, "none" for a view whose shares are not defined."""
    explain = scenario.get("explain")
    if not explain:
        return "—"
    if explain.get("error"):
        return f"explain failed: {_e(explain['error'])}"
    views = []
    for view in ("closed_loop", "lock_step"):
        v = explain.get(view) or {}
        if not v.get("dominant"):
            views.append("none")
            continue
        share = v.get("share")
        finite = isinstance(share, (int, float)) and math.isfinite(share)
        views.append(f"{_e(v['dominant'])} ({f'{100 * share:.0f} %' if finite else 'share n/a'})")
    text = " / ".join(views)
    report = scenario.get("report")
    return f'<a href="{_e(report)}#explain">{text}</a>' if report else text


def _changes_html(changes):
    if not changes or changes.get("previous") is None:
        return "<p>No earlier complete night in the history to compare with.</p>"
    prev = changes["previous"]
    items = [f"<li>Compared with night {prev['id']} ({_e(prev['started_at'])}).</li>"]
    rev = changes.get("git_revision")
    items.append(
        "<li>git revision unchanged</li>"
        if rev is None
        else f"<li>git revision: {_e(rev['before'])} → {_e(rev['now'])}</li>"
    )
    pk = changes.get("packages") or {}
    items.append(
        "<li>package versions unchanged</li>"
        if not pk
        else "<li>package versions: "
        + ", ".join(f"{_e(p)} {_e(v['before'])} → {_e(v['now'])}" for p, v in pk.items())
        + "</li>"
    )
    for key, label in (
        ("scenarios_changed", "scenarios changed (hash)"),
        ("scenarios_added", "scenarios added"),
        ("scenarios_removed", "scenarios removed"),
    ):
        names = changes.get(key) or []
        items.append(f"<li>{label}: {_e(', '.join(names)) if names else 'none'}</li>")
    return "<ul>" + "".join(items) + "</ul>"


def _coverage_html(scenarios):
    head = (
        "<tr><th>scenario</th><th>faults flown</th><th>k (elevator, stabilizer)</th><th>λmax(B2 K "
        "B2ᵀ)</th>"
        "<th>λ0</th><th>inside D (Prop. 2)</th><th>damage flown / "
        "designed</th><th>γa</th><th>γ2</th>"
        "<th>γ2·γa</th><th>small gain &lt; 1</th></tr>"
    )
    rows = []
    for s in scenarios:
        cov = s.get("coverage")
        if not cov or "error" in cov:
            rows.append(
                f"<tr><td>{_e(s['name'])}</td><td "
                f"colspan=10>{_e((cov or {}).get('error', 'no run'))}</td></tr>"
            )
            continue
        dmg = cov.get("damage")
        dmg_text = (
            "—"
            if dmg is None
            else (
                f"{dmg['flown_fraction']:g} / {dmg['design_fraction']:g} "
                f"({'inside' if dmg['inside'] else 'OUTSIDE'})"
            )
        )
        k = cov["k"]
        rows.append(
            f"<tr><td>{_e(s['name'])}</td><td "
            f"class='small'>{'<br>'.join(_e(n) for n in cov['notes']) or 'none'}</td>"
            f"<td>{_num(k.get('elevator'))}, "
            f"{_num(k.get('stabilizer'))}</td><td>{_num(cov['lambda_max'])}</td>"
            f"<td>{_num(cov['lambda_0'])}</td><td><b>{_num(cov['inside_D'])}</b></td><td>{dmg_text}</td>"
            f"<td>{_num(cov['gamma_a'])}</td><td>{_num(cov['gamma_2'])}</td><td>{_num(cov['small_gain_product'])}</td>"
            f"<td>{_num(cov['small_gain_ok'])}</td></tr>"
        )
    return (
        f'<table id="coverage">{head}{"".join(rows)}</table><p class="small">Paper convention: k '
        "= 0 healthy, "
        "k = 1 total failure (eq. (1)); Proposition 2 covers faults with λmax(B2 K B2ᵀ) &lt; λ0 "
        "&lt; 1; "
        "stability under airframe damage rests on γ2·γa &lt; 1 (eq. (34)) with γa computed for "
        "the paper's "
        "10 % change A^δ.</p>"
    )


def _validity_html(scenarios):
    head = (
        "<tr><th>scenario</th><th>first to leave its band</th><th>at [s]</th><th>by</th>"
        "<th>max |FPA error| [deg]</th><th>ΔV [m/s]</th><th>Δh [m]</th><th>Δα "
        "[deg]</th><th>ΔEPR</th>"
        "<th>rate-saturated (el, st)</th><th>at a stop (el, st)</th></tr>"
    )
    rows, names, errors, band = [], [], [], None
    for s in scenarios:
        v = s.get("validity")
        if not v or "error" in v:
            rows.append(
                f"<tr><td>{_e(s['name'])}</td><td "
                f"colspan=10>{_e((v or {}).get('error', 'no time series'))}</td></tr>"
            )
            continue
        fpa = v["signals"]["fpa"]
        band = fpa["band"]
        names.append(s["name"])
        errors.append(fpa["max_abs_error"] if fpa["max_abs_error"] is not None else float("nan"))
        first, cond = v["first"], v["condition"]
        if first is None:
            rows.append(
                f"<tr><td>{_e(s['name'])}</td><td>none (inside every band)</td><td>—</td><td>—</td>"
                f"<td>{_num(fpa['max_abs_error'])}</td>" + "<td>—</td>" * 6 + "</tr>"
            )
            continue

        def flags(key):
            return ", ".join(
                _num((cond.get(sf) or {}).get(key)) for sf in ("elevator", "stabilizer")
            )

        unit = v["units"].get(first["signal"], "")
        rows.append(
            f"<tr><td>{_e(s['name'])}</td><td>{_e(first['signal'])}</td><td>{_num(first['first_exit_time_s'])}</td>"
            f"<td>{_num(first['error_at_exit'])} "
            f"{_e(unit)}</td><td>{_num(fpa['max_abs_error'])}</td>"
            f"<td>{_num(cond.get('dV_mps'))}</td><td>{_num(cond.get('dh_m'))}</td><td>{_num(cond.get('dalpha_deg'))}</td>"
            f"<td>{_num(cond.get('depr'))}</td><td>{flags('rate_saturated')}</td><td>{flags('position_saturated')}</td></tr>"
        )
    out = f'<table id="validity">{head}{"".join(rows)}</table>'
    if names:
        fig, ax = plt.subplots(figsize=(7, 0.4 * len(names) + 1.2))
        ax.barh(names, errors, color="tab:blue")
        ax.axvline(band, color="tab:red", ls="--", label=f"band ±{band:.2g}°")
        ax.set_xlabel("max |airframe − lock-step linear| FPA [deg]")
        ax.legend(fontsize=7)
        out += img_tag(png_bytes(fig), "FPA prediction error per scenario")
    return out


def _sweep_html(sweep):
    if not sweep:
        return (
            "<p class='small'>No amplitude sweep this night (<code>python -m cosim nightly ... "
            "--sweep "
            "SCENARIO</code> adds the validity envelope).</p>"
        )
    rows = "".join(
        f"<tr><td>{_num(p['amplitude'])}</td><td>{_e(p['status'])}</td><td>{_num(p['max_error_deg'])}</td>"
        f"<td>{_num(p['rms_error_deg'])}</td><td>{_num(p.get('first_exit_time_s'))}</td></tr>"
        for p in sweep["points"]
    )
    return (
        f"<h3>Validity envelope: {_e(sweep['key'])} swept on {_e(sweep['scenario'])}</h3>"
        + envelope_html(sweep)
        + '<table id="sweep"><tr><th>amplitude</th><th>run</th><th>max FPA error [deg]</th>'
        "<th>RMS [deg]</th><th>first exit [s]</th></tr>" + rows + "</table>"
    )


def _trend_colours(trends):
    """One colour per scenario, the same in every trend plot."""
    names = sorted({row["name"] for row in trends})
    cmap = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")
    return {name: matplotlib.colors.to_hex(cmap(i % cmap.N)) for i, name in enumerate(names)}


#: A trend plot's size (in) and resolution (dpi), and its margins (in): fixed, so each plot is
#: drawn once (a "tight" bounding box drew each twice to measure it).
TREND_SIZE_IN, TREND_DPI = (4.2, 2.6), 80
TREND_MARGINS_IN = {"left": 0.55, "right": 0.12, "bottom": 0.4, "top": 0.25}


def _trend_figures(trends, colours):
    """One plot per metric: its value over the complete nights, a line per scenario.

    A night has one plot per recorded metric (~60), so they are drawn on one figure and axes
    reused from plot to plot (new lines, title and limits each time) rather than built anew: the
    axes, their ticks and the layout are made once (issue 22: 4.7 -> 1.9 s for 61 plots)."""
    from matplotlib.ticker import MaxNLocator

    series = defaultdict(lambda: defaultdict(list))
    for row in trends:
        if row["value"] is not None:
            series[row["metric"]][row["name"]].append((row["night_id"], row["value"]))
    if not series:
        return []
    fig, ax = plt.subplots(figsize=TREND_SIZE_IN)
    width, height = TREND_SIZE_IN
    m = TREND_MARGINS_IN
    fig.subplots_adjust(
        left=m["left"] / width,
        right=1 - m["right"] / width,
        bottom=m["bottom"] / height,
        top=1 - m["top"] / height,
    )
    ax.set_xlabel("night", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=5, integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=4))
    figures = []
    try:
        for metric in sorted(series):
            for line in list(ax.lines):
                line.remove()
            for name, points in sorted(series[metric].items()):
                xs, ys = zip(*points)
                ax.plot(xs, ys, "o-", ms=3, lw=1, color=colours[name], label=name)
            ax.set_title(metric, fontsize=8)
            ax.relim()
            ax.autoscale_view()
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=TREND_DPI, pil_kwargs={"compress_level": 1})
            figures.append(img_tag(buf.getvalue(), f"trend of {metric}"))
    finally:
        plt.close(fig)
    return figures


def _legend_html(colours):
    return (
        '<p class="small">'
        + " ".join(
            f'<span style="display:inline-block;width:1em;height:0.7em;background:{c}"></span> '
            f"{_e(n)}&nbsp;&nbsp;"
            for n, c in colours.items()
        )
        + "</p>"
    )


def render_index(summary, trends, baselines=()):
    """The index page as an HTML string."""
    night = summary["night"]
    scenarios = summary["scenarios"]
    banner = ""
    if night["state"] != "complete":
        kept = (
            "The history could not be written: this night's results are in its run folders and "
            "summary.json"
            if summary.get("history_error")
            else "Its results are kept in the history but excluded from the trends"
        )
        banner = f'<p class="banner">PARTIAL NIGHT: {_e(night.get("note"))}. {kept}.</p>'
    base = [b for b in baselines if b["name"] == night.get("baseline")]
    base_text = (
        "no baseline accepted yet: scenarios judged on their thresholds only"
        if not base
        else f"baseline “{_e(base[-1]['name'])}” accepted {_e(base[-1]['accepted_at'])}"
        f" — {_e(base[-1]['reason'] or 'no reason given')}"
    )
    counts = ", ".join(
        f"{_e(VERDICT_LABELS.get(k, k))}: {v}" for k, v in sorted(summary["counts"].items())
    )
    colours = _trend_colours(trends)
    trend_figs = _trend_figures(trends, colours)
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>cosim nightly {_e(night['date'])}</title>",
        f"<style>{CSS}{TABLE_CSS}</style></head><body>",
        f"<h1>cosim nightly — night {night['id']}, {_e(night['started_at'])}</h1>",
        banner,
        f"<p>Exit status <b>{summary['exit_status']}</b>. {counts}. git "
        f"{_e(night['git_revision'])}. {base_text}.</p>",
        "<h2>Scenarios</h2>",
        verdict_table(scenarios, trends, explain_cell=_explain_cell),
        "<h2>What changed since the last night</h2>",
        _changes_html(summary.get("changes")),
        "<h2>Design robustness and what was flown</h2>",
        _coverage_html(scenarios),
        "<h2>Linearization validity</h2>",
        "<p>The first moment the airframe's response leaves the tolerance band around the "
        "lock-step linear "
        "prediction, by how much, and the flight condition then (deviations from trim).</p>",
        _validity_html(scenarios),
        _sweep_html(summary.get("validity_sweep")),
        f"<h2>Trends over complete nights ({len({r['night_id'] for r in trends})} nights)</h2>",
        _legend_html(colours) + '<div class="trends">' + "".join(trend_figs) + "</div>"
        if trend_figs
        else "<p>No complete night yet.</p>",
        "</body></html>",
    ]
    return "\n".join(parts)


def write_index(path, summary, trends, baselines=()):
    """Write the index page atomically."""
    write_text_atomic(path, render_index(summary, trends, baselines))
