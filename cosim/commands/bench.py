"""``python -m cosim bench [--json FILE] [--quick]``: the harness's speed against bare JSBSim (issue
7).

Prints each figure as it is measured (see :mod:`cosim.benchmark.bench`), then the goals met or not,
and writes the figures with the machine's description and provenance to ``--json`` (atomically).
Always exits 0 when the measurements ran: a missed goal is a finding, not an error. The machine is
shared, so the load average is printed and recorded with the figures.
"""

import os
from pathlib import Path

_UNITS = {
    "bare_steps_per_s": "steps/s",
    "cosim_steps_per_s": "steps/s",
    "ratio": "",
    "run_wall_s": "s",
    "run_process_s": "s",
    "design_s": "s",
    "campaign_efficiency_2w": "",
    "peak_rss_mb": "MiB",
}


def add_arguments(parser):
    parser.add_argument(
        "--json",
        metavar="FILE",
        type=Path,
        default=None,
        help="also write the figures, machine and provenance here (JSON)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace a file at --json that is not a record cosim bench wrote",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a few simulated seconds per measurement (checks that it runs; figures are rough)",
    )


def _print_figure(name, value):
    if isinstance(value, dict):  # a figure per controller kind
        for kind, v in value.items():
            _print_figure(f"{name}.{kind}", v)
        return
    shown = f"{value:,.0f}" if value >= 1000 else f"{value:.3f}"
    print(f"{name:24s} {shown:>12s} {_UNITS.get(name, '')}", flush=True)


def main(args):
    from cosim.benchmark.bench import run_all
    from cosim.infra.outputs import check_output_file, write_json_atomic
    from cosim.infra.provenance import machine, stamp

    if args.json is not None:  # before minutes of measuring: a bad path writes nothing
        args.json = Path(os.path.abspath(args.json))
        check_output_file(args.json, option="--json", kind="bench", force=args.force)

    load_before = os.getloadavg()
    print(
        f"cosim bench{' --quick' if args.quick else ''}: load average {load_before[0]:.2f} "
        f"on {os.cpu_count()} cores",
        flush=True,
    )
    result = run_all(quick=args.quick, report=_print_figure)
    d = result["details"]
    loop = max(d["stepping"]["cosim"], key=lambda r: r["cosim_steps_per_s"])
    rss = d["peak_rss_mb"]
    print(
        f"context: the timed airframe flight ended {loop['status']} at {loop['stop_time_s']:.1f} "
        "s; "
        f"CPU time per frame {d['stepping']['cpu_us_per_step']['bare']:.1f} us bare, "
        f"{d['stepping']['cpu_us_per_step']['cosim']:.1f} us in the loop; the machine gave two "
        "processes "
        f"{d['campaign_efficiency_2w']['machine_2_process_efficiency']:.2f} of two cores during "
        "the campaign, "
        "whose efficiency with worker start-up included was "
        f"{d['campaign_efficiency_2w']['end_to_end_efficiency']:.3f} "
        f"(first results after {d['campaign_efficiency_2w']['one_worker']['first_results_s']:.2f} "
        "s on 1 worker, "
        f"{d['campaign_efficiency_2w']['two_workers']['first_results_s']:.2f} s on 2); "
        f"the {rss['duration_s']:.0f} s run of {rss['scenario']} ended {rss['status']}"
        + (f" ({rss['reason']})" if rss.get("reason") else "")
    )
    kinds = d["ratio_by_controller"]
    print(
        "controller kinds on stab_runaway: "
        + "; ".join(
            f"{kind} ratio {ratio:.3f}, step {kinds['step_us'][kind]:.1f} us alone, flight "
            f"{kinds['flights'][kind]['status']}"
            for kind, ratio in result["figures"]["ratio_by_controller"].items()
        )
    )
    for name, goal in result["goals"].items():
        head, _, kind = name.partition(".")
        value = result["figures"][head][kind] if kind else result["figures"][name]
        print(f"goal {name} {goal['goal']}: {value:.3f} -> {'met' if goal['met'] else 'NOT met'}")
    if args.json is not None:
        record = {
            "benchmark": "cosim bench",
            **result,
            "loadavg_before": load_before,
            "machine": machine(),
            **stamp(),
        }
        write_json_atomic(args.json, record)
        print(f"wrote {args.json}")
    return 0
