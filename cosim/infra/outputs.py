"""Atomic output: files and folders appear complete or not at all, and never at a user's expense.

The rule for an output folder (``--out`` of ``run``, ``nightly``, ``campaign``;
:func:`check_output_dir`):

- a missing path or an empty folder is used;
- a folder that is a previous output of the same kind of the harness is replaced (a run folder) or
  reused (a night or campaign folder, which the harness only adds its own files to);
- anything else (a folder holding other files, a read-only folder, a symbolic link to be replaced)
  is refused as bad input, unless ``force``: then the harness writes its own files (by their names)
  into the folder, each atomically, and leaves every other entry there as it is;
- a file where a folder is wanted is always refused.

Temporaries (``.<name>.cosim-<host>-<pid>.<random>.{partial,tmp,old}``) carry their writer's host
and pid in their name; the next write beside them removes those whose writer is dead, and restores a
previous run folder (``.old``) whose replacement was cut off between two renames. Nothing without
that mark is touched.
"""

import contextlib
import ctypes
import errno
import json
import os
import re
import shutil
import socket
import sys
import tempfile
from pathlib import Path

from cosim.infra.errors import InputError

#: Key of a harness output's main JSON file that marks the folder as the harness's own:
#: ``{"kind": "run" | "night" | "campaign", ...}``; a run folder also lists its ``files``.
MARKER_KEY = "cosim_output"
#: kind -> (main JSON file, keys every such file written before the marker existed carries).
KINDS = {
    "run": ("manifest.json", ("scenario", "scenario_hash", "flights")),
    "night": ("summary.json", ("night", "exit_status", "counts", "scenarios")),
    "campaign": ("campaign.json", ("campaign", "provenance", "state", "runs_total")),
    "baseline": ("baseline.json", ("name", "accepted_at", "golden_format", "scenarios")),
}
#: Kinds whose folder is replaced as a whole (so the parent is written too); the others are only
#: added to.
REPLACED_KINDS = ("run", "baseline")
#: The files a run folder held before manifests listed them (a folder holding more is not replaced).
_LEGACY_RUN_FILES = frozenset(
    {"manifest.json", "metrics.json", "design.json", "timeseries.parquet", "report.html"}
)
_TEMP_KINDS = ("partial", "tmp", "old")


def _host_tag():
    return re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname())[:32] or "host"


def _temp_prefix(name):
    """The start of a temporary's name for destination ``name``: it records this host and pid."""
    return f".{name}.cosim-{_host_tag()}-{os.getpid()}."


_TEMP_RE = re.compile(
    r"^\.(?P<name>.+)\.cosim-(?P<host>[A-Za-z0-9_-]+)-(?P<pid>\d+)\.[A-Za-z0-9_]+"
    r"\.(?P<what>partial|tmp|old)$"
)


def _parse_temp(entry_name):
    """``(destination name, host, pid, what)`` of a harness temporary, or None for any other
    name."""
    m = _TEMP_RE.match(entry_name)
    if m is None:
        return None
    return m["name"], m["host"], int(m["pid"]), m["what"]


def _writer_dead(host, pid):
    """True only when the writer was on this host and no process has its pid any more, or the
    one that has it is a zombie (it has ended; only its exit status waits to be collected, which
    an init that does not reap orphans never does: a killed run's forked child stays one)."""
    if host != _host_tag() or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # EPERM: a process with that pid exists
        pass
    return _zombie(pid)


def _zombie(pid):
    """True when ``pid`` is a zombie (Linux /proc; False where it cannot be told)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):
        return False


def clean_stale(parent, name=None, what=_TEMP_KINDS):
    """Remove the harness's temporaries in ``parent`` whose writer is dead; restore a cut-off swap.

    Only entries named by :func:`_temp_prefix` are considered, only those of the kinds ``what``,
    and only for destination ``name`` (every destination when None). A dead writer's ``.old`` (the
    previous run folder, renamed away by the two-rename fallback of :func:`swap_folder`) is renamed
    back when its destination is missing, else removed. Returns the names removed or restored.
    """
    parent = Path(parent)
    try:
        entries = list(os.scandir(parent))
    except (FileNotFoundError, NotADirectoryError):
        return []
    done = []
    if name is not None:
        done += _restore_legacy_old(parent, name)
    for entry in entries:
        parsed = _parse_temp(entry.name)
        if (
            parsed is None
            or parsed[3] not in what
            or (name is not None and parsed[0] != name)
            or not _writer_dead(*parsed[1:3])
        ):
            continue
        dest = parent / parsed[0]
        path = Path(entry.path)
        if parsed[3] == "old" and not os.path.lexists(dest):
            os.rename(path, dest)
        elif entry.is_dir(follow_symlinks=False):
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
        done.append(entry.name)
    return done


def _restore_legacy_old(parent, name):
    """Before the marked names, the fallback renamed the previous folder to ``.<name>.old``: put it
    back when ``name`` is missing and it is a harness output."""
    old, dest = parent / f".{name}.old", parent / name
    if os.path.lexists(dest) or not any(is_output(old, kind) for kind in KINDS):
        return []
    os.rename(old, dest)
    return [old.name]


#: Parents whose stale temporary files this process has already cleaned (once per folder per
# process: : a campaign writes thousands of files into results/, and listing it for each would be
# quadratic).
_CLEANED_PARENTS = set()


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``.

    The writer fills the temporary file (any writer: text, parquet, ...). On an exception the
    temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    key = os.path.realpath(path.parent)
    if key not in _CLEANED_PARENTS:
        clean_stale(path.parent, what=("tmp",))
        _CLEANED_PARENTS.add(key)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temp_prefix(path.name), suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; outputs are for every reader of the folder
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text_atomic(path, text):
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


def write_json_atomic(path, obj):
    """Write ``obj`` as indented JSON, atomically."""
    write_text_atomic(
        path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n"
    )


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


# ---------------------------------------------------------------------------------------------
# Swapping a folder into place


_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100  # linux/fcntl.h
_renameat2_fn = None


def _renameat2():
    """libc's ``renameat2`` (glibc >= 2.28, Linux >= 3.15), or None where there is none."""
    global _renameat2_fn
    if _renameat2_fn is None:
        _renameat2_fn = False
        if sys.platform.startswith("linux"):
            try:
                fn = ctypes.CDLL(None, use_errno=True).renameat2
            except (AttributeError, OSError):
                fn = None
            if fn is not None:
                fn.argtypes = [
                    ctypes.c_int,
                    ctypes.c_char_p,
                    ctypes.c_int,
                    ctypes.c_char_p,
                    ctypes.c_uint,
                ]
                fn.restype = ctypes.c_int
                _renameat2_fn = fn
    return _renameat2_fn or None


def exchange_paths(a, b):
    """Swap the entries ``a`` and ``b`` in one step (``renameat2(RENAME_EXCHANGE)``).

    Both must exist. Returns False, having changed nothing, where the system or the file system
    cannot exchange; raises OSError for any other failure.
    """
    fn = _renameat2()
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(a), None, str(b))


def swap_folder(new, final):
    """Put the folder ``new`` at ``final``; a folder already at ``final`` is removed afterwards.

    With an exchange there is no moment without ``final``: the old folder ends up at ``new``'s
    (marked) name and is removed from there. Without one, the old folder is first renamed to a
    marked ``.old`` name; :func:`clean_stale` restores it if the process dies before the second
    rename.
    """
    new, final = Path(new), Path(final)
    if not os.path.lexists(final):
        os.rename(new, final)
        return
    if exchange_paths(new, final):
        shutil.rmtree(new)
        return
    old = Path(tempfile.mkdtemp(dir=final.parent, prefix=_temp_prefix(final.name), suffix=".old"))
    os.rmdir(old)  # only its (unique, marked) name is wanted
    os.rename(final, old)
    os.rename(new, final)
    shutil.rmtree(old)


@contextlib.contextmanager
def atomic_folder(final_dir, overwrite=True):
    """Yield a temporary folder beside ``final_dir``; swap it into place on success.

    On any exception (including KeyboardInterrupt) the temporary folder is removed and
    ``final_dir`` is left as it was. The caller decides whether an existing ``final_dir`` may be
    replaced (:func:`check_output_dir`); ``overwrite=False`` refuses any existing one.
    """
    final_dir = Path(final_dir)
    final_dir.parent.mkdir(parents=True, exist_ok=True)
    # Every dead writer's temporaries beside it, whatever name they were for (docs/runtime.md: "the
    # next write beside them"), and a cut-off swap of this name restored.
    _restore_legacy_old(final_dir.parent, final_dir.name)
    clean_stale(final_dir.parent)
    tmp = Path(
        tempfile.mkdtemp(
            dir=final_dir.parent, prefix=_temp_prefix(final_dir.name), suffix=".partial"
        )
    )
    os.chmod(tmp, 0o755)  # mkdtemp makes 0700
    try:
        yield tmp
        if os.path.lexists(final_dir) and not overwrite:
            raise FileExistsError(final_dir)
        swap_folder(tmp, final_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


# ---------------------------------------------------------------------------------------------
# Which paths the harness may write


def read_only(path):
    """True when nobody may write ``path`` by its mode bits (root ignores them, so check them here)
    or this process may not write it."""
    return not (os.stat(path).st_mode & 0o222) or not os.access(path, os.W_OK)


def _check_creatable(path, option):
    """``path`` is missing: its nearest existing ancestor must be a writable folder."""
    parent = Path(os.path.abspath(path)).parent
    while not os.path.lexists(parent):
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(path, option, f"cannot be created: {parent} is a file, not a folder")
    if read_only(parent):
        raise InputError(path, option, f"cannot be created: {parent} is read-only")


def _main_json(folder, kind):
    """The kind's main JSON file of ``folder`` as a dict, or None when missing or not a JSON
    object."""
    try:
        data = json.loads((Path(folder) / KINDS[kind][0]).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _own_entries(folder):
    """The entries of ``folder`` except the harness's marked temporaries."""
    return {n for n in os.listdir(folder) if _parse_temp(n) is None}


def is_output(folder, kind):
    """True when ``folder`` is a previous output of ``kind`` written by the harness alone.

    The kind's main JSON file carries the marker (or, written before the marker existed, every key
    such a file always had). A run folder must also hold nothing but the files its manifest lists,
    since replacing it deletes them all; a night or campaign folder is only added to, so its other
    entries do not matter. A night killed before its summary is recognised by holding only ``runs/``
    with run folders in it.
    """
    folder = Path(folder)
    if not folder.is_dir() or (kind in REPLACED_KINDS and folder.is_symlink()):  # not replaced
        return False
    data = _main_json(folder, kind)
    marker = data.get(MARKER_KEY) if data else None
    if isinstance(marker, dict):
        ours = marker.get("kind") == kind
    else:
        ours = data is not None and all(k in data for k in KINDS[kind][1])
    if kind == "night" and data is None and _own_entries(folder) == {"runs"}:
        runs = folder / "runs"
        return runs.is_dir() and all(is_output(runs / n, "run") for n in _own_entries(runs))
    if not ours or kind not in REPLACED_KINDS:
        return ours
    if kind == "baseline":
        return _only_baseline_files(folder, data)
    files = set(marker.get("files", ())) if isinstance(marker, dict) else _LEGACY_RUN_FILES
    return _own_entries(folder) <= files | {KINDS[kind][0]}


def _only_baseline_files(folder, data):
    """A baseline folder holds baseline.json and golden/ with the golden files it lists, nothing
    else (replacing it deletes them all)."""
    listed = set()
    for entry in data["scenarios"].values() if isinstance(data.get("scenarios"), dict) else ():
        golden = entry.get("golden") if isinstance(entry, dict) else None
        if not isinstance(golden, str) or Path(golden).parent != Path("golden"):
            return False
        listed.add(Path(golden).name)
    entries = _own_entries(folder)
    if not entries <= {"baseline.json", "golden"}:
        return False
    golden_dir = Path(folder) / "golden"
    if "golden" not in entries:
        return True
    if golden_dir.is_symlink() or not golden_dir.is_dir():
        return False
    return _own_entries(golden_dir) <= listed


def _other_kind(folder, kind):
    return next((k for k in KINDS if k != kind and is_output(folder, k)), None)


def check_output_dir(path, kind, force=False, option="--out"):
    """Check, before anything is written, that the harness may write a ``kind`` folder at ``path``.

    Parameters
    ----------
    path : path
        The output folder.
    kind : {"run", "night", "campaign", "baseline"}
    force : bool
        Write into a folder that is not the harness's own (keeping everything in it) instead of
        refusing it.
    option : str
        The command-line option named in the error.

    Returns
    -------
    str
        ``"new"`` (missing or empty), ``"ours"`` (a previous output of this kind: a run folder is
        replaced, a night or campaign folder reused) or ``"forced"`` (write in place, file by file).

    Raises
    ------
    InputError
        A file where the folder is wanted (always), or a folder the harness may not take over
        (unless ``force``), or a parent that cannot hold it.
    """
    path = Path(path)
    if not os.path.lexists(path):
        _check_creatable(path, option)
        return "new"
    if not path.is_dir():
        raise InputError(path, option, "is a file, not a folder; nothing written")
    if read_only(path):
        if force and os.access(path, os.W_OK):
            return "forced"
        raise InputError(
            path, option, "is a read-only folder; nothing written (--force writes into it anyway)"
        )
    replaces = kind in REPLACED_KINDS  # replaced as a whole, so its parent is written too
    parent_locked = replaces and read_only(path.parent)
    if not os.listdir(path) and not path.is_symlink() and not parent_locked:
        return "new"
    if is_output(path, kind) and not parent_locked:
        return "ours"
    if force:
        return "forced"
    if parent_locked:
        reason = f"cannot be replaced: its folder {path.parent} is read-only"
    elif path.is_symlink():
        reason = "is a symbolic link, which the harness does not replace"
    elif _other_kind(path, kind):
        reason = f"is a {_other_kind(path, kind)} folder of the harness, not a {kind} folder"
    else:
        sample = sorted(_own_entries(path))[:3]
        reason = (
            f"is not a {kind} folder of the harness (it holds {', '.join(map(repr, sample))}"
            f"{', ...' if len(_own_entries(path)) > 3 else ''})"
        )
    raise InputError(
        path,
        option,
        f"{reason}; nothing written (--force writes the harness's files into it "
        "and keeps every other file)",
    )


#: Marks of the files the harness writes, by kind (:func:`check_output_file`). An FMU carries its
#: provenance in the archive; a design artifact has the design's keys; the LQR system file says in
#: its header who wrote it; a bench record names the benchmark.
FMU_PROVENANCE = "resources/ism_uio_provenance.json"
FMU_GENERATOR = "python -m cosim export-fmu"
DESIGN_KEYS = frozenset({"F", "E", "gains", "ism", "provenance", "small_gain_product"})
LQR_MARK = "Written by `python -m cosim design --law lqr`"
BENCH_MARK = "cosim bench"
JUNIT_MARK = '<testsuites name="cosim nightly'
#: What a file must be, by kind, in words (for the refusal).
FILE_KINDS = {
    "fmu": "an FMU written by cosim export-fmu",
    "design": "a design artifact written by cosim design",
    "lqr": "an LQR system file written by cosim design --law lqr",
    "bench": "a record written by cosim bench",
    "junit": "a JUnit report written by cosim nightly",
}
#: No file of the harness's kinds is larger (an FMU ~ 30 kB, a design ~ 100 kB): a larger one is
#: not read to find out, it is not the harness's.
_MARK_READ_LIMIT = 16 * 2**20


def is_harness_file(path, kind):
    """True when the regular file ``path`` is a previous output of ``kind`` (:data:`FILE_KINDS`)."""
    import zipfile

    path = Path(path)
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > _MARK_READ_LIMIT:
            return False
        if kind == "fmu":
            with zipfile.ZipFile(path) as archive:
                info = json.loads(archive.read(FMU_PROVENANCE))
            return isinstance(info, dict) and info.get("generator") == FMU_GENERATOR
        text = path.read_text(encoding="utf-8")
        if kind == "lqr":
            return LQR_MARK in text[:1000]
        if kind == "junit":
            return JUNIT_MARK in text[:1000]
        data = json.loads(text)
        if kind == "design":
            return isinstance(data, dict) and DESIGN_KEYS <= data.keys()
        if kind == "bench":
            return isinstance(data, dict) and data.get("benchmark") == BENCH_MARK
    except (OSError, ValueError, KeyError, RuntimeError, zipfile.BadZipFile):
        return False  # unreadable, not a zip, not JSON, not UTF-8: not the harness's
    raise ValueError(f"unknown file kind {kind!r}")


def check_output_file(path, option="--out", kind=None, force=False):
    """Check, before anything is written, that the harness may write the file ``path``.

    Refused always: a folder at ``path``, a read-only file, a parent that is a file or read-only.
    With a ``kind`` (:data:`FILE_KINDS`), an existing file is replaced only when it is a previous
    output of that kind (:func:`is_harness_file`); any other file, and a symbolic link, is refused
    unless ``force`` (which replaces the file, or the link itself: its target is never written).
    """
    path = Path(path)
    if not os.path.lexists(path):
        _check_creatable(path, option)
        return
    if path.is_dir():
        raise InputError(path, option, "is a folder, not a file; nothing written")
    if kind is not None and path.is_symlink() and not force:
        raise InputError(
            path,
            option,
            "is a symbolic link, which the harness does not replace; nothing written "
            "(--force replaces the link, never its target)",
        )
    if read_only(path.parent) or (not path.is_symlink() and read_only(path)):
        raise InputError(path, option, "is read-only; nothing written")
    if kind is not None and not force and not path.is_symlink() and not is_harness_file(path, kind):
        raise InputError(
            path,
            option,
            f"exists and is not {FILE_KINDS[kind]}; nothing written (--force replaces it)",
        )


def child_folder(root, name):
    """``root / name`` when ``name`` is a plain name whose folder is directly inside ``root``, else
    None."""
    if (
        not isinstance(name, str)
        or name in ("", ".", "..")
        or Path(name).name != name
        or "\\" in name
    ):
        return None
    path = Path(root) / name
    if os.path.realpath(path.parent) != os.path.realpath(root):
        return None
    return path


@contextlib.contextmanager
def output_folder(path, kind, mode):
    """Yield the folder to write a ``kind`` output into, as :func:`check_output_dir` allowed
    (``mode``).

    ``"new"`` and ``"ours"``: a temporary folder, swapped into place on success
    (:func:`atomic_folder`); just before the swap, the folder at ``path`` is checked again (it may
    have changed since). ``"forced"``: ``path`` itself; the writer writes each file atomically and
    nothing else is touched.
    """
    path = Path(path)
    if mode == "forced":
        path.mkdir(parents=True, exist_ok=True)
        yield path
        return
    with atomic_folder(path) as tmp:
        yield tmp
        check_output_dir(path, kind)  # raises when the folder is no longer one to replace
