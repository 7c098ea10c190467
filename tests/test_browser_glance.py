"""The night's pages read at a glance, measured in headless Chromium at 1400 x 900 px (issue 23).

- The index: each scenario on one line (every row shorter than two text lines), its deciding
  reason shown whole (not clipped), nothing wider than the window; the columns sort on a click;
  a reason's <details> opens to every reason. Measured on the session's short night (its index,
  flown in this session) and on the index rendered from a recorded summary of
  ``cosim nightly scenarios/realistic`` (tests/data/realistic_night.json: eight 60 s flights, six
  lost with their fault-free twin, reasons up to eleven long; recorded because flying it costs a
  minute or more here; how it was recorded is in its ``recorded`` key).
- The run report: the verdict and the deciding figures inside the first screen (their boxes'
  bottoms above 900 px), for a failing and a passing case of the short night.

Each page loads in a frame of a checker page whose script measures the frame's DOM
(getBoundingClientRect) after load and writes the result into its own DOM, which ``--dump-dom``
prints (file pages share one origin with --allow-file-access-from-files). Budget: five browser
loads (~1-2 s each) beside the shared night.
"""

import json
import re
from pathlib import Path

import pytest
from test_browser_reports import CHROMIUM, checker_result
from test_nightly_helpers import summary

# Not in `make test-fast` (issue 22): headless Chromium loads beside the shared night.
pytestmark = pytest.mark.slow

WIDTH_PX, HEIGHT_PX = 1400, 900
DATA = Path(__file__).parent / "data"

CHECKER = """<!DOCTYPE html><html><body style="margin:0"><pre id="result">pending</pre>
<iframe id="page" src="{url}" width="{width}" height="{height}" style="border:0"></iframe>
<script>
document.getElementById('page').addEventListener('load', function () {{
  const d = this.contentDocument;
  const out = {{}};
  try {{ {probe} }} catch (e) {{ out.error = String(e); }}
  document.getElementById('result').textContent = JSON.stringify(out);
}});
</script></body></html>
"""

#: Each scenario row: its height, one text line's height (the scenario name's), and whether the
#: deciding reason is clipped; then a click on the verdict header (sorted worst first) and on the
#: scenario header twice, and the first row with <details> opened.
INDEX_PROBE = """
const rows = () => Array.from(d.querySelectorAll('#scenarios tr.scenario'));
const lineOf = function (el) {
  const r = d.createRange(); r.selectNodeContents(el); return r.getBoundingClientRect().height;
};
out.page_width = d.documentElement.scrollWidth;
out.table_right = d.getElementById('scenarios').getBoundingClientRect().right;
out.rows = rows().map(function (row) {
  const why = row.querySelector('td.why summary, td.why .one');
  return {
    name: row.cells[0].textContent,
    height: row.getBoundingClientRect().height,
    line: lineOf(row.cells[0]),
    reason: why ? why.textContent : null,
    reason_clipped: why ? why.scrollWidth > why.clientWidth + 1 : null,
    reason_right: why ? why.getBoundingClientRect().right : null,
  };
});
const heads = d.querySelectorAll('#scenarios thead th');
heads[1].click();
out.by_verdict = rows().map(r => r.getAttribute('data-status'));
heads[0].click();
out.by_name = rows().map(r => r.cells[0].textContent);
heads[0].click();
out.by_name_desc = rows().map(r => r.cells[0].textContent);
const first = d.querySelector('#scenarios tr.scenario details');
if (first) {
  const row = first.closest('tr');
  const before = row.getBoundingClientRect().height;
  first.open = true;
  out.opened = {name: row.cells[0].textContent, before: before,
                after: row.getBoundingClientRect().height,
                items: first.querySelectorAll('li').length};
}
"""

#: Where the verdict, the deciding reason and the deciding figures are on the report's page.
REPORT_PROBE = """
const box = function (id) {
  const e = d.getElementById(id); if (!e) return null;
  const r = e.getBoundingClientRect(); return {top: r.top, bottom: r.bottom, text: e.textContent};
};
out.verdict = box('verdict');
out.reason = box('deciding-reason');
out.figures = box('deciding-figures');
out.first_figure = (function () { const img = d.querySelector('img'); return img ?
  img.getBoundingClientRect().top : null; })();
out.thresholds_open = d.getElementById('thresholds') ? d.getElementById('thresholds').open : null;
out.viewport = d.defaultView.innerHeight;
"""


def measure(page, probe, tmp_path):
    """Load ``page`` at WIDTH_PX x HEIGHT_PX in headless Chromium; return what ``probe`` found."""
    assert CHROMIUM.exists(), (
        "headless Chromium is missing: run `make browser` (installs Debian's chromium)"
    )
    checker = tmp_path / f"measure_{page.stem}_{abs(hash(probe)) % 10**6}.html"
    checker.write_text(
        CHECKER.format(url=page.resolve().as_uri(), width=WIDTH_PX, height=HEIGHT_PX, probe=probe),
        encoding="utf-8",
    )
    result = checker_result(
        checker,
        tmp_path / "chromium-profile",
        [f"--window-size={WIDTH_PX + 100},{HEIGHT_PX + 200}"],
    )
    seen = json.loads(
        result.replace("&quot;", '"')
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&")
    )
    assert "error" not in seen, seen.get("error")
    return seen


def _assert_one_line_each(seen, scenarios):
    from cosim.report.deciding import night_reasons, short_reason

    by_name = {s["name"]: s for s in scenarios}
    assert sorted(r["name"] for r in seen["rows"]) == sorted(by_name)
    assert seen["page_width"] <= WIDTH_PX and seen["table_right"] <= WIDTH_PX
    for row in seen["rows"]:
        # One line: a second line of text in any cell would make the row at least two lines tall.
        assert 0 < row["line"] and row["height"] < 2 * row["line"], row
        reasons = night_reasons(by_name[row["name"]])
        if reasons:
            assert row["reason"] == short_reason(reasons), row
        if row["reason"]:  # the deciding reason (a passing row: its note) shown whole
            assert row["reason_clipped"] is False and row["reason_right"] <= WIDTH_PX, row
    return by_name


def _assert_sorts_and_opens(seen, by_name):
    from cosim.report.deciding import night_reasons
    from cosim.report.index_table import VERDICT_RANK

    ranks = [VERDICT_RANK[s] for s in seen["by_verdict"]]
    assert ranks == sorted(ranks)
    assert seen["by_name"] == sorted(by_name) and seen["by_name_desc"] == sorted(by_name)[::-1]
    opened = seen["opened"]
    assert opened["after"] > opened["before"]
    assert opened["items"] == len(night_reasons(by_name[opened["name"]]))


@pytest.fixture(scope="module")
def night(short_night):
    assert short_night["proc"].returncode == 1, short_night["proc"].stderr
    return short_night["out"]


def test_short_night_index_one_line_per_scenario(night, tmp_path):
    seen = measure(night / "index.html", INDEX_PROBE, tmp_path)
    data, _ = summary(night)
    by_name = _assert_one_line_each(seen, data["scenarios"])
    _assert_sorts_and_opens(seen, by_name)


def test_realistic_night_index_one_line_per_scenario(tmp_path):
    from cosim.report.nightly_index import write_index

    recorded = json.loads((DATA / "realistic_night.json").read_text(encoding="utf-8"))
    page = tmp_path / "index.html"
    write_index(page, recorded["summary"], recorded["trends"], [])
    seen = measure(page, INDEX_PROBE, tmp_path)
    scenarios = recorded["summary"]["scenarios"]
    by_name = _assert_one_line_each(seen, scenarios)
    assert len(seen["rows"]) == 8
    # The lost flights read as lost, and their deviation from the lost twin is not a 0.
    text = page.read_text(encoding="utf-8")
    lost = [s for s in scenarios if s["run_status"] != "ok"]
    assert lost and text.count("n/a: both flights lost") == len(lost)
    # Self-contained: nothing loaded from elsewhere (the sparklines are inline SVG, the script
    # inline, the links relative).
    assert not re.search(r'(?:src|href)="(?:https?:|//)', text) and "<script src" not in text
    _assert_sorts_and_opens(seen, by_name)


@pytest.mark.parametrize("case", ["broken", "clean_a"])
def test_run_report_answers_in_the_first_screen(night, tmp_path, case):
    _, by_name = summary(night)
    seen = measure(night / by_name[case]["report"], REPORT_PROBE, tmp_path)
    assert seen["viewport"] == HEIGHT_PX
    for part in ("verdict", "figures"):
        assert seen[part] is not None and 0 <= seen[part]["top"] < seen[part]["bottom"] <= HEIGHT_PX
    if case == "broken":
        assert seen["verdict"]["text"].startswith("FAILED")
        assert seen["reason"] is not None and seen["reason"]["bottom"] <= HEIGHT_PX
        assert "fpa_max_error_deg" in seen["reason"]["text"]
    else:
        assert seen["verdict"]["text"] == "PASSED" and seen["reason"] is None
    # The answer comes before the first figure, and the full thresholds table is collapsed.
    assert seen["first_figure"] is None or seen["figures"]["bottom"] < seen["first_figure"]
    assert seen["thresholds_open"] is False
