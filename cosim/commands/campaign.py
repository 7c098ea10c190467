"""``python -m cosim campaign CAMPAIGN.toml --out DIR [--workers N] [--scheduler ADDRESS]``."""

from pathlib import Path


def add_arguments(parser):
    parser.add_argument("campaign", type=Path, help="campaign file (TOML)")
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="campaign folder; rerunning into the same folder resumes; any folder that is "
        "not a campaign folder is refused (see --force), a file always refused",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into an --out folder that is not a campaign folder, keeping every other file "
        "there",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: one per core); ignored with --scheduler",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler (tcp://host:port): run there instead",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-report", action="store_true", help="do not write report.html")


def main(args):
    """Exit status 0 when every run has a result and none failed to run, 1 when some failed, 2 bad
    input."""
    from cosim.campaign.flights import run_campaign
    from cosim.config.campaign import load_campaign
    from cosim.infra.errors import InputError

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", str(args.workers), "must be >= 1")
    campaign = load_campaign(args.campaign)
    result = run_campaign(
        campaign,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        write_report=not args.no_report,
        force=args.force,
    )
    print(
        f"{campaign.name}: {result.total} runs ({result.skipped} already done, {result.executed} "
        "run now, "
        f"{result.failed} failed) -> {result.out_dir / 'results.parquet'}"
    )
    return 1 if result.failed else 0
