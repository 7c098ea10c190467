"""Bare stepping rate of the project's JSBSim airframe, with and without the loop's property
traffic.

Run: ``.venv/bin/python benchmarks/bench_jsbsim.py [--seconds S] [--json FILE]``. Prints steps per
second for (a) ``JSBSimPlant.step()`` alone and (b) ``set_inputs`` + ``step`` + ``outputs`` (the
three command writes and nine output reads the loop does every plant step through cached property
nodes). Timings, so not a test: the machine is shared.
"""

import argparse
import json
import time

import numpy as np

from cosim.plants.jsbsim_plant import JSBSimPlant


def bench(seconds_simulated=300.0, rate_hz=120, aircraft="b747_ftc"):
    results = {}
    for mode in ("step_only", "step_with_io"):
        with JSBSimPlant(aircraft=aircraft, rate_hz=rate_hz) as plant:
            trim = plant.trim()
            u = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])
            out = np.empty(9)
            n = int(seconds_simulated * rate_hz)
            t0 = time.perf_counter()
            if mode == "step_only":
                for _ in range(n):
                    plant.step()
            else:
                for _ in range(n):
                    plant.set_inputs(u)
                    plant.step()
                    plant.outputs(out)
            wall = time.perf_counter() - t0
        results[mode] = {
            "steps": n,
            "wall_s": wall,
            "steps_per_s": n / wall,
            "real_time_factor": seconds_simulated / wall,
        }
    return results


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=300.0, help="simulated seconds per mode")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    results = bench(args.seconds)
    for mode, r in results.items():
        print(
            f"{mode:14s} {r['steps_per_s']:12.0f} steps/s   {r['real_time_factor']:8.0f} x real "
            "time at 120 Hz"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
