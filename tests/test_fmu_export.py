"""``python -m cosim export-fmu``: the paper's controller as an FMI 2.0 co-simulation FMU.

The FMU is built for real (pythonfmu), read back and stepped through FMPy, and compared with the
native controller built independently (the paper's design, the JSBSim trim at the design point)
on the same inputs. The last test flies the FMU through ``kind = "fmu"``.
"""

import ast
import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from cosim import PROJECT_ROOT
from cosim.cli import main as cli_main
from cosim.config.scenario import DEFAULT_DELTA, PAPER_RHO
from cosim.controllers.fmu_slave import ism_uio_slave
from cosim.controllers.ism_uio import IsmUioController
from cosim.infra.provenance import hash_object

# Not in `make test-fast` (issue 22): builds and flies exported FMUs.
pytestmark = pytest.mark.slow

INPUTS = ("q_rad_s", "vtas_mps", "theta_rad", "fpa_ref_rad")
OUTPUTS = ("elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd", "sigma")


class SteppedFmu:
    """An FMU instance stepped the harness's way: inputs at t, doStep(t, dt), outputs."""

    def __init__(self, path, folder, logging_on=False):
        self.md = read_model_description(str(path))
        refs = {v.name: v.valueReference for v in self.md.modelVariables}
        self.inputs = [refs[n] for n in INPUTS]
        self.outputs = [refs[n] for n in OUTPUTS]
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=extract(str(path), str(folder)),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="test",
        )
        self.fmu.instantiate(loggingOn=logging_on)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, t_s, dt_s, values):
        self.fmu.setReal(self.inputs, list(values))
        self.fmu.doStep(t_s, dt_s)
        return self.fmu.getReal(self.outputs)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def excursion(trim, rate_hz, n_steps):
    """Measurements and reference (absolute) moving about the trim: rows [q, V, theta, fpa_ref]."""
    t = np.arange(n_steps) / rate_hz
    ramp = np.where(t > 1.0, 1.0 - np.exp(-(t - 1.0) / 0.5), 0.0)
    return np.column_stack(
        [
            0.02 * np.sin(2 * np.pi * 0.4 * t),
            trim.vtas_mps + 1.5 * np.sin(2 * np.pi * 0.1 * t),
            trim.theta_rad + 0.02 * np.sin(2 * np.pi * 0.3 * t + 0.5),
            trim.fpa_rad + math.radians(3.0) * ramp,
        ]
    )


def native_commands(controller, rows):
    """The native controller's [commands, sigma] per row (its pure step, the loop's arithmetic)."""
    x = controller.initial_state(rows[0][:3])
    out = []
    for k, row in enumerate(rows):
        x, step = controller.step(k / controller.rate_hz, x, row[:3], row[3])
        out.append([*step.u.tolist(), *step.sigma.tolist()])
    return np.array(out)


def fmu_commands(path, folder, rows, rate_hz):
    fmu = SteppedFmu(path, folder)
    try:
        return np.array([fmu.step(k / rate_hz, 1.0 / rate_hz, row) for k, row in enumerate(rows)])
    finally:
        fmu.close()


def resources_json(path):
    with zipfile.ZipFile(path) as z:
        return json.loads(z.read(f"resources/{ism_uio_slave.PROVENANCE_FILE}"))


@pytest.fixture(scope="module")
def native_default():
    """The default export's controller, built here without the exporter: the paper's design, the
    airframe trimmed at the design point, the schema's default [controller] at 120 Hz."""
    from cosim.design import build_design
    from cosim.plants.jsbsim_plant import JSBSimPlant

    design = build_design("paper")
    with JSBSimPlant(aircraft="b747_ftc", rate_hz=120) as plant:
        trim = plant.trim()
    data = design.data if hasattr(design, "data") else dict(design)
    controller = IsmUioController.from_design(
        data, trim, 120, rho=PAPER_RHO, delta=DEFAULT_DELTA, mode="fixed"
    )
    return controller, trim, design.to_dict()


@pytest.fixture(scope="module")
def default_fmu(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export")
    out = folder / "ism_uio.fmu"
    assert cli_main(["export-fmu", "--out", str(out)]) == 0
    assert sorted(os.listdir(folder)) == ["ism_uio.fmu"]  # no temporary left beside it
    return out


def test_the_fmu_is_fmi2_cosimulation_with_the_harness_names(default_fmu, native_default):
    _, trim, design_json = native_default
    md = read_model_description(str(default_fmu), validate=True)
    assert md.fmiVersion == "2.0"
    assert md.coSimulation is not None and md.modelExchange is None
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False
    assert float(md.defaultExperiment.stepSize) == 1.0 / 120
    found = {v.name: (v.causality, v.type) for v in md.modelVariables}
    assert found == {
        **{n: ("input", "Real") for n in INPUTS},
        **{n: ("output", "Real") for n in OUTPUTS},
    }
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "input"}
    assert starts == {
        "q_rad_s": 0.0,
        "vtas_mps": trim.vtas_mps,
        "theta_rad": trim.theta_rad,
        "fpa_ref_rad": trim.fpa_rad,
    }

    info = resources_json(default_fmu)
    design_hash = hash_object(design_json)
    assert info["design"]["hash"] == design_hash and info["design"]["gains"] == "paper"
    assert info["trim"] == trim.to_dict()
    assert info["controller"]["rate_hz"] == 120 and info["controller"]["mode"] == "fixed"
    assert (info["controller"]["rho"], info["controller"]["delta"]) == (PAPER_RHO, DEFAULT_DELTA)
    assert info["git_revision"] and info["cosim_version"]
    assert design_hash[:12] in md.description and design_hash[:12] in md.version
    assert md.generationTool.startswith("cosim ") and info["git_revision"] in md.generationTool
    assert md.author == "cosim export-fmu"


def test_the_fmu_bakes_the_native_controller_exactly(default_fmu, native_default):
    controller, _, _ = native_default
    with zipfile.ZipFile(default_fmu) as z:
        with z.open(f"resources/{ism_uio_slave.DESIGN_FILE}") as fh:
            baked = dict(np.load(fh, allow_pickle=False))
    for name in ("M", "u_nl", "z0_map"):
        assert baked[name].dtype == np.float64 and np.array_equal(
            baked[name], getattr(controller, name)
        ), name
    assert (baked["rho"].item(), baked["delta"].item(), baked["rate_hz"].item()) == (
        controller.rho,
        controller.delta,
        120,
    )


def test_the_fmu_steps_like_the_native_controller(default_fmu, native_default, tmp_path):
    controller, trim, _ = native_default
    rows = excursion(trim, 120, 600)
    native = native_commands(controller, rows)
    fmu = fmu_commands(default_fmu, tmp_path, rows, 120)
    diff = np.abs(fmu - native).max()
    print(
        f"\nFMU vs native, 600 steps at 120 Hz: max |difference| = {diff:.3g} "
        f"(commands and sigma; sigma reached {np.abs(native[:, 3]).max():.3g})"
    )
    assert np.abs(native[:, 3]).max() > 0.01  # the sliding term was at work
    assert diff == 0.0, "the slave repeats the native arithmetic: bit-identical commands"


def test_an_adaptive_scenario_at_60_hz(tmp_path):
    from cosim.config.scenario import load_scenario
    from cosim.runs.assemble import assemble

    scenario = tmp_path / "adaptive.toml"
    scenario.write_text(
        '[scenario]\nname = "adaptive"\nverifies = "export"\nduration_s = 5.0\n'
        "[timing]\nplant_rate_hz = 120\ncontroller_rate_hz = 60\n"
        "[initial]\nvtas_mps = 95.0\n[controller]\nadaptive_rho = true\ndelta = 0.1\n",
        encoding="utf-8",
    )
    out = tmp_path / "adaptive.fmu"
    assert (
        cli_main(
            ["export-fmu", "--scenario", str(scenario), "--gains", "synthesized", "--out", str(out)]
        )
        == 0
    )
    md = read_model_description(str(out))
    assert float(md.defaultExperiment.stepSize) == 1.0 / 60
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(out)) == []
    info = resources_json(out)
    assert info["controller"]["mode"] == "adaptive" and info["design"]["gains"] == "synthesized"
    assert abs(info["trim"]["vtas_mps"] - 95.0) < 1e-6

    sc = load_scenario(scenario, overrides={"controller.gains": "synthesized"})
    plan = assemble(sc)
    with plan.airframe() as plant:
        trim = plan.trim(plant)
    controller = plan.build_controller(trim)
    rows = excursion(trim, 60, 300)
    diff = np.abs(
        fmu_commands(out, tmp_path / "x", rows, 60) - native_commands(controller, rows)
    ).max()
    print(f"\nadaptive FMU vs native, 300 steps at 60 Hz: max |difference| = {diff:.3g}")
    assert diff == 0.0, "the slave repeats the native arithmetic: bit-identical commands"


def test_a_step_of_another_size_is_refused_and_computes_nothing(
    default_fmu, native_default, tmp_path, capfd
):
    controller, trim, _ = native_default
    rows = excursion(trim, 120, 3)
    native = native_commands(controller, rows)
    fmu = SteppedFmu(default_fmu, tmp_path, logging_on=True)
    try:
        for wrong in (2.0 / 120, 1.0 / 100):
            with pytest.raises(FMICallException) as err:
                fmu.step(0.0, wrong, rows[0])
            # pythonfmu's strongest non-fatal status: fmi2Discard, the last successful time at t.
            assert err.value.status == 2
        # The rounding of t_{k+1} - t_k is not a different step.
        got = [
            fmu.step(k / 120, ((k + 1) - k * (1 + 1e-12)) / 120, row) for k, row in enumerate(rows)
        ]
    finally:
        fmu.close()
    assert np.array_equal(np.array(got), native)  # the refused steps left the state alone
    assert "steps by 1/120 s" in capfd.readouterr().out


def test_the_fmu_runs_without_cosim(default_fmu, tmp_path):
    tree = ast.parse(Path(ism_uio_slave.__file__).read_text(encoding="utf-8"))
    imported = {
        alias.name.split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for alias in node.names
    }
    imported |= {
        node.module.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
    }
    assert imported <= {"json", "math", "pathlib", "numpy", "pythonfmu"}, imported
    # Another process, outside the checkout, where importing cosim fails.
    script = (
        "import sys; sys.modules['cosim'] = None\n"
        "from fmpy.fmi2 import FMU2Slave\nfrom fmpy import extract, read_model_description\n"
        f"path = {str(default_fmu)!r}\nmd = read_model_description(path)\n"
        "refs = {v.name: v.valueReference for v in md.modelVariables}\n"
        f"fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, {str(tmp_path / 'x')!r}),"
        " modelIdentifier='IsmUio', instanceName='outside')\n"
        "fmu.instantiate(); fmu.setupExperiment(startTime=0.0); fmu.enterInitializationMode(); "
        "fmu.exitInitializationMode()\n"
        "fmu.setReal([refs['fpa_ref_rad']], [0.05]); fmu.doStep(0.0, 1 / 120)\n"
        "print(fmu.getReal([refs['elevator_cmd_rad']])[0]); fmu.terminate(); fmu.freeInstance()\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert math.isfinite(float(done.stdout.split()[-1]))


def test_the_fmu_passes_fmpy_validation(default_fmu):
    """FMPy's own validator (issue 24, class 8): FMI 2.0 wants every output without a start value
    in ModelStructure/InitialUnknowns, which pythonfmu leaves out; the export adds it."""
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(default_fmu)) == []
    md = read_model_description(str(default_fmu), validate=True)
    outputs = [i + 1 for i, v in enumerate(md.modelVariables) if v.causality == "output"]
    assert [md.modelVariables.index(u.variable) + 1 for u in md.initialUnknowns] == outputs


def test_fmpy_simulate_fmu_flies_it_outside_the_harness(default_fmu, native_default, tmp_path):
    """FMPy's ``simulate_fmu`` (validation on, its own stepping, no cosim importable) steps the FMU
    by 1/120 s and reads the native controller's commands, each one step later (FMPy records the
    outputs after the step they were computed in), to an input's rounding."""
    controller, trim, _ = native_default
    rows = excursion(trim, 120, 240)
    np.save(tmp_path / "rows.npy", rows)
    script = (
        "import sys; sys.modules['cosim'] = None\n"
        "import numpy as np\nfrom fmpy import simulate_fmu\n"
        f"rows = np.load({str(tmp_path / 'rows.npy')!r})\n"
        "names = ['q_rad_s', 'vtas_mps', 'theta_rad', 'fpa_ref_rad']\n"
        "signal = np.zeros(len(rows), dtype=[('time', float)] + [(n, float) for n in names])\n"
        "signal['time'] = np.arange(len(rows)) / 120\n"
        "for i, n in enumerate(names): signal[n] = rows[:, i]\n"
        f"res = simulate_fmu({str(default_fmu)!r}, validate=True, stop_time=(len(rows) - 1) / 120,"
        " step_size=1 / 120, output_interval=1 / 120, input=signal, fmi_type='CoSimulation',"
        " output=['elevator_cmd_rad', 'stabilizer_cmd_rad', 'epr_cmd', 'sigma'])\n"
        f"np.save({str(tmp_path / 'out.npy')!r}, np.array(res.tolist()))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env={**env, "TMPDIR": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    got = np.load(tmp_path / "out.npy")
    native = native_commands(controller, rows)
    assert got.shape == (len(rows), 5)
    # Not bitwise: FMPy interpolates the input signal at its own step times (measured: 1.1e-16,
    # one rounding of an input); the harness's stepping is bitwise (the tests above).
    assert np.abs(got[1:, 1:] - native[:-1]).max() <= 1e-12


def test_help_states_the_default_controller():
    import argparse

    from cosim.commands import export_fmu

    parser = argparse.ArgumentParser()
    export_fmu.add_arguments(parser)
    text = " ".join(parser.format_help().split())
    assert f"rho = {PAPER_RHO:g}, delta = {DEFAULT_DELTA:g}, fixed rho" in text


def test_bad_out_or_scenario_exits_2_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "taken.fmu").mkdir()
    (tmp_path / "file").write_text("x", encoding="utf-8")
    locked = tmp_path / "locked.fmu"
    locked.write_text("keep", encoding="utf-8")
    locked.chmod(0o444)
    bad_key = tmp_path / "bad.toml"
    bad_key.write_text(
        '[scenario]\nname = "b"\nverifies = "b"\nduration_s = 1.0\n[controller]\nrho = -1.0\n',
        encoding="utf-8",
    )
    before = sorted(os.listdir(tmp_path))
    cases = {
        "a folder": ["--out", str(tmp_path / "taken.fmu")],
        "not .fmu": ["--out", str(tmp_path / "controller.zip")],
        "under a file": ["--out", str(tmp_path / "file" / "c.fmu")],
        "read-only": ["--out", str(locked)],
        "missing scenario": [
            "--scenario",
            str(tmp_path / "none.toml"),
            "--out",
            str(tmp_path / "c.fmu"),
        ],
        "bad scenario key": ["--scenario", str(bad_key), "--out", str(tmp_path / "c.fmu")],
    }
    for what, argv in cases.items():
        assert cli_main(["export-fmu", *argv]) == 2, what
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, (what, err)
    assert "controller.rho" in err
    assert sorted(os.listdir(tmp_path)) == before
    assert locked.read_text(encoding="utf-8") == "keep"


# Needs the ``kind = "fmu"`` importer (the lead's controller kinds and the FMU helper's importer):
# on the export branch alone the scenario below is refused (controller.kind is not a key yet).
def test_exported_fmu_flies_like_native(tmp_path):
    from cosim.config.scenario import load_scenario
    from cosim.runs.runner import fly_scenario

    source = PROJECT_ROOT / "scenarios" / "stab_runaway.toml"
    out = tmp_path / "ism_uio.fmu"
    assert cli_main(["export-fmu", "--scenario", str(source), "--out", str(out)]) == 0
    text = source.read_text(encoding="utf-8")
    start = text.index("[controller]\n")
    end = text.index("\n[", start + 1)
    fmu_table = (
        '[controller]\nkind = "fmu"\nfmu = "ism_uio.fmu"\nsignals = "absolute"\n'
        "[controller.inputs]\n"
        + "".join(f'{n} = "{n}"\n' for n in INPUTS)
        + "[controller.outputs]\n"
        + "".join(f'{n} = "{n}"\n' for n in OUTPUTS[:3])
    )
    flown_by_fmu = tmp_path / "stab_runaway_fmu.toml"
    flown_by_fmu.write_text(text[:start] + fmu_table + text[end:], encoding="utf-8")

    native = fly_scenario(load_scenario(source), progress=False)
    by_fmu = fly_scenario(load_scenario(flown_by_fmu), progress=False)
    assert by_fmu.outcome.status == native.outcome.status
    a, b = native.table, by_fmu.table
    assert len(a) == len(b)
    angles = [
        c for c in a.columns if c in b.columns and (c.endswith("_rad") or c.endswith("_rad_s"))
    ]
    assert any(c.startswith("plant.") for c in angles) and any(c.startswith("cmd.") for c in angles)
    worst = max(
        angles, key=lambda c: np.nanmax(np.abs(a[c].to_numpy() - b[c].to_numpy()), initial=0.0)
    )
    diff = float(np.nanmax(np.abs(a[worst].to_numpy() - b[worst].to_numpy()), initial=0.0))
    print(
        f"\nstab_runaway flown by the exported FMU vs native: max |difference| over {len(angles)} "
        f"recorded angles = {diff:.3g} rad ({worst})"
    )
    for c in angles:
        assert np.array_equal(np.isnan(a[c].to_numpy()), np.isnan(b[c].to_numpy())), c
    assert diff <= 1e-9
