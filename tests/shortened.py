"""Shipped scenarios copied with a shorter flight, for tests that need real nights quickly (no
tests)."""

import re
import tomllib
from pathlib import Path

from cosim import PROJECT_ROOT


def copy_shortened(names, folder, duration_s):
    """Copy ``scenarios/<name>.toml`` into ``folder`` with ``duration_s`` and without the FPA steps
    commanded at or after it (a step past the end is bad input). Returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)

    def step_inside(match):
        return match.group(0) if float(match.group(1)) < duration_s else ""

    for name in names:
        text = (PROJECT_ROOT / "scenarios" / f"{name}.toml").read_text(encoding="utf-8")
        text, count = re.subn(r"(?m)^duration_s = .*$", f"duration_s = {duration_s}", text)
        assert count == 1, f"{name}.toml: expected one duration_s line"
        text = re.sub(
            r"\[\[reference\.fpa\]\]\ntime_s = ([0-9.]+)\nfpa_deg = [-0-9.]+\n", step_inside, text
        )
        assert tomllib.loads(text)["scenario"]["duration_s"] == duration_s
        (folder / f"{name}.toml").write_text(text, encoding="utf-8")
    return folder
