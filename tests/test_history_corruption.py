"""A damaged nightly history: refused up front and left untouched; damaged mid-night, the night's
results are kept and the night says it did not complete.

Every history here is a real one, written by a real night on the JSBSim airframe: a copy of the
session's shared short night's (tests/conftest.py, ``short_night``), which only needs to be a sound
history with a night's rows in it. The night this file flies itself, damaged midway, flies two
shipped scenarios shortened to 20 s: nominal and stab_runaway, whose runaway starts at 15 s. Budget:
that night (~30 s on two workers) plus a few one-second refusals, beside the shared night.
"""

import json
import shutil
import sqlite3
import subprocess
import sys

import pytest
from shortened import copy_shortened
from test_nightly_helpers import cosim

from cosim import PROJECT_ROOT

# Not in `make test-fast` (issue 22): the real short night and its history.
pytestmark = pytest.mark.slow

#: 20 s keeps the first FPA step (5 s) and the runaway (15 s) of the shipped cases and flies in a
# few s.
DURATION_S = 20.0


@pytest.fixture(scope="module")
def real_night(short_night, tmp_path_factory):
    """A real night's history (copied here from the shared night's) and output folder, and a
    scenario
    folder of two shortened shipped cases for the nights this file starts."""
    root = tmp_path_factory.mktemp("history_corruption")
    history = root / "history.sqlite"
    shutil.copy(short_night["history"], history)
    scen = copy_shortened(["nominal", "stab_runaway"], root / "scenarios", DURATION_S)
    return {"root": root, "scen": scen, "history": history, "out": short_night["out"]}


def _page_size_and_root(path, table):
    """The page size of the SQLite file and the root b-tree page number of ``table``."""
    db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        page_size = db.execute("PRAGMA page_size").fetchone()[0]
        root = db.execute("SELECT rootpage FROM sqlite_master WHERE name = ?", (table,)).fetchone()[
            0
        ]
    finally:
        db.close()
    return page_size, root


def _damage_page(path, table):
    """Overwrite the root b-tree page of ``table`` with a byte pattern no page type starts with."""
    page_size, root = _page_size_and_root(path, table)
    with open(path, "r+b") as fh:
        fh.seek((root - 1) * page_size)  # pages are numbered from 1
        fh.write(b"\xa5" * page_size)  # 0xA5 is not a b-tree page type (2, 5, 10, 13)


def _garbage_header(path):
    data = bytearray(path.read_bytes())
    data[:100] = b"not a database header, " * 4 + b"!" * 8  # the 100-byte SQLite header
    path.write_bytes(bytes(data))


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _results_page(path):
    _damage_page(path, "results")


CORRUPTIONS = {
    "garbage header": (_garbage_header, "not a SQLite database"),
    "truncated": (_truncate, "truncated"),
    "damaged results page": (_results_page, "damaged SQLite file"),
}


@pytest.mark.parametrize("kind", sorted(CORRUPTIONS))
def test_a_damaged_history_is_refused_up_front_and_left_as_it_was(real_night, tmp_path, kind):
    corrupt, reason = CORRUPTIONS[kind]
    folder = tmp_path / "hist"
    folder.mkdir()
    history = folder / "history.sqlite"
    shutil.copy(real_night["history"], history)
    corrupt(history)
    before = history.read_bytes()
    out = tmp_path / "night"

    proc = cosim("nightly", real_night["scen"], "--out", out, "--history", history, "--workers", 2)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("InputError: ") and str(history) in lines[0] and reason in lines[0]
    assert history.read_bytes() == before  # byte-identical
    assert sorted(p.name for p in folder.iterdir()) == ["history.sqlite"]  # no journal, no WAL
    assert not out.exists()  # nothing flown, no night folder

    # baseline accept opens the same history: refused the same way, and no baseline folder written.
    proc = cosim("baseline", "accept", real_night["out"], "--history", history, "--reason", "test")
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and reason in proc.stderr, proc.stderr
    assert history.read_bytes() == before
    assert sorted(p.name for p in folder.iterdir()) == ["history.sqlite"]


def test_a_sound_history_passes_the_check_and_a_foreign_database_is_refused(real_night, tmp_path):
    from cosim.infra.errors import InputError
    from cosim.nightly.history import check_history

    check_history(real_night["history"])  # the real night's file is sound
    check_history(tmp_path / "absent.sqlite")  # a missing file is created by the first night
    other = tmp_path / "other.sqlite"
    db = sqlite3.connect(other)
    db.execute("CREATE TABLE invoices (id INTEGER PRIMARY KEY, amount REAL)")
    db.commit()
    db.close()
    before = other.read_bytes()
    with pytest.raises(InputError, match="not a cosim history"):
        check_history(other)
    assert other.read_bytes() == before


def test_a_page_damaged_during_the_night_keeps_the_nights_results(real_night, tmp_path):
    """The damage is made after the night's up-front check passed, when the night prints its first
    result: the root page of the ``baselines`` table is overwritten. The night's own connection has
    not read that page yet (a night reads baselines only to draw its index), so SQLite meets the
    damage itself, in the night's read at the end, as it would meet a page damaged by the disk.
    """
    history = tmp_path / "history.sqlite"
    shutil.copy(real_night["history"], history)
    out = tmp_path / "night2"
    cmd = [
        sys.executable,
        "-m",
        "cosim",
        "nightly",
        str(real_night["scen"]),
        "--out",
        str(out),
        "--history",
        str(history),
        "--workers",
        "2",
    ]
    proc = subprocess.Popen(cmd, cwd=PROJECT_ROOT, stderr=subprocess.PIPE, text=True)
    stderr = []
    try:
        for line in proc.stderr:
            stderr.append(line)
            if line.startswith("[1/2] "):
                _damage_page(history, "baselines")
        proc.wait(timeout=300)  # a 20 s night on two workers takes ~25 s; 300 s only bounds a hang
    finally:
        if proc.poll() is None:
            proc.kill()
    text = "".join(stderr)
    assert any(line.startswith("[1/2] ") for line in stderr), text
    assert proc.returncode == 1, text  # did not complete cleanly
    assert "Traceback" not in text, text
    assert "history failed" in text and str(history) in text

    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["exit_status"] == 1
    assert str(history) in summary["history_error"] and "malformed" in summary["history_error"]
    assert summary["night"]["state"] == "partial"
    assert "history failed" in summary["night"]["note"]
    by_name = {s["name"]: s for s in summary["scenarios"]}
    assert sorted(by_name) == ["nominal", "stab_runaway"]
    for item in by_name.values():  # both flown, judged and kept
        assert item["status"] == "pass" and item["run_status"] == "ok"
        assert (out / item["run_dir"] / "timeseries.parquet").exists()
        assert (out / item["report"]).exists()
    assert "PARTIAL NIGHT" in (out / "index.html").read_text(encoding="utf-8")


#: A writer killed mid-commit: enough rows, with a one-page cache, that SQLite spills changed pages
#: into the file before the commit, so the file on its own is inconsistent and the journal is hot.
KILLED_MID_COMMIT = """
import os, sqlite3, sys
db = sqlite3.connect(sys.argv[1])
db.execute("PRAGMA cache_size = 1")
db.execute("BEGIN")
for i in range(2000):
    db.execute("INSERT INTO metric_values VALUES (?, ?, ?)", (1, f"spilled.{i}" + "x" * 200, 1.0))
os._exit(0)
"""


def test_a_history_left_mid_commit_by_a_killed_night_is_rolled_back_not_refused(
    real_night, tmp_path
):
    """The one case where the check may write: SQLite's own rollback of a hot journal (a read-only
    connection cannot do it). The file must come back to its last committed bytes, journal gone."""
    from cosim.nightly.history import check_history

    history = tmp_path / "history.sqlite"
    shutil.copy(real_night["history"], history)
    committed = history.read_bytes()
    subprocess.run([sys.executable, "-c", KILLED_MID_COMMIT, str(history)], check=True, timeout=60)
    journal = tmp_path / "history.sqlite-journal"
    assert (
        journal.exists() and history.read_bytes() != committed
    )  # a hot journal, a half-written file
    check_history(history)
    assert not journal.exists() and history.read_bytes() == committed
