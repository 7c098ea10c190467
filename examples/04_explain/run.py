"""Example 4: why does my flight leave the linear prediction? `cosim run`, then `cosim explain`.

    python examples/04_explain/run.py [--out DIR]     # DIR defaults to out/ beside this file

Flies loe_short.toml into DIR/run/, explains it (explain.json, explain.parquet and the report's
"Explaining the gap" section, all in DIR/run/), and reads the answer back: the dominant effect in
each view, the effect removed one at a time, and the re-initialized prediction segment by segment.
Writes only into DIR.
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


def cosim(*args):
    """`python -m cosim ARGS`, its output shown; the exit status."""
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}  # no __pycache__ beside the example
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], env=env).returncode


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "out", help="output folder")
    out = parser.parse_args(argv).out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    run_dir = out / "run"

    # 1. The run: lin_vs_nonlin_fpa_rms_deg is the lock-step linear prediction's gap.
    status = cosim("run", HERE / "loe_short.toml", "--out", run_dir)
    if status == 2:
        return 2
    # 2. The ladder: 17 flights from the design model to the full airframe (in this process).
    if cosim("explain", run_dir) != 0:
        return 2

    # 3. explain.json, view by view. Shares are of the FPA RMS gap and add up to 1 in a view.
    explained = json.loads((run_dir / "explain.json").read_text())
    for view in ("closed_loop", "lock_step"):
        part = explained[view]
        top = max(part["effects"], key=lambda effect: effect["share"])
        print(
            f"{view}: dominant {part['dominant']} ({top['share']:.0%}), removed one at a time the "
            f"largest change is {part['one_at_a_time_dominant']}; design model vs airframe "
            f"max FPA gap {part['total']['fpa_max_gap_deg']:.3f} deg"
        )
    again = explained["reinitialized"]
    print(
        f"re-initialized every {again['horizon_s']:g} s: max FPA gap "
        f"{again['fpa_max_gap_deg']:.3f} deg, "
        f"open loop {again['open_loop']['fpa_max_gap_deg']:.3f} deg"
    )

    # 4. explain.parquet beside the run's own table: the re-initialized prediction's gap per
    #    segment shows *when* the model goes wrong (the fault starts at 5 s).
    ladder = pd.read_parquet(run_dir / "explain.parquet")
    flight = pd.read_parquet(run_dir / "timeseries.parquet")
    gap_deg = (ladder["reinitialized.fpa_rad"] - flight["plant.fpa_rad"]).abs().map(math.degrees)
    # A restart tick's value is the end of the segment before it, so t = 5 s closes 0-5 s.
    segment = np.maximum(np.ceil(ladder["time_s"] / again["horizon_s"]) - 1, 0).astype(int)
    for k, worst in gap_deg.groupby(segment).max().items():
        start = k * again["horizon_s"]
        print(
            f"  segment {start:4.1f}-{start + again['horizon_s']:4.1f} s: "
            f"max FPA gap {worst:.3f} deg"
        )
    return status


if __name__ == "__main__":
    sys.exit(main())
