"""Output paths that must not lose data (issue 11): what ``--out`` may replace, what it refuses,
what ``--force`` keeps, and what a kill leaves behind.

The command-line cases run real ``python -m cosim`` subprocesses on a 4 s cut of stab_runaway (the
shortest flight that still trims, flies its three flights and writes every file), so the checks
are on the real writes, the real exit status and the real stderr.
"""

import dataclasses
import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys

import pytest
from processes import signal_when

from cosim import PROJECT_ROOT
from cosim.config.scenario import load_scenario
from cosim.infra.errors import ScenarioError
from cosim.infra.outputs import (
    _host_tag,
    atomic_folder,
    atomic_path,
    clean_stale,
    exchange_paths,
    is_output,
    swap_folder,
)
from cosim.runs.run_folder import default_run_dir

# Not in `make test-fast` (issue 22): cosim run, nightly and campaign processes.
pytestmark = pytest.mark.slow

SCEN = PROJECT_ROOT / "scenarios"
#: A run takes ~5 s alone and ~15 s with its report on this 2-core machine; under the load of a full
#: suite beside other jobs it can be several times longer, hence the generous limit.
TIMEOUT_S = 300


def _cosim(*args, cwd=PROJECT_ROOT):
    return subprocess.run(
        [sys.executable, "-m", "cosim", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )


def _write_short(folder):
    """stab_runaway cut to 4 s with no reference step, named "short", written into ``folder``."""
    text = (SCEN / "stab_runaway.toml").read_text()
    text = text.replace("duration_s = 60.0", "duration_s = 4.0").split("[[reference.fpa]]")[0]
    path = folder / "short.toml"
    path.write_text(text.replace('name = "stab_runaway"', 'name = "short"'))
    return path


@pytest.fixture
def short(tmp_path):
    return _write_short(tmp_path)


@pytest.fixture(scope="module")
def previous_run(tmp_path_factory):
    """A run folder of "short" as ``cosim run`` wrote it, report.html included, flown once for the
    tests that need a previous run folder to replace or to keep; each copies it to where it wants it
    (a copy holds the same files and marker, so the harness sees the run folder it wrote)."""
    root = tmp_path_factory.mktemp("previous_run")
    proc = _cosim("run", _write_short(root), "--out", root / "run")
    assert proc.returncode in (0, 1), proc.stderr  # flown (thresholds aside)
    assert "report.html" in os.listdir(root / "run")
    return root / "run"


def _snapshot(root):
    """Every entry under ``root`` (itself included): relative path -> (mode, SHA-256 of a file's
    bytes)."""
    found = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in ["."] + dirnames + filenames:
            path = os.path.join(dirpath, name) if name != "." else dirpath
            st = os.lstat(path)
            digest = None
            if stat.S_ISREG(st.st_mode):
                with open(path, "rb") as fh:
                    digest = hashlib.sha256(fh.read()).hexdigest()
            found[os.path.relpath(path, root)] = (st.st_mode, digest)
    return found


def _user_folder(path):
    """A folder of a user's own: a file, a sub-folder with a file, and a file named like a run's."""
    path.mkdir()
    (path / "notes.txt").write_text("my notes\n")
    (path / "data").mkdir()
    (path / "data" / "flight.csv").write_bytes(bytes(range(256)) * 40)
    (path / "metrics.txt").write_text("not the harness's\n")
    return path


def _one_line(proc, *names):
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr  # one line, no traceback
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


def _no_temporaries(folder):
    return [
        n for n in os.listdir(folder) if ".cosim-" in n or n.endswith((".partial", ".tmp", ".old"))
    ]


# --- what --out refuses -----------------------------------------------------------------------


def test_a_users_folder_is_refused_and_kept_byte_for_byte(short, tmp_path):
    user = _user_folder(tmp_path / "mine")
    before = _snapshot(tmp_path)
    proc = _cosim("run", short, "--out", user, "--no-report")
    assert proc.returncode == 2
    assert "not a run folder" in _one_line(proc, user)
    assert _snapshot(tmp_path) == before  # nothing written, nothing moved


def test_a_file_as_out_is_refused_even_with_force(short, tmp_path):
    target = tmp_path / "results.txt"
    target.write_text("a user's file\n")
    before = _snapshot(tmp_path)
    for extra in ((), ("--force",)):
        proc = _cosim("run", short, "--out", target, "--no-report", *extra)
        assert proc.returncode == 2
        assert "is a file" in _one_line(proc, target)
    under = _cosim("run", short, "--out", target / "run", "--no-report")
    assert under.returncode == 2 and "is a file" in _one_line(under, target)
    assert _snapshot(tmp_path) == before


def test_a_read_only_folder_is_refused(short, tmp_path):
    locked = _user_folder(tmp_path / "locked")
    os.chmod(locked, 0o555)  # we may run as root, whom the bits do not stop: the harness reads them
    try:
        before = _snapshot(tmp_path)
        proc = _cosim("run", short, "--out", locked, "--no-report")
        assert proc.returncode == 2
        assert "read-only" in _one_line(proc, locked)
        assert _snapshot(tmp_path) == before
    finally:
        os.chmod(locked, 0o755)


def test_nightly_and_campaign_refuse_a_file_as_out_and_a_history_under_a_file(short, tmp_path):
    scenarios = tmp_path / "scenarios"
    scenarios.mkdir()
    (scenarios / "short.toml").write_text(short.read_text())
    target = tmp_path / "night.txt"
    target.write_text("a user's file\n")
    before = _snapshot(tmp_path)
    night = _cosim("nightly", scenarios, "--out", target, "--history", tmp_path / "h.sqlite")
    assert night.returncode == 2 and "is a file" in _one_line(night, target)
    history = _cosim(
        "nightly", scenarios, "--out", tmp_path / "night", "--history", target / "h.sqlite"
    )
    assert history.returncode == 2 and "--history" in _one_line(history, target)
    campaign = _cosim(
        "campaign", PROJECT_ROOT / "campaigns" / "runaway_envelope.toml", "--out", target
    )
    assert campaign.returncode == 2 and "is a file" in _one_line(campaign, target)
    assert _snapshot(tmp_path) == before  # no night folder, no history, no campaign folder


def test_design_refuses_a_folder_as_its_out_file(tmp_path):
    proc = _cosim("design", "--out", tmp_path)
    assert proc.returncode == 2 and "is a folder" in _one_line(proc, tmp_path)
    assert os.listdir(tmp_path) == []


def test_a_default_run_folder_stays_inside_reports_runs(short):
    scenario = load_scenario(short)
    assert default_run_dir(scenario) == PROJECT_ROOT / "reports" / "runs" / "short"
    for name in (".", "..", "../../x", "a/b", ""):
        with pytest.raises(ScenarioError, match="scenario.name"):
            default_run_dir(dataclasses.replace(scenario, name=name))


# --- what --out replaces, and what --force keeps ----------------------------------------------


def test_force_writes_the_run_into_a_users_folder_and_keeps_every_file(short, tmp_path):
    user = _user_folder(tmp_path / "mine")
    before = _snapshot(user)
    proc = _cosim("run", short, "--out", user, "--no-report", "--force")
    assert proc.returncode in (0, 1), proc.stderr
    after = _snapshot(user)
    assert {k: v for k, v in after.items() if k in before and k != "."} == {
        k: v for k, v in before.items() if k != "."
    }  # every file of the user's as it was
    assert {"manifest.json", "metrics.json", "design.json", "timeseries.parquet"} <= set(
        os.listdir(user)
    )
    assert _no_temporaries(user) == [] and _no_temporaries(tmp_path) == []
    # The folder is still the user's: without --force a second run refuses it instead of replacing
    # it.
    again = _cosim("run", short, "--out", user, "--no-report")
    assert again.returncode == 2 and "not a run folder" in _one_line(again, user)
    assert _snapshot(user) == after


def test_a_previous_run_folder_is_replaced(short, previous_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(previous_run, out)  # with its report.html
    assert is_output(out, "run")
    inode = os.stat(out).st_ino
    second = _cosim("run", short, "--out", out, "--no-report")
    assert second.returncode in (0, 1), second.stderr
    assert os.stat(out).st_ino != inode  # a new folder took its place
    assert sorted(os.listdir(out)) == [
        "design.json",
        "manifest.json",
        "metrics.json",
        "timeseries.parquet",
    ]
    assert sorted(os.listdir(tmp_path)) == ["run", "short.toml"]
    # A run folder is not a campaign folder: a campaign would add its files to someone's run.
    before = _snapshot(tmp_path)
    campaign = _cosim(
        "campaign", PROJECT_ROOT / "campaigns" / "runaway_envelope.toml", "--out", out
    )
    assert campaign.returncode == 2 and "run folder" in _one_line(campaign, out)
    assert _snapshot(tmp_path) == before


# --- what a kill leaves -----------------------------------------------------------------------


def _dead_pid():
    proc = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    return int(proc.stdout)


def test_a_killed_write_leaves_no_stale_partial_after_the_next_run(short, previous_run, tmp_path):
    """kill -9 of a real run while it writes its folder; the next run to the same folder removes the
    dead writer's partial folder and nothing else."""
    runs = tmp_path / "runs"
    out = runs / "short"
    runs.mkdir()
    shutil.copytree(previous_run, out)  # the folder the killed run would replace
    kept = _snapshot(out)
    (runs / ".x.partial").mkdir()  # not the harness's: no mark
    (runs / ".x.partial" / "keep.txt").write_text("mine\n")
    (runs / ".short.abcd1234.partial").mkdir()  # unmarked, though named alike

    def writing(proc):
        for name in os.listdir(runs):
            # The table is written first; the report, seconds long, follows: kill in between.
            if name.startswith(".short.cosim-") and (runs / name / "timeseries.parquet").exists():
                return runs / name
        return None

    partial, _ = signal_when(
        [sys.executable, "-m", "cosim", "run", str(short), "--out", str(out)],
        writing,
        within_s=TIMEOUT_S,
        poll_s=0.01,
        what="the run's write phase",
        exit_within_s=60,
        stderr=subprocess.DEVNULL,
    )
    assert partial.exists()  # the kill left it ...
    assert _snapshot(out) == kept  # ... and the old folder whole
    again = _cosim("run", short, "--out", out, "--no-report")
    assert again.returncode in (0, 1), again.stderr
    assert not partial.exists()
    assert sorted(os.listdir(runs)) == [".short.abcd1234.partial", ".x.partial", "short"]
    assert (runs / ".x.partial" / "keep.txt").read_text() == "mine\n"


def test_dead_writers_temporaries_are_removed_and_a_live_writers_kept(tmp_path):
    dead, host = _dead_pid(), _host_tag()
    stale_dir = tmp_path / f".out.cosim-{host}-{dead}.abc123.partial"
    stale_dir.mkdir()
    (stale_dir / "timeseries.parquet").write_bytes(b"x" * 1000)
    stale_file = tmp_path / f".out.json.cosim-{host}-{dead}.abc123.tmp"
    stale_file.write_text("{")
    live = tmp_path / f".out.cosim-{host}-{os.getppid()}.abc123.partial"  # our parent: alive
    live.mkdir()
    elsewhere = (
        tmp_path / f".out.cosim-otherhost-{dead}.abc123.partial"
    )  # another host's: unknowable
    elsewhere.mkdir()
    with atomic_folder(tmp_path / "out") as tmp:
        (tmp / "manifest.json").write_text("{}")
    assert not stale_dir.exists() and live.exists() and elsewhere.exists()
    with atomic_path(tmp_path / "out.json") as tmp:
        tmp.write_text("{}")
    assert not stale_file.exists()
    assert (tmp_path / "out.json").read_text() == "{}"


def test_a_swap_cut_between_its_two_renames_is_restored(tmp_path):
    """Where there is no exchange the previous folder is renamed away first; a kill right after
    leaves the destination missing. The next write beside it puts the folder back."""
    final = tmp_path / "run"
    with atomic_folder(final) as tmp:
        (tmp / "manifest.json").write_text(
            json.dumps({"cosim_output": {"kind": "run", "files": ["manifest.json"]}})
        )
    kept = _snapshot(final)
    os.rename(
        final, tmp_path / f".run.cosim-{_host_tag()}-{_dead_pid()}.abc123.old"
    )  # as the dead writer left it
    assert clean_stale(tmp_path, "run")
    assert _snapshot(final) == kept and os.listdir(tmp_path) == ["run"]
    os.rename(final, tmp_path / ".run.old")  # the name the old code used
    clean_stale(tmp_path, "run")
    assert _snapshot(final) == kept and os.listdir(tmp_path) == ["run"]


_POLLER = r"""
import os, sys
target, stop = sys.argv[1], sys.argv[2]
polls = misses = 0
print("ready", flush=True)
while not os.path.exists(stop):
    for _ in range(200):
        polls += 1
        misses += not os.path.exists(target)
print(polls, misses, flush=True)
"""


def test_replacing_a_folder_leaves_no_moment_without_it(tmp_path):
    """Another process watching the folder during 300 replacements never finds it missing.

    With the two renames of the old code the folder is missing for microseconds per replacement:
    measured with this watcher, 158 and 5601 missing polls in two trials of 300 replacements (0 and
    0 with the exchange).
    """
    final = tmp_path / "run"
    final.mkdir()
    (final / "manifest.json").write_text("{}")
    stop = tmp_path / "stop"
    watcher = subprocess.Popen(
        [sys.executable, "-c", _POLLER, str(final / "manifest.json"), str(stop)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert watcher.stdout.readline().strip() == "ready"
        for i in range(300):
            with atomic_folder(final) as tmp:
                (tmp / "manifest.json").write_text(json.dumps({"i": i}))
        stop.touch()
        polls, misses = map(int, watcher.stdout.readline().split())
    finally:
        watcher.kill()
        watcher.wait()
    assert json.loads((final / "manifest.json").read_text()) == {"i": 299}
    assert polls > 1000  # the watcher was looking while the folder was replaced
    assert misses == 0
    assert _no_temporaries(tmp_path) == []


def test_exchange_swaps_two_folders_in_one_step(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    ino_a, ino_b = os.stat(a).st_ino, os.stat(b).st_ino
    if not exchange_paths(a, b):
        pytest.skip("this system has no renameat2(RENAME_EXCHANGE); swap_folder uses two renames")
    assert (os.stat(a).st_ino, os.stat(b).st_ino) == (ino_b, ino_a)
    swap_folder(a, b)  # b replaced by a's folder, the old b removed
    assert os.listdir(tmp_path) == ["b"] and os.stat(b).st_ino == ino_b
