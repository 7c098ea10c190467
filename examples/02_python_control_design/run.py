"""Example 2: design an LQR with python-control on the paper's linearization, then fly it.

    python examples/02_python_control_design/run.py [--out DIR]   # DIR defaults to out/ beside this

Prints the design (gains and closed-loop poles on the design model), flies lqr.toml with
`cosim run` into DIR/run/, and compares the airframe with the closed-loop linear twin: the flight
the design predicts. Writes only into DIR.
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

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # lqr_design.py, the module the scenario names
sys.dont_write_bytecode = True  # importing it writes no __pycache__ beside it (nor does cosim's)
ENV = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}

import lqr_design  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "out", help="output folder")
    out = parser.parse_args(argv).out.resolve()
    out.mkdir(parents=True, exist_ok=True)

    # 1. The design, on the paper's A_p, B_p (cosim.design.model.load_design_model).
    K, A_z, B_z = lqr_design.design()
    poles = np.linalg.eigvals(A_z - B_z @ K)
    with np.printoptions(precision=3, suppress=True):
        print("K (rows elevator, EPR; columns q, V, alpha, theta, int fpa_error, int vtas_error):")
        print(K)
        print("closed-loop poles on the design model:", np.sort_complex(poles))

    # 2. Fly it. The harness calls lqr_design.elevator_lqr() and samples it by ZOH at 120 Hz.
    run_dir = out / "run"
    command = [sys.executable, "-m", "cosim", "run", str(HERE / "lqr.toml"), "--out", str(run_dir)]
    status = subprocess.run(command, env=ENV).returncode
    print(f"cosim run exit status: {status}")
    if status == 2:
        return 2

    # 3. The design's promise against the airframe: linear_cl.* is the same controller flying the
    #    design model (with the airframe's actuators), plant.* the nonlinear JSBSim B747.
    metrics = json.loads((run_dir / "metrics.json").read_text())
    table = pd.read_parquet(run_dir / "timeseries.parquet")
    gap = (table["plant.fpa_rad"] - table["linear_cl.fpa_rad"]).abs()
    worst = table["time_s"][gap.idxmax()]
    print(
        f"airframe vs closed-loop linear twin: max FPA gap {math.degrees(gap.max()):.3f} deg "
        f"at t = {worst:.2f} s (metrics.json: {metrics['lin_cl_vs_nonlin_fpa_max_deg']:.3f} deg)"
    )
    manifest = json.loads((run_dir / "manifest.json").read_text())
    print(
        f"manifest: controller kind {manifest['controller']['kind']!r}, passed {metrics['passed']}"
    )
    return status


if __name__ == "__main__":
    sys.exit(main())
