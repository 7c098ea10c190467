"""Bad input through the real CLI: one line on stderr naming the file (and the key), exit status 2,
no traceback, nothing written.

Each case is a real file handed to ``python -m cosim run`` or ``campaign`` in a subprocess. The
"cannot be read" case needs a file the process may not read; the tests run as root, whom
``chmod 000`` does not stop (CAP_DAC_OVERRIDE), so that subprocess is started through ``setpriv``
with CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH dropped from its bounding set: root then obeys the
file's mode bits. (Running it as ``nobody`` is not possible here: the interpreter lives under
/root, which only root may enter.) A read that fails with an I/O error uses ``/proc/self/mem``, a
regular file whose read at offset 0 fails with EIO.
"""

import os
import shutil
import subprocess
import sys

import pytest

from cosim import PROJECT_ROOT

SCENARIO = PROJECT_ROOT / "scenarios" / "stab_runaway.toml"
BASE = SCENARIO.read_text(encoding="utf-8")
TIMEOUT_S = 180          # a refused input returns in seconds; the trim case builds the airframe once


def _tree(root):
    """Every path under ``root``, to show that a refused run wrote nothing."""
    return set(root.rglob("*")) if root.exists() else set()


WATCHED = (PROJECT_ROOT / "reports",)      # where runs go without --out


def _cli(*args, prefix=(), watch=None):
    """Run ``python -m cosim ARGS``; ``proc.wrote`` lists what appeared or vanished under reports/
    and in ``watch`` (the test's folder) while it ran."""
    env = dict(os.environ, PYTHONPATH=str(PROJECT_ROOT))
    roots = WATCHED + ((watch,) if watch is not None else ())
    before = [_tree(root) for root in roots]
    proc = subprocess.run([*prefix, sys.executable, "-m", "cosim", *map(str, args)], cwd=PROJECT_ROOT,
                          env=env, capture_output=True, text=True, timeout=TIMEOUT_S)
    proc.wrote = sorted(str(p) for root, old in zip(roots, before) for p in _tree(root) ^ old)
    return proc


def _refused(proc, source, *parts):
    """Exit 2, exactly one line on stderr, naming ``source`` and each of ``parts``, no traceback."""
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.wrote == [], proc.wrote
    assert str(source) in lines[0], lines[0]
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


def _scenario(tmp_path, old=None, new=None, name="x.toml"):
    text = BASE if old is None else BASE.replace(old, new, 1)
    assert old is None or old in BASE
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------
# Files that cannot be read as TOML

def test_binary_scenario_file(tmp_path):
    path = tmp_path / "x.toml"
    path.write_bytes(bytes(range(256)) * 4)
    _refused(_cli("run", path, "--out", tmp_path / "run", watch=tmp_path), path, "not a UTF-8 text file")


def test_non_utf8_scenario_file(tmp_path):
    path = tmp_path / "x.toml"
    path.write_bytes(BASE.replace('name = "stab_runaway"', 'name = "caf\xe9"').encode("latin-1"))
    _refused(_cli("run", path, "--out", tmp_path / "run", watch=tmp_path), path, "not a UTF-8 text file")


def test_nul_bytes_in_a_utf8_file(tmp_path):
    path = tmp_path / "x.toml"
    path.write_bytes(b"\x00" * 64 + BASE.encode())
    _refused(_cli("run", path, "--out", tmp_path / "run", watch=tmp_path), path, "NUL bytes")


def test_directory_given_as_scenario(tmp_path):
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    _refused(_cli("run", folder, "--out", tmp_path / "run", watch=tmp_path), folder, "is a directory")


def test_fifo_given_as_scenario(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    # Opened without blocking and refused: a FIFO with no writer must not hang the loader.
    _refused(_cli("run", fifo, "--out", tmp_path / "run", watch=tmp_path), fifo, "not a regular file")


def test_unreadable_scenario_file(tmp_path):
    if shutil.which("setpriv") is None:
        pytest.skip("setpriv (util-linux) is needed to drop CAP_DAC_OVERRIDE")
    path = _scenario(tmp_path)
    path.chmod(0)
    drop = "-dac_override,-dac_read_search"
    proc = _cli("run", path, "--out", tmp_path / "run", watch=tmp_path,
                prefix=("setpriv", f"--bounding-set={drop}", f"--inh-caps={drop}"))
    _refused(proc, path, "permission denied")
    path.chmod(0o644)        # so the fixture (and pytest) can look at it again


def test_read_that_fails_with_an_io_error(tmp_path):
    _refused(_cli("run", "/proc/self/mem", "--out", tmp_path / "run", watch=tmp_path), "/proc/self/mem",
             "cannot be read", "Input/output error")


def test_binary_design_model(tmp_path):
    path = tmp_path / "model.toml"
    path.write_bytes(b"\xff\xfe\x00\x01" * 100)
    _refused(_cli("design", "--model", path, "--out", tmp_path / "design.json", watch=tmp_path), path, "not a UTF-8 text file")


@pytest.mark.parametrize("content", [b"\x89PNG\r\n\x1a\n\x00\x00", b'{"A": [[1, 2], [3', b"[1, 2, 3]",
                                     b'{"A": "not a matrix"}'], ids=["binary", "truncated", "not-object",
                                                                     "not-matrix"])
def test_garbage_design_artifact(tmp_path, content):
    artifact = tmp_path / "design.json"
    artifact.write_bytes(content)
    path = _scenario(tmp_path, 'gains = "paper"', f'artifact = "{artifact}"')
    line = _refused(_cli("run", path, "--out", tmp_path / "run", watch=tmp_path), path, "controller.artifact")
    assert str(artifact) in line


# ---------------------------------------------------------------------------------------------
# Values that crashed or were flown though absurd

ABSURD = [
    # (replace, with, key, part of the reason)
    ("prefilter_tau_s = 2.0", "prefilter_tau_s = 1e-300", "reference.prefilter_tau_s", "controller period"),
    ("duration_s = 60.0", "duration_s = 1e9", "scenario.duration_s", "B747-400's endurance"),
    ("plant_rate_hz = 120 ", "plant_rate_hz = 1 ", "timing.plant_rate_hz", "must be in [60, 1200] Hz"),
    ("plant_rate_hz = 120 ", "plant_rate_hz = 1000000 ", "timing.plant_rate_hz", "must be in [60, 1200] Hz"),
    ("controller_rate_hz = 120", "controller_rate_hz = 10", "timing.controller_rate_hz", "bandwidth"),
    ("rate_limit_deg_s = 15.0", "rate_limit_deg_s = 1e-300", "actuators.stabilizer.rate_limit_deg_s", "jam"),
    ("rate_limit_deg_s = 15.0", "rate_limit_deg_s = 15.0\nlag_s = 1e-300",
     "actuators.stabilizer.lag_s", "half a plant period"),
    ("[timing]", "[engine]\nlag_s = 1e300\n\n[timing]", "engine.lag_s", "14 CFR 33.73"),
    ("[timing]", "[initial]\nmass_kg = 1\n\n[timing]", "initial.mass_kg", "operating empty mass"),
    ("[timing]", "[initial]\nvtas_mps = 1000.0\n\n[timing]", "initial.vtas_mps", "monitor"),
    ("[timing]", "[initial]\naltitude_m = 50000.0\n\n[timing]", "initial.altitude_m", "ceiling"),
    ("[timing]", "[turbulence]\nkind = \"milspec\"\nseed = 1\nseverity = 0\n\n[timing]",
     "turbulence.severity", "must be in [1, 7]"),
    ("[timing]", "[noise]\nq_rad_s = 5.0\n\n[timing]", "noise.q_rad_s", "failed sensor"),
    ("rate_deg_s = 1.0 ", "rate_deg_s = 1e9 ", "faults[0].rate_deg_s", "must be in [0.01, 100] deg/s"),
    ("fpa_deg = 3.0", "fpa_deg = 29.0", "reference.fpa[0].fpa_deg", "climb or descent"),
    ('name = "stab_runaway"', 'name = "."', "scenario.name", "plain name"),
    ('name = "stab_runaway"', 'name = "a/b"', "scenario.name", "plain name"),
]


@pytest.mark.parametrize("old,new,key,reason", ABSURD, ids=[f"{c[2]}={c[1].split('=')[-1].strip()}" for c in ABSURD])
def test_absurd_value_is_refused_naming_file_and_key(tmp_path, old, new, key, reason):
    path = _scenario(tmp_path, old, new)
    _refused(_cli("run", path, watch=tmp_path), path, key, reason)     # no --out: the default run folder is not touched


def test_run_too_large_for_memory_is_refused(tmp_path):
    """15 h at 1200 Hz is inside the duration and rate bounds; its memory estimate (~160 GiB) is not."""
    path = _scenario(tmp_path, "duration_s = 60.0", "duration_s = 54000.0")
    path.write_text(path.read_text().replace("plant_rate_hz = 120 ", "plant_rate_hz = 1200 ")
                    .replace("controller_rate_hz = 120", "controller_rate_hz = 1200"))
    _refused(_cli("run", path, watch=tmp_path), path, "scenario.duration_s", "GiB", "memory")


def test_untrimmable_initial_condition_names_file_and_keys(tmp_path):
    """55 m/s is inside the bounds but below the 263 t airframe's stall speed: the trim fails."""
    path = _scenario(tmp_path, "[timing]", "[initial]\nvtas_mps = 55.0\n\n[timing]")
    line = _refused(_cli("run", path, "--out", tmp_path / "run", watch=tmp_path), path, "TrimError", ": initial: ",
                    "cannot trim at", "vtas_mps = 55")
    assert "did not converge" in line


# ---------------------------------------------------------------------------------------------
# Campaigns

def _campaign(tmp_path, body):
    path = tmp_path / "c.toml"
    path.write_text(f'scenario = "{SCENARIO}"\n' + body, encoding="utf-8")
    return path


def test_binary_campaign_file(tmp_path):
    path = tmp_path / "c.toml"
    path.write_bytes(b"\x00\xff" * 300)
    _refused(_cli("campaign", path, "--out", tmp_path / "out", watch=tmp_path), path, "not a UTF-8 text file")


def test_directory_given_as_campaign(tmp_path):
    _refused(_cli("campaign", tmp_path, "--out", tmp_path / "out", watch=tmp_path), tmp_path, "is a directory")


def test_binary_base_scenario_of_a_campaign(tmp_path):
    base = tmp_path / "base.toml"
    base.write_bytes(b"\xfe\xed" * 50)
    path = tmp_path / "c.toml"
    path.write_text(f'scenario = "{base}"\n[parameters]\n"faults[0].rate_deg_s" = [1.0, 2.0]\n')
    _refused(_cli("campaign", path, "--out", tmp_path / "out", watch=tmp_path), path, "scenario", str(base), "UTF-8")


def test_campaign_override_out_of_bounds(tmp_path):
    path = _campaign(tmp_path, '[overrides]\n"scenario.duration_s" = 1e9\n'
                               '[parameters]\n"faults[0].rate_deg_s" = [1.0, 2.0]\n')
    _refused(_cli("campaign", path, "--out", tmp_path / "out", watch=tmp_path), path, 'overrides."scenario.duration_s"',
             "endurance")


def test_campaign_point_inside_the_corners_is_validated(tmp_path):
    """50 Hz lies between the valid 30 and 60 Hz corners and does not divide the 120 Hz plant rate:
    only a check of every point, not of the corners, finds it before anything flies."""
    path = _campaign(tmp_path, '[parameters]\n"timing.controller_rate_hz" = [30, 50, 60]\n')
    _refused(_cli("campaign", path, "--out", tmp_path / "out", watch=tmp_path), path,
             'parameters."timing.controller_rate_hz"', "value 50", "must divide")


def test_campaign_sampled_value_out_of_bounds(tmp_path):
    path = _campaign(tmp_path, '[sampler]\nkind = "random"\nn = 4\nseed = 1\n'
                               '[parameters]\n"initial.mass_kg" = { min = 1.0, max = 300000.0 }\n')
    _refused(_cli("campaign", path, "--out", tmp_path / "out", watch=tmp_path), path, 'parameters."initial.mass_kg"',
             "operating empty mass")


def test_campaign_run_that_cannot_trim_names_the_initial_keys(tmp_path):
    """Per run, the trim failure is recorded with the base scenario file and its initial keys."""
    import pandas as pd

    path = _campaign(tmp_path, '[parameters]\n"initial.vtas_mps" = [55.0]\n')
    proc = _cli("campaign", path, "--out", tmp_path / "out", "--workers", "1", "--no-progress", "--no-report")
    assert proc.returncode == 1, proc.stderr
    reason = pd.read_parquet(tmp_path / "out" / "results.parquet")["reason"].iloc[0]
    assert reason.startswith("TrimError: ") and f"{SCENARIO}: initial: cannot trim at" in reason, reason
