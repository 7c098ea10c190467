"""``python -m cosim design``: bad design-model data is one line and exit 2, nothing written; good
data writes an artifact and a table that says what did not reproduce."""

import json
import re
import subprocess
import sys

import pytest

from cosim import PROJECT_ROOT
from cosim.cli import main
from cosim.design.model import DEFAULT_MODEL_PATH

# Not in `make test-fast` (issue 22): cosim design processes (the synthesis).
pytestmark = pytest.mark.slow

MODEL_TEXT = DEFAULT_MODEL_PATH.read_text(encoding="utf-8")


def _edit(text, pattern, replacement):
    new, count = re.subn(pattern, replacement, text, count=1, flags=re.S)
    assert count == 1, pattern
    return new


BAD_MODELS = {
    # A_p with a row missing: 3x4
    "wrong_shape": (
        r"A_p = \[\n  \[-0.4623,  0.0004, -0.5248,  0.0    \],\n",
        "A_p = [\n",
        "plant.A_p",
    ),
    # Q given as a 2x3 block
    "non_square_Q": (r"Q = \[.*?\n\]\n", "Q = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]\n", "lqr.Q"),
    # alpha made statically unstable: the invariant zero of (A, B, C) moves to +0.54 (A3 fails)
    "A3_fails": (
        r"\[ 1.1071, -0.0021, -0.5655,  0.0    \]",
        "[ 1.1071, -0.0021, 0.5655, 0.0 ]",
        "assumptions.A3",
    ),
    # elevator and stabilizer columns made parallel: rank B = 1 (A2 fails)
    "A2_fails": (
        r"B_p = \[.*?\n\]\n",
        "B_p = [\n [-0.6228, -1.2456, 0.0599],\n [0.0, 0.0, 5.7071],\n"
        " [-0.0352, -0.0704, -0.0085],\n [0.0, 0.0, 0.0],\n]\n",
        "assumptions.A2",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_MODELS))
def test_bad_design_model_is_one_line_and_exit_2(case, tmp_path, capsys):
    pattern, replacement, key = BAD_MODELS[case]
    model = tmp_path / "model.toml"
    model.write_text(_edit(MODEL_TEXT, pattern, replacement), encoding="utf-8")
    out = tmp_path / "design.json"
    status = main(["design", "--model", str(model), "--out", str(out)])
    captured = capsys.readouterr()
    assert status == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("DesignModelError: ")
    assert str(model) in lines[0] and key in lines[0]
    assert not out.exists()


def test_design_command_writes_artifact_and_table(tmp_path):
    out = tmp_path / "design.json"
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "design", "--gains", "synthesized", "--out", str(out)],
        cwd=PROJECT_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data["gains"] == "synthesized"
    assert data["solver"]["status"] == "optimal"
    # the table has a verdict per figure, and every NO in it is explained below it
    assert "match" in proc.stdout.splitlines()[0]
    rows = [r for r in data["comparison"] if r["match"] is False]
    if rows:
        assert "What did not reproduce:" in proc.stdout


def test_missing_model_file_is_exit_2(tmp_path, capsys):
    status = main(
        ["design", "--model", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "d.json")]
    )
    assert status == 2
    assert "file not found" in capsys.readouterr().err
