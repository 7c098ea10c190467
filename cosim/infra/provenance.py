"""Provenance stamped on every output: package versions, git revision, content hashes."""

import hashlib
import json
import platform
import subprocess
from importlib import metadata

from cosim import PROJECT_ROOT, __version__

PACKAGES = (
    "jsbsim",
    "numpy",
    "scipy",
    "cvxpy",
    "clarabel",
    "control",
    "pandas",
    "matplotlib",
    "pyarrow",
    "dask",
    "distributed",
)


def package_versions():
    """Installed versions of the packages cosim depends on (``None`` when absent)."""
    versions = {"cosim": __version__, "python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def git_revision():
    """The checkout's git revision, with ``+dirty`` when the work tree has uncommitted changes."""
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=PROJECT_ROOT,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=PROJECT_ROOT,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def hash_object(obj):
    """SHA-256 of an object's canonical JSON form (sorted keys), as hex."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def hash_file(path):
    """SHA-256 of a file's bytes, as hex."""
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def machine():
    """A short description of the machine, for benchmark records."""
    import os

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
    }


def stamp():
    """The provenance block common to every output."""
    return {"git_revision": git_revision(), "packages": package_versions()}
