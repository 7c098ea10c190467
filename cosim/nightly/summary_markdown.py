"""A night as GitHub-flavoured markdown (``summary.md``), the kind a CI job appends to
``$GITHUB_STEP_SUMMARY``: the night's answer in one line, then one table row per scenario (verdict,
deciding reason, deciding figure, headline figures), failures first, and each case's other reasons
folded in a ``<details>`` block (GitHub renders that HTML element inside markdown).
"""

from pathlib import Path

from cosim.infra.outputs import write_text_atomic
from cosim.report.deciding import deciding_figure, headline_figures, night_reasons, short_reason

#: Verdict -> (order for the table, marker). Failures first.
ORDER = {
    "fail": (0, "❌ fail"),
    "regressed": (1, "🟠 regressed"),
    "fixed?": (2, "🟡 fixed?"),
    "xfail": (3, "⚪ expected fail"),
    "improved": (4, "🔵 improved"),
    "pass": (5, "✅ pass"),
}


def _cell(text):
    """A table cell: pipes escaped, no line breaks."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def summary_markdown(summary, index_path="index.html"):
    """The night's markdown summary as a string (``index_path``: how the text names the index)."""
    night = summary["night"]
    scenarios = sorted(
        summary["scenarios"], key=lambda s: (ORDER.get(s["status"], (9, ""))[0], s["name"])
    )
    counts = ", ".join(
        f"{ORDER.get(k, (9, k))[1]}: {v}"
        for k, v in sorted(summary["counts"].items(), key=lambda kv: ORDER.get(kv[0], (9,))[0])
    )
    answer = ("passed" if summary["exit_status"] == 0 else "**failed** (exit status 1)") + (
        "" if night["state"] == "complete" else f" — night {night['state']}: {night.get('note')}"
    )
    lines = [
        f"## cosim nightly: {answer}",
        "",
        f"Night {night['id']}, {night['started_at']}, git `{night['git_revision']}`. {counts}. "
        f"Index: `{index_path}`.",
        "",
        "| scenario | verdict | deciding reason | deciding figure | FPA max error [deg] "
        "| FPA max dev. from twin [deg] |",
        "|---|---|---|---|---|---|",
    ]
    details = []
    for s in scenarios:
        metrics = s.get("metrics") or {}
        reasons = night_reasons(s)
        figure = deciding_figure(metrics, reasons, s.get("run_status"))
        headline = headline_figures(metrics, s.get("run_status"))
        lines.append(
            "| "
            + " | ".join(
                _cell(c)
                for c in (
                    f"`{s['name']}`",
                    ORDER.get(s["status"], (9, s["status"]))[1],
                    short_reason(reasons)
                    or "; ".join(f"note: {n}" for n in s.get("notes") or [])
                    or "—",
                    "—" if figure is None else f"{figure['label']} {figure['text']}",
                    headline[0]["text"],
                    headline[1]["text"],
                )
            )
            + " |"
        )
        if len(reasons) > 1:
            details.append(
                f"<details><summary>{s['name']}: {len(reasons)} reasons</summary>\n\n"
                + "\n".join(f"- {r}" for r in reasons)
                + "\n\n</details>"
            )
    if details:
        lines += ["", *details]
    return "\n".join(lines) + "\n"


def write_summary_markdown(path, summary):
    """Write ``summary.md`` atomically."""
    write_text_atomic(Path(path), summary_markdown(summary))
