"""One ``--out`` rule for every command that writes (issue 24, class 6), through the real CLI.

``baseline accept`` (its ``--baseline-root``/``--name`` folder), ``export-fmu --out``, ``design
--out`` (both laws) and ``bench --json`` replace only what the harness wrote, refuse anything else
(a user's file or folder, a link, a name leading out of the root) with one line and exit 2 unless
``--force``, and a relative ``--out`` is resolved before any user code runs. Every refusal leaves
every byte around as it was and nothing in the temporary directory.
"""

import json
import os
import shutil
import zipfile

import pytest
from reliability_helpers import assert_refused, run_cli, snapshot

from cosim import PROJECT_ROOT


def _night(folder):
    """A complete night whose one scenario is an expected failure: accepting it writes an empty
    baseline without flying anything."""
    folder.mkdir()
    summary = {
        "night": {"state": "complete", "id": 1, "git_revision": "test", "started_at": "now"},
        "scenarios": [{"name": "known", "expect": "fail"}],
    }
    (folder / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    return folder


@pytest.fixture
def place(tmp_path):
    """A work folder with a user's files in it, and a private temporary directory."""
    work = tmp_path / "work"
    (work / "user").mkdir(parents=True)
    (work / "user" / "notes.txt").write_text("mine", encoding="utf-8")
    (work / "mine.fmu").write_bytes(b"a user's own file")
    with zipfile.ZipFile(work / "other.fmu", "w") as z:  # another tool's FMU
        z.writestr("modelDescription.xml", "<fmiModelDescription/>")
    (work / "target.txt").write_text("link target", encoding="utf-8")
    os.symlink(work / "target.txt", work / "link.fmu")
    os.symlink(work / "user", work / "linked_dir")
    shutil.copy(PROJECT_ROOT / "scenarios" / "nominal.toml", work / "my_scenario.toml")
    (work / "user.json").write_text('{"mine": true}', encoding="utf-8")
    return {"work": work, "tmp": tmp_path / "tmp", "night": _night(tmp_path / "night")}


def _refused(place, argv, *words):
    before = snapshot(place["work"])
    proc = run_cli(*argv, tmpdir=place["tmp"], cwd=place["work"])
    line = assert_refused(proc, *words)
    assert snapshot(place["work"]) == before
    assert list(place["tmp"].iterdir()) == []
    return line


def _accept(place, *extra):
    return [
        "baseline", "accept", place["night"], "--history", place["work"].parent / "h.sqlite",
        "--baseline-root", place["work"], *extra,
    ]  # fmt: skip


@pytest.mark.slow  # eight baseline processes
@pytest.mark.parametrize(
    "name, words",
    [
        ("user", ["user", "not a baseline folder", "--force"]),
        ("linked_dir", ["linked_dir", "symbolic link"]),
        ("mine.fmu", ["mine.fmu", "is a file"]),
        ("../escaped", ["--name", "plain folder name"]),
        ("../../escaped", ["--name", "plain folder name"]),
        ("a/b", ["--name", "plain folder name"]),
        ("..", ["--name", "plain folder name"]),
        (".", ["--name", "plain folder name"]),
    ],
)
def test_baseline_accept_refuses_what_is_not_a_baseline(place, name, words):
    _refused(place, _accept(place, "--name", name), *words)
    assert not (place["work"].parent / "h.sqlite").exists()
    assert not (place["work"].parent / "escaped").exists()
    assert not (place["work"].parent.parent / "escaped").exists()


def test_baseline_accept_replaces_its_own_and_forces_into_a_users_folder(place):
    proc = run_cli(*_accept(place, "--name", "fresh"), tmpdir=place["tmp"])
    assert proc.returncode == 0, proc.stderr
    first = json.loads((place["work"] / "fresh" / "baseline.json").read_text(encoding="utf-8"))
    assert first["cosim_output"] == {"kind": "baseline"}
    proc = run_cli(*_accept(place, "--name", "fresh"), tmpdir=place["tmp"])  # its own: replaced
    assert proc.returncode == 0, proc.stderr
    assert sorted(os.listdir(place["work"] / "fresh")) == ["baseline.json", "golden"]
    proc = run_cli(*_accept(place, "--name", "user", "--force"), tmpdir=place["tmp"])
    assert proc.returncode == 0, proc.stderr
    assert (place["work"] / "user" / "notes.txt").read_text(encoding="utf-8") == "mine"
    assert (place["work"] / "user" / "baseline.json").is_file()
    assert list(place["tmp"].iterdir()) == []


@pytest.mark.parametrize(
    "out, words",
    [
        ("mine.fmu", ["mine.fmu", "not an FMU written by cosim export-fmu", "--force"]),
        ("other.fmu", ["other.fmu", "not an FMU written by cosim export-fmu"]),
        ("link.fmu", ["link.fmu", "symbolic link"]),
        ("user", ["must name a file ending in .fmu"]),
    ],
)
def test_export_fmu_refuses_a_users_file(place, out, words):
    _refused(place, ["export-fmu", "--out", out], *words)


def test_export_fmu_replaces_its_own_and_force_replaces_a_link_not_its_target(place):
    work = place["work"]
    for _ in range(2):  # the second replaces the first, which it wrote
        proc = run_cli("export-fmu", "--out", "c.fmu", tmpdir=place["tmp"], cwd=work)
        assert proc.returncode == 0, proc.stderr
    proc = run_cli("export-fmu", "--out", "link.fmu", "--force", tmpdir=place["tmp"], cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert not (work / "link.fmu").is_symlink() and zipfile.is_zipfile(work / "link.fmu")
    assert (work / "target.txt").read_text(encoding="utf-8") == "link target"
    assert list(place["tmp"].iterdir()) == []


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--law", "lqr", "--out", "my_scenario.toml"], ["my_scenario.toml", "not an LQR system"]),
        (["--law", "lqr", "--out", "x.json"], ["x.json", "TOML", ".toml suffix"]),
        (["--out", "user.json"], ["user.json", "not a design artifact"]),
        (["--out", "my_scenario.toml"], ["my_scenario.toml", "JSON", "name a .json file"]),
        (["--law", "lqr", "--out", "link.toml"], ["link.toml"]),
    ],
)
def test_design_refuses_to_overwrite_a_users_file(place, argv, words):
    os.symlink(place["work"] / "target.txt", place["work"] / "link.toml")
    _refused(place, ["design", *argv], *words)


def test_design_replaces_its_own_lqr_file(place):
    work = place["work"]
    for _ in range(2):
        proc = run_cli(
            "design", "--law", "lqr", "--out", "servo.toml", tmpdir=place["tmp"], cwd=work
        )
        assert proc.returncode == 0, proc.stderr
    proc = run_cli(
        "design", "--law", "lqr", "--out", "my_scenario.toml", "--force", tmpdir=place["tmp"],
        cwd=work,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "LQR servo" in (work / "my_scenario.toml").read_text(encoding="utf-8")


@pytest.mark.parametrize(
    "out, words", [("user", ["user", "is a folder"]), ("user.json", ["not a record"])]
)
def test_bench_json_is_checked_before_measuring(place, out, words):
    line = _refused(place, ["bench", "--quick", "--json", out], *words)
    assert "--json" in line


CHDIR_LAW = '''
import os


class Wanderer:
    """Holds the trim and changes the working directory when built and at every step."""

    def __init__(self, rate_hz, to):
        self.rate_hz, self.to = rate_hz, to
        self.input_names = ("vtas_mps",)
        os.chdir(to)

    def new_context(self, inputs0):
        return self

    def step(self, t_s, inputs):
        os.chdir(self.to)
        return [0.0, 0.0, 0.0]

    def close(self):
        pass
'''


def test_a_controller_that_changes_directory_does_not_move_the_run_folder(place):
    work = place["work"]
    elsewhere = work.parent / "elsewhere"
    elsewhere.mkdir()
    (work / "wander_law.py").write_text(CHDIR_LAW, encoding="utf-8")
    (work / "wander.toml").write_text(
        '[scenario]\nname = "wander"\nverifies = "chdir"\nduration_s = 1.0\n'
        '[controller]\nkind = "python"\nclass = "wander_law:Wanderer"\n'
        f"[controller.options]\nto = {str(elsewhere)!r}\n",
        encoding="utf-8",
    )
    proc = run_cli(
        "run", "wander.toml", "--out", "runs/wander", "--no-report", tmpdir=place["tmp"], cwd=work
    )
    assert proc.returncode in (0, 1), proc.stderr
    assert (work / "runs" / "wander" / "manifest.json").is_file()
    assert os.listdir(elsewhere) == []
    assert list(place["tmp"].iterdir()) == []


def test_nightly_junit_does_not_overwrite_a_users_file(place):
    scen = place["work"].parent / "scenarios"
    scen.mkdir()
    shutil.copy(PROJECT_ROOT / "scenarios" / "nominal.toml", scen / "nominal.toml")
    (place["work"] / "report.xml").write_text("<mine/>", encoding="utf-8")
    _refused(
        place,
        ["nightly", scen, "--out", "night", "--history", "h.sqlite", "--junit", "report.xml"],
        "report.xml",
        "not a JUnit report written by cosim nightly",
    )
