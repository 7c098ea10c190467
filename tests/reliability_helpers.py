"""Helpers of the reliability tests (issue 24): the real CLI in a private temporary directory, and
snapshots of every byte of a folder, so a refusal can be shown to have changed nothing and left
nothing behind (no tests of its own)."""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

from cosim import PROJECT_ROOT


def run_cli(*args, tmpdir, cwd=PROJECT_ROOT, timeout=600, env=None):
    """``python -m cosim ARGS`` with ``TMPDIR`` set to ``tmpdir`` (created); a CompletedProcess."""
    Path(tmpdir).mkdir(parents=True, exist_ok=True)
    full_env = {
        **os.environ,
        "TMPDIR": str(tmpdir),
        "PYTHONPATH": os.pathsep.join(
            filter(None, [str(PROJECT_ROOT), os.environ.get("PYTHONPATH")])
        ),
        **(env or {}),
    }
    return subprocess.run(
        [sys.executable, "-m", "cosim", *map(str, args)],
        cwd=cwd,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def snapshot(root):
    """``{relative path: sha256 of the bytes, or 'dir' / 'link -> target'}`` of everything under
    ``root`` (the root itself included), without following links."""
    root = Path(root)
    found = {}
    if not os.path.lexists(root):
        return found
    paths = [root] + sorted(root.rglob("*")) if root.is_dir() and not root.is_symlink() else [root]
    for path in paths:
        rel = str(path.relative_to(root))
        if path.is_symlink():
            found[rel] = f"link -> {os.readlink(path)}"
        elif path.is_dir():
            found[rel] = "dir"
        elif not path.is_file():  # a FIFO or device: never opened (a FIFO would block)
            found[rel] = f"special {path.lstat().st_mode:o}"
        else:
            found[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return found


def assert_refused(proc, *words):
    """Exit 2, one line on stderr naming every word, no traceback."""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])
    assert len(lines) == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]
