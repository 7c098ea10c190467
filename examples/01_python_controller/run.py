"""Example 1: fly your own Python controller (pi_pitch.py) with `cosim run`, read what it wrote.

    python examples/01_python_controller/run.py [--out DIR]   # DIR defaults to out/ beside this

Writes only into DIR: DIR/run/ is the run folder (timeseries.parquet, metrics.json, manifest.json,
design.json, report.html).
"""

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
#: cosim imports pi_pitch.py from its folder: without bytecode, nothing is written beside it.
ENV = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "out", help="output folder")
    out = parser.parse_args(argv).out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    run_dir = out / "run"

    # 1. Fly it: the airframe with the fault, its fault-free twin and the closed-loop linear twin.
    command = [sys.executable, "-m", "cosim", "run", str(HERE / "pi_pitch.toml")]
    status = subprocess.run([*command, "--out", str(run_dir)], env=ENV).returncode
    print(f"cosim run exit status: {status}  (0 passed, 1 failed its verdict, 2 bad input)")
    if status == 2:
        return 2

    # 2. metrics.json: the verdict, why, and every metric (degrees and m/s, as named).
    metrics = json.loads((run_dir / "metrics.json").read_text())
    print(f"\nmetrics.json: status {metrics['status']}, passed {metrics['passed']}")
    for name in ("fpa_max_error_deg", "fpa_max_dev_from_nominal_deg", "vtas_max_dev_mps"):
        print(f"  {name} = {metrics[name]:.3f}")
    checks = metrics["thresholds"]
    for name, check in checks.items():
        if check["source"] == "scenario":  # the file's own [thresholds]; the rest are defaults
            print(
                f"  threshold {name}: {check['value']:.3f} <= {check['limit']} -> {check['pass']}"
            )
    defaults = [check["pass"] for check in checks.values() if check["source"] == "default"]
    print(f"  default limits met: {sum(defaults)} of {len(defaults)}")

    # 3. The time series: one row per controller tick, SI units and radians, columns by prefix
    #    (plant.* the airframe, nominal.* its fault-free twin, linear_cl.* the closed-loop linear
    #    twin, ctrl.* the commands and the controller's diagnostics).
    table = pd.read_parquet(run_dir / "timeseries.parquet")
    print(f"\ntimeseries.parquet: {len(table)} rows x {len(table.columns)} columns")
    after_fault = table[table["time_s"] >= 10.0]
    gap_deg = (after_fault["plant.fpa_rad"] - after_fault["nominal.fpa_rad"]).abs().max()
    elevator_deg = after_fault["plant.elevator_rad"].map(math.degrees)
    print(f"  after the 10 s fault: max |FPA - fault-free FPA| = {math.degrees(gap_deg):.3f} deg")
    print(f"  elevator range {elevator_deg.min():.2f} .. {elevator_deg.max():.2f} deg")
    last = table.iloc[-1]
    print(
        f"  at t = {last['time_s']:.2f} s: FPA {math.degrees(last['plant.fpa_rad']):.3f} deg "
        f"(command {math.degrees(last['ref.fpa_rad']):.3f}), FPA-error integral "
        f"{last['ctrl.int_fpa_error_rad_s']:.5f} rad s"
    )
    return status


if __name__ == "__main__":
    sys.exit(main())
