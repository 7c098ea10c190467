"""``python -m cosim run SCENARIO.toml [--out DIR] [--no-report] [--explain]``: fly one scenario,
write its folder.

With ``--explain`` the run's assumption ladder is flown after it (``cosim explain``, on
``--workers`` local processes or a Dask ``--scheduler``) and the report carries its "Explaining the
gap" section.

Exit status: 0 when the run passed (ok, every threshold of the scenario and every default limit met,
fault-free twin healthy; the summary prints why it did not), 1 when it did not (a scenario marked
``expect = "fail"`` is reported the same way; the nightly suite judges the expectation), 2 on bad
input (nothing written).
"""

from pathlib import Path


def add_arguments(parser):
    parser.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/stab_runaway.toml")
    parser.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="run folder (default: reports/runs/<scenario name>); a previous run folder is "
        "replaced, any other folder refused (see --force), a file always refused",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into an --out folder that is not a run folder: the run's files are "
        "written into it and every other file there is kept",
    )
    parser.add_argument("--no-report", action="store_true", help="skip report.html")
    parser.add_argument(
        "--explain",
        action="store_true",
        help="also fly the run's assumption ladder (cosim explain) and add it to the report",
    )
    from cosim.commands.explain import add_workers_argument

    add_workers_argument(parser, prefix="with --explain: ")
    parser.add_argument(
        "--scheduler",
        default=None,
        help="with --explain: a Dask scheduler (tcp://host:port) to fly the ladder on",
    )
    from cosim.commands.explain import add_horizon_argument

    add_horizon_argument(parser)
    parser.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override a scenario key, e.g. --set controller.rho=0 (TOML value syntax)",
    )


def _overrides(items, source):
    import tomllib

    from cosim.infra.errors import ScenarioError

    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(source, item, "--set needs KEY=VALUE")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text  # a bare word is a string
        out[key.strip()] = value
    return out


def main(args):
    from cosim.config.scenario import load_scenario
    from cosim.runs.runner import run_scenario
    from cosim.runs.terminal import summary_lines

    scenario = load_scenario(args.scenario, overrides=_overrides(args.set, args.scenario) or None)
    if args.explain:  # refused before anything flies, like every other bad input
        from cosim.commands.explain import check_workers
        from cosim.explain.explanation import check_horizon, check_ladder_airframe

        check_workers(args.workers)
        check_ladder_airframe(scenario.airframe, scenario.source, "scenario.airframe")
        check_horizon(args.horizon, scenario, "--horizon")
    result = run_scenario(
        scenario,
        None if args.out is None else Path(args.out),
        write_report=not args.no_report and not args.explain,
        force=args.force,
    )
    for line in summary_lines(result):
        print(line)
    if args.explain:
        from cosim.commands.explain import explain_and_print

        explain_and_print(args, result.run_dir)
    m = result.metrics
    if scenario.expect == "fail":
        verdict = (
            "failed as expected"
            if not m.get("passed")
            else "PASSED, but the scenario expects a failure"
        )
        print(f"  expect = fail ({scenario.expect_reason}): {verdict}")
    where = result.run_dir / "report.html"
    print(f"report: {where if where.exists() else result.run_dir}")
    return 0 if m.get("passed") else 1
