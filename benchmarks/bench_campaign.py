"""Campaign throughput on 1 and 2 local workers, and the parallel efficiency between them.

    .venv/bin/python benchmarks/bench_campaign.py [--duration-s S] [--json PATH]

The measurement of ``python -m cosim bench`` (:func:`cosim.benchmark.bench.campaign_efficiency_2w`:
the runaway-envelope campaign on 1, 2, 2, 1 workers, pooled per count), with a flight duration of
your choice: longer flights show how the end-to-end efficiency, worker start-up included, approaches
the steady-state one. Also printed: the mean wall and CPU seconds per run (when the CPU per run
stays put while the wall time grows with two workers, the runs waited for a core) and what the
machine gave two pure-Python processes meanwhile (the ceiling). Read the figures with the load
average printed.
"""

import argparse
import os
import sys
from pathlib import Path

from cosim.benchmark.bench import campaign_efficiency_2w
from cosim.infra.outputs import write_json_atomic
from cosim.infra.provenance import machine, stamp


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--duration-s",
        type=float,
        default=None,
        help="override scenario.duration_s of every run (default: as shipped, 20 s)",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    result = campaign_efficiency_2w(duration_s=args.duration_s)
    for r in (result["one_worker"], result["two_workers"]):
        print(
            f"{r['workers']} worker(s): {r['runs']} runs ({r['failed']} failed) of "
            f"{result['run_duration_s']:g} s "
            f"in {r['wall_s']:.2f} s = {r['runs_per_s']:.2f} runs/s end to end, "
            f"{r['steady_runs_per_s']:.2f} "
            f"once started (first results after {r['first_results_s']:.2f} s); mean run "
            f"{r['mean_run_wall_s']:.3f} s wall, {r['mean_run_cpu_s']:.3f} s CPU"
        )
    print(
        f"efficiency thr2 / (2 thr1): {result['campaign_efficiency_2w']:.3f} once started, "
        f"{result['end_to_end_efficiency']:.3f} end to end; two pure-Python processes got "
        f"{result['machine_2_process_efficiency']:.2f} of two cores (load average before "
        f"{load_before[0]:.2f}, {os.cpu_count()} cores)"
    )
    if args.json is not None:
        write_json_atomic(
            args.json,
            {
                "benchmark": "campaign_parallel_efficiency",
                **result,
                "loadavg_before": load_before,
                "loadavg_after": os.getloadavg(),
                "machine": machine(),
                **stamp(),
            },
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
