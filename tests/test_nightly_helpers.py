"""Short scenarios and CLI helpers shared by the nightly and browser tests (no tests of its own)."""

import json
import subprocess
import sys
from pathlib import Path

from cosim import PROJECT_ROOT

#: Short flights keep the suite inside its budget: 6 s holds a prefiltered 1 deg FPA step from 1 s
#: (tau 1 s, so the command has settled by ~6 s) and the response to it.
DURATION_S = 6.0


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
# The paper cases' fast stabilizer: with the airframe's 1 deg/s one this flight limit-cycles (elevator
# +-1.4 deg at 0.8 Hz) and the default oscillation limits fail it; a "clean" case must be clean.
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
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], cwd=PROJECT_ROOT,
                          capture_output=True, text=True, timeout=timeout)


def summary(out_dir):
    """summary.json of a night as a dict, and its scenarios by name."""
    data = json.loads((Path(out_dir) / "summary.json").read_text(encoding="utf-8"))
    return data, {s["name"]: s for s in data["scenarios"]}
