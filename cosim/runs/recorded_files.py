"""What a run's manifest records of the files behind it, and the check that they are still those.

``manifest.json``'s ``recorded_files`` (issue 24, class 5) holds the SHA-256 and size of every file
the run wrote that a later command reads (``timeseries.parquet`` with its row count,
``metrics.json``, ``design.json``) and of the controller's files: the FMU, the module file of a
``python`` controller's class, the module of a ``module:function`` system, a ``.toml``/``.npz``
system file. ``cosim explain`` calls :func:`check_recorded_files` before anything flies: a file
that differs is one line naming it, exit 2.

A controller file is checked when explain reads it (``explain_reads``): the FMU, a class's module,
a NonlinearIOSystem's module. A system file and a linear ``module:function``'s module are recorded
only: their matrices are in the manifest's scenario (under its hash), which is what explain flies.
A module is recorded by its own file; what it imports in turn is not followed.
"""

import hashlib
import importlib.util
import os
import sys
from pathlib import Path

from cosim.infra.errors import InputError

#: The key of the manifest that holds the records.
KEY = "recorded_files"
#: The run folder's files recorded, in the order they are checked.
RUN_FILES = ("timeseries.parquet", "metrics.json", "design.json")
#: What a run folder's file is, in the reason a changed one is refused with.
_WHAT = {
    "timeseries.parquet": "the time series the run recorded",
    "metrics.json": "the metrics the run computed",
    "design.json": "the design the run flew",
}

#: A controller file's role, as the reason a changed one is refused with names it.
_ROLES = {
    "FMU": "the FMU",
    "class module": "the module of the controller class",
    "system module": "the module of the system function",
    "system file": "the system file",
}


def _sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def _parquet_rows(path):
    """The row count a parquet file's footer states (the file is not read whole)."""
    import pyarrow.parquet as pq

    return pq.ParquetFile(path).metadata.num_rows


def run_file_records(folder):
    """``{name: {"sha256", "bytes"[, "rows"]}}`` of the run folder's :data:`RUN_FILES`, as
    written."""
    folder = Path(folder)
    records = {}
    for name in RUN_FILES:
        path = folder / name
        records[name] = {"sha256": _sha256(path), "bytes": path.stat().st_size}
        if name.endswith(".parquet"):
            records[name]["rows"] = _parquet_rows(path)
    return records


def _module_file(ref, folder):
    """The file the module of ``module:name`` was (or would be) imported from, or None."""
    name = ref.partition(":")[0]
    module = sys.modules.get(name)
    origin = getattr(module, "__file__", None)
    if origin is None:
        sys.path.insert(0, str(folder))
        try:
            found = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            found = None
        finally:
            sys.path.remove(str(folder))
        origin = getattr(found, "origin", None)
    return origin if origin and os.path.isfile(origin) else None


def _controller_files(spec, locate=True):
    """``[(role, path or None, explain_reads)]`` of the controller's files (none for the paper's
    law, whose design is ``design.json``); a module's path is looked up only with ``locate``."""

    def module(ref):
        return _module_file(ref, spec.source_dir) if locate else None

    if spec.kind == "fmu":
        return [("FMU", spec.fmu_path, True)]
    if spec.kind == "python":
        return [("class module", module(spec.class_ref), True)]
    if spec.kind != "statespace" or spec.system is None:
        return []
    if spec.nonlinear is not None:
        return [("system module", module(spec.nonlinear), True)]
    if ":" in spec.system and not spec.system.endswith((".toml", ".npz")):
        return [("system module", module(spec.system), False)]
    return [("system file", str(Path(spec.source_dir) / spec.system), False)]


def controller_file_records(spec):
    """``[{"role", "path", "sha256", "bytes", "explain_reads"}]`` of the controller's files (none
    for the paper's law, whose design is ``design.json``)."""
    records = []
    for role, path, reads in _controller_files(spec):
        if path is None:  # a module without a file (built in, namespace): nothing to hash
            continue
        path = str(Path(path).resolve())
        # the FMU's hash as the scenario read it at load (the one its hash includes)
        digest = getattr(spec, "sha256", None) if role == "FMU" else None
        records.append(
            {
                "role": role,
                "path": path,
                "sha256": digest or _sha256(path),
                "bytes": os.path.getsize(path),
                "explain_reads": reads,
            }
        )
    return records


def check_recorded_files(run_dir, manifest, spec):
    """Refuse (:class:`InputError` naming the file) a run folder whose files are not those its
    manifest records: a run file or a controller file explain reads (``spec``: the run's
    controller spec) that is missing, not recorded, or whose SHA-256 differs, a time series of
    another length; or a manifest without the records (a run written before they were kept:
    explain cannot tell its files are the run's)."""
    run_dir = Path(run_dir)
    source = run_dir / "manifest.json"
    records = manifest.get(KEY)
    if records is not None and not (
        isinstance(records, dict) and isinstance(records.get("run"), dict)
    ):
        raise InputError(
            source, KEY, "is not the record a run writes (edited?): explain cannot check the files"
        )
    if records is None:
        raise InputError(
            source,
            KEY,
            "missing: the run was written before manifests recorded the SHA-256 of its files, so "
            "explain cannot tell its time series, design and controller files are the ones it "
            "flew; fly the run again (cosim run) to explain it",
        )
    for name in RUN_FILES:
        recorded = records["run"].get(name)
        if not isinstance(recorded, dict):
            raise InputError(source, f"{KEY}.run.{name}", "missing: the file is not recorded")
        _check_file(run_dir / name, recorded, _WHAT[name], rows=name.endswith(".parquet"))
    entries = records.get("controller")
    entries = [e for e in entries if isinstance(e, dict)] if isinstance(entries, list) else []
    for role, _, reads in _controller_files(spec, locate=False):
        if not reads:
            continue
        entry = next((e for e in entries if e.get("role") == role), None)
        if entry is None:
            raise InputError(
                source,
                f"{KEY}.controller",
                f"has no record of the {role}, which explain reads: it cannot be checked",
            )
        if role == "FMU" and entry.get("sha256") != spec.sha256:  # the scenario's, under its hash
            raise InputError(
                source, f"{KEY}.controller", "the FMU's SHA-256 differs from the scenario's"
            )
        path = Path(spec.fmu_path) if role == "FMU" else Path(str(entry.get("path")))
        _check_file(path, entry, f"{_ROLES[role]} the run flew")


def _check_file(path, recorded, what, rows=False):
    """Refuse ``path`` unless its SHA-256 (and, for a table, its row count) is ``recorded``'s;
    ``what`` is what it should be ("the design the run flew")."""
    if not path.is_file():
        raise InputError(path, "", f"missing or not a file: manifest.json records {what} here")
    try:
        digest = _sha256(path)
    except OSError as exc:
        raise InputError(path, "", f"cannot be read: {exc.strerror or exc}") from None
    if digest == recorded.get("sha256"):
        return
    detail = "its SHA-256 differs from manifest.json's"
    if rows:
        try:
            now = _parquet_rows(path)
        except Exception:  # pyarrow raises its own types for a damaged file
            now = None
        if now != recorded.get("rows"):
            detail = f"{now} rows where the run wrote {recorded.get('rows')}"
    verb = "are" if what.startswith("the metrics") else "is"
    raise InputError(
        path, "", f"{verb} not {what}: {detail} ({KEY}); explain would explain another run"
    )
