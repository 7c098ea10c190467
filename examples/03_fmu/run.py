"""Example 3: fly an FMU built by another tool, and export the paper's law as an FMU for others.

    python examples/03_fmu/run.py [--out DIR]     # DIR defaults to out/ beside this file

Part A builds DIR/PitchLaw.fmu from pitch_law_slave.py with pythonfmu and flies it with
`cosim run fmu_law.toml` (its variables mapped in the scenario) into DIR/fmu_run/.
Part B flies paper_law.toml (the paper's law, natively) into DIR/paper_run/, exports the same law
with `cosim export-fmu` to DIR/paper_law.fmu, simulates that FMU standalone in FMPy on the flight's
recorded measurements and compares its commands with the ones the harness flew. Writes only
into DIR.
"""

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from fmpy import read_model_description, simulate_fmu

HERE = Path(__file__).resolve().parent
#: The exported FMU's inputs (absolute, SI/rad) and the run's columns the paper's law read.
REPLAYED = {
    "q_rad_s": "meas.q_rad_s",
    "vtas_mps": "meas.vtas_mps",
    "theta_rad": "meas.theta_rad",
    "fpa_ref_rad": "ref.fpa_rad",
}


def cosim(*args):
    """`python -m cosim ARGS`, its output shown; the exit status."""
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}  # no __pycache__ beside the example
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], env=env).returncode


def build_pitch_law(out):
    """Part A's FMU, built with pythonfmu into ``out``; its path."""
    from pythonfmu import FmuBuilder

    sys.dont_write_bytecode = True  # the builder imports the slave: no __pycache__ beside it
    return Path(FmuBuilder.build_FMU(HERE / "pitch_law_slave.py", dest=out))


def replay(fmu, table):
    """The exported FMU simulated in FMPy on ``table``'s recorded inputs, one doStep per tick.

    FMPy records the outputs at each communication point: the row at t_k+1 holds what
    doStep(t_k, 1/rate) computed from the inputs at t_k, the command held over [t_k, t_k+1).
    """
    step_s = float(read_model_description(fmu).defaultExperiment.stepSize)
    inputs = np.zeros(len(table), dtype=[("time", float)] + [(name, float) for name in REPLAYED])
    inputs["time"] = table["time_s"]
    for name, column in REPLAYED.items():
        inputs[name] = table[column]
    stop_s = float(table["time_s"].iloc[-1]) + step_s
    result = simulate_fmu(
        str(fmu),
        start_time=0.0,
        stop_time=stop_s,
        step_size=step_s,
        output_interval=step_s,
        input=inputs,
        output=["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"],
    )
    return result[1 : len(table) + 1]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "out", help="output folder")
    out = parser.parse_args(argv).out.resolve()
    out.mkdir(parents=True, exist_ok=True)

    # A. Another tool's FMU: build it, fly it. The scenario names out/PitchLaw.fmu; --set points it
    #    at the one just built (a TOML string, as every --set value).
    fmu = build_pitch_law(out)
    print(f"built {fmu.name}: {len(read_model_description(fmu).modelVariables)} variables")
    fmu_run = out / "fmu_run"
    status = cosim(
        "run",
        HERE / "fmu_law.toml",
        "--out",
        fmu_run,
        "--set",
        f"controller.fmu={json.dumps(str(fmu))}",
    )
    print(f"cosim run (FMU) exit status: {status}")
    if status == 2:
        return 2
    manifest = json.loads((fmu_run / "manifest.json").read_text())
    flown = manifest["controller"]
    print(
        f"manifest: kind {flown['kind']!r}, fmu sha256 {flown['sha256'][:12]}, "
        f"inputs {flown['inputs']}"
    )

    # B. The paper's law: fly it natively, export it, replay the flight through the FMU in FMPy.
    paper_run = out / "paper_run"
    status_b = cosim("run", HERE / "paper_law.toml", "--out", paper_run, "--no-report")
    if status_b == 2 or cosim(
        "export-fmu", "--scenario", HERE / "paper_law.toml", "--out", out / "paper_law.fmu"
    ):
        return 2
    table = pd.read_parquet(paper_run / "timeseries.parquet")
    commands = replay(out / "paper_law.fmu", table)
    print(f"FMPy replayed {len(commands)} steps of paper_law.fmu:")
    for name in ("elevator", "stabilizer"):
        diff = np.abs(commands[f"{name}_cmd_rad"] - table[f"ctrl.{name}_rad"].to_numpy()).max()
        print(f"  max |FMU - harness| {name} command: {math.degrees(diff):.3g} deg")
    diff = np.abs(commands["epr_cmd"] - table["ctrl.epr"].to_numpy()).max()
    print(f"  max |FMU - harness| EPR command: {diff:.3g}")
    return max(status, status_b)


if __name__ == "__main__":
    sys.exit(main())
