"""The nightly index and a run's report open in headless Chromium with their tables and figures.

Chromium is installed by the project's own set-up (``make browser``, part of ``make test``); this
test fails, not skips, when it is missing. Each page is loaded inside a frame of a small checker
page that reads the frame's DOM after load (file pages are one origin with
--allow-file-access-from-files) and writes what it found into its own DOM, which ``--dump-dom``
prints.

The pages are the session's shared short night (tests/conftest.py, ``short_night``: five scenarios
and a three-point validity sweep), flown once for this file and three others. Budget: three browser
loads (~1 s each) beside the shared night.
"""

import json
import re
import subprocess
from pathlib import Path

import pandas as pd
import pytest
from test_nightly_helpers import SWEEP_AMPLITUDES_DEG, summary

# Not in `make test-fast` (issue 22): the real short night's pages in a headless browser.
pytestmark = pytest.mark.slow

CHROMIUM = Path("/usr/bin/chromium")

CHECKER = """<!DOCTYPE html><html><body><pre id="result">pending</pre>
<iframe id="page" src="{url}" width="1300" height="900"></iframe>
<script>
document.getElementById('page').addEventListener('load', function () {{
  const d = this.contentDocument;
  const imgs = Array.from(d.images);
  document.getElementById('result').textContent = JSON.stringify({{
    title: d.title,
    tables: d.querySelectorAll('table').length,
    scenario_rows: d.querySelectorAll('#scenarios tr.scenario').length,
    table_rows: d.querySelectorAll('table tr').length,
    sweep_rows: d.querySelectorAll('#sweep tr').length,
    images: imgs.length,
    loaded: imgs.filter(i => i.complete && i.naturalWidth > 0 && i.naturalHeight > 0).length,
    data_images: imgs.filter(i => i.src.startsWith('data:image/png;base64,')).length,
    links: Array.from(d.querySelectorAll('#scenarios a')).map(a => a.getAttribute('href'))}});
}});
</script></body></html>
"""


def render(page, tmp_path):
    """Load ``page`` in headless Chromium; return what the checker saw in it."""
    assert CHROMIUM.exists(), (
        "headless Chromium is missing: run `make browser` (installs Debian's chromium)"
    )
    checker = tmp_path / f"check_{page.stem}.html"
    checker.write_text(CHECKER.format(url=page.resolve().as_uri()), encoding="utf-8")
    result = checker_result(checker, tmp_path / "chromium-profile")
    return json.loads(result.replace("&quot;", '"').replace("&amp;", "&"))


def checker_result(checker, profile, extra_flags=()):
    """Open the ``checker`` page in headless Chromium (a fresh ``profile`` folder, the flags this
    closed network needs, ``extra_flags``) and return the text of its ``<pre id="result">``,
    still HTML-escaped."""
    cmd = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--allow-file-access-from-files",
        *extra_flags,
        "--virtual-time-budget=10000",
        "--dump-dom",
        checker.resolve().as_uri(),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    match = re.search(r'<pre id="result">(.*?)</pre>', out.stdout, re.S)
    assert match, f"no checker output from chromium: {out.stderr[-2000:]}"
    assert match.group(1) != "pending", "the page did not finish loading in chromium"
    return match.group(1)


#: The run report and validity section opened: a case that flies and passes, as a user opens first.
CASE = "clean_a"


@pytest.fixture(scope="module")
def night(short_night):
    assert short_night["proc"].returncode == 1, short_night[
        "proc"
    ].stderr  # the broken case fails it
    return short_night["out"]


def test_index_renders_its_table_and_figures(night, tmp_path):
    seen = render(night / "index.html", tmp_path)
    data, by_name = summary(night)
    assert seen["title"].startswith("cosim nightly")
    assert seen["scenario_rows"] == len(by_name) == 5
    assert seen["links"] == [s["report"] for s in data["scenarios"]] and all(
        seen["links"]
    )  # row order
    assert seen["sweep_rows"] == 1 + len(SWEEP_AMPLITUDES_DEG)  # header and the sweep points
    # the validity bar chart, the envelope figure and one trend plot per recorded metric
    assert seen["images"] >= 3 and seen["loaded"] == seen["images"] == seen["data_images"]


def test_run_report_renders_its_tables_and_figures(night, tmp_path):
    _, by_name = summary(night)
    seen = render(night / by_name[CASE]["report"], tmp_path)
    assert seen["tables"] >= 1 and seen["table_rows"] >= 2
    assert seen["images"] >= 1 and seen["loaded"] == seen["images"] == seen["data_images"]


def test_validity_section_renders(night, tmp_path):
    from cosim.report.validity_figures import validity_section_html

    _, by_name = summary(night)
    table = pd.read_parquet(night / by_name[CASE]["run_dir"] / "timeseries.parquet")
    page = tmp_path / "validity.html"
    page.write_text(
        "<!DOCTYPE html><html><head><title>validity</title></head><body>"
        + validity_section_html(table)
        + "</body></html>",
        encoding="utf-8",
    )
    seen = render(page, tmp_path)
    assert seen["tables"] == 1 and seen["images"] == 1 and seen["loaded"] == 1
