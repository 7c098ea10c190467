"""The nightly index's verdict table, read at a glance: one line per scenario.

Each row: the scenario, its verdict in colour, the deciding (first) reason in a short form with
every other reason one click away (a ``<details>`` element), the deciding figure against its limit,
a sparkline of that figure over the history's complete nights (inline SVG), the headline FPA
figures ("n/a: both flights lost" rather than a deviation of 0 between two lost flights) and the
report link. Columns sort on a click (a few lines of inline script, no server, no library).
"""

import html
from collections import defaultdict

from cosim.report.deciding import (
    deciding_figure,
    finite,
    fmt,
    headline_figures,
    night_reasons,
    short_reason,
)

VERDICT_COLOURS = {
    "pass": "#cfeecf",
    "improved": "#b6e3ff",
    "regressed": "#ffd59e",
    "fail": "#ffb3b3",
    "xfail": "#e6e6e6",
    "fixed?": "#fff3a0",
}
VERDICT_LABELS = {"xfail": "expected fail"}

#: A "fixed?" row's line (its note, with what to do, is in the row's <details>).
FIXED_HEAD = "expected to fail, but flew and met every threshold: fixed?"

#: Sort order of the verdict column: the worst first.
VERDICT_RANK = {"fail": 0, "regressed": 1, "fixed?": 2, "xfail": 3, "improved": 4, "pass": 5}

CSS = """
#scenarios { width: 100%; table-layout: auto; font-size: 0.88em; }
#scenarios td { white-space: nowrap; vertical-align: top; }
#scenarios th { cursor: pointer; user-select: none; vertical-align: bottom; }
#scenarios th.sorted-asc::after { content: " ▲"; font-size: 0.7em; }
#scenarios th.sorted-desc::after { content: " ▼"; font-size: 0.7em; }
#scenarios td.verdict { font-weight: bold; }
#scenarios td.num { text-align: right; font-variant-numeric: tabular-nums; }
#scenarios td.why { width: 100%; max-width: 0; }
#scenarios .why summary, #scenarios .why .one {
  display: block; overflow: hidden; text-overflow: ellipsis; cursor: pointer; }
#scenarios .why summary::before { content: "▸ "; color: #555; }
#scenarios .why details[open] > summary::before { content: "▾ "; }
#scenarios th.figure { min-width: 5.5em; }
#scenarios .why ol, #scenarios .why p { white-space: normal; margin: 0.3em 0 0.3em 0; }
#scenarios .failed { color: #b00020; font-weight: bold; }
#scenarios .why .note { color: #555; font-style: italic; }
#scenarios .na { color: #666; font-style: italic; font-size: 0.9em; }
#scenarios .small { color: #555; font-size: 0.85em; }
svg.spark { vertical-align: middle; }
"""

#: Click a header to sort by it, again to reverse; cells sort by their data-sort value, numbers
#: as numbers. Plain DOM calls only, so the page works from a file.
SORT_SCRIPT = """
<script>
(function () {
  const table = document.getElementById('scenarios');
  if (!table) return;
  const heads = table.tHead.rows[0].cells;
  Array.from(heads).forEach(function (th, col) {
    th.addEventListener('click', function () {
      const asc = !th.classList.contains('sorted-asc');
      Array.from(heads).forEach(h => h.classList.remove('sorted-asc', 'sorted-desc'));
      th.classList.add(asc ? 'sorted-asc' : 'sorted-desc');
      const body = table.tBodies[0];
      const key = function (row) {
        const cell = row.cells[col];
        const raw = cell.hasAttribute('data-sort') ? cell.getAttribute('data-sort')
                                                   : cell.textContent.trim();
        const num = parseFloat(raw);
        return isNaN(num) ? [1, raw.toLowerCase()] : [0, num];
      };
      const rows = Array.from(body.rows);
      rows.sort(function (a, b) {
        const ka = key(a), kb = key(b);
        const c = ka[0] - kb[0] || (ka[1] < kb[1] ? -1 : ka[1] > kb[1] ? 1 : 0);
        return asc ? c : -c;
      });
      rows.forEach(r => body.appendChild(r));
    });
  });
})();
</script>
"""


def _e(value):
    return html.escape("" if value is None else str(value))


def _series(trends):
    """``(scenario, metric) -> [(night_id, value)]`` from the history's trend rows."""
    out = defaultdict(list)
    for row in trends:
        if row["value"] is not None and finite(row["value"]):
            out[(row["name"], row["metric"])].append((row["night_id"], float(row["value"])))
    return out


def sparkline(points, limit=None, width=72, height=18):
    """An inline SVG sparkline of ``points`` ([(night, value)], night order): a line, the last
    value as a dot, and the limit as a dashed red line when it is inside the drawn range."""
    if not points:
        return "<span class='na'>no history</span>"
    values = [v for _, v in points]
    lo, hi = min(values), max(values)
    # The limit is drawn when it is within 3 times the largest value, so the trend stays readable.
    if finite(limit) and min(lo, 0.0) <= limit <= 3 * abs(hi) + 1e-12:
        lo, hi = min(lo, limit), max(hi, limit)
    span = hi - lo
    pad = 3

    def xy(i, v):
        x = pad + (width - 2 * pad) * (i / (len(values) - 1) if len(values) > 1 else 0.5)
        y = height / 2 if not span else height - pad - (height - 2 * pad) * ((v - lo) / span)
        return x, y

    coords = [xy(i, v) for i, v in enumerate(values)]
    path = " ".join(f"{x:.1f},{y:.1f}" for x, y in coords)
    parts = [
        f'<svg class="spark" width="{width}" height="{height}" viewBox="0 0 {width} {height}" '
        f'role="img" aria-label="trend">',
        "<title>"
        + _e(", ".join(f"night {n}: {fmt(v)}" for n, v in points))
        + ("" if limit is None else _e(f"; limit {fmt(limit)}"))
        + "</title>",
    ]
    if finite(limit) and lo <= limit <= hi:
        y = xy(0, limit)[1]
        parts.append(
            f'<line x1="0" x2="{width}" y1="{y:.1f}" y2="{y:.1f}" stroke="#c00" '
            'stroke-dasharray="3,2" stroke-width="1"/>'
        )
    if len(coords) > 1:
        parts.append(f'<polyline points="{path}" fill="none" stroke="#246" stroke-width="1.3"/>')
    x, y = coords[-1]
    parts.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="2.2" fill="#246"/>')
    parts.append("</svg>")
    return "".join(parts)


def _reason_cell(s, reasons):
    """The deciding reason on one line; the others (and the notes) inside its <details>."""
    notes = list(s.get("notes") or [])
    if s.get("status") == "xfail":  # its one note repeats every reason; the list shows them
        notes = [n for n in notes if not n.startswith("failed as expected")]
        if s.get("expect_reason"):
            notes.insert(0, f"expected to fail: {s['expect_reason']}")
    head = short_reason(reasons) if reasons else (notes[0] if notes else "")
    rest = len(reasons) - 1 if reasons else len(notes) - 1
    title = reasons[0] if reasons else head
    if s.get("status") == "fixed?" and notes:  # the short form; the note's advice one click away
        head, title, notes, rest = FIXED_HEAD, notes[0], [FIXED_HEAD, *notes], len(notes)
    if rest <= 0 and not (reasons and notes):
        cls = "one" if reasons else "one note"  # a passing row shows its note, not a reason
        return (
            f'<td class="why" data-sort="{_e(head)}"><span class="{cls}" title="{_e(title)}">'
            f"{_e(head)}</span></td>"
        )
    body = ""
    if reasons:
        body += "<ol>" + "".join(f"<li>{_e(r)}</li>" for r in reasons) + "</ol>"
    body += "".join(f"<p class='note'>{_e(n)}</p>" for n in (notes if reasons else notes[1:]))
    cls = "" if reasons else ' class="note"'
    return (
        f'<td class="why" data-sort="{_e(head)}"><details><summary{cls} title="{_e(title)}">'
        f"{_e(head)}</summary>{body}</details></td>"
    )


def verdict_table(scenarios, trends=(), explain_cell=None):
    """The verdict table's HTML (``id="scenarios"``, rows ``tr.scenario``, in the given order).

    ``trends``: the history's rows ``{night_id, name, metric, value}`` (complete nights); the
    sparkline of each row draws its deciding figure's metric. ``explain_cell``: function of a
    scenario giving its "dominant effect" cell HTML, for a night run with ``--explain``.
    """
    series = _series(trends)
    explained = explain_cell is not None and any(s.get("explain") for s in scenarios)
    head = (
        "<thead><tr><th>scenario</th><th>verdict</th>"
        '<th title="how many reasons it failed for (click a reason for all of them)">reasons</th>'
        "<th>deciding reason</th>"
        '<th title="value against its limit">deciding figure</th><th>trend</th>'
        '<th class="figure" title="fpa_max_error_deg">max FPA error [deg]</th>'
        '<th class="figure" title="fpa_max_dev_from_nominal_deg: from the fault-free twin">'
        "max FPA dev. from twin [deg]</th>"
        + ("<th>Dominant effect (closed loop / lock-step)</th>" if explained else "")
        + "<th>report</th></tr></thead>"
    )
    rows = []
    for s in scenarios:
        status = s["status"]
        metrics = s.get("metrics") or {}
        reasons = night_reasons(s)
        figure = deciding_figure(metrics, reasons, s.get("run_status"))
        headline = headline_figures(metrics, s.get("run_status"))
        link = f'<a href="{_e(s["report"])}">report</a>' if s.get("report") else "—"
        rows.append(
            f'<tr class="scenario" data-status="{_e(status)}">'
            f'<td title="{_e(s.get("verifies"))}">{_e(s["name"])}</td>'
            f'<td class="verdict" data-sort="{VERDICT_RANK.get(status, 9)}" '
            f'style="background:{VERDICT_COLOURS.get(status, "#fff")}" '
            f'title="run {_e(s.get("run_status"))}">{_e(VERDICT_LABELS.get(status, status))}</td>'
            + f'<td class="num" data-sort="{len(reasons)}">{len(reasons) or ""}</td>'
            + _reason_cell(s, reasons)
            + _figure_cell(figure)
            + _trend_cell(s["name"], figure, series)
            + "".join(_headline_cell(f) for f in headline)
            + (f'<td class="explain">{explain_cell(s)}</td>' if explained else "")
            + f"<td>{link}</td></tr>"
        )
    return f'<table id="scenarios">{head}<tbody>{"".join(rows)}</tbody></table>' + SORT_SCRIPT


def _figure_cell(figure):
    if figure is None:
        return '<td data-sort="-1">—</td>'
    severity = figure["severity"]
    sort = "1e308" if not finite(severity) else f"{severity:.6g}"
    cls = "failed" if figure["failed"] else ""
    # A failing row's deciding reason names the metric; a passing row's figure names its own.
    label = (
        "lost at t = "
        if figure["metric"] == "status_time_s"
        else ""
        if figure["failed"]
        else f"<span class='small'>{_e(figure['metric'])}</span> "
    )
    return (
        f'<td data-sort="{sort}" title="{_e(figure["metric"])}">{label}'
        f"<span class='{cls}'>{_e(figure['text'])}</span></td>"
    )


def _trend_cell(name, figure, series):
    if figure is None:
        return "<td>—</td>"
    points = series.get((name, figure["metric"]), [])
    title = f"{figure['metric']} over the complete nights"
    return f'<td title="{_e(title)}">{sparkline(points, figure["limit"])}</td>'


def _headline_cell(f):
    if f["value"] is None and f["text"] != "n/a":
        return f'<td class="num na" data-sort="">{_e(f["text"])}</td>'
    value = f["value"]
    sort = f"{value:.6g}" if finite(value) else ""
    cls = "num failed" if f["failed"] else "num"
    title = "" if f["limit"] is None else f' title="limit {fmt(f["limit"])}"'
    return f'<td class="{cls}" data-sort="{sort}"{title}>{_e(f["text"])}</td>'
