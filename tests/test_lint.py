"""The project's formatter and linter: ``ruff format --check`` and ``ruff check`` over the package,
its tests, benchmarks, tools and the airframe's scripts (configuration: ``[tool.ruff]`` in
pyproject.toml: lines of at most 100 characters, imports sorted, pyflakes' errors)."""

import shutil
import subprocess
import sys
from pathlib import Path

from cosim import PROJECT_ROOT

#: What the linter reads: every Python file the project ships or tests with.
LINTED = ("cosim", "tests", "benchmarks", "tools", "aircraft")


def ruff(*args):
    exe = Path(sys.executable).with_name("ruff")
    exe = str(exe) if exe.exists() else shutil.which("ruff")
    assert exe, "ruff is not installed: pip install -e '.[test]'"
    return subprocess.run(
        [exe, *args, *LINTED],
        cwd=PROJECT_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_the_code_is_formatted():
    result = ruff("format", "--check", "--no-cache")
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_linter_finds_nothing():
    result = ruff("check", "--no-cache", "--output-format", "concise")
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_linter_reports_a_long_line_and_an_unsorted_import(tmp_path):
    # The same configuration on a file that breaks it: the check can fail.
    bad = tmp_path / "bad.py"
    bad.write_text("import sys\nimport os\n\nx = '" + "a" * 120 + "'\n", encoding="utf-8")
    exe = Path(sys.executable).with_name("ruff")
    exe = str(exe) if exe.exists() else shutil.which("ruff")
    result = subprocess.run(
        [exe, "check", "--no-cache", "--config", str(PROJECT_ROOT / "pyproject.toml"), str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1
    assert "E501" in result.stdout and "I001" in result.stdout
