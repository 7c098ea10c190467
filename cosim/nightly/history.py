"""SQLite history of nightly runs: one row per scenario per night, nights marked complete or
partial.

A night is written as ``running`` when it starts, each scenario's row is committed as soon as it is
judged, and the night is marked ``complete`` only after every scenario has been recorded. A night
that raised or was interrupted is marked ``partial``; one whose process was killed outright is left
``running`` and marked ``partial`` by the next night that opens the history. Trends read complete
nights only, so half a night is never mixed in as a whole one.

An existing history file is checked before anything opens it for writing (:func:`check_history`): a
file that is not SQLite, is damaged or lacks the tables and columns above is refused as bad input
and left exactly as it was. A failure of the file met later, while a night writes to it, is raised
as :class:`HistoryError`, so the night can keep its results and say that its history failed.
"""

import functools
import json
import math
import os
import socket
import sqlite3
from datetime import datetime, timezone
from pathlib import Path

from cosim.infra.errors import InputError

SCHEMA = """
CREATE TABLE IF NOT EXISTS nights (
    id            INTEGER PRIMARY KEY AUTOINCREMENT,
    date          TEXT NOT NULL,          -- UTC date the night started, YYYY-MM-DD
    started_at    TEXT NOT NULL,          -- UTC ISO-8601
    finished_at   TEXT,
    state         TEXT NOT NULL CHECK (state IN ('running', 'complete', 'partial')),
    note          TEXT,
    git_revision  TEXT,
    packages      TEXT,                   -- JSON {package: version}
    baseline      TEXT,                   -- baseline name judged against (NULL: none)
    scenario_dir  TEXT,
    out_dir       TEXT,
    host          TEXT,
    pid           INTEGER
);
CREATE TABLE IF NOT EXISTS results (
    id             INTEGER PRIMARY KEY AUTOINCREMENT,
    night_id       INTEGER NOT NULL REFERENCES nights(id),
    name           TEXT NOT NULL,
    scenario_hash  TEXT,
    status         TEXT NOT NULL,         -- verdict: pass, fail, regressed, improved, xfail, fixed?
    run_status     TEXT,                  -- the run's own status: ok, diverged, failed, error
    reasons        TEXT,                  -- JSON list of strings
    metrics        TEXT,                  -- JSON, the run's metrics.json as written
    run_dir        TEXT,
    UNIQUE (night_id, name)
);
CREATE TABLE IF NOT EXISTS metric_values (
    result_id  INTEGER NOT NULL REFERENCES results(id),
    metric     TEXT NOT NULL,             -- dotted name for nested metrics, e.g. stabilizer.chatter
    value      REAL,
    PRIMARY KEY (result_id, metric)
);
CREATE TABLE IF NOT EXISTS baselines (
    id              INTEGER PRIMARY KEY AUTOINCREMENT,
    name            TEXT NOT NULL,
    accepted_at     TEXT NOT NULL,
    reason          TEXT,
    source_dir      TEXT,
    source_night_id INTEGER,
    git_revision    TEXT,
    path            TEXT,
    scenarios       TEXT                  -- JSON list of scenario names promoted
);
"""


class HistoryError(RuntimeError):
    """The history file failed while being read or written after its check (a page damaged since,
    a full disk, a folder no longer writable). The message names the file and SQLite's reason."""


def _expected_columns():
    """``{table: [column, ...]}`` of :data:`SCHEMA`, read from SQLite itself (in memory)."""
    db = sqlite3.connect(":memory:")
    try:
        db.executescript(SCHEMA)
        return _columns(db)
    finally:
        db.close()


def _columns(db):
    tables = [
        row[0]
        for row in db.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'"
            " AND name NOT LIKE 'sqlite_%' ORDER BY name"
        )
    ]
    return {
        table: [row[1] for row in db.execute(f'PRAGMA table_info("{table}")')] for table in tables
    }


def _first_problem(db):
    """None when ``PRAGMA integrity_check`` finds the file sound, else its first finding and how
    many."""
    # integrity_check (not quick_check) also matches every index against its table. Measured on a
    # year of nights (365 x 11 scenarios, 27 MB): 0.8 s (quick_check 0.3 s) on the loaded 2-core
    # machine, done twice a night (up front and at the open): small beside the night's flights.
    found = [row[0] for row in db.execute("PRAGMA integrity_check")]
    if found == ["ok"]:
        return None
    first = " ".join(found[0].split())  # a finding can span lines; the refusal is one line
    return first if len(found) == 1 else f"{first} (and {len(found) - 1} more findings)"


def _schema_problem(found):
    """None when the tables ``found`` are a cosim history (or there are none yet), else why not."""
    if not found:
        return None  # an empty SQLite file: the history's tables are created in it
    expected = _expected_columns()
    absent = sorted(set(expected) - set(found))
    if absent:
        return (
            f"not a cosim history: it has tables {', '.join(sorted(found))} but lacks "
            f"{', '.join(absent)}"
        )
    for table, columns in expected.items():
        missing = [c for c in columns if c not in found[table]]
        if missing:
            return (
                f"table {table} lacks columns {', '.join(missing)}: not the schema this cosim "
                "writes"
            )
    return None


def _truncation(path):
    """Why ``path`` is shorter than its SQLite header says, or None (also for a non-SQLite
    header)."""
    with open(path, "rb") as fh:
        header = fh.read(100)
    if len(header) < 100 or not header.startswith(b"SQLite format 3\x00"):
        return None
    page_size = int.from_bytes(header[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size  # 1 is how the header spells 65536
    pages = int.from_bytes(header[28:32], "big")
    size = path.stat().st_size
    if pages and size < pages * page_size:
        return f"truncated: {size} bytes, its header says {pages} pages of {page_size} bytes"
    return None


class _HotJournal(Exception):
    """The file has a hot journal: a write was interrupted (the process killed mid-commit)."""


def _problem(path):
    """Why the existing file ``path`` is not a usable history, or None; raises
    :class:`_HotJournal`."""
    # A file mid-commit may be any length until its journal is rolled back; only then is size news.
    truncated = None if Path(f"{path}-journal").exists() else _truncation(path)
    if truncated is not None:
        return f"damaged SQLite file, {truncated}"
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=30)
    except sqlite3.Error as exc:
        return f"cannot open the history read-only: {exc}"
    try:
        db.execute(
            "PRAGMA schema_version"
        ).fetchone()  # reads the header: SQLite or not, hot journal
        found = _first_problem(db)
        return _schema_problem(_columns(db)) if found is None else f"damaged SQLite file: {found}"
    except sqlite3.DatabaseError as exc:
        code = getattr(exc, "sqlite_errorcode", None)
        if code == sqlite3.SQLITE_READONLY_ROLLBACK:
            raise _HotJournal() from None
        if code == sqlite3.SQLITE_NOTADB:
            return "not a SQLite database (its header is not SQLite's)"
        return f"damaged SQLite file: {exc}"
    finally:
        db.close()


def _roll_back(path):
    """Let SQLite roll back an interrupted write from its hot journal (its own recovery, which any
    read-write open does first): the file returns to its last committed state and the journal
    goes."""
    db = sqlite3.connect(path, timeout=30)
    try:
        db.execute("PRAGMA schema_version").fetchone()
    except sqlite3.DatabaseError:
        pass  # the check that follows names what is wrong
    finally:
        db.close()


def check_history(path):
    """Refuse a history file that cosim cannot use, before anything writes to it.

    A missing file is fine (it is created at the first night). An existing one is opened read-only
    (nothing is created or changed beside it, not even a journal) and must be a SQLite database that
    passes ``PRAGMA integrity_check`` and holds the tables and columns of :data:`SCHEMA` (or no
    table at all). One exception to read-only: a file left with a hot journal by a night killed
    while it committed is first rolled back to its last committed state, as SQLite itself would on
    opening it (a read-only connection cannot), and then checked.

    Raises
    ------
    InputError
        Naming the file and the reason: not SQLite, truncated, damaged (SQLite's first finding),
        another program's database, or an older or foreign schema.
    """
    path = Path(path)
    if not path.exists():
        return
    if not path.is_file():
        raise InputError(path, "", "the history is not a regular file")
    try:
        problem = _problem(path)
    except _HotJournal:
        _roll_back(path)
        try:
            problem = _problem(path)
        except _HotJournal:
            problem = "its journal of an interrupted write could not be rolled back"
    if problem is not None:
        raise InputError(path, "", f"{problem}; the file was left as it is")


def _guarded(method):
    """Turn a SQLite failure inside a :class:`History` method into a :class:`HistoryError`."""

    @functools.wraps(method)
    def call(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except sqlite3.Error as exc:
            raise HistoryError(f"{self.path}: {type(exc).__name__}: {exc}") from None

    return call


def utc_now():
    """The current UTC time as an ISO-8601 string with seconds."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


#: Top-level blocks of metrics.json that are not metrics: the judged thresholds, the chatter verdict
#: (its numbers repeat ``<surface>_chatter_*`` with the measure's settings) and the twins' run
# statuses.
NOT_METRICS = ("thresholds", "chatter", "twins", "status", "reason")


def numeric_metrics(metrics, prefix=""):
    """Numeric scalar metrics as ``{dotted_name: float}``: what is trended and compared with a
    baseline (a campaign's table keeps every value: :func:`cosim.campaign.worker.metrics_columns`).

    Nested dicts become dotted names; booleans, strings and the blocks in :data:`NOT_METRICS` are
    left out (the thresholds are judged, not trended).
    """
    flat = {}
    for key, value in (metrics or {}).items():
        if not prefix and key in NOT_METRICS:
            continue
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(numeric_metrics(value, prefix=f"{name}."))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            flat[name] = float(value)
    return flat


def _pid_alive(pid):
    try:
        os.kill(int(pid), 0)
    except (OSError, TypeError, ValueError):
        return False
    return True


class History:
    """The nightly history store (a SQLite file); use as ``with History(path) as h:``.

    Opening checks the file first (:func:`check_history`: InputError, the file untouched); a SQLite
    failure in any method afterwards is raised as :class:`HistoryError`.
    """

    def __init__(self, path):
        self.path = Path(path)
        check_history(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.db = sqlite3.connect(self.path, timeout=30)
            self.db.row_factory = sqlite3.Row
            self.db.execute("PRAGMA foreign_keys = ON")
            self.db.executescript(SCHEMA)
            self.db.commit()
        except sqlite3.Error as exc:
            raise HistoryError(f"{self.path}: {type(exc).__name__}: {exc}") from None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self.db.close()

    # -- nights -----------------------------------------------------------------------------
    @_guarded
    def mark_abandoned(self):
        """Mark ``running`` nights whose process is gone (killed) as partial; returns their ids."""
        host = socket.gethostname()
        stale = [
            row["id"]
            for row in self.db.execute("SELECT id, host, pid FROM nights WHERE state = 'running'")
            if not (row["host"] == host and _pid_alive(row["pid"]) and row["pid"] != os.getpid())
        ]
        for night_id in stale:
            self.db.execute(
                "UPDATE nights SET state = 'partial', note = ? WHERE id = ?",
                ("never finished: its process ended without closing the night", night_id),
            )
        self.db.commit()
        return stale

    @_guarded
    def begin_night(self, git_revision, packages, baseline=None, scenario_dir=None, out_dir=None):
        """Open a night (state ``running``) and return its id."""
        self.mark_abandoned()
        started = utc_now()
        cur = self.db.execute(
            "INSERT INTO nights (date, started_at, state, git_revision, packages, baseline, "
            "scenario_dir,"
            " out_dir, host, pid) VALUES (?, ?, 'running', ?, ?, ?, ?, ?, ?, ?)",
            (
                started[:10],
                started,
                git_revision,
                json.dumps(packages, sort_keys=True),
                baseline,
                None if scenario_dir is None else str(scenario_dir),
                None if out_dir is None else str(out_dir),
                socket.gethostname(),
                os.getpid(),
            ),
        )
        self.db.commit()
        return cur.lastrowid

    @_guarded
    def finish_night(self, night_id, state="complete", note=None):
        """Close a night as ``complete`` or ``partial``."""
        if state not in ("complete", "partial"):
            raise ValueError(f"night state must be complete or partial, not {state!r}")
        self.db.execute(
            "UPDATE nights SET state = ?, finished_at = ?, note = ? WHERE id = ?",
            (state, utc_now(), note, night_id),
        )
        self.db.commit()

    @_guarded
    def night(self, night_id):
        """One night as a dict (packages decoded), or None."""
        row = self.db.execute("SELECT * FROM nights WHERE id = ?", (night_id,)).fetchone()
        if row is None:
            return None
        night = dict(row)
        night["packages"] = json.loads(night["packages"] or "{}")
        return night

    @_guarded
    def nights(self, state=None):
        """All nights in start order, optionally only those in ``state``."""
        query, args = "SELECT id FROM nights", ()
        if state is not None:
            query, args = query + " WHERE state = ?", (state,)
        return [self.night(row["id"]) for row in self.db.execute(query + " ORDER BY id", args)]

    @_guarded
    def previous_complete_night(self, night_id):
        """The last complete night before ``night_id``, or None."""
        row = self.db.execute(
            "SELECT id FROM nights WHERE state = 'complete' AND id < ? ORDER BY id DESC LIMIT 1",
            (night_id,),
        ).fetchone()
        return None if row is None else self.night(row["id"])

    # -- results ----------------------------------------------------------------------------
    @_guarded
    def add_result(
        self, night_id, name, scenario_hash, status, run_status, reasons, metrics, run_dir
    ):
        """Record one scenario's verdict and every metric for a night (committed at once)."""
        cur = self.db.execute(
            "INSERT INTO results (night_id, name, scenario_hash, status, run_status, reasons, "
            "metrics, run_dir)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (
                night_id,
                name,
                scenario_hash,
                status,
                run_status,
                json.dumps(list(reasons)),
                json.dumps(metrics, default=str),
                None if run_dir is None else str(run_dir),
            ),
        )
        rows = [
            (cur.lastrowid, metric, value if math.isfinite(value) else None)
            for metric, value in numeric_metrics(metrics).items()
        ]
        self.db.executemany(
            "INSERT INTO metric_values (result_id, metric, value) VALUES (?, ?, ?)", rows
        )
        self.db.commit()
        return cur.lastrowid

    @_guarded
    def results(self, night_id):
        """The recorded rows of one night, as dicts with decoded reasons and metrics."""
        out = []
        for row in self.db.execute(
            "SELECT * FROM results WHERE night_id = ? ORDER BY name", (night_id,)
        ):
            item = dict(row)
            item["reasons"] = json.loads(item["reasons"] or "[]")
            item["metrics"] = json.loads(item["metrics"] or "{}")
            out.append(item)
        return out

    @_guarded
    def trends(self):
        """Every metric value of every complete night: list of dicts
        ``{night_id, date, started_at, name, metric, value}`` in night order."""
        rows = self.db.execute(
            "SELECT n.id AS night_id, n.date, n.started_at, r.name, m.metric, m.value"
            " FROM metric_values m JOIN results r ON m.result_id = r.id JOIN nights n ON "
            "r.night_id = n.id"
            " WHERE n.state = 'complete' ORDER BY n.id, r.name, m.metric"
        )
        return [dict(row) for row in rows]

    # -- baselines --------------------------------------------------------------------------
    @_guarded
    def record_baseline(
        self, name, reason, source_dir, source_night_id, git_revision, path, scenarios
    ):
        """Record that a night's results were promoted to baseline ``name`` (when and why)."""
        accepted = utc_now()
        self.db.execute(
            "INSERT INTO baselines (name, accepted_at, reason, source_dir, source_night_id, "
            "git_revision, path,"
            " scenarios) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (
                name,
                accepted,
                reason,
                str(source_dir),
                source_night_id,
                git_revision,
                str(path),
                json.dumps(list(scenarios)),
            ),
        )
        self.db.commit()
        return accepted

    @_guarded
    def baselines(self, name=None):
        """Baseline acceptances, oldest first, optionally for one name."""
        query, args = "SELECT * FROM baselines", ()
        if name is not None:
            query, args = query + " WHERE name = ?", (name,)
        out = []
        for row in self.db.execute(query + " ORDER BY id", args):
            item = dict(row)
            item["scenarios"] = json.loads(item["scenarios"] or "[]")
            out.append(item)
        return out
