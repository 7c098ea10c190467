"""A user's controller never decides the verdict (issue 24, classes 1 and 2), through the real CLI.

A ``sys.exit(0)``, a ``KeyboardInterrupt`` or a bare ``BaseException`` raised in a controller's
step, and a step returning garbage in the default deviation convention, end the flight as failed
with its data kept: exit 1, the run folder written, the reason in the manifest. A ``sys.exit``
outside the flight (in the constructor) is exit 1 with one line, never 0.
"""

import json

import pytest
from reliability_helpers import run_cli

LAW = """
import sys


class Law:
    input_names = ("vtas_mps",)

    def __init__(self, rate_hz, what="none", at_s=0.5):
        self.rate_hz, self.what, self.at_s = rate_hz, what, at_s
        if what == "exit_in_init":
            sys.exit(0)

    def new_context(self, inputs0):
        return self

    def step(self, t_s, inputs):
        if t_s < self.at_s:
            return [0.0, 0.0, 0.0]
        if self.what == "exit":
            sys.exit(0)
        if self.what == "keyboard":
            raise KeyboardInterrupt
        if self.what == "base":
            raise BaseException("mine")
        return {"none": None, "string": "abc", "nested": [[0.0], [0.0], [0.0]],
                "dict": {"a": 1.0, "b": 2.0, "c": 3.0}}[self.what]
"""


def _run(tmp_path, what):
    (tmp_path / "law.py").write_text(LAW, encoding="utf-8")
    (tmp_path / "s.toml").write_text(
        '[scenario]\nname = "s"\nverifies = "user code"\nduration_s = 1.0\n'
        '[controller]\nkind = "python"\nclass = "law:Law"\n'
        f'[controller.options]\nwhat = "{what}"\n',
        encoding="utf-8",
    )
    tmp = tmp_path / "tmp"
    proc = run_cli("run", "s.toml", "--out", "out", "--no-report", tmpdir=tmp, cwd=tmp_path)
    assert list(tmp.iterdir()) == []
    return proc


@pytest.mark.parametrize("what", ["exit", "keyboard", "base", "none", "string", "nested", "dict"])
def test_a_controller_ending_its_flight_is_a_failed_run_with_its_data(tmp_path, what):
    proc = _run(tmp_path, what)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text(encoding="utf-8"))
    flight = manifest["flights"]["airframe"]
    assert flight["status"] == "failed", flight
    assert "0.500 s" in flight["reason"]
    import pandas as pd

    table = pd.read_parquet(tmp_path / "out" / "timeseries.parquet")
    assert len(table) == 60  # the rows before t = 0.5 s at 120 Hz are kept


def test_sys_exit_outside_the_flight_is_not_exit_0(tmp_path):
    proc = _run(tmp_path, "exit_in_init")
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
