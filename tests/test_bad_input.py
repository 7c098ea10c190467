"""Bad input through the real CLI: one line on stderr naming the file (and the key), exit status 2,
no traceback, nothing written.

Each case is a real file handed to ``python -m cosim run``, ``design`` or ``campaign`` in a
subprocess. The "cannot be read" case needs a file the process may not read; the tests run as root,
whom ``chmod 000`` does not stop (CAP_DAC_OVERRIDE), so that subprocess is started through
``setpriv`` with CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH dropped from its bounding set: root then
obeys the file's mode bits. (Running it as ``nobody`` is not possible here: the interpreter lives
under /root, which only root may enter.) A read that fails with an I/O error uses
``/proc/self/mem``, a regular file whose read at offset 0 fails with EIO.

Every case is one entry of :data:`REFUSALS` and one parametrized test of :func:`_refused`'s checks.
The subprocesses, one per case, each with its own folder, are started together by the module's
``refusals`` fixture, as many at a time as there are cores: each spends its second or two starting
Python and importing the harness, so one after another they took a minute or more. Each case still
checks that nothing appeared or vanished in its folder or under reports/ while it ran; with the
cases side by side a write by any of them shows in every case running then, so a write cannot hide.
"""

import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import pytest

from cosim import PROJECT_ROOT

# Not in `make test-fast` (issue 22): one cosim process per refused input.
pytestmark = pytest.mark.slow

SCENARIO = PROJECT_ROOT / "scenarios" / "stab_runaway.toml"
BASE = SCENARIO.read_text(encoding="utf-8")
TIMEOUT_S = 180  # a refused input returns in seconds; the trim case builds the airframe once


def _tree(root):
    """Every path under ``root``, to show that a refused run wrote nothing."""
    return set(root.rglob("*")) if root.exists() else set()


WATCHED = (PROJECT_ROOT / "reports",)  # where runs go without --out


def _cli(*args, prefix=(), watch=None):
    """Run ``python -m cosim ARGS``; ``proc.wrote`` lists what appeared or vanished under reports/
    and in ``watch`` (the test's folder) while it ran."""
    env = dict(os.environ, PYTHONPATH=str(PROJECT_ROOT))
    roots = WATCHED + ((watch,) if watch is not None else ())
    before = [_tree(root) for root in roots]
    proc = subprocess.run(
        [*prefix, sys.executable, "-m", "cosim", *map(str, args)],
        cwd=PROJECT_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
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


class Command(NamedTuple):
    """One case's command line and what its one line of stderr must name."""

    args: tuple  # the arguments after ``python -m cosim``
    source: object  # the file (or option) the line names
    parts: tuple  # further text the line contains: the key, the reason
    prefix: tuple = ()  # a command the interpreter is started through (setpriv)


#: Case name -> a function that writes the case's input into a folder and returns its Command (or
#: None when this machine cannot stage it: the test then skips, saying why).
REFUSALS = {}


def refusal(build, name=None):
    """Register ``build`` as a case, under ``name`` or its own name."""
    name = name or build.__name__
    assert name not in REFUSALS, name
    REFUSALS[name] = build
    return build


# ---------------------------------------------------------------------------------------------
# Files that cannot be read as TOML


@refusal
def binary_scenario_file(folder):
    path = folder / "x.toml"
    path.write_bytes(bytes(range(256)) * 4)
    return Command(("run", path, "--out", folder / "run"), path, ("not a UTF-8 text file",))


@refusal
def non_utf8_scenario_file(folder):
    path = folder / "x.toml"
    path.write_bytes(BASE.replace('name = "stab_runaway"', 'name = "caf\xe9"').encode("latin-1"))
    return Command(("run", path, "--out", folder / "run"), path, ("not a UTF-8 text file",))


@refusal
def nul_bytes_in_a_utf8_file(folder):
    path = folder / "x.toml"
    path.write_bytes(b"\x00" * 64 + BASE.encode())
    return Command(("run", path, "--out", folder / "run"), path, ("NUL bytes",))


@refusal
def directory_given_as_scenario(folder):
    directory = folder / "folder.toml"
    directory.mkdir()
    return Command(("run", directory, "--out", folder / "run"), directory, ("is a directory",))


@refusal
def fifo_given_as_scenario(folder):
    fifo = folder / "pipe.toml"
    os.mkfifo(fifo)
    # Opened without blocking and refused: a FIFO with no writer must not hang the loader.
    return Command(("run", fifo, "--out", folder / "run"), fifo, ("not a regular file",))


@refusal
def unreadable_scenario_file(folder):
    if shutil.which("setpriv") is None:
        return None
    path = _scenario(folder)
    path.chmod(0)  # given back its mode by the fixture, so pytest can remove it
    drop = "-dac_override,-dac_read_search"
    return Command(
        ("run", path, "--out", folder / "run"),
        path,
        ("permission denied",),
        prefix=("setpriv", f"--bounding-set={drop}", f"--inh-caps={drop}"),
    )


@refusal
def read_that_fails_with_an_io_error(folder):
    return Command(
        ("run", "/proc/self/mem", "--out", folder / "run"),
        "/proc/self/mem",
        ("cannot be read", "Input/output error"),
    )


@refusal
def binary_design_model(folder):
    path = folder / "model.toml"
    path.write_bytes(b"\xff\xfe\x00\x01" * 100)
    return Command(
        ("design", "--model", path, "--out", folder / "design.json"),
        path,
        ("not a UTF-8 text file",),
    )


GARBAGE_ARTIFACTS = {
    "binary": b"\x89PNG\r\n\x1a\n\x00\x00",
    "truncated": b'{"A": [[1, 2], [3',
    "not-object": b"[1, 2, 3]",
    "not-matrix": b'{"A": "not a matrix"}',
}


def _garbage_artifact(content):
    def build(folder):
        artifact = folder / "design.json"
        artifact.write_bytes(content)
        path = _scenario(folder, 'gains = "paper"', f'artifact = "{artifact}"')
        return Command(
            ("run", path, "--out", folder / "run"), path, ("controller.artifact", str(artifact))
        )

    return build


for _name, _content in GARBAGE_ARTIFACTS.items():
    refusal(_garbage_artifact(_content), f"garbage_design_artifact[{_name}]")


# ---------------------------------------------------------------------------------------------
# Values that crashed or were flown though absurd

ABSURD = [
    # (replace, with, key, part of the reason)
    (
        "prefilter_tau_s = 2.0",
        "prefilter_tau_s = 1e-300",
        "reference.prefilter_tau_s",
        "controller period",
    ),
    ("duration_s = 60.0", "duration_s = 1e9", "scenario.duration_s", "B747-400's endurance"),
    (
        "plant_rate_hz = 120 ",
        "plant_rate_hz = 1 ",
        "timing.plant_rate_hz",
        "must be in [60, 1200] Hz",
    ),
    (
        "plant_rate_hz = 120 ",
        "plant_rate_hz = 1000000 ",
        "timing.plant_rate_hz",
        "must be in [60, 1200] Hz",
    ),
    (
        "controller_rate_hz = 120",
        "controller_rate_hz = 10",
        "timing.controller_rate_hz",
        "bandwidth",
    ),
    (
        "rate_limit_deg_s = 15.0",
        "rate_limit_deg_s = 1e-300",
        "actuators.stabilizer.rate_limit_deg_s",
        "jam",
    ),
    (
        "rate_limit_deg_s = 15.0",
        "rate_limit_deg_s = 15.0\nlag_s = 1e-300",
        "actuators.stabilizer.lag_s",
        "half a plant period",
    ),
    ("[timing]", "[engine]\nlag_s = 1e300\n\n[timing]", "engine.lag_s", "14 CFR 33.73"),
    ("[timing]", "[initial]\nmass_kg = 1\n\n[timing]", "initial.mass_kg", "operating empty mass"),
    ("[timing]", "[initial]\nvtas_mps = 1000.0\n\n[timing]", "initial.vtas_mps", "monitor"),
    ("[timing]", "[initial]\naltitude_m = 50000.0\n\n[timing]", "initial.altitude_m", "ceiling"),
    (
        "[timing]",
        '[turbulence]\nkind = "milspec"\nseed = 1\nseverity = 0\n\n[timing]',
        "turbulence.severity",
        "must be in [1, 7]",
    ),
    ("[timing]", "[noise]\nq_rad_s = 5.0\n\n[timing]", "noise.q_rad_s", "failed sensor"),
    (
        "rate_deg_s = 1.0 ",
        "rate_deg_s = 1e9 ",
        "faults[0].rate_deg_s",
        "must be in [0.01, 100] deg/s",
    ),
    ("fpa_deg = 3.0", "fpa_deg = 29.0", "reference.fpa[0].fpa_deg", "climb or descent"),
    ('name = "stab_runaway"', 'name = "."', "scenario.name", "plain name"),
    ('name = "stab_runaway"', 'name = "a/b"', "scenario.name", "plain name"),
]


def _absurd(old, new, key, reason):
    def build(folder):
        path = _scenario(folder, old, new)
        return Command(
            ("run", path), path, (key, reason)
        )  # no --out: the default run folder is not touched

    return build


for _old, _new, _key, _reason in ABSURD:
    refusal(
        _absurd(_old, _new, _key, _reason), f"absurd_value[{_key}={_new.split('=')[-1].strip()}]"
    )


@refusal
def run_too_large_for_memory(folder):
    """15 h at 1200 Hz is inside the duration and rate bounds; its memory estimate (~160 GiB) is
    not."""
    path = _scenario(folder, "duration_s = 60.0", "duration_s = 54000.0")
    path.write_text(
        path.read_text()
        .replace("plant_rate_hz = 120 ", "plant_rate_hz = 1200 ")
        .replace("controller_rate_hz = 120", "controller_rate_hz = 1200")
    )
    return Command(("run", path), path, ("scenario.duration_s", "GiB", "memory"))


@refusal
def untrimmable_initial_condition_names_file_and_keys(folder):
    """55 m/s is inside the bounds but below the 263 t airframe's stall speed: the trim fails."""
    path = _scenario(folder, "[timing]", "[initial]\nvtas_mps = 55.0\n\n[timing]")
    return Command(
        ("run", path, "--out", folder / "run"),
        path,
        ("TrimError", ": initial: ", "cannot trim at", "vtas_mps = 55", "did not converge"),
    )


# ---------------------------------------------------------------------------------------------
# Issue 15's remedies: the input filter and the gain bound (tests/test_remedies.py has the rest)

REMEDIES = [
    # (replace, with, key, part of the reason)
    (
        "delta = 0.25 ",
        "delta = 0.25\ninput_filter_hz = 61.0 ",
        "controller.input_filter_hz",
        "Nyquist",
    ),
    (
        "delta = 0.25 ",
        'delta = 0.25\ninput_filter_hz = 5.0\ninput_filter_signals = ["alpha_rad"] ',
        "controller.input_filter_signals",
        "not a measured signal this controller reads",
    ),
    (
        "delta = 0.25 ",
        "delta = 0.25\ngain_bound = 5.0 ",
        "controller.gain_bound",
        'needs gains = "synthesized"',
    ),
    (
        'gains = "paper"',
        'gains = "synthesized"\ngain_bound = 0.2',
        "controller.gain_bound",
        "no synthesized design with ||F||_2 <= 0.2",
    ),
]


def _remedy(old, new, key, reason):
    def build(folder):
        path = _scenario(folder, old, new)
        return Command(("run", path, "--out", folder / "run"), path, (key, reason))

    return build


for _old, _new, _key, _reason in REMEDIES:
    refusal(_remedy(_old, _new, _key, _reason), f"remedy[{_new.split(chr(10))[-1].strip()}]")


@refusal
def design_gain_bound_with_the_paper_gains(folder):
    return Command(
        ("design", "--gains", "paper", "--gain-bound", "5", "--out", folder / "d.json"),
        "--gain-bound",
        ('needs gains = "synthesized"',),
    )


@refusal
def design_gain_bound_not_positive(folder):
    return Command(
        ("design", "--gain-bound", "0", "--out", folder / "d.json"),
        "--gain-bound",
        ("finite and > 0",),
    )


@refusal
def export_fmu_of_a_scenario_with_an_input_filter(folder):
    path = _scenario(folder, "delta = 0.25 ", "delta = 0.25\ninput_filter_hz = 5.0 ")
    return Command(
        ("export-fmu", "--scenario", path, "--out", folder / "law.fmu"),
        path,
        ("controller.input_filter_hz", "the exported FMU would fly without it"),
    )


# ---------------------------------------------------------------------------------------------
# Campaigns (a campaign run that cannot trim is recorded, not refused:
# tests/test_campaign_flight.py, test_runs_that_cannot_trim_are_recorded_and_not_repeated, checks
# that its row names the base file and the initial keys)


def _campaign(folder, body):
    path = folder / "c.toml"
    path.write_text(f'scenario = "{SCENARIO}"\n' + body, encoding="utf-8")
    return path


@refusal
def binary_campaign_file(folder):
    path = folder / "c.toml"
    path.write_bytes(b"\x00\xff" * 300)
    return Command(("campaign", path, "--out", folder / "out"), path, ("not a UTF-8 text file",))


@refusal
def directory_given_as_campaign(folder):
    return Command(("campaign", folder, "--out", folder / "out"), folder, ("is a directory",))


@refusal
def binary_base_scenario_of_a_campaign(folder):
    base = folder / "base.toml"
    base.write_bytes(b"\xfe\xed" * 50)
    path = folder / "c.toml"
    path.write_text(f'scenario = "{base}"\n[parameters]\n"faults[0].rate_deg_s" = [1.0, 2.0]\n')
    return Command(
        ("campaign", path, "--out", folder / "out"), path, ("scenario", str(base), "UTF-8")
    )


@refusal
def campaign_override_out_of_bounds(folder):
    path = _campaign(
        folder,
        '[overrides]\n"scenario.duration_s" = 1e9\n'
        '[parameters]\n"faults[0].rate_deg_s" = [1.0, 2.0]\n',
    )
    return Command(
        ("campaign", path, "--out", folder / "out"),
        path,
        ('overrides."scenario.duration_s"', "endurance"),
    )


@refusal
def campaign_point_inside_the_corners_is_validated(folder):
    """50 Hz lies between the valid 30 and 60 Hz corners and does not divide the 120 Hz plant rate:
    only a check of every point, not of the corners, finds it before anything flies."""
    path = _campaign(folder, '[parameters]\n"timing.controller_rate_hz" = [30, 50, 60]\n')
    return Command(
        ("campaign", path, "--out", folder / "out"),
        path,
        ('parameters."timing.controller_rate_hz"', "value 50", "must divide"),
    )


@refusal
def campaign_sampled_value_out_of_bounds(folder):
    path = _campaign(
        folder,
        '[sampler]\nkind = "random"\nn = 4\nseed = 1\n'
        '[parameters]\n"initial.mass_kg" = { min = 1.0, max = 300000.0 }\n',
    )
    return Command(
        ("campaign", path, "--out", folder / "out"),
        path,
        ('parameters."initial.mass_kg"', "operating empty mass"),
    )


# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def refusals(tmp_path_factory):
    """Every case of :data:`REFUSALS` staged in its own folder and run, the subprocesses side by
    side: ``{case: (Command, CompletedProcess)}`` (``(None, None)`` for a case this machine cannot
    stage)."""
    staged = {}
    for i, (name, build) in enumerate(REFUSALS.items()):
        folder = tmp_path_factory.mktemp(f"case{i}")
        staged[name] = (folder, build(folder))
    try:
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            running = {
                name: pool.submit(_cli, *command.args, prefix=command.prefix, watch=folder)
                for name, (folder, command) in staged.items()
                if command is not None
            }
            return {
                name: (command, running[name].result() if command is not None else None)
                for name, (_, command) in staged.items()
            }
    finally:
        for folder, _ in staged.values():
            for path in folder.rglob("*"):
                if not path.is_symlink() and path.stat().st_mode & 0o777 == 0:
                    path.chmod(0o644)


@pytest.mark.parametrize("case", list(REFUSALS))
def test_bad_input_is_refused_in_one_line_and_nothing_is_written(refusals, case):
    command, proc = refusals[case]
    if command is None:
        pytest.skip("setpriv (util-linux) is needed to drop CAP_DAC_OVERRIDE")
    _refused(proc, command.source, *command.parts)
