"""Every example in examples/ runs as its README says, into a folder it is given, and prints what
its README shows (issue 25).

Each example's ``run.py`` is run as a user runs it, ``python examples/<name>/run.py --out DIR``,
in a fresh process on the real JSBSim airframe; its flights are 10-20 s. The lines of the README's
printed block that do not depend on the machine (paths, wall times, addresses, git revision)
must appear in the output verbatim, so a change that moves a printed number makes the README
stale and fails here. The Dask example starts a real scheduler and workers on loopback: slow.
The CI example cannot run a CI server here: its workflow is parsed and its night step checked
against the project's own `cosim nightly` command line.
"""

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pandas as pd
import pytest
import yaml  # PyYAML: a dependency of dask, itself a dependency of the project

from cosim.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

#: A printed line naming any of these depends on the machine or the moment, not on the flight.
VOLATILE = re.compile(
    r"/|\bwall time\b|flights in|scheduler at|KiB|sha256|git|[0-9.]+ s\)|trim: |design [0-9a-f]{12}"
)


def files_of(folder):
    """Every file and folder under ``folder``, relative, with size and modification time."""
    return {
        str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in folder.rglob("*")
    }


def run_example(name, out):
    """Run ``examples/<name>/run.py --out out``; the completed process (output captured).

    Checks that the example wrote nothing into its own folder (no out/, no __pycache__).
    """
    folder = EXAMPLES / name
    before = files_of(folder)
    path = [str(ROOT), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # the examples must not rely on it
    done = subprocess.run(
        [sys.executable, str(folder / "run.py"), "--out", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert files_of(folder) == before, f"{name} wrote into its own folder"
    return done


def readme_lines(name):
    """The machine-independent lines of the README's first ```text block: what it prints."""
    text = (EXAMPLES / name / "README.md").read_text()
    block = re.search(r"```text\n(.*?)```", text, re.S)
    assert block, f"examples/{name}/README.md has no ```text block of printed output"
    return [
        line for line in block.group(1).splitlines() if line.strip() and not VOLATILE.search(line)
    ]


def assert_prints_its_readme(name, done):
    printed = done.stdout + done.stderr
    lines = readme_lines(name)
    assert len(lines) >= 3, name
    missing = [line for line in lines if line.rstrip() not in printed]
    assert not missing, f"examples/{name}/README.md shows lines this run did not print: {missing}"


#: The examples that fly (10-20 s flights with their reports, 12-23 s each here) are slow: the
#: fast subset keeps the ones that read, parse and check (issue 22).
FLIES = pytest.mark.slow


@pytest.fixture(scope="module")
def python_controller(tmp_path_factory):
    out = tmp_path_factory.mktemp("example1")
    return out, run_example("01_python_controller", out)


@FLIES
def test_your_own_python_controller_flies_and_its_files_read_with_pandas(python_controller):
    out, done = python_controller
    assert done.returncode == 0, done.stderr
    assert_prints_its_readme("01_python_controller", done)
    metrics = json.loads((out / "run" / "metrics.json").read_text())
    manifest = json.loads((out / "run" / "manifest.json").read_text())
    assert metrics["passed"] and manifest["controller"]["kind"] == "python"
    table = pd.read_parquet(out / "run" / "timeseries.parquet")
    # The class's diagnostics are recorded: its FPA-error integral is the error summed per tick.
    error = table["ref.fpa_rad"] - table["plant.fpa_rad"]
    np.testing.assert_allclose(
        table["ctrl.int_fpa_error_rad_s"], np.cumsum(error) / 120.0, rtol=0, atol=1e-12
    )
    assert (out / "run" / "report.html").is_file()


@FLIES
def test_a_python_control_design_flies_through_module_function(tmp_path):
    done = run_example("02_python_control_design", tmp_path)
    assert done.returncode == 0, done.stderr
    assert_prints_its_readme("02_python_control_design", done)
    table = pd.read_parquet(tmp_path / "run" / "timeseries.parquet")
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["controller"]["kind"] == "statespace"
    # The design leaves the stabilizer at trim (its row of C and D is zero) and moves the elevator.
    np.testing.assert_array_equal(table["ctrl.stabilizer_rad"], manifest["trim"]["stabilizer_rad"])
    assert np.ptp(table["ctrl.elevator_rad"]) > np.radians(0.5)


@FLIES
def test_an_fmu_from_another_tool_flies_and_the_exported_law_replays_in_fmpy(
    tmp_path, python_controller
):
    done = run_example("03_fmu", tmp_path)
    assert done.returncode == 0, done.stderr
    assert_prints_its_readme("03_fmu", done)
    assert (tmp_path / "PitchLaw.fmu").is_file() and (tmp_path / "paper_law.fmu").is_file()
    # The FMU carries example 1's law: the same flight, bit for bit, through FMPy and pythonfmu.
    fmu = pd.read_parquet(tmp_path / "fmu_run" / "timeseries.parquet")
    native = pd.read_parquet(python_controller[0] / "run" / "timeseries.parquet")
    for column in ("plant.fpa_rad", "ctrl.elevator_rad", "ctrl.epr"):
        np.testing.assert_array_equal(fmu[column], native[column], err_msg=column)
    replayed = re.findall(r"max \|FMU - harness\| \w+ command: (\S+)", done.stdout)
    assert len(replayed) == 3 and all(float(value) < 1e-9 for value in replayed), done.stdout


@FLIES
def test_explaining_a_flight_names_the_fault_model_and_when_it_acts(tmp_path):
    done = run_example("04_explain", tmp_path)
    assert done.returncode == 0, done.stderr
    assert_prints_its_readme("04_explain", done)
    explained = json.loads((tmp_path / "run" / "explain.json").read_text())
    assert explained["lock_step"]["dominant"] == "fault_model"
    assert (tmp_path / "run" / "explain.parquet").is_file()
    assert 'id="explain"' in (tmp_path / "run" / "report.html").read_text()


@pytest.mark.slow
def test_a_campaign_on_a_loopback_dask_cluster_reads_back_from_results_parquet(tmp_path):
    done = run_example("05_dask_campaign", tmp_path)
    assert done.returncode == 0, done.stderr
    assert_prints_its_readme("05_dask_campaign", done)
    rows = pd.read_parquet(tmp_path / "campaign" / "results.parquet")
    assert len(rows) == 4 and set(rows["status"]) == {"ok"}
    campaign = json.loads((tmp_path / "campaign" / "campaign.json").read_text())
    assert campaign["state"] == "complete" and "dask" in json.dumps(campaign["executor"]).lower()
    # The scheduler removes its file when it shuts down: the cluster was stopped.
    assert not (tmp_path / "scheduler.json").exists()


def test_the_ci_workflow_installs_flies_the_night_and_publishes_its_files():
    workflow = yaml.safe_load((EXAMPLES / "06_nightly_ci" / "nightly.yml").read_text())
    triggers = workflow.get("on", workflow.get(True))  # YAML 1.1 reads a bare `on` as true
    assert "schedule" in triggers
    (job,) = workflow["jobs"].values()
    steps = job["steps"]
    runs = [step.get("run", "") for step in steps]
    assert any("pip install -e ." in run for run in runs)
    (night,) = [step for step in steps if "cosim nightly" in step.get("run", "")]
    assert "if" not in night, "the night's own exit status must fail the job"
    # The night step is a command line the project's own parser accepts (argparse exits 2 on an
    # option `cosim nightly` does not have), with the JUnit file where the job publishes it.
    env = job["env"]
    assert night["run"] == 'python -m cosim nightly --out "$NIGHT_DIR" --junit "$JUNIT_FILE"'
    words = [env.get(word[1:], word) for word in shlex.split(night["run"])]
    assert words[:3] == ["python", "-m", "cosim"]
    args = build_parser(["nightly"]).parse_args(words[3:])
    assert (args.command, args.out, args.junit) == ("nightly", env["NIGHT_DIR"], env["JUNIT_FILE"])
    # Every publishing step runs after a failed night too, and names the files the night writes.
    publishing = steps[steps.index(night) + 1 :]
    assert publishing and all("!cancelled()" in step["if"] for step in publishing)
    published = yaml.safe_dump(publishing)
    for name in ("index.html", "junit.xml", "summary.md", "summary.json", env["JUNIT_FILE"]):
        assert name in published, name
    for path in re.findall(r"reports/nightly/ci\S*", published):
        assert path.startswith(env["NIGHT_DIR"])
    # The GitLab job in the README is valid YAML doing the same.
    readme = (EXAMPLES / "06_nightly_ci" / "README.md").read_text()
    gitlab = yaml.safe_load(re.search(r"```yaml\n(.*?)```", readme, re.S).group(1))
    job = gitlab["cosim-nightly"]
    assert env["JUNIT_FILE"] == job["artifacts"]["reports"]["junit"]
    assert job["artifacts"]["when"] == "always"
    assert any(
        line
        == night["run"]
        .replace('"$NIGHT_DIR"', env["NIGHT_DIR"])
        .replace('"$JUNIT_FILE"', env["JUNIT_FILE"])
        for line in job["script"]
    )


def test_every_example_has_a_readme_and_the_tutorial_links_them_in_order():
    names = sorted(p.name for p in EXAMPLES.iterdir() if p.is_dir())
    assert names[:6] == [
        "01_python_controller",
        "02_python_control_design",
        "03_fmu",
        "04_explain",
        "05_dask_campaign",
        "06_nightly_ci",
    ]
    tutorial = (ROOT / "docs" / "tutorial.md").read_text()
    places = [tutorial.find(f"../examples/{name}") for name in names]
    assert all(place >= 0 for place in places) and places == sorted(places)
    for name in names:
        assert (EXAMPLES / name / "README.md").is_file(), name
    readme = (ROOT / "README.md").read_text()
    quick = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = [line.split()[0:2] for line in quick.splitlines() if line.startswith("    ")]
    assert commands == [["make", "run"], ["make", "test"]]
    assert "docs/tutorial.md" in quick


@pytest.mark.slow
def test_the_workflows_night_step_publishes_its_files_and_fails_on_a_regression(tmp_path):
    """The workflow's own night command, flown on one short scenario against a baseline of its
    own: a first night passes (exit 0) and writes every file the workflow publishes; after the
    baseline is made to say the flight used to be better, the same command exits 1 (the step, and
    so the job, fails) and the JUnit file carries the regression as a failure."""
    workflow = yaml.safe_load((EXAMPLES / "06_nightly_ci" / "nightly.yml").read_text())
    (job,) = workflow["jobs"].values()
    (night,) = [step for step in job["steps"] if "cosim nightly" in step.get("run", "")]
    paths = {name: str(tmp_path / value) for name, value in job["env"].items()}
    scenarios = tmp_path / "scenarios"
    scenarios.mkdir()
    (scenarios / "loe_short.toml").write_text(
        (EXAMPLES / "04_explain" / "loe_short.toml").read_text()
    )
    words = [paths.get(word[1:], word) for word in shlex.split(night["run"])]
    # Outside CI's checkout: this test's scenarios, history and baselines, not the project's.
    local = [str(scenarios), "--history", str(tmp_path / "history.sqlite")]
    local += ["--baseline-root", str(tmp_path / "baselines"), "--workers", "1"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def fly():
        command = [sys.executable, *words[1:], *local]
        return subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True)

    first = fly()
    assert first.returncode == 0, first.stderr
    night_dir = Path(paths["NIGHT_DIR"])
    for name in ("index.html", "summary.json", "summary.md", "junit.xml"):
        assert (night_dir / name).is_file(), name
    assert Path(paths["JUNIT_FILE"]).is_file()
    accept = subprocess.run(
        [sys.executable, "-m", "cosim", "baseline", "accept", str(night_dir), "--reason", "test"]
        + ["--history", str(tmp_path / "history.sqlite")]
        + ["--baseline-root", str(tmp_path / "baselines")],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert accept.returncode == 0, accept.stderr
    baseline_file = tmp_path / "baselines" / "default" / "baseline.json"
    baseline = json.loads(baseline_file.read_text())
    accepted = baseline["scenarios"]["loe_short"]["metrics"]
    accepted["fpa_max_error_deg"] *= 0.5  # "it used to track twice as well"
    baseline_file.write_text(json.dumps(baseline))
    second = fly()
    assert second.returncode == 1, second.stderr
    cases = ElementTree.parse(paths["JUNIT_FILE"]).getroot().iter("testcase")
    (case,) = [case for case in cases if case.get("name") == "loe_short"]
    assert case.find("failure").get("type") == "regressed"
    assert "fpa_max_error_deg" in case.find("failure").get("message")
