"""``python -m cosim baseline accept DIR [--reason TEXT] [--name NAME] [--history FILE]``.

Promotes a complete night's results (metrics and golden time series) to the baseline, by default
``baselines/<NAME>/`` at the project root (committed with the code), and records when and why in the
history.
"""

import sys


def add_arguments(parser):
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    accept = sub.add_parser("accept", help="promote a night's results to the baseline")
    accept.add_argument("night_dir", help="a nightly output folder (holding summary.json)")
    accept.add_argument(
        "--reason", default=None, help="why this night becomes the baseline (recorded)"
    )
    accept.add_argument("--name", default="default", help="baseline name (default: default)")
    accept.add_argument(
        "--history",
        default="reports/history.sqlite",
        help="SQLite history (default: reports/history.sqlite)",
    )
    accept.add_argument(
        "--force",
        action="store_true",
        help="write into a --baseline-root/--name folder that is not a baseline folder, keeping "
        "every other file there",
    )
    accept.add_argument(
        "--baseline-root",
        default=None,
        help="folder holding baselines (default: baselines/ at the project root, committed)",
    )


def main(args):
    from cosim.nightly.baseline import accept, check_baseline_out
    from cosim.nightly.history import HistoryError, check_history

    # Before anything is written: where the baseline goes, and a damaged history, are bad input.
    check_baseline_out(args.name, args.baseline_root, force=args.force)
    check_history(args.history)
    try:
        result = accept(
            args.night_dir,
            name=args.name,
            reason=args.reason,
            history_path=args.history,
            root=args.baseline_root,
            force=args.force,
        )
    except HistoryError as exc:  # the file failed after its check, once the baseline was written
        print(
            f"baseline {args.name!r} written, but the history could not record it: {exc}",
            file=sys.stderr,
        )
        return 1
    print(
        f"baseline {args.name!r} accepted {result['accepted_at']} in {result['folder']}: "
        f"{len(result['promoted'])} scenarios promoted"
    )
    for item in result["skipped"]:
        print(f"  not promoted: {item['name']} ({item['why']})")
    if result["dropped"]:
        print(f"  dropped (not in that night): {', '.join(result['dropped'])}")
    return 0
