"""The layers hold: the import-linter contracts of pyproject.toml, run by the real ``lint-imports``.

The contracts (``[tool.importlinter]``) say which layer may import which and that jsbsim, cvxpy and
matplotlib are each imported in one place only. Kept by hand here is only what the linter cannot
say: that every part of the package is in some layer, and that the contracts do catch a broken
import.
"""

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

from cosim import PROJECT_ROOT

PACKAGE = PROJECT_ROOT / "cosim"


def lint_imports(root):
    """Run ``lint-imports`` on the checkout at ``root`` (its pyproject.toml, its cosim/); no cache
    is written."""
    exe = Path(sys.executable).with_name("lint-imports")
    exe = str(exe) if exe.exists() else shutil.which("lint-imports")
    assert exe, "lint-imports is not installed: pip install -e '.[test]'"
    return subprocess.run(
        [exe, "--no-cache", "--no-logo", str(root / "pyproject.toml")],
        cwd=root,
        env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_the_import_contracts_are_kept():
    result = lint_imports(PROJECT_ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_every_part_of_the_package_is_in_a_layer():
    # A package left out of the layers contract would be held to no layer at all.
    config = tomllib.loads((PROJECT_ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"][
        "importlinter"
    ]
    layers = next(c for c in config["contracts"] if c["type"] == "layers")["layers"]
    named = {name.strip() for layer in layers for name in layer.split("|")}
    parts = {
        f"cosim.{p.stem}"
        for p in PACKAGE.iterdir()
        if (p.is_dir() and (p / "__init__.py").exists())
        or (p.suffix == ".py" and p.name != "__init__.py")
    }
    assert parts - named == set()
    assert named - parts == set()


def test_an_upward_import_inside_a_function_breaks_the_contract(tmp_path):
    # The contracts must see what the cycles used to hide behind: an import inside a function body.
    shutil.copy(PROJECT_ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    shutil.copytree(PACKAGE, tmp_path / "cosim", ignore=shutil.ignore_patterns("__pycache__"))
    with open(tmp_path / "cosim" / "config" / "scenario.py", "a", encoding="utf-8") as f:
        f.write("\n\ndef _upward():\n    from cosim.runs import runner\n    return runner\n")
    with open(tmp_path / "cosim" / "sim" / "loop.py", "a", encoding="utf-8") as f:
        f.write("\n\ndef _plot():\n    import matplotlib\n    return matplotlib\n")
    result = lint_imports(tmp_path)
    assert result.returncode != 0
    assert "cosim.config.scenario -> cosim.runs.runner" in result.stdout
    assert "cosim.sim.loop -> matplotlib" in result.stdout
