"""Finished designs kept on disk by their design hash, so a run does not redo its design.

A design is a pure function of its inputs: the gain set, the design-model file's bytes, the
allocation weights, the gain bound, the design options (issue 20), the code that computes it (every
``.py`` file of ``cosim/design``, ``cosim/config/design_models.py`` and ``cosim/infra``) and the
versions of the numerical packages it calls. The SHA-256 of all of these is the *design hash*; the
design built for it is kept as ``<hash>.json`` in ``.cache/cosim/designs/`` under the checkout
(git-ignored; the folder ``COSIM_CACHE_DIR`` names instead, when set; ``COSIM_DESIGN_CACHE=off``
turns the disk cache off). A changed input or line of design code is a new hash, so a stale design
is never read: the new one is built and written beside it. The folder's ``zoh/`` holds the
discretizations of :mod:`cosim.infra.discretize`, cached the same way.

Each entry is written to a temporary file in the same folder and renamed into place, so a reader
sees a whole entry or none, and writers racing on one hash (the workers of a night, two runs at
once) each leave a whole entry of the same design. An entry that does not parse or carries
another hash is ignored and rebuilt. The JSON holds every float as ``repr`` does, which reads back
to the same bits: a design read from the cache flies exactly as the one built (every shipped
scenario was checked, ``tools/timeseries_digest.py``).

A design the solver cannot solve is kept too, as its reason (``{"design_hash", "failure"}``): the
synthesis is as deterministic as its success, and a failing one costs the most (with badly scaled
weights each CLARABEL solve runs to its iteration limit, 2 s apiece, 20 s in all), so a campaign's
infeasible cell or a night's repeated scenario is refused at once, with the same reason.

This module imports neither cvxpy nor python-control (the synthesis and its LQR cross-check):
reading a cached design costs milliseconds, building one 0.1-1 s plus their 1-3 s of imports.
"""

import functools
import hashlib
import json
from importlib import metadata

from cosim import PROJECT_ROOT
from cosim.infra.cache_folder import cache_dir, enabled  # noqa: F401 - this module's API too

#: Bump when the entry's layout changes (entries of another format are ignored).
FORMAT = 1
#: Packages whose versions enter the hash: a solver or linear-algebra update may move the result.
NUMERIC_PACKAGES = ("numpy", "scipy", "cvxpy", "clarabel", "scs", "control")
#: The code a design is computed by, relative to the checkout.
CODE_FOLDERS = ("cosim/design", "cosim/infra")
CODE_FILES = ("cosim/config/design_models.py",)


@functools.lru_cache(maxsize=1)
def code_fingerprint():
    """SHA-256 of the design code and the numerical packages' versions (once per process)."""
    digest = hashlib.sha256()
    files = [PROJECT_ROOT / f for f in CODE_FILES]
    for folder in CODE_FOLDERS:
        files.extend((PROJECT_ROOT / folder).rglob("*.py"))
    for path in sorted(files):
        digest.update(path.relative_to(PROJECT_ROOT).as_posix().encode())
        digest.update(path.read_bytes())
    for name in NUMERIC_PACKAGES:
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            version = None
        digest.update(f"{name}={version}".encode())
    return digest.hexdigest()


def design_hash(gains, model_sha256, weights, gain_bound, options=None):
    """The design hash of one design (see the module docstring): a hex SHA-256. ``options``: the
    design options of issue 20 (:func:`cosim.design.options.normalise_design_options`; empty or
    None: the paper's choices, and the hash is the one without them)."""
    inputs = {
        "format": FORMAT,
        "gains": gains,
        "model_sha256": model_sha256,
        "allocation_weights": None if weights is None else [float(w) for w in weights],
        "gain_bound": None if gain_bound is None else float(gain_bound),
        "code": code_fingerprint(),
    }
    if options:
        inputs["design_options"] = dict(sorted(options.items()))
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def _entry(digest):
    """The cache file of ``digest`` as a dict when it is one and names that hash, else None."""
    try:
        with open(cache_dir() / f"{digest}.json", encoding="utf-8") as fh:
            entry = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(entry, dict) or entry.get("design_hash") != digest:
        return None
    return entry


def load(digest):
    """The cached design of ``digest`` as a :class:`cosim.design.artifact.Design`, or None."""
    from cosim.design.artifact import Design, arrays_from_dict

    entry = _entry(digest)
    if entry is None:
        return None
    artifact = dict(entry.get("artifact") or {})
    table = artifact.pop("comparison", None)
    if not artifact or table is None:
        return None
    return Design(data=arrays_from_dict(artifact), table=table)


def load_failure(digest):
    """The recorded reason the design of ``digest`` could not be solved, or None."""
    entry = _entry(digest)
    if entry is None:
        return None
    failure = entry.get("failure")
    return failure if isinstance(failure, str) and failure else None


def store_failure(digest, reason):
    """Record that the design of ``digest`` has no solution, and why (atomically; False when the
    folder cannot be written)."""
    from cosim.infra.outputs import write_json_atomic

    try:
        cache_dir().mkdir(parents=True, exist_ok=True)
        write_json_atomic(
            cache_dir() / f"{digest}.json", {"design_hash": digest, "failure": reason}
        )
    except OSError:
        return False
    return True


def store(digest, design):
    """Write ``design`` as the entry of ``digest``, atomically; False when the folder cannot be
    written (a read-only checkout still runs, it only builds its designs every time)."""
    from cosim.infra.outputs import write_json_atomic

    try:
        cache_dir().mkdir(parents=True, exist_ok=True)
        write_json_atomic(
            cache_dir() / f"{digest}.json", {"design_hash": digest, "artifact": design.to_dict()}
        )
    except OSError:
        return False
    return True
