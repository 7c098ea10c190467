"""A campaign's report.html: envelope figures over the varied parameters, self-contained (base64
PNG).

Figures, for the report's ``x`` and ``y`` parameters and ``metric``:

- the metric as a heat map over x × y (a grid), or a coloured scatter (a sample); with more than two
  parameters each cell shows the worst (largest) value over the others. Only the runs flown to the
  end count for it: a run lost early reads a small deviation when its fault-free twin is lost with
  it, so each cell also says how many of its runs were lost (grey: all of them; a sample marks them
  x);
- a verdict map: pass (flown, every threshold met: the scenario's and the default limits on
  oscillation, growth and command authority, fault-free twin healthy), fail (diverged, a threshold
  or default limit missed, or an unhealthy twin: the run's own ``passed``), or run failed (not flown
  to the end: crashed, lost worker); the failed runs' reasons in words;
- with a single parameter, the metric against it.
"""

from __future__ import annotations

import html
import math

import numpy as np
import pandas as pd

from cosim.infra.outputs import write_text_atomic

VERDICTS = ("pass", "fail", "run failed")
_VERDICT_COLOURS = ("#3b9c49", "#e0a030", "#b03030")


def verdicts(table):
    """Per row: "run failed" (status failed), "fail" (status not ok, ``passed`` false or any
    ``threshold.*.pass`` false), else "pass"."""
    passes = [c for c in table.columns if c.startswith("threshold.") and c.endswith(".pass")]
    if "passed" in table.columns:
        passes.append("passed")
    out = []
    for _, row in table.iterrows():
        if row.get("status") == "failed":
            out.append("run failed")
        elif row.get("status") != "ok" or any(
            not bool(row[c]) for c in passes if not _missing(row[c])
        ):
            out.append("fail")
        else:
            out.append("pass")
    return pd.Series(out, index=table.index, dtype=object)


def write_campaign_report(path, table, campaign, manifest):
    """Write the campaign's HTML report atomically.

    Parameters
    ----------
    path : str or Path
        Where to write ``report.html``.
    table : pandas.DataFrame
        The merged results (one row per run, as in ``results.parquet``).
    campaign : dict
        ``Campaign.as_dict()`` plus ``keys`` (the varied parameters, in order).
    manifest : dict
        The campaign manifest (provenance, executor, state), shown at the end.
    """
    from cosim.report.figures import img_tag  # matplotlib (Agg) only when a report is written

    report = campaign["report"]
    x, y, metric = report["x"], report["y"], report["metric"]
    verdict = verdicts(table)
    figures = []
    if metric in table.columns and x in table.columns:
        values = pd.to_numeric(table[metric], errors="coerce")
        if y is not None:
            figures.append(
                (f"{metric} over {x} × {y}", _map_figure(table, x, y, values, metric, campaign))
            )
        else:
            figures.append((f"{metric} against {x}", _line_figure(table, x, values, metric)))
    seed_key = _seed_key(campaign["keys"])
    if seed_key is not None and metric in table.columns:
        figures.append(
            (
                f"per seed: {metric} of every configuration on every {seed_key} "
                "(grey: lost before the end; a cell is one run)",
                _seed_figure(table, seed_key, campaign["keys"], metric, verdict),
            )
        )
    if x in table.columns:
        figures.append(
            (
                "verdict map: pass (flown, every threshold and default limit met, fault-free twin "
                "healthy), fail (diverged, a threshold or default limit missed, or the twin "
                "unhealthy), "
                "run failed (crashed or worker lost)",
                _verdict_figure(table, x, y, verdict, campaign),
            )
        )

    counts = verdict.value_counts()
    parts = [
        f"<h1>Campaign {html.escape(str(campaign['name']))}</h1>",
        f"<p>{html.escape(str(campaign.get('description', '')))}</p>",
        "<table>",
        _tr("base scenario", campaign["scenario"]),
        _tr("runs", len(table)),
        _tr("sampler", campaign["sampler"]),
        _tr("varied", ", ".join(campaign["keys"])),
        _tr("fixed overrides", campaign["overrides"]),
        *(_tr(v, int(counts.get(v, 0))) for v in VERDICTS),
        "</table>",
    ]
    if metric not in table.columns:
        parts.append(
            f"<p><b>No run reported the metric {html.escape(metric)}</b>; no envelope figure.</p>"
        )
    for title, png in figures:
        parts.append(f"<h2>{html.escape(title)}</h2>{img_tag(png, title)}")
    parts.append(_reasons_table(table[verdict == "fail"], campaign["keys"]))
    failed = table[verdict == "run failed"]
    if len(failed):
        parts.append(
            "<h2>Failed runs</h2><table><tr><th>run</th>"
            + "".join(f"<th>{html.escape(k)}</th>" for k in campaign["keys"])
            + "<th>reason</th></tr>"
        )
        for _, row in failed.head(100).iterrows():
            parts.append(
                "<tr>"
                + "".join(
                    f"<td>{html.escape(str(row.get(c, '')))}</td>"
                    for c in ["run_id", *campaign["keys"], "reason"]
                )
                + "</tr>"
            )
        parts.append("</table>")
    parts.append(
        "<h2>Provenance</h2><table>"
        + _tr("campaign hash", campaign["campaign_hash"])
        + _tr("git revision", manifest.get("provenance", {}).get("git_revision", ""))
        + _tr("executor", manifest.get("executor", ""))
        + _tr("state", manifest.get("state", ""))
        + "</table>"
    )
    style = (
        "body{font-family:sans-serif;max-width:1000px;margin:2em auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px "
        "6px;text-align:left}"
    )
    text = (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>Campaign "
        f"{html.escape(str(campaign['name']))}</title><style>{style}</style></head><body>"
        + "\n".join(parts)
        + "</body></html>\n"
    )
    write_text_atomic(path, text)


def _reasons(row):
    """The row's failure reasons (a JSON list in the row, as cosim.campaign.worker flattens it)."""
    import json

    text = row.get("failure_reasons")
    if _missing(text):
        return []
    try:
        value = json.loads(text) if isinstance(text, str) else list(text)
    except ValueError:
        return [str(text)]
    return [str(v) for v in value] if isinstance(value, list) else [str(value)]


def _reasons_table(failing, keys):
    """The runs that flew and failed their verdict, each with why (the first 100)."""
    if not len(failing):
        return ""
    rows = [
        "<h2>Runs that failed their verdict</h2><table><tr><th>run</th>"
        + "".join(f"<th>{html.escape(k)}</th>" for k in keys)
        + "<th>why</th></tr>"
    ]
    for _, row in failing.head(100).iterrows():
        why = "<br>".join(html.escape(r) for r in _reasons(row)) or html.escape(
            str(row.get("reason", ""))
        )
        rows.append(
            "<tr>"
            + "".join(f"<td>{html.escape(str(row.get(c, '')))}</td>" for c in ["run_id", *keys])
            + f"<td>{why}</td></tr>"
        )
    rows.append("</table>")
    return "".join(rows)


def _map_figure(table, x, y, values, metric, campaign):
    import matplotlib.pyplot as plt

    from cosim.report.figures import png_bytes  # sets the Agg backend first

    fig, ax = plt.subplots(figsize=(7, 5))
    # A run lost before the end says little through its metric (airframe and twin lost together
    # read 0 deviation): the cells show the runs flown to the end, and how many were lost.
    if campaign["sampler"]["kind"] == "grid":
        xs, ys, grid, n_lost, n_runs = map_cells(table, x, y, values)
        cmap = plt.get_cmap("viridis").with_extremes(
            bad="lightgrey"
        )  # grey: every run of the cell lost
        mesh = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap)
        _categorical_axes(ax, xs, ys)
        for (i, j), v in np.ndenumerate(grid):
            text = f"{v:.3g}" if math.isfinite(v) else ""
            if n_lost[i, j]:
                text += f"\n{int(n_lost[i, j])}/{int(n_runs[i, j])} lost" if text else "all lost"
            light = not math.isfinite(v) or mesh.norm(v) > 0.6  # dark text on grey and on yellow
            ax.text(j, i, text, ha="center", va="center", color="k" if light else "w", fontsize=8)
    else:
        lost = _lost(table)
        mesh = ax.scatter(table[x][~lost], table[y][~lost], c=values[~lost], cmap="viridis", s=30)
        ax.scatter(table[x][lost], table[y][lost], marker="x", c="k", s=30, label="lost")
        if lost.any():
            ax.legend(loc="upper left", bbox_to_anchor=(1.25, 1.0), fontsize=8)
    fig.colorbar(
        mesh, ax=ax, label=metric + " (runs flown to the end)" + _worst_note(campaign, x, y)
    )
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    return png_bytes(fig)


def _verdict_figure(table, x, y, verdict, campaign):
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from cosim.report.figures import png_bytes  # sets the Agg backend first

    code = verdict.map({v: i for i, v in enumerate(VERDICTS)}).astype(float)
    fig, ax = plt.subplots(figsize=(7, 5))
    cmap = ListedColormap(_VERDICT_COLOURS)
    if y is not None and campaign["sampler"]["kind"] == "grid":
        xs, ys, grid = _worst_grid(table[x], table[y], code)
        ax.imshow(
            grid, origin="lower", aspect="auto", cmap=cmap, vmin=-0.5, vmax=len(VERDICTS) - 0.5
        )
        _categorical_axes(ax, xs, ys)
    else:
        ys = table[y] if y is not None else np.zeros(len(table))
        ax.scatter(table[x], ys, c=code, cmap=cmap, vmin=-0.5, vmax=len(VERDICTS) - 0.5, s=40)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in _VERDICT_COLOURS]
    ax.legend(handles, VERDICTS, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_xlabel(x)
    ax.set_ylabel(y or "")
    ax.set_title("verdict" + _worst_note(campaign, x, y))
    fig.tight_layout()
    return png_bytes(fig)


#: Configurations drawn in the per-seed figure at most (the rest are said to be left out).
SEED_FIGURE_MAX_ROWS = 80


def _seed_key(keys):
    """The campaign parameter that varies a seed (a key, or a linked ``a+b`` key, one of whose
    parts ends in ``seed``), or None."""
    for key in keys:
        if any(part.split(".")[-1].endswith("seed") for part in str(key).split("+")):
            return key
    return None


def seed_cells(table, seed_key, keys, metric):
    """The per-seed figure's cells: one row per configuration (the values of the other keys), one
    column per seed; the metric of each run flown to the end (NaN where it was lost) and whether it
    was lost.

    Returns
    -------
    labels, seeds, values, lost
        ``labels``: a text per configuration ("key=value, ..."), ``seeds`` sorted, ``values`` and
        ``lost`` arrays (configurations x seeds; ``lost`` is None where no run was flown).
    """
    others = [k for k in keys if k != seed_key]
    seeds = sorted(set(table[seed_key]))
    configs = []
    for _, row in table.iterrows():
        config = tuple(str(row[k]) for k in others)
        if config not in configs:
            configs.append(config)
    values = np.full((len(configs), len(seeds)), np.nan)
    lost = np.full((len(configs), len(seeds)), None, dtype=object)
    metric_values = pd.to_numeric(table[metric], errors="coerce")
    lost_flags = _lost(table)
    for (_, row), v, was_lost in zip(table.iterrows(), metric_values, lost_flags):
        i = configs.index(tuple(str(row[k]) for k in others))
        j = seeds.index(row[seed_key])
        lost[i, j] = bool(was_lost)
        if not was_lost:
            values[i, j] = v
    labels = [
        ", ".join(f"{k.split('.')[-1]}={v}" for k, v in zip(others, config)) for config in configs
    ]
    return labels, seeds, values, lost


def _seed_figure(table, seed_key, keys, metric, verdict):
    import matplotlib.pyplot as plt

    from cosim.report.figures import png_bytes  # sets the Agg backend first

    labels, seeds, values, lost = seed_cells(table, seed_key, keys, metric)
    shown = min(len(labels), SEED_FIGURE_MAX_ROWS)
    fig, ax = plt.subplots(figsize=(8.5, 1.0 + 0.22 * shown))
    cmap = plt.get_cmap("viridis").with_extremes(bad="lightgrey")
    mesh = ax.imshow(
        np.ma.masked_invalid(values[:shown]), aspect="auto", cmap=cmap, interpolation="nearest"
    )
    for (i, j), v in np.ndenumerate(values[:shown]):
        text = f"{v:.2g}" if math.isfinite(v) else ("lost" if lost[i, j] else "")
        light = not math.isfinite(v) or mesh.norm(v) > 0.6
        ax.text(j, i, text, ha="center", va="center", color="k" if light else "w", fontsize=6)
    ax.set_xticks(range(len(seeds)), [str(s) for s in seeds])
    ax.set_yticks(range(shown), labels[:shown], fontsize=6)
    ax.set_xlabel(seed_key)
    title = f"{metric} per configuration and seed"
    if shown < len(labels):
        title += f" (first {shown} of {len(labels)} configurations)"
    ax.set_title(title, fontsize=8)
    fig.colorbar(mesh, ax=ax, label=metric + " (runs flown to the end)")
    fig.tight_layout()
    return png_bytes(fig)


def _line_figure(table, x, values, metric):
    import matplotlib.pyplot as plt

    from cosim.report.figures import png_bytes  # sets the Agg backend first

    fig, ax = plt.subplots(figsize=(7, 4))
    order = np.argsort(pd.to_numeric(table[x], errors="coerce").to_numpy())
    ax.plot(table[x].to_numpy()[order], values.to_numpy()[order], "o-")
    ax.set_xlabel(x)
    ax.set_ylabel(metric)
    ax.grid(True, alpha=0.3)
    return png_bytes(fig)


def _worst_grid(xcol, ycol, values):
    """Distinct x and y values (sorted) and the largest value per (y, x) cell (NaN where none)."""
    xs, ys = sorted(set(xcol)), sorted(set(ycol))
    grid = np.full((len(ys), len(xs)), np.nan)
    for xv, yv, v in zip(xcol, ycol, values):
        if _missing(v):
            continue
        i, j = ys.index(yv), xs.index(xv)
        grid[i, j] = v if math.isnan(grid[i, j]) else max(grid[i, j], v)
    return xs, ys, grid


def map_cells(table, x, y, values):
    """The envelope map's cells of a grid campaign: distinct ``x`` and ``y`` values (sorted), the
    worst ``values`` per (y, x) cell over the runs flown to the end (NaN where every run was lost),
    and per
    cell the number of runs lost (status other than "ok") and of runs."""
    lost = _lost(table)
    xs, ys, worst = _worst_grid(table[x], table[y], pd.Series(values).where(~lost))
    _, _, n_lost = _count_grid(table[x], table[y], lost)
    _, _, n_runs = _count_grid(table[x], table[y], np.ones(len(table), bool))
    return xs, ys, worst, n_lost, n_runs


def _lost(table):
    """Per run: not flown to the end (status other than "ok")."""
    return (table["status"] != "ok").to_numpy() if "status" in table else np.zeros(len(table), bool)


def _count_grid(xcol, ycol, flags):
    """Distinct x and y values (sorted) and the number of true ``flags`` per (y, x) cell."""
    xs, ys = sorted(set(xcol)), sorted(set(ycol))
    grid = np.zeros((len(ys), len(xs)))
    for xv, yv, flag in zip(xcol, ycol, flags):
        grid[ys.index(yv), xs.index(xv)] += bool(flag)
    return xs, ys, grid


def _categorical_axes(ax, xs, ys):
    ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, (int, float)) else str(v) for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, (int, float)) else str(v) for v in ys])


def _worst_note(campaign, x, y):
    """Grid cells show the worst over the other parameters; a sample's scatter shows every point."""
    others = [k for k in campaign["keys"] if k not in (x, y)]
    return (
        f" (worst over {', '.join(others)})"
        if others and campaign["sampler"]["kind"] == "grid"
        else ""
    )


def _missing(value):
    return value is None or (isinstance(value, float) and math.isnan(value))


def _tr(label, value):
    return f"<tr><th>{html.escape(str(label))}</th><td>{html.escape(str(value))}</td></tr>"
