"""Bad files and values are one line and exit 2, never a traceback (issue 24, class 3), and the
wording fixes found beside them; through the real CLI, every byte around unchanged and nothing left
in the temporary directory."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from reliability_helpers import assert_refused, run_cli, snapshot

from cosim import PROJECT_ROOT

HEAD = '[scenario]\nname = "bad"\nverifies = "a bad file"\nduration_s = 1.0\n'
STATESPACE = (
    '[controller]\nkind = "statespace"\nsystem = "{system}"\ninputs = ["fpa_error_rad"]\n'
    'outputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]\n'
)


@pytest.fixture
def work(tmp_path):
    folder = tmp_path / "work"
    folder.mkdir()
    (folder / "keep.txt").write_text("a user's file", encoding="utf-8")
    return folder


def _refused(work, argv, *words, cwd=None):
    tmp = work.parent / "tmp"
    before = snapshot(work)
    proc = run_cli(*argv, tmpdir=tmp, cwd=cwd or work)
    line = assert_refused(proc, *words)
    assert snapshot(work) == before
    assert list(tmp.iterdir()) == []
    return line


def _scenario(work, text, name="bad.toml"):
    (work / name).write_text(HEAD + text, encoding="utf-8")
    return name


def test_a_600_deep_nested_array_is_one_line(work):
    name = _scenario(work, "[thresholds]\nx = " + "[" * 600 + "]" * 600 + "\n")
    _refused(work, ["run", name, "--out", "out"], "bad.toml", "nested too deeply")


def test_an_npz_with_the_zip_magic_that_is_not_a_zip(work):
    (work / "sys.npz").write_bytes(b"PK\x03\x04 and then not a zip at all")
    name = _scenario(work, STATESPACE.format(system="sys.npz"))
    _refused(work, ["run", name, "--out", "out"], "controller.system", "not a readable .npz")


def test_an_npz_that_is_a_directory_or_a_fifo_is_named_so(work):
    (work / "dir.npz").mkdir()
    os.mkfifo(work / "fifo.npz")
    name = _scenario(work, STATESPACE.format(system="dir.npz"))
    _refused(work, ["run", name, "--out", "out"], "is a directory")
    name = _scenario(work, STATESPACE.format(system="fifo.npz"), "fifo.toml")
    _refused(work, ["run", name, "--out", "out"], "is a FIFO, not a regular file")
    (work / "device.npz").symlink_to("/dev/null")
    name = _scenario(work, STATESPACE.format(system="device.npz"), "device.toml")
    _refused(work, ["run", name, "--out", "out"], "is a character device, not a regular file")
    # a .toml system file (and a profile, a scenario: the same reader) says the same
    (work / "device_sys.toml").symlink_to("/dev/null")
    name = _scenario(work, STATESPACE.format(system="device_sys.toml"), "device2.toml")
    _refused(work, ["run", name, "--out", "out"], "is a character device, not a regular file")


def test_a_profile_that_is_a_folder_or_a_fifo_is_named_so(work, monkeypatch):
    # Profiles are plain names under the project's profiles/, so the folder is moved here (in
    # process) rather than a folder made inside the checkout.
    from cosim.config import scenario as scenario_module
    from cosim.infra.errors import ScenarioError

    profiles = work / "profiles"
    profiles.mkdir()
    (profiles / "folder.toml").mkdir()
    os.mkfifo(profiles / "fifo.toml")
    monkeypatch.setattr(scenario_module, "PROFILES_DIR", profiles)
    for name, words in (("folder", "is a directory"), ("fifo", "is a FIFO, not a regular file")):
        path = work / f"{name}_profile.toml"
        path.write_text(HEAD + f'profile = "{name}"\n', encoding="utf-8")
        with pytest.raises(ScenarioError) as info:
            scenario_module.load_scenario(path)
        assert words in str(info.value) and f"{name}.toml" in str(info.value), str(info.value)


@pytest.mark.parametrize("order", [201, 1000])
def test_an_npz_too_large_is_refused_before_it_is_inflated(work, order):
    A = np.zeros((order, order))  # compresses to a few kB; 8 MB inflated at 1000 states
    np.savez_compressed(work / "big.npz", A=A, B=np.zeros((order, 1)), C=np.zeros((3, order)),
                        D=np.zeros((3, 1)))  # fmt: skip
    name = _scenario(work, STATESPACE.format(system="big.npz"))
    line = _refused(work, ["run", name, "--out", "out"], "controller.system")
    assert "limit" in line or "at most 200" in line


def test_a_boolean_dt_is_not_one_second(work):
    (work / "sys.toml").write_text(
        'time = "discrete"\ndt_s = true\nD = [[0.0], [0.0], [0.0]]\n', encoding="utf-8"
    )
    name = _scenario(work, STATESPACE.format(system="sys.toml"))
    _refused(work, ["run", name, "--out", "out"], "sys.toml", "dt_s", "not a boolean")
    np.savez(work / "sys.npz", D=np.zeros((3, 1)), dt_s=np.array(True))
    name = _scenario(work, STATESPACE.format(system="sys.npz"), "npz.toml")
    _refused(work, ["run", name, "--out", "out"], "sys.npz", "dt_s", "not a boolean")


def test_a_rate_that_is_a_string_is_named_so(work):
    (work / "law.py").write_text(
        "class Law:\n    input_names = ('vtas_mps',)\n\n    def __init__(self, rate_hz):\n"
        "        self.rate_hz = str(rate_hz)\n\n    def new_context(self, inputs0):\n"
        "        return self\n",
        encoding="utf-8",
    )
    name = _scenario(work, '[controller]\nkind = "python"\nclass = "law:Law"\n')
    line = _refused(work, ["run", name, "--out", "out"], "controller.class", "not a number of Hz")
    assert "the scenario's" not in line


def test_schema_to_a_full_disk_is_one_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT), "TMPDIR": str(tmp_path)}
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [sys.executable, "-m", "cosim", "schema", "scenario"],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            timeout=120,
        )
    assert_refused(proc, "standard output cannot be written", "No space left")
    assert list(tmp_path.iterdir()) == []


# Slow: the synthesis runs eight CLARABEL solves to their iteration limit (~20 s of CPU) first.
@pytest.mark.slow
def test_weights_inside_their_bounds_the_synthesis_cannot_meet(work, tmp_path, monkeypatch):
    # [0.001, 1000] solves since issue 20's regularized CLARABEL retry; [0.001, 0.001], inside the
    # same bounds, still ends in CLARABEL's solver_error (measured 22 Dec 2026).
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "designs"))  # a failure of its own
    name = _scenario(
        work, '[controller]\ngains = "synthesized"\nallocation_weights = [0.001, 0.001]\n'
    )
    _refused(work, ["run", name, "--out", "out"], "controller.allocation_weights")
    (entry,) = (tmp_path / "designs").glob("*.json")  # the reason is kept by its design hash
    assert "solver_error" in json.loads(entry.read_text(encoding="utf-8"))["failure"]
    _refused(  # the same design: refused from that record, with the same reason
        work,
        ["design", "--allocation-weights", "0.001", "0.001", "--out", "d.json"],
        "--allocation-weights",
        "cannot be built",
        "solver_error",
    )


@pytest.mark.parametrize(
    "value",
    [
        "[0.0, -0.03, 1.2 + 1j]",  # a Python complex
        "np.array([0.0, -0.03, 1.2 + 1e-3j])",  # numpy's: once copied in, imaginary part dropped
        "[0.0, -0.03, np.complex128(1.2)]",  # a complex zero imaginary part is still complex
    ],
)
def test_a_complex_return_is_named_so(work, value):
    (work / "law.py").write_text(
        "import numpy as np\n\n\nclass Law:\n    input_names = ('vtas_mps',)\n\n"
        "    def __init__(self, rate_hz):\n        self.rate_hz = rate_hz\n\n"
        "    def new_context(self, inputs0):\n        return self\n\n"
        f"    def step(self, t_s, inputs):\n        return {value}\n",
        encoding="utf-8",
    )
    name = _scenario(
        work, '[controller]\nkind = "python"\nclass = "law:Law"\nsignals = "absolute"\n'
    )
    proc = run_cli("run", name, "--out", "out", "--no-report", tmpdir=work.parent / "tmp", cwd=work)
    assert proc.returncode == 1, proc.stderr
    assert "ComplexWarning" not in proc.stderr
    manifest = json.loads((work / "out" / "manifest.json").read_text(encoding="utf-8"))
    reason = manifest["flights"]["airframe"]["reason"]
    assert "returned complex values" in reason and "not real numbers" in reason, reason
    assert "not 3 (" not in reason  # it had 3 values: the count was never the problem


@pytest.fixture(scope="module")
def flown_run(tmp_path_factory):
    """One short run folder of a shipped scenario, for explain."""
    root = tmp_path_factory.mktemp("explain_bad")
    proc = run_cli(
        "run", PROJECT_ROOT / "scenarios" / "nominal.toml", "--set", "scenario.duration_s=6.0",
        "--set", "reference.fpa=[{time_s = 1.0, fpa_deg = 1.0}]",
        "--out", root / "run", "--no-report", tmpdir=root / "tmp",
    )  # fmt: skip
    assert proc.returncode in (0, 1), proc.stderr
    return root / "run"


@pytest.mark.parametrize("edit", ["nan", "other design"])
def test_explain_refuses_a_design_that_is_not_the_one_flown(flown_run, tmp_path, edit):
    import shutil

    run = tmp_path / "work" / "run"
    shutil.copytree(flown_run, run)
    path = run / "design.json"
    design = json.loads(path.read_text(encoding="utf-8"))
    if edit == "nan":
        design["F"][0][0] = float("nan")
        manifest = json.loads((run / "manifest.json").read_text(encoding="utf-8"))
        from cosim.infra.provenance import hash_object

        manifest["design"]["hash"] = hash_object(design)  # the hash made to match: finiteness
        (run / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
        words = ["design.json", "F", "non-finite"]
    else:
        design["gains"] = "synthesized"
        words = ["design.json", "not the design the run flew"]
    path.write_text(json.dumps(design), encoding="utf-8")
    _refused(tmp_path / "work", ["explain", run], *words)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--law", "lqr", "--out", "x.json"], ["x.json", "--out", "TOML", "name a .toml file"]),
        (["--out", "x.toml"], ["x.toml", "--out", "JSON", "name a .json file"]),
    ],
)
def test_design_out_names_the_format_it_writes(work, argv, words):
    # The LQR servo is TOML (a statespace system file), the design artifact JSON: a file named for
    # the other format is refused before anything is designed, not written in the wrong one.
    _refused(work, ["design", *argv], *words, "nothing written")
