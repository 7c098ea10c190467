"""User code that ends its process is a failed run, never exit 0 (issue 24, class 1), through the
real CLI: ``os._exit(0)`` and a segfault (``ctypes.string_at(0)``) in a Python controller's step,
in ``cosim run``, in a night of several scenarios and in a campaign; a user's
``KeyboardInterrupt`` or ``sys.exit`` in a worker is a failed run with its data kept (class 2).

A user-code controller flies in a forked child (cosim/runs/contained.py): the run folder is written
by the parent with the rows recorded before the child died (0.5 s at 120 Hz: 60 rows), the files
around are unchanged and the temporary directory is left empty. Flights of 1 s.
"""

import json
import signal
import subprocess

import pandas as pd
import pytest
from processes import signal_when
from reliability_helpers import assert_refused, run_cli, snapshot

from cosim import PROJECT_ROOT

LAW = """
import ctypes
import os
import sys


class Law:
    input_names = ("vtas_mps",)

    def __init__(self, rate_hz, what="none", at_s=0.5):
        self.rate_hz, self.what, self.at_s = rate_hz, what, at_s
        if what == "os_exit_in_init":
            os._exit(0)

    def new_context(self, inputs0):
        return self

    def step(self, t_s, inputs):
        if t_s >= self.at_s:
            if self.what == "os_exit":
                os._exit(0)
            if self.what == "segv":
                ctypes.string_at(0)
            if self.what == "keyboard":
                raise KeyboardInterrupt
            if self.what == "exit":
                sys.exit(0)
        return [0.0, 0.0, 0.0]
"""


def _scenario(folder, name, what, duration_s=1.0):
    (folder / f"{name}.toml").write_text(
        f'[scenario]\nname = "{name}"\nverifies = "user code"\nduration_s = {duration_s}\n'
        '[controller]\nkind = "python"\nclass = "law:Law"\n'
        f'[controller.options]\nwhat = "{what}"\n',
        encoding="utf-8",
    )
    return folder / f"{name}.toml"


def _failed_with_rows(run_dir, how, killed=True):
    """The run folder of a run whose controller ended it at 0.5 s (``killed``: its process):
    failed, the reason saying how, the 60 rows before kept (and the twins never flown)."""
    manifest = json.loads((run_dir / "manifest.json").read_text(encoding="utf-8"))
    flight = manifest["flights"]["airframe"]
    assert flight["status"] == "failed", flight
    assert how in flight["reason"] and "t = 0.500 s" in flight["reason"], flight["reason"]
    table = pd.read_parquet(run_dir / "timeseries.parquet")
    assert len(table) == 60
    assert table["plant.vtas_mps"].notna().all()  # real rows, not padding
    assert table["nominal.vtas_mps"].isna().all() == killed  # a killed run's twins never flew
    return manifest


@pytest.mark.parametrize(
    ("what", "how"), [("os_exit", "exit status 0"), ("segv", "killed by SIGSEGV")]
)
def test_run_killed_by_its_controller_is_a_failed_run_with_its_rows(tmp_path, what, how):
    (tmp_path / "law.py").write_text(LAW, encoding="utf-8")
    _scenario(tmp_path, "s", what)
    before = snapshot(tmp_path)
    tmp = tmp_path / "tmp"
    proc = run_cli("run", "s.toml", "--out", "out", "--no-report", tmpdir=tmp, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert f"status: failed (the process flying it ended ({how})" in proc.stdout
    _failed_with_rows(tmp_path / "out", how)
    assert list(tmp.iterdir()) == []
    after = snapshot(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith(("out", "tmp", "__pycache__"))} == {
        k: v for k, v in before.items() if not k.startswith("__pycache__")
    }


def test_a_constructor_ending_its_process_is_a_one_line_refusal(tmp_path):
    (tmp_path / "law.py").write_text(LAW, encoding="utf-8")
    _scenario(tmp_path, "s", "os_exit_in_init")
    tmp = tmp_path / "tmp"
    proc = run_cli("run", "s.toml", "--out", "out", tmpdir=tmp, cwd=tmp_path)
    assert_refused(proc, "s.toml", "controller", "exit status 0", "before anything flew")
    assert not (tmp_path / "out").exists() and list(tmp.iterdir()) == []


def test_a_real_interrupt_still_stops_a_contained_run(tmp_path):
    """SIGINT to ``cosim run`` while its child flies: exit 130, no folder, the child gone."""
    import os
    import sys

    (tmp_path / "law.py").write_text(LAW, encoding="utf-8")
    _scenario(tmp_path, "s", "none", duration_s=600.0)
    env = {**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", "")}

    def child_flying(proc):
        try:
            with open(f"/proc/{proc.pid}/task/{proc.pid}/children", encoding="ascii") as fh:
                return [int(pid) for pid in fh.read().split()]
        except OSError:
            return []

    # Its output goes to files (read after the signal, unlike a pipe the child may hold open), so
    # a wrong exit status says what the command printed.
    with open(tmp_path / "stdout.txt", "w") as out, open(tmp_path / "stderr.txt", "w") as err:
        children, status = signal_when(
            [sys.executable, "-m", "cosim", "run", "s.toml", "--out", "out", "--no-report"],
            child_flying,
            within_s=120,
            what="the contained child flying",
            sig=signal.SIGINT,
            cwd=tmp_path,
            env=env,
            stdout=out,
            stderr=err,
        )
    printed = {n: (tmp_path / f"{n}.txt").read_text()[-3000:] for n in ("stdout", "stderr")}
    assert status == 130, printed
    assert not (tmp_path / "out").exists()
    for pid in children:
        assert not os.path.exists(f"/proc/{pid}") or "Z" in _state(pid)


def _state(pid):
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"


@pytest.mark.slow  # a night of four 1 s scenarios on two workers: ~30 s on this machine
def test_a_night_with_killing_and_interrupting_controllers_judges_every_scenario(tmp_path):
    night = tmp_path / "night"
    night.mkdir()
    (night / "law.py").write_text(LAW, encoding="utf-8")
    for name, what in (("a_ok", "none"), ("b_exit", "os_exit"), ("c_kbd", "keyboard")):
        _scenario(night, name, what)
    _scenario(night, "d_ok", "none")
    before = snapshot(night)
    tmp = tmp_path / "tmp"
    proc = run_cli(
        "nightly",
        night,
        "--out",
        tmp_path / "out",
        "--history",
        tmp_path / "h.sqlite",
        "--workers",
        "2",
        tmpdir=tmp,
    )
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text(encoding="utf-8"))
    verdicts = {s["name"]: s for s in summary["scenarios"]}
    assert sorted(verdicts) == ["a_ok", "b_exit", "c_kbd", "d_ok"]
    assert verdicts["a_ok"]["status"] == verdicts["d_ok"]["status"] == "pass"
    for name, how in (("b_exit", "exit status 0"), ("c_kbd", "KeyboardInterrupt")):
        assert verdicts[name]["status"] == "fail" and verdicts[name]["run_status"] == "failed"
        table = pd.read_parquet(tmp_path / "out" / verdicts[name]["run_dir"] / "timeseries.parquet")
        assert len(table) == 60
        assert how in verdicts[name]["run_reason"], verdicts[name]["run_reason"]
    assert snapshot(night) == before
    assert list(tmp.iterdir()) == []


@pytest.mark.slow  # a campaign of five 1 s runs on two workers
def test_a_campaign_records_each_killed_or_exiting_run_as_failed_with_its_rows(tmp_path):
    (tmp_path / "law.py").write_text(LAW, encoding="utf-8")
    _scenario(tmp_path, "base", "none")
    (tmp_path / "c.toml").write_text(
        'name = "c"\ndescription = "user code ends runs"\nscenario = "base.toml"\n'
        "keep_time_series = true\n[parameters]\n"
        '"controller.options.what" = ["none", "os_exit", "segv", "keyboard", "exit"]\n',
        encoding="utf-8",
    )
    tmp = tmp_path / "tmp"
    proc = run_cli("campaign", "c.toml", "--out", "out", "--workers", "2", tmpdir=tmp, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    rows = pd.read_parquet(tmp_path / "out" / "results.parquet")
    by_what = {r["controller.options.what"]: r for _, r in rows.iterrows()}
    assert by_what["none"]["status"] == "ok"
    for what, how in (
        ("os_exit", "exit status 0"),
        ("segv", "SIGSEGV"),
        ("keyboard", "KeyboardInterrupt"),
        ("exit", "SystemExit(0)"),
    ):
        row = by_what[what]
        assert row["status"] == "failed" and not row["worker_lost"], dict(row)
        assert how in row["reason"] and "t = 0.5" in row["reason"], row["reason"]
        table = pd.read_parquet(tmp_path / "out" / "runs" / row["run_id"] / "timeseries.parquet")
        assert len(table) == 60
    assert list(tmp.iterdir()) == []


def test_a_failed_run_whose_reader_closed_the_pipe_still_exits_1(tmp_path):
    """``cosim run s.toml | head -0``: the reader has gone before the summary is printed; the
    command drops its output and still exits with its verdict (it once exited 0)."""
    import os
    import subprocess
    import sys

    (tmp_path / "law.py").write_text(LAW, encoding="utf-8")
    _scenario(tmp_path, "s", "exit")  # sys.exit(0) at 0.5 s: a failed run, exit 1 without a pipe
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "run", "s.toml", "--out", "out", "--no-report"],
        cwd=tmp_path,
        env={**os.environ, "TMPDIR": str(tmp_path)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    proc.stdout.close()  # the reader goes before anything is written
    err = proc.stderr.read()
    assert proc.wait(timeout=300) == 1, err
    assert "Traceback" not in err
    _failed_with_rows(tmp_path / "out", "SystemExit(0)", killed=False)


EXITING_SLAVE = """
import os

from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class CosimExits(Fmi2Slave):
    \"\"\"Holds the trim (zero deviations); os._exit(0) in its step from t = 0.5 s.\"\"\"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time >= 0.5:
            os._exit(0)
        return True
"""


def test_an_fmu_ending_its_process_is_a_failed_run_without_debris(tmp_path):
    """``os._exit(0)`` in an FMU's step (it once made ``cosim run`` exit 0 and left its extraction
    folder in the temporary directory for ever)."""
    from fmu_builders import _build
    from pythonfmu import FmuBuilder

    fmu = _build(FmuBuilder, EXITING_SLAVE, tmp_path / "fmu", "cosim_exits")
    (tmp_path / "s.toml").write_text(
        '[scenario]\nname = "s"\nverifies = "an FMU ending its process"\nduration_s = 1.0\n'
        f'[controller]\nkind = "fmu"\nfmu = "{fmu}"\n[controller.inputs]\nu = "vtas_mps"\n'
        '[controller.outputs]\nelevator_cmd_rad = "y"\nstabilizer_cmd_rad = "y"\nepr_cmd = "y"\n',
        encoding="utf-8",
    )
    tmp = tmp_path / "tmp"
    proc = run_cli("run", "s.toml", "--out", "out", "--no-report", tmpdir=tmp, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    _failed_with_rows(tmp_path / "out", "exit status 0")
    assert list(tmp.iterdir()) == []  # the child's extraction folder went with it


#: A Ctrl-C landing in the instant after the fork, while Python runs its at-fork hooks in the parent
#: (an exception a signal handler raises there is printed and dropped): the hook sends it.
CTRL_C_IN_THE_FORK = """
import os, signal, sys
fired = []


def ctrl_c_now():
    if not fired:
        fired.append(True)
        os.kill(os.getpid(), signal.SIGINT)


os.register_at_fork(after_in_parent=ctrl_c_now)
from cosim.cli import main

sys.exit(main(["run", "s.toml", "--out", "out", "--no-report"]))
"""


def test_a_ctrl_c_while_the_run_forks_is_not_lost(tmp_path):
    """It was: the 600 s flight flew on (found by a repeated interrupt under load)."""
    import os
    import sys

    (tmp_path / "law.py").write_text(LAW, encoding="utf-8")
    _scenario(tmp_path, "s", "none", duration_s=600.0)
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", CTRL_C_IN_THE_FORK],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.returncode == 130, proc.stderr[-3000:]
    assert proc.stderr.strip() == "interrupted"
    assert not (tmp_path / "out").exists()
