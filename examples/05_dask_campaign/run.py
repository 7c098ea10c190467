"""Example 5: a campaign on a Dask cluster: a scheduler and two workers on loopback, then
`cosim campaign --scheduler`, then results.parquet with pandas.

    python examples/05_dask_campaign/run.py [--out DIR]     # DIR defaults to out/ beside this file

On a real cluster the scheduler and workers are started once, by hand or by the cluster's tools
(docs/campaigns.md, "Dask"); here this script starts them itself, listening on 127.0.0.1 only, and
stops them when it ends (they also die if it is killed: Linux's parent-death signal). Writes only
into DIR: DIR/campaign/ (results.parquet, campaign.json, report.html), DIR/scheduler.json, and
the workers' scratch space DIR/dask-scratch/.
"""

import argparse
import ctypes
import os
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
from distributed import Client

HERE = Path(__file__).resolve().parent
WORKERS = 2


def _die_with_parent():
    """In the child before exec: ask Linux for SIGTERM when this script dies (PR_SET_PDEATHSIG)."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)


@contextmanager
def loopback_cluster(out):
    """A Dask scheduler and WORKERS one-thread worker processes on 127.0.0.1; its address."""
    scheduler_file = out / "scheduler.json"
    scheduler_file.unlink(missing_ok=True)
    # One thread per worker and one BLAS thread: each run holds a core (docs/campaigns.md).
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    dask = [sys.executable, "-m", "dask"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    started = [
        subprocess.Popen(
            [
                *dask,
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(scheduler_file),
            ],
            preexec_fn=_die_with_parent,
            **quiet,
        )
    ]
    try:
        started.append(
            subprocess.Popen(
                [
                    *dask,
                    "worker",
                    "--scheduler-file",
                    str(scheduler_file),
                    "--host",
                    "127.0.0.1",
                    "--nworkers",
                    str(WORKERS),
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--local-directory",
                    str(out / "dask-scratch"),
                ],
                preexec_fn=_die_with_parent,
                **quiet,
            )
        )
        # The scheduler writes its file once it listens; wait for it, then for the workers.
        with Client(scheduler_file=str(scheduler_file), timeout="60s") as client:
            client.wait_for_workers(WORKERS, timeout=120)
            address = client.scheduler.address
        yield address
    finally:
        for process in reversed(started):  # workers first, then the scheduler
            process.terminate()
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "out", help="output folder")
    out = parser.parse_args(argv).out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    campaign_dir = out / "campaign"

    with loopback_cluster(out) as address:
        print(f"Dask scheduler at {address} with {WORKERS} workers (loopback only)")
        command = [
            sys.executable,
            "-m",
            "cosim",
            "campaign",
            str(HERE / "campaign.toml"),
            "--out",
            str(campaign_dir),
            "--scheduler",
            address,
            "--no-progress",
        ]
        status = subprocess.run(command).returncode
    print(
        f"cosim campaign exit status: {status}  "
        "(0 every run flown, 1 some could not run, 2 bad input)"
    )
    if status == 2:
        return 2

    # One row per run: the varied keys, status, verdict, every metric, and where it ran.
    rows = pd.read_parquet(campaign_dir / "results.parquet")
    columns = [
        "faults[0].rate_deg_s",
        "faults[0].start_s",
        "status",
        "passed",
        "fpa_max_dev_from_nominal_deg",
    ]
    table = rows.sort_values(columns[:2])[columns]
    with pd.option_context("display.float_format", "{:.3f}".format, "display.width", 120):
        print(table.to_string(index=False))
    print(
        f"runs flown on {rows['worker'].nunique()} worker processes; mean run wall time "
        f"{rows['wall_s'].mean():.2f} s"
    )
    return status


if __name__ == "__main__":
    sys.exit(main())
