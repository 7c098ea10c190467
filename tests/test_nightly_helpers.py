"""Short scenarios, CLI helpers and the shared short night of the nightly, browser, history and
sweep
tests (no tests of its own)."""

import json
import subprocess
import sys
from pathlib import Path

from cosim import PROJECT_ROOT

#: Short flights keep the suite inside its budget: 6 s holds a prefiltered 1 deg FPA step from 1 s
#: (tau 1 s, so the command has settled by ~6 s) and the response to it.
DURATION_S = 6.0

GENEROUS = {
    "fpa_max_error_deg": 5.0
}  # a 1 deg step tracked within 5 deg: met by any flight that holds
BROKEN = {"fpa_max_error_deg": 1e-6}  # no flight tracks a 1 deg step within a micro-degree

#: The short night's validity sweep of clean_a: FPA steps of 0.5, 2 and 6 deg, a 12 times larger
# step : at the top, so the prediction error must grow across the sweep
# (tests/test_validity_sweep.py).
SWEEP_AMPLITUDES_DEG = (0.5, 2.0, 6.0)


def write_scenario(folder, name, thresholds, expect=None, faults=""):
    """Write a short scenario TOML into ``folder``; returns its path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    expect_lines = "" if expect is None else f'expect = "fail"\nreason = "{expect}"\n'
    limits = "\n".join(f"{k} = {v!r}" for k, v in thresholds.items())
    text = f"""[scenario]
name = "{name}"
verifies = "nightly test case {name}"
duration_s = {DURATION_S}
{expect_lines}
# The paper cases' fast stabilizer: with the airframe's 1 deg/s one this flight limit-cycles
# (elevator +-1.4 deg at 0.8 Hz) and the default oscillation limits fail it; a "clean" case must
# be clean.
[actuators.stabilizer]
rate_limit_deg_s = 15.0

[controller]
gains = "paper"

[reference]
prefilter = "second_order"
prefilter_tau_s = 1.0

[[reference.fpa]]
time_s = 1.0
fpa_deg = 1.0
{faults}
[thresholds]
{limits}
"""
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def cosim(*args, timeout=600):
    """Run ``python -m cosim ARGS`` from the project root; returns the CompletedProcess."""
    return subprocess.run(
        [sys.executable, "-m", "cosim", *map(str, args)],
        cwd=PROJECT_ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def summary(out_dir):
    """summary.json of a night as a dict, and its scenarios by name."""
    data = json.loads((Path(out_dir) / "summary.json").read_text(encoding="utf-8"))
    return data, {s["name"]: s for s in data["scenarios"]}


def fly_short_night(root):
    """One real night of five short scenarios on two workers, with a validity sweep; its outputs in
    ``root``.

    The cases: two clean ones, one with a broken threshold, an expected failure and an unexpected
    pass (tests/test_nightly_cli.py), judged on their thresholds alone (``--baseline-root`` an empty
    folder), and after the night a sweep of clean_a over :data:`SWEEP_AMPLITUDES_DEG` at the default
    bound; its JUnit file also goes to ``root/ci/junit.xml`` (``--junit``). Several test files read
    this one night (tests/conftest.py, ``short_night``); none may change it. Returns ``{root, scen,
    out, history, proc, junit}``.
    """
    root = Path(root)
    scen = root / "scenarios"
    write_scenario(scen, "clean_a", GENEROUS)
    write_scenario(scen, "clean_b", GENEROUS)
    write_scenario(scen, "broken", BROKEN)
    write_scenario(
        scen, "known_limit", BROKEN, expect="tracks a 1 deg step within 1e-6 deg: it cannot"
    )
    write_scenario(scen, "maybe_fixed", GENEROUS, expect="was thought to fail; it flies fine")
    history = root / "history.sqlite"
    junit = root / "ci" / "junit.xml"  # --junit into a folder that does not exist yet
    proc = cosim(
        "nightly",
        scen,
        "--out",
        root / "night1",
        "--history",
        history,
        "--workers",
        2,
        "--baseline-root",
        root / "no_baselines",
        "--sweep",
        "clean_a",
        "--sweep-amplitudes",
        ",".join(map(str, SWEEP_AMPLITUDES_DEG)),
        "--junit",
        junit,
    )
    return {
        "root": root,
        "scen": scen,
        "out": root / "night1",
        "history": history,
        "proc": proc,
        "junit": junit,
    }
