"""A user's controller never decides the verdict (issue 24, classes 1 and 2), through the real CLI.

A ``sys.exit(0)``, a ``KeyboardInterrupt`` or a bare ``BaseException`` raised in a controller's
step, and a step returning garbage in the default deviation convention, end the flight as failed
with its data kept: exit 1, the run folder written, the reason in the manifest. A ``sys.exit``
outside the flight (in the constructor) is exit 1 with one line, never 0.
"""

import json

import pytest
from reliability_helpers import assert_refused, run_cli, snapshot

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


# ----------------------------------------------------------------------------------------------
# A python-control system function (``kind = "statespace"``, ``system = "module:function"``)

SYSTEMS = """
from pathlib import Path

import control
import numpy as np


def _system(update=None, output=None):
    def upd(t, x, u, params):
        return -x

    def out(t, x, u, params):
        return np.zeros(3)

    return control.NonlinearIOSystem(
        update or upd, output or out, inputs=1, outputs=3, states=1, dt=0
    )


def counted():
    with open(Path(__file__).with_name("calls.txt"), "a", encoding="utf-8") as fh:
        fh.write("called\\n")
    return _system()


def update_raises():
    def upd(t, x, u, params):
        if t >= 0.5:
            raise RuntimeError("update broke")
        return -x

    return _system(update=upd)


def output_short():
    return _system(output=lambda t, x, u, params: np.zeros(2) if t >= 0.5 else np.zeros(3))


def factory_raises():
    raise RuntimeError("factory broke")


def factory_exits():
    raise SystemExit(3)
"""


def _run_system(tmp_path, function):
    (tmp_path / "systems.py").write_text(SYSTEMS, encoding="utf-8")
    (tmp_path / "s.toml").write_text(
        '[scenario]\nname = "s"\nverifies = "user system"\nduration_s = 1.0\n'
        f'[controller]\nkind = "statespace"\nsystem = "systems:{function}"\n'
        'inputs = ["vtas_mps"]\noutputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]\n',
        encoding="utf-8",
    )
    tmp = tmp_path / "tmp"
    proc = run_cli("run", "s.toml", "--out", "out", "--no-report", tmpdir=tmp, cwd=tmp_path)
    assert list(tmp.iterdir()) == []
    return proc


@pytest.mark.parametrize(
    ("function", "words", "rows"),
    [
        ("update_raises", "the system's update function raised RuntimeError: update broke", 59),
        ("output_short", "the system's output function returned 2 values, not 3", 60),
    ],
)
def test_a_system_failing_mid_flight_is_a_failed_run_with_its_data(tmp_path, function, words, rows):
    """Its update raising (inside the integration over the tick at 0.492 s, which reaches 0.5 s)
    or its output the wrong length: exit 1, the folder written, the rows before kept."""
    proc = _run_system(tmp_path, function)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text(encoding="utf-8"))
    flight = manifest["flights"]["airframe"]
    assert flight["status"] == "failed" and words in flight["reason"], flight
    import pandas as pd

    assert len(pd.read_parquet(tmp_path / "out" / "timeseries.parquet")) == rows


def test_the_system_function_is_called_once(tmp_path):
    """Once, at load: the flights fly the system it returned (three flights, one call)."""
    proc = _run_system(tmp_path, "counted")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "calls.txt").read_text(encoding="utf-8").splitlines() == ["called"]


@pytest.mark.parametrize(
    ("function", "words"),
    [("factory_raises", "RuntimeError: factory broke"), ("factory_exits", "SystemExit(3)")],
)
def test_a_failing_system_function_is_a_one_line_refusal(tmp_path, function, words):
    (tmp_path / "systems.py").write_text(SYSTEMS, encoding="utf-8")
    proc = _run_system(tmp_path, function)
    assert_refused(proc, "s.toml", "controller.system", f"systems:{function}() raised {words}")
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------------------------
# Refused before anything flies: what the run could not record, attributes that cannot be read

CLASSES = """
class Base:
    input_names = ("vtas_mps",)
    diagnostic_names = ()

    def __init__(self, rate_hz, **options):
        self.rate_hz = rate_hz

    def new_context(self, inputs0):
        return self

    def step(self, t_s, inputs):
        return [0.0, 0.0, 0.0, 1.0]


class EprDiagnostic(Base):
    diagnostic_names = ("epr",)


class InputsFive(Base):
    input_names = 5


class InputsString(Base):
    input_names = "vtas_mps"


class RateRaises(Base):
    def __init__(self, rate_hz, **options):
        pass

    @property
    def rate_hz(self):
        raise RuntimeError("no rate")


class DiagnosticsRaise(Base):
    @property
    def diagnostic_names(self):
        raise KeyboardInterrupt
"""


@pytest.mark.parametrize(
    ("cls", "options", "words"),
    [
        ("EprDiagnostic", "", ("controller.class", "'epr'", "ctrl.epr")),
        (
            "Base",
            "when = 1979-05-27T07:32:00Z\n",
            ("controller.options.when", "TOML datetime", "manifest.json"),
        ),
        ("Base", "t = {at = [1, 07:32:00]}\n", ("controller.options.t.at.1", "TOML time")),
        ("InputsFive", "", ("controller.class", "input_names is 5, not a list or tuple")),
        ("InputsString", "", ("controller.class", "input_names is 'vtas_mps', not a list")),
        ("RateRaises", "", ("controller.class", "rate_hz raised RuntimeError: no rate")),
        ("DiagnosticsRaise", "", ("controller.class", "diagnostic_names raised KeyboardInterrupt")),
    ],
)
def test_what_a_run_could_not_record_or_read_is_refused_before_flying(
    tmp_path, cls, options, words
):
    (tmp_path / "laws.py").write_text(CLASSES, encoding="utf-8")
    (tmp_path / "s.toml").write_text(
        '[scenario]\nname = "s"\nverifies = "refusals"\nduration_s = 1.0\n'
        f'[controller]\nkind = "python"\nclass = "laws:{cls}"\n[controller.options]\n{options}',
        encoding="utf-8",
    )
    before = snapshot(tmp_path)
    tmp = tmp_path / "tmp"
    proc = run_cli("run", "s.toml", "--out", "out", tmpdir=tmp, cwd=tmp_path)
    assert_refused(proc, "s.toml", *words)
    assert not (tmp_path / "out").exists()
    assert list(tmp.iterdir()) == []
    after = {k: v for k, v in snapshot(tmp_path).items() if "__pycache__" not in k and k != "tmp"}
    assert after == {k: v for k, v in before.items() if "__pycache__" not in k}
