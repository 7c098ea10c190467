"""``python -m cosim run SCENARIO.toml [--out DIR] [--no-report]``: fly one scenario, write its folder.

Exit status: 0 when the run passed (ok, every threshold of the scenario and every default limit met,
fault-free twin healthy; the summary prints why it did not), 1 when it did not (a scenario marked ``expect = "fail"`` is reported the same way; the nightly suite
judges the expectation), 2 on bad input (nothing written).
"""

from pathlib import Path


def add_arguments(parser):
    parser.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/stab_runaway.toml")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="run folder (default: reports/runs/<scenario name>); a previous run folder is "
                             "replaced, any other folder refused (see --force), a file always refused")
    parser.add_argument("--force", action="store_true",
                        help="write into an --out folder that is not a run folder: the run's files are "
                             "written into it and every other file there is kept")
    parser.add_argument("--no-report", action="store_true", help="skip report.html")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                        help="override a scenario key, e.g. --set controller.rho=0 (TOML value syntax)")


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
            value = text                        # a bare word is a string
        out[key.strip()] = value
    return out


def main(args):
    from cosim.runs.runner import run_scenario, summary_lines
    from cosim.config.scenario import load_scenario

    scenario = load_scenario(args.scenario, overrides=_overrides(args.set, args.scenario) or None)
    result = run_scenario(scenario, None if args.out is None else Path(args.out),
                          write_report=not args.no_report, force=args.force)
    for line in summary_lines(result):
        print(line)
    m = result.metrics
    if scenario.expect == "fail":
        verdict = "failed as expected" if not m.get("passed") else "PASSED, but the scenario expects a failure"
        print(f"  expect = fail ({scenario.expect_reason}): {verdict}")
    where = result.run_dir / "report.html"
    print(f"report: {where if where.exists() else result.run_dir}")
    return 0 if m.get("passed") else 1
