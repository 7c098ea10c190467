"""``python -m cosim nightly [SCENARIO_DIR] [--out DIR] [--history FILE] [--baseline NAME]
[--explain]``.

Without ``--out`` the night goes to ``reports/nightly/<UTC date and time>``; it is judged against
the baseline committed in ``baselines/default`` unless told otherwise.

Exit status 0 when every scenario passes (an expected failure that fails counts as a pass), 1 when
any fails a threshold, fails to fly or regresses against the baseline, 2 on bad input.
"""

import sys
from datetime import datetime, timezone
from pathlib import Path


def add_arguments(parser):
    parser.add_argument(
        "scenario_dir",
        nargs="?",
        default="scenarios",
        help="folder of scenario TOML files (default: scenarios/)",
    )
    parser.add_argument(
        "--out",
        default=None,
        help="night output folder: runs/, summary.json, index.html (default: reports/nightly/<UTC "
        "date and time>); a previous night folder is reused, any other folder refused (see "
        "--force), a file always refused",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into an --out folder that is not a night folder, keeping every other file "
        "there",
    )
    parser.add_argument(
        "--history",
        default="reports/history.sqlite",
        help="SQLite history (default: reports/history.sqlite)",
    )
    parser.add_argument(
        "--baseline",
        default=None,
        help="baseline name to judge against (default: 'default', skipped when never accepted; "
        "a name given here must exist)",
    )
    parser.add_argument(
        "--baseline-root",
        default=None,
        help="folder holding baselines (default: baselines/ at the project root, committed)",
    )
    parser.add_argument(
        "--junit",
        metavar="FILE",
        default=None,
        help="also write the night's JUnit XML test report here, for a CI server (it is always "
        "written as junit.xml in the night folder, beside summary.md)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: the core count)"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        help="a Dask scheduler (tcp://host:port) to fly the night on instead of local workers",
    )
    parser.add_argument(
        "--explain",
        action="store_true",
        help="also fly each run's assumption ladder (cosim explain) and show each scenario's "
        "dominant effect in the index",
    )
    from cosim.commands.explain import add_horizon_argument

    add_horizon_argument(parser)
    parser.add_argument(
        "--sweep",
        metavar="SCENARIO",
        default=None,
        help="after the night, sweep this scenario's amplitude and show the validity envelope",
    )
    parser.add_argument(
        "--sweep-key",
        default="reference.fpa[0].fpa_deg",
        help="scenario key swept (default: the first FPA step, reference.fpa[0].fpa_deg; "
        "fault magnitudes e.g. faults[0].effectiveness)",
    )
    parser.add_argument(
        "--sweep-amplitudes",
        default=None,
        help="comma-separated values (default for FPA steps: 0.5,1,2,3,5,7.5,10 deg)",
    )
    parser.add_argument(
        "--sweep-bound-deg",
        type=float,
        default=None,
        help="stated bound on the max FPA prediction error, deg (default 0.3)",
    )


def default_out():
    """``reports/nightly/<UTC date and time>``: a new folder for each night, sorted by when it
    ran."""
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H%M%SZ")
    return Path.cwd() / "reports" / "nightly" / stamp


def main(args):
    from cosim.infra.errors import InputError
    from cosim.nightly.night import run_night

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", "", "must be at least 1")
    sweep = None
    if args.sweep is not None:
        from cosim.analysis.validity import DEFAULT_BOUND_DEG
        from cosim.runs.sweep import DEFAULT_FPA_AMPLITUDES_DEG

        amplitudes = DEFAULT_FPA_AMPLITUDES_DEG
        if args.sweep_amplitudes:
            try:
                amplitudes = tuple(float(a) for a in args.sweep_amplitudes.split(","))
            except ValueError:
                raise InputError(
                    "--sweep-amplitudes", "", "must be comma-separated numbers"
                ) from None
        bound = DEFAULT_BOUND_DEG if args.sweep_bound_deg is None else args.sweep_bound_deg
        if not bound > 0:
            raise InputError("--sweep-bound-deg", "", "must be > 0")
        sweep = {
            "scenario": args.sweep,
            "key": args.sweep_key,
            "amplitudes": amplitudes,
            "bound_deg": bound,
        }
    if args.out is None:
        args.out = default_out()
    summary = run_night(
        args.scenario_dir,
        args.out,
        args.history,
        baseline_name=args.baseline or "default",
        baseline_root=args.baseline_root,
        workers=args.workers,
        scheduler=args.scheduler,
        require_baseline=args.baseline is not None,
        sweep=sweep,
        force=args.force,
        explain_horizon_s=args.horizon if args.explain else None,
        junit=args.junit,
    )
    counts = ", ".join(f"{k}: {v}" for k, v in sorted(summary["counts"].items()))
    print(
        f"night {summary['night']['id']} {summary['night']['state']}: {counts}; index: "
        f"{args.out}/index.html",
        file=sys.stderr,
    )
    return summary["exit_status"]
