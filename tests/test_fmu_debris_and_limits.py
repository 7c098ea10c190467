"""What a user's FMU may cost, and what a killed run leaves behind (issue 24, class 7), through
the real CLI.

An FMU's extraction folder is named after the process that owns it (``cosim_fmu_<host>-<pid>_*``
in the temporary directory); a run killed outright cannot remove it, the next FMU run does. A run
folder's ``.partial`` left by ``kill -9`` goes with the next write beside it, whatever its name.
An archive that inflates past the stated limits, or whose member names leave the extraction
folder, is refused before anything is extracted; so is a fixed step of 0 s.
"""

import os
import signal
import time
import zipfile

import fmu_builders as builders
import pytest
from reliability_helpers import assert_refused, run_cli, snapshot

from cosim import PROJECT_ROOT
from cosim.controllers.fmu_check import MAX_EXTRACTED_BYTES, MAX_MODEL_DESCRIPTION_BYTES

SCENARIO = """[scenario]
name = "{name}"
verifies = "an FMU controller's debris and limits"
duration_s = {duration}

[controller]
kind = "fmu"
fmu = "{fmu}"
[controller.inputs]
u_a = "q_rad_s"
u_b = "fpa_error_rad"
[controller.outputs]
elevator_cmd_rad = "y_gain"
stabilizer_cmd_rad = "y_gain"
epr_cmd = "y_gain"
[controller.parameters]
k = 0.0
"""


@pytest.fixture(scope="module")
def gain_fmu(tmp_path_factory):
    return builders.build_gain2(tmp_path_factory.mktemp("gain"), module="cosim_gain2_debris")


def _scenario(folder, fmu, name="fmu_run", duration=2.0):
    path = folder / f"{name}.toml"
    path.write_text(SCENARIO.format(name=name, duration=duration, fmu=fmu), encoding="utf-8")
    return path


def _popen(args, tmpdir):
    import subprocess
    import sys

    env = {**os.environ, "TMPDIR": str(tmpdir), "PYTHONPATH": str(PROJECT_ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "cosim", *map(str, args)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _wait_for(predicate, timeout_s=300):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def _extractions(tmp):
    return [p.name for p in tmp.iterdir() if p.name.startswith("cosim_fmu_")]


@pytest.mark.slow
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_fmu_run_leaves_nothing_after_the_next_run(gain_fmu, tmp_path, how):
    """Killed mid-flight (its FMU extracted for 1 s, of a 600 s flight), the run leaves its
    extraction folder and its writer-marked ``.partial`` beside the run folders (a writer killed
    while it wrote, by the harness's own atomic_folder); the next FMU run, written beside it under
    another name, removes both."""
    import subprocess
    import sys

    tmp, runs = tmp_path / "tmp", tmp_path / "runs"
    tmp.mkdir()
    runs.mkdir()
    long = _scenario(tmp_path, gain_fmu, "long_run", duration=600.0)
    proc = _popen(["run", long, "--out", runs / "long_run", "--no-report"], tmp)
    try:
        assert _wait_for(lambda: _extractions(tmp))
        time.sleep(1.0)
        flying = _extractions(tmp)
        assert flying and proc.poll() is None
    finally:
        proc.send_signal(how)
        proc.wait(timeout=60)
    assert _extractions(tmp) == flying  # the killed run's debris
    killed_writer = (
        "import os, signal\nfrom cosim.infra.outputs import atomic_folder\n"
        f"with atomic_folder({str(runs / 'killed_run')!r}) as tmp:\n"
        "    (tmp / 'half.txt').write_text('half')\n    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT), "TMPDIR": str(tmp)}
    done = subprocess.run([sys.executable, "-c", killed_writer], env=env, timeout=120)
    assert done.returncode == -signal.SIGKILL
    assert [p.name for p in runs.iterdir() if p.name.endswith(".partial")]
    short = _scenario(tmp_path, gain_fmu, "next_run")
    done = run_cli("run", short, "--out", runs / "next_run", "--no-report", tmpdir=tmp)
    assert done.returncode in (0, 1), done.stderr
    assert [p.name for p in tmp.iterdir()] == []
    assert sorted(p.name for p in runs.iterdir()) == ["next_run"]


def _with_members(source_fmu, dest, extra, description=None):
    """A copy of ``source_fmu`` plus members ``{name: (size_bytes or bytes)}``; a member given as
    a size is that many zero bytes, written in chunks (deflated to a few kB per MB)."""
    with zipfile.ZipFile(source_fmu) as zin, zipfile.ZipFile(
        dest, "w", zipfile.ZIP_DEFLATED
    ) as zout:  # fmt: skip
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml" and description is not None:
                data = description(data)
            zout.writestr(info, data)
        for name, content in extra.items():
            if isinstance(content, bytes):
                zout.writestr(name, content)
                continue
            with zout.open(name, "w", force_zip64=True) as fh:
                chunk = bytes(2**20)
                for _ in range(content // 2**20 + 1):
                    fh.write(chunk)
    return dest


def _refused_run(tmp_path, fmu, *words):
    tmp = tmp_path / "tmp"
    scenario = _scenario(tmp_path, fmu)
    before = snapshot(tmp_path)
    proc = run_cli("run", scenario, "--out", tmp_path / "out", tmpdir=tmp)
    assert_refused(proc, *words)
    after = snapshot(tmp_path)
    del after["tmp"]
    assert after == before and list(tmp.iterdir()) == []


@pytest.mark.slow
def test_a_zip_bomb_is_refused_before_it_is_extracted(gain_fmu, tmp_path):
    fmu = _with_members(
        gain_fmu, tmp_path / "bomb.fmu", {"resources/zeros.bin": MAX_EXTRACTED_BYTES}
    )
    assert fmu.stat().st_size < 5 * 2**20
    _refused_run(tmp_path, fmu, "bomb.fmu", "inflates to", "MiB limit")


def test_a_huge_model_description_is_refused_before_it_is_parsed(gain_fmu, tmp_path):
    pad = b" " * (MAX_MODEL_DESCRIPTION_BYTES + 1)
    fmu = _with_members(
        gain_fmu, tmp_path / "wordy.fmu", {}, description=lambda d: d.replace(b"?>", b"?>" + pad, 1)
    )
    _refused_run(tmp_path, fmu, "wordy.fmu", "modelDescription.xml", "MiB limit")


@pytest.mark.parametrize("member", ["resources\\evil.txt", "resources/c:evil.txt", "../evil.txt"])
def test_a_member_name_leaving_the_folder_is_refused(gain_fmu, tmp_path, member):
    fmu = _with_members(gain_fmu, tmp_path / "names.fmu", {member: b"x"})
    _refused_run(tmp_path, fmu, "names.fmu", "not a relative path inside the FMU")


def test_a_fixed_step_of_zero_seconds_is_refused(tmp_path):
    fixed = builders.build_gain2(
        tmp_path / "build", module="cosim_gain2_zero_step", fixed_step_s=0.01
    )

    def zero(data):
        assert b'stepSize="0.01"' in data
        return data.replace(b'stepSize="0.01"', b'stepSize="0"')

    fmu = _with_members(fixed, tmp_path / "zero.fmu", {}, description=zero)
    _refused_run(tmp_path, fmu, "zero.fmu", "positive number of seconds")
