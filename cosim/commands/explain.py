"""``python -m cosim explain RUN_DIR [--workers N] [--scheduler ADDR] [--horizon S]``.

Flies the assumption ladder of a finished run and writes ``explain.json``, ``explain.parquet`` and
the report's "Explaining the gap" section into the run folder. Exit status 0, or 2 on bad input
(nothing written).
"""

from pathlib import Path


def add_horizon_argument(parser):
    from cosim.explain.explanation import DEFAULT_HORIZON_S

    parser.add_argument(
        "--horizon",
        type=float,
        default=DEFAULT_HORIZON_S,
        metavar="S",
        help="H (s) of the re-initialized linear prediction, restarted from the airframe's "
        f"state every H seconds (default {DEFAULT_HORIZON_S:g})",
    )


def add_workers_argument(parser, prefix=""):
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help=f"{prefix}local worker processes for the ladder's flights (default: 2 forked "
        "workers where the machine has two CPUs and workers fork, else 1: in this process); "
        "ignored with --scheduler",
    )


def default_workers():
    """The ladder's local workers when ``--workers`` is not given: 2 where this process may use two
    CPUs and local workers fork (Linux: they start in milliseconds; a 60 s run's 17 rungs then fly
    in ~1.4 s instead of ~2.6 s in one process), else 1 (in this process). A worker process of a
    pool explains in itself."""
    import multiprocessing

    from cosim.infra.forking import usable_cpus
    from cosim.infra.parallel import START_METHOD

    forks = START_METHOD == "fork" and multiprocessing.parent_process() is None
    return 2 if usable_cpus() >= 2 and forks else 1


def add_arguments(parser):
    parser.add_argument(
        "run_dir", type=Path, help="a run folder (cosim run's output), e.g. reports/runs/loe"
    )
    add_workers_argument(parser)
    parser.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler (tcp://host:port): fly the rungs there",
    )
    add_horizon_argument(parser)
    parser.add_argument("--no-report", action="store_true", help="do not rewrite report.html")


def check_workers(workers):
    from cosim.infra.errors import InputError

    if workers is not None and workers < 1:
        raise InputError("--workers", str(workers), "must be >= 1")


def summary_lines(explain):
    """The explanation as short lines for the terminal."""
    lines = []
    for view, title in (("closed_loop", "closed loop"), ("lock_step", "lock-step")):
        from cosim.explain.gaps import dominant_share

        data = explain[view]
        dominant, share = dominant_share(data)
        total = data["total"]["fpa_max_gap_deg"]
        head = f"{title}: total FPA gap {total:.3g} deg (max); dominant effect: "
        lines.append(
            head + (f"{dominant} ({100 * share:.0f} % of the FPA RMS gaps)" if dominant else "none")
        )
        for e in data["effects"]:
            share_text = "n/a" if e["share"] is None else f"{100 * e['share']:.1f} %"
            lines.append(
                f"  {e['name']:<18} FPA max {e['fpa_max_gap_deg']:.3g} deg, RMS "
                f"{e['fpa_rms_gap_deg']:.3g} deg,"
                f" share {share_text}"
            )
    r = explain["reinitialized"]
    lines.append(
        f"re-initialized every {r['horizon_s']:g} s: FPA max {r['fpa_max_gap_deg']:.3g} deg "
        f"(open loop {r['open_loop']['fpa_max_gap_deg']:.3g} deg)"
    )
    t = explain["timing"]
    lines.append(
        f"{t['flights']} flights in {t['wall_s']:.1f} s ({t['executor'].get('kind')}, "
        f"{t['executor'].get('workers')} workers)"
    )
    return lines


def explain_and_print(args, run_dir):
    """Explain ``run_dir`` with the command line's ``--workers``, ``--scheduler``, ``--horizon``
    and ``--no-report`` (``cosim explain``, ``cosim run --explain``) and print its summary lines;
    returns the explanation."""
    from cosim.explain.explanation import explain_run

    explain = explain_run(
        run_dir,
        workers=args.workers or default_workers(),
        scheduler=args.scheduler,
        horizon_s=args.horizon,
        write_report=not args.no_report,
    )
    for line in summary_lines(explain):
        print(line)
    return explain


def main(args):
    check_workers(args.workers)
    explain_and_print(args, args.run_dir)
    print(f"explain: {args.run_dir / 'explain.json'}")
    return 0
