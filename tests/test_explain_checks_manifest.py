"""``cosim explain`` explains only the run its folder recorded (issue 24, class 5): the time series,
metrics, design and every controller file it reads match the SHA-256 (and row count) in the run's
manifest, else one line naming the file, exit 2, nothing written; a manifest written before the
records is refused with that reason. Through the real CLI, on short real flights."""

import hashlib
import json
import shutil

import fmu_builders as builders
import pandas as pd
import pytest
from reliability_helpers import assert_refused, run_cli, snapshot

from cosim import PROJECT_ROOT

#: A 3 s flight: the run is ~2 s, its ladder's 17 flights ~1 s.
SHORT = (
    "--set",
    "scenario.duration_s=3.0",
    "--set",
    "reference.fpa=[{time_s = 1.0, fpa_deg = 1.0}]",
)
HEAD = """[scenario]
name = "{name}"
verifies = "explain checks the files against the manifest"
duration_s = 3.0

[[reference.fpa]]
time_s = 1.0
fpa_deg = 1.0

"""
FMU = """[controller]
kind = "fmu"
fmu = "law.fmu"
[controller.inputs]
u_a = "q_rad_s"
u_b = "fpa_error_rad"
[controller.outputs]
elevator_cmd_rad = "y_gain"
stabilizer_cmd_rad = "y_gain"
epr_cmd = "y_gain"
[controller.parameters]
k = 0.0
"""
PYTHON = """[controller]
kind = "python"
class = "law:Law"
"""
LAW = """class Law:
    input_names = ("fpa_error_rad",)

    def __init__(self, rate_hz):
        self.rate_hz = rate_hz

    def new_context(self, inputs0):
        return self

    def step(self, t_s, inputs):
        return [-2.0 * inputs[0], 0.0, 0.0]
"""
STATESPACE = """[controller]
kind = "statespace"
system = "{system}"
inputs = ["fpa_error_rad"]
outputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]
"""
NONLINEAR = """import control
import numpy as np


def pitch():
    return control.NonlinearIOSystem(
        lambda t, x, u, params: np.array([u[0]]),
        lambda t, x, u, params: np.array([-(0.5 * x[0] + 2.0 * u[0]), 0.0, 0.0]),
        states=1, inputs=1, outputs=3,
    )
"""


def _fly(folder, scenario, *extra):
    proc = run_cli("run", scenario, "--out", folder / "run", "--no-report", *extra,
                   tmpdir=folder / "tmp", cwd=folder)  # fmt: skip
    assert proc.returncode in (0, 1), proc.stderr[-3000:]
    return folder / "run"


def _scenario(folder, name, controller):
    path = folder / f"{name}.toml"
    path.write_text(HEAD.format(name=name) + controller, encoding="utf-8")
    return path


def _refused(root, run, *words):
    """explain on ``run``: exit 2, one line naming ``words``; every byte under ``root`` unchanged,
    nothing left in the temporary directory."""
    before = snapshot(root)
    tmp = root.parent / "explain_tmp"
    line = assert_refused(run_cli("explain", run, "--horizon", "1", tmpdir=tmp, cwd=root), *words)
    assert snapshot(root) == before
    assert list(tmp.iterdir()) == []
    return line


def _explained(run):
    proc = run_cli("explain", run, "--horizon", "1", tmpdir=run.parent / "explain_tmp")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((run / "explain.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def nominal_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("nominal")
    return _fly(root, PROJECT_ROOT / "scenarios" / "nominal.toml", *SHORT)


@pytest.fixture
def copy(nominal_run, tmp_path):
    root = tmp_path / "work"
    shutil.copytree(nominal_run, root / "run")
    return root, root / "run"


def test_the_manifest_records_the_folders_files(nominal_run):
    manifest = json.loads((nominal_run / "manifest.json").read_text(encoding="utf-8"))
    run = manifest["recorded_files"]["run"]
    assert set(run) == {"timeseries.parquet", "metrics.json", "design.json"}
    assert run["timeseries.parquet"]["rows"] == len(
        pd.read_parquet(nominal_run / "timeseries.parquet")
    )
    assert manifest["recorded_files"]["controller"] == []  # the paper's law: its design.json


def test_a_time_series_cut_to_100_rows(copy):
    root, run = copy
    path = run / "timeseries.parquet"
    rows = len(pd.read_parquet(path))
    pd.read_parquet(path).head(100).to_parquet(path, index=False)
    _refused(root, run, "timeseries.parquet", "is not the time series the run recorded",
             f"100 rows where the run wrote {rows}")  # fmt: skip


def test_a_time_series_of_the_same_length_with_one_value_changed(copy):
    root, run = copy
    path = run / "timeseries.parquet"
    table = pd.read_parquet(path)
    table.loc[50, "plant.fpa_rad"] += 1e-9
    table.to_parquet(path, index=False)
    _refused(root, run, "timeseries.parquet", "SHA-256 differs")


def test_edited_metrics(copy):
    root, run = copy
    path = run / "metrics.json"
    metrics = json.loads(path.read_text(encoding="utf-8"))
    metrics["passed"] = not metrics.get("passed")
    path.write_text(json.dumps(metrics), encoding="utf-8")
    _refused(root, run, "metrics.json", "are not the metrics the run computed")


def test_another_design_with_its_hash_written_into_the_manifest(copy):
    # design.hash made to match the new design: the file's SHA-256 in recorded_files still differs
    from cosim.infra.provenance import hash_object

    root, run = copy
    design = json.loads((run / "design.json").read_text(encoding="utf-8"))
    design["F"][0][0] *= 2.0
    (run / "design.json").write_text(json.dumps(design), encoding="utf-8")
    manifest = json.loads((run / "manifest.json").read_text(encoding="utf-8"))
    manifest["design"]["hash"] = hash_object(design)
    (run / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    _refused(root, run, "design.json", "is not the design the run flew")


def test_a_manifest_written_before_the_records_is_refused_with_that_reason(copy):
    root, run = copy
    manifest = json.loads((run / "manifest.json").read_text(encoding="utf-8"))
    del manifest["recorded_files"]
    (run / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    _refused(root, run, "manifest.json", "recorded_files", "missing", "fly the run again")


@pytest.mark.slow  # builds two FMUs with pythonfmu and flies one, ~7 s
def test_a_replaced_fmu(tmp_path):
    root = tmp_path / "work"
    root.mkdir()
    fmu = builders.build_gain2(tmp_path / "built", module="cosim_gain2_manifest")
    other = builders.build_gain2(tmp_path / "other", module="cosim_gain2_other")
    shutil.copy(fmu, root / "law.fmu")
    run = _fly(root, _scenario(root, "fmu_law", FMU))
    manifest = json.loads((run / "manifest.json").read_text(encoding="utf-8"))
    (entry,) = manifest["recorded_files"]["controller"]
    assert entry["role"] == "FMU" and entry["path"] == str((root / "law.fmu").resolve())
    shutil.copy(other, root / "law.fmu")
    _refused(root, run, "law.fmu", "is not the FMU the run flew")
    # the record edited to the new FMU's hash, or dropped: the scenario's own hash of the FMU (under
    # scenario_hash) still tells
    original = (run / "manifest.json").read_text(encoding="utf-8")
    entry["sha256"] = hashlib.sha256((root / "law.fmu").read_bytes()).hexdigest()
    (run / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    _refused(root, run, "manifest.json", "recorded_files.controller", "differs from the scenario's")
    manifest["recorded_files"]["controller"] = []
    (run / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    _refused(root, run, "manifest.json", "has no record of the FMU")
    (run / "manifest.json").write_text(original, encoding="utf-8")
    (root / "law.fmu").unlink()
    _refused(root, run, "law.fmu", "missing")
    shutil.copy(fmu, root / "law.fmu")  # the run's own FMU back: explained
    assert _explained(run)["scenario_hash"] == manifest["scenario_hash"]


@pytest.mark.slow  # runs and their explains
@pytest.mark.parametrize("kind", ["python", "nonlinear"])
def test_an_edited_controller_module(tmp_path, kind):
    root = tmp_path / "work"
    root.mkdir()
    if kind == "python":
        module, controller, role = root / "law.py", PYTHON, "controller class"
        module.write_text(LAW, encoding="utf-8")
    else:
        module, role = root / "nlsys.py", "system function"
        controller = STATESPACE.format(system="nlsys:pitch")
        module.write_text(NONLINEAR, encoding="utf-8")
    run = _fly(root, _scenario(root, kind, controller))
    module.write_text(module.read_text(encoding="utf-8").replace("2.0", "3.0"), encoding="utf-8")
    _refused(root, run, str(module), f"is not the module of the {role} the run flew")


@pytest.mark.slow  # the explain ladder
def test_a_system_file_is_recorded_and_not_read_by_explain(tmp_path):
    # explain flies the matrices in the manifest's scenario (under its hash), not the file: even a
    # file that no longer parses changes nothing explain reads; the record says where it came from.
    root = tmp_path / "work"
    root.mkdir()
    system = root / "gain_system.toml"
    system.write_text("D = [[-2.0], [0.0], [0.0]]\n", encoding="utf-8")
    run = _fly(root, _scenario(root, "gain", STATESPACE.format(system="gain_system.toml")))
    manifest = json.loads((run / "manifest.json").read_text(encoding="utf-8"))
    (entry,) = manifest["recorded_files"]["controller"]
    assert entry["role"] == "system file" and entry["explain_reads"] is False
    assert entry["path"] == str(system.resolve())
    system.write_text("D = not a matrix\n", encoding="utf-8")
    explain = _explained(run)
    assert explain["provenance"]["run_scenario_hash"] == manifest["scenario_hash"]


DYING_LAW = LAW.replace(
    "    def step(self, t_s, inputs):\n",
    "    def step(self, t_s, inputs):\n"
    "        import os\n\n"
    "        if os.environ.get('COSIM_TEST_LAW_DIES') and t_s > 1.0:\n"
    "            os._exit(0)\n",
)


@pytest.mark.slow  # a run and its explain through the CLI
def test_a_rung_whose_controller_ends_its_worker_is_one_line_and_exit_1(tmp_path):
    # Explain's rungs fly on forked local workers by default on this 2-CPU machine; a user's
    # controller that ends its worker's process is a failed explain: one line, exit 1 (not 0, not a
    # traceback), nothing written.
    root = tmp_path / "work"
    root.mkdir()
    (root / "law.py").write_text(DYING_LAW, encoding="utf-8")
    run = _fly(root, _scenario(root, "python", PYTHON))
    before = snapshot(root)
    proc = run_cli(
        "explain", run, "--horizon", "1", "--workers", "2",
        tmpdir=root.parent / "explain_tmp", cwd=root, env={"COSIM_TEST_LAW_DIES": "1"},
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr[-2000:]
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("failed: explain: rung closed_loop") and "worker lost" in line, line
    assert "nothing written" in line
    assert snapshot(root) == before
