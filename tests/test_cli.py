"""The CLI front door: help lists commands; bad input is one line and exit status 2."""

import subprocess
import sys

from cosim import PROJECT_ROOT
from cosim.cli import main
from cosim.infra.errors import ScenarioError


def test_help_lists_subcommands():
    out = subprocess.run(
        [sys.executable, "-m", "cosim", "--help"],
        cwd=PROJECT_ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0
    assert "design" in out.stdout


def test_input_error_names_file_key_reason():
    err = ScenarioError("scenarios/x.toml", "faults[0].rate_deg_s", "must be > 0")
    assert str(err) == "scenarios/x.toml: faults[0].rate_deg_s: must be > 0"


def test_no_command_is_usage_error(capsys):
    assert main([]) == 2


def test_trim_error_carries_file_and_key_and_survives_pickling():
    """Worker processes send errors back pickled: the parts must come back, not a TypeError."""
    import pickle

    from cosim.infra.errors import InputError, TrimError

    plain = TrimError("b747_ftc at 263000 kg: JSBSim trim did not converge")
    assert (
        str(plain) == "b747_ftc at 263000 kg: JSBSim trim did not converge"
    )  # the plant's: no file yet
    named = TrimError("cannot trim at vtas_mps = 55: no", source="scenarios/x.toml", key="initial")
    assert str(named) == "scenarios/x.toml: initial: cannot trim at vtas_mps = 55: no"
    assert isinstance(named, InputError)  # so the CLI prints one line and exits 2
    for err in (plain, named, ScenarioError("a.toml", "scenario.name", "bad")):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err)
        assert (back.source, back.key, back.reason) == (err.source, err.key, err.reason)


def test_a_multi_line_message_is_printed_on_one_line(tmp_path, capsys):
    """A message may span lines (here an unknown TOML key that holds a newline); stderr gets one."""
    path = tmp_path / "x.toml"
    path.write_text(
        '[scenario]\nname = "x"\nverifies = "v"\nduration_s = 20.0\n"two\\nlines" = 1\n'
    )
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(
        f"ScenarioError: {path}: scenario.two; lines: unknown key"
    )
    assert not (tmp_path / "run").exists()
