"""One night: fly every scenario of a folder in parallel, judge, record, and write the index.

Order of a night: load every scenario (bad input stops the night before anything is written), load
the baseline, open the night in the history, fly the scenarios on the worker pool
(``cosim.infra.parallel``) and judge and record each as it finishes, close the night as complete,
then write ``summary.json`` and ``index.html``. An exception or Ctrl-C midway closes the night as
partial (its rows stay, marked), and the summary and index written then say so.

The history file is checked before anything is written (a damaged one is bad input, left untouched).
If it fails later, while the night writes to it, the night goes on without it: every scenario is
still flown and judged, the run folders, ``summary.json`` and ``index.html`` are written, the
summary's ``history_error`` says what failed, and the night counts as partial (exit status 1).
"""

import json
import math
import os
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from cosim.analysis.coverage import fault_coverage, find_design
from cosim.infra.errors import InputError
from cosim.infra.outcomes import RunStatus
from cosim.infra.outputs import (
    MARKER_KEY,
    check_output_dir,
    check_output_file,
    child_folder,
    write_json_atomic,
)
from cosim.infra.provenance import git_revision, package_versions
from cosim.nightly import baseline as baseline_store
from cosim.nightly.ci_outputs import CI_OUTPUTS, write_ci_outputs
from cosim.nightly.history import History, HistoryError, check_history, utc_now
from cosim.nightly.judge import PASSING, judge


def _fly(task):
    """Worker: load and fly one scenario into its run folder; return the run's outcome as plain data
    (``status`` as its plain word)."""
    from cosim.config.scenario import load_scenario
    from cosim.runs.runner import run_scenario, worker_twins

    scenario = load_scenario(task["path"])
    explain = task.get("explain_horizon_s") is not None
    started = time.perf_counter()
    result = run_scenario(
        scenario,
        task["run_dir"],
        progress=None,
        write_report=not explain,
        twins=worker_twins(),
        force=task.get("force", False),
    )
    out = {
        "status": result.status.value,
        "reason": result.reason,
        "metrics": result.metrics,
        "run_dir": str(result.run_dir),
        "wall_time_s": time.perf_counter() - started,
    }
    if explain:
        out["explain"] = _explain(result.run_dir, task["explain_horizon_s"])
    return out


def _explain(run_dir, horizon_s):
    """Worker: ``cosim explain`` on a night's run folder, in this process (the night's workers are
    the parallelism). Returns each view's dominant effect and share, or why there is none; a run
    whose
    ladder cannot be flown keeps its verdict and gets its report without the section."""
    from cosim.explain.explanation import explain_run

    try:
        explain = explain_run(run_dir, workers=1, horizon_s=horizon_s)
    except Exception as exc:  # e.g. an airframe without the ladder's switches
        from cosim.runs.run_folder import write_report

        write_report(run_dir)
        return {"error": f"{type(exc).__name__}: {exc}"}
    from cosim.explain.gaps import dominant_share

    return {
        view: dict(zip(("dominant", "share"), dominant_share(explain[view])))
        for view in ("closed_loop", "lock_step")
    }


def discover(scenario_dir):
    """The scenarios of a folder (``*.toml``, sorted), each loaded and validated.

    Raises InputError when the folder is missing or empty, when a file is malformed, or when two
    files share a scenario name (the history is keyed by name).
    """
    from cosim.config.scenario import load_scenario

    folder = Path(scenario_dir)
    if not folder.is_dir():
        raise InputError(folder, "", "no such scenario folder")
    paths = sorted(folder.glob("*.toml"))
    if not paths:
        raise InputError(folder, "", "no scenario files (*.toml) in this folder")
    scenarios, seen = [], {}
    for path in paths:
        scenario = load_scenario(path)
        if scenario.name in seen:
            raise InputError(
                path,
                "scenario.name",
                f"{scenario.name!r} is also the name in {seen[scenario.name]}",
            )
        seen[scenario.name] = path
        scenarios.append((path, scenario))
    return scenarios


def _manifest(run_dir):
    path = Path(run_dir) / "manifest.json"
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else None


def _validity(table, manifest):
    """The run's linearization-validity summary; surface limits as flown come from its manifest."""
    from cosim.analysis.validity import departure

    limits = (manifest or {}).get("surface_limits")
    try:
        return departure(table, limits=limits)
    except KeyError as exc:
        return {"error": str(exc)}


def _coverage(run_dir, manifest, scenario):
    """The flown faults against the design's fault set, from the design artifact the run flew."""
    if manifest is None:
        return {"error": "no manifest.json in the run folder"}
    design = find_design(manifest)
    if design is None:
        artifact = Path(run_dir) / ((manifest.get("design") or {}).get("file") or "design.json")
        if artifact.exists():
            design = json.loads(artifact.read_text(encoding="utf-8"))
    if design is None or "B2" not in design:
        return {"error": "the run carries no design artifact with B2 and gamma_a"}
    return fault_coverage(design, scenario.faults)


def _relative(path, root):
    if path is None:
        return None
    try:
        return os.path.relpath(Path(path).resolve(), Path(root).resolve())
    except ValueError:
        return str(path)


def _entry(path, scenario, outcome, baseline, out_dir):
    """Judge one scenario's outcome; return its summary entry (all JSON-ready)."""
    if outcome["ok"]:
        run = outcome["value"]
    else:
        run = {
            "status": RunStatus.ERROR.value,
            "reason": outcome["error"],
            "metrics": {},
            "run_dir": None,
        }
    table = manifest = None
    run_dir = run.get("run_dir")
    if run_dir:
        manifest = _manifest(run_dir)
    if run_dir and (Path(run_dir) / "timeseries.parquet").exists():
        table = pd.read_parquet(Path(run_dir) / "timeseries.parquet")
    base_entry = None if baseline is None else baseline["scenarios"].get(scenario.name)
    golden, table_at_golden = None, table
    if base_entry is not None and scenario.expect != "fail":
        golden = baseline_store.golden_table(baseline, scenario.name)
        if table is not None:  # compared at exactly the rows the golden series keeps
            table_at_golden = baseline_store.at_golden_rows(table, base_entry)
    verdict = judge(
        scenario.name,
        run["status"],
        run.get("reason"),
        run.get("metrics") or {},
        scenario.threshold_map(),
        expect=scenario.expect,
        scenario_hash=scenario.hash,
        baseline=base_entry,
        table=table_at_golden,
        golden=golden,
    )
    entry = verdict.to_dict()
    report = Path(run_dir) / "report.html" if run_dir else None
    entry.update(
        {
            "source": str(path),
            "expect": scenario.expect,
            "expect_reason": scenario.expect_reason,
            "verifies": scenario.verifies,
            "scenario_hash": scenario.hash,
            "run_status": run["status"],
            "run_reason": run.get("reason"),
            "metrics": run.get("metrics") or {},
            "wall_time_s": run.get("wall_time_s"),
            "run_dir": _relative(run_dir, out_dir),
            "report": _relative(report, out_dir)
            if report is not None and report.exists()
            else None,
            "validity": _validity(table, manifest) if table is not None else None,
            "coverage": _coverage(run_dir, manifest, scenario) if run_dir else None,
        }
    )
    if "explain" in run:
        entry["explain"] = run["explain"]
    return entry


def changes_since(previous, previous_results, night, entries):
    """What changed since the previous complete night: revision, package versions, scenario
    hashes."""
    if previous is None:
        return {"previous": None}
    before = {r["name"]: r["scenario_hash"] for r in previous_results}
    now = {e["name"]: e["scenario_hash"] for e in entries}
    packages = sorted(set(previous["packages"]) | set(night["packages"]))
    return {
        "previous": {
            "id": previous["id"],
            "date": previous["date"],
            "started_at": previous["started_at"],
        },
        "git_revision": None
        if previous["git_revision"] == night["git_revision"]
        else {"before": previous["git_revision"], "now": night["git_revision"]},
        "packages": {
            p: {"before": previous["packages"].get(p), "now": night["packages"].get(p)}
            for p in packages
            if previous["packages"].get(p) != night["packages"].get(p)
        },
        "scenarios_added": sorted(set(now) - set(before)),
        "scenarios_removed": sorted(set(before) - set(now)),
        "scenarios_changed": sorted(n for n in set(now) & set(before) if now[n] != before[n]),
    }


class _NightHistory:
    """The night's calls on its history. The first :class:`HistoryError` is kept (``error``) and
    printed once; later calls return their default instead, so a history that fails midway costs the
    history, not the night's results. The night is then partial, in the summary and (when the file
    still takes the update) in the history."""

    def __init__(self, history, night_id, log):
        self.history, self.night_id, self.log = history, night_id, log
        self.error = None
        self._night = history.night(night_id)  # the night as opened, for when the file fails later

    def call(self, method, *args, default=None):
        if self.error is None:
            try:
                return getattr(self.history, method)(*args)
            except HistoryError as exc:
                self.error = str(exc)
                print(
                    f"history failed; the night goes on without it: {exc}",
                    file=self.log,
                    flush=True,
                )
        return default

    def finish(self, state, note=None):
        """Close the night as ``state``, or as partial naming the history's failure."""
        if self.error is not None:
            state, note = (
                "partial",
                "; ".join(filter(None, [f"history failed: {self.error}", note])),
            )
        self._night.update(state=state, note=note, finished_at=utc_now())
        try:
            self.history.finish_night(self.night_id, state, note=note)
        except HistoryError:
            pass  # the failure is already recorded in self.error and the summary

    def night(self):
        """The night as a dict: read back from the history, or as known here once it failed."""
        if self.error is None:
            night = self.call("night", self.night_id)
            if night is not None:
                return night
        if self._night["state"] != "partial":  # it failed after closing: the night is partial now
            self.finish(self._night["state"], self._night.get("note"))
        return dict(self._night)


def _write_outputs(out_dir, store, entries, changes, sweep=None, accepted=None, junit=None):
    """summary.json and index.html; ``accepted``: the baseline judged against, as its baseline.json
    says
    (a fresh clone's history has no acceptance record of the committed baseline)."""
    from cosim.report.nightly_index import write_index

    trends = store.call("trends", default=[])
    # The history's acceptance records, then the baseline judged against as its baseline.json says
    # (a fresh clone's history has no record of the committed baseline); the index shows the last.
    baselines = store.call("baselines", default=[]) + list(accepted or [])
    night = store.night()
    failing = [e for e in entries if e["status"] not in PASSING]
    summary = {
        MARKER_KEY: {"kind": "night"},
        "night": night,
        "exit_status": 1 if failing or night["state"] != "complete" else 0,
        "history_error": store.error,
        "counts": dict(Counter(e["status"] for e in entries)),
        "changes": changes,
        "scenarios": sorted(entries, key=lambda e: e["name"]),
        "validity_sweep": sweep,
    }
    write_json_atomic(Path(out_dir) / "summary.json", _json_safe(summary))
    write_index(Path(out_dir) / "index.html", summary, trends, baselines)
    write_ci_outputs(out_dir, _json_safe(summary), junit)
    return summary


def _json_safe(obj):
    """NaN and infinity become None so summary.json is strict JSON."""
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def check_night_outputs(out_dir, history_path, scenarios, sweep=None, force=False, junit=None):
    """Refuse, before anything is written, a night whose outputs would land where they must not.

    ``out_dir`` must be missing, empty or a night folder of the harness (``force``: any folder; see
    :func:`cosim.infra.outputs.check_output_dir`); each ``runs/<scenario name>`` inside it a run
    folder (or, with ``force``, any folder); each validity-sweep point folder missing or a run
    folder; ``history_path`` and ``junit`` (``--junit``, optional) files that can be written.
    Returns ``scenario name -> run folder``.
    """
    out_dir = Path(out_dir)
    check_output_dir(out_dir, "night", force=force)
    for name in ("summary.json", "index.html", *CI_OUTPUTS):
        check_output_file(out_dir / name)
    if junit is not None:
        check_output_file(junit, option="--junit", kind="junit", force=force)
    check_output_file(history_path, option="--history")
    run_dirs = {}
    for path, scenario in scenarios:
        run_dir = child_folder(out_dir / "runs", scenario.name)
        if run_dir is None:
            raise InputError(
                path,
                "scenario.name",
                f"{scenario.name!r} is not a plain folder name for {out_dir / 'runs'}/<name>",
            )
        check_output_dir(run_dir, "run", force=force)
        run_dirs[scenario.name] = run_dir
    if sweep is not None:
        check_output_file(out_dir / "validity_sweep" / "sweep.json")
        for i in range(len(sweep["amplitudes"])):
            check_output_dir(out_dir / "validity_sweep" / f"point_{i}", "run")
    return run_dirs


def _sweep_scenario(scenarios, sweep, scenario_dir):
    """The file of the scenario the validity sweep flies, every sweep point's override checked."""
    from cosim.config.scenario import load_scenario

    by_name = {sc.name: path for path, sc in scenarios}
    if sweep["scenario"] not in by_name:
        raise InputError(
            "--sweep", "", f"no scenario named {sweep['scenario']!r} in {scenario_dir}"
        )
    sweep_path = by_name[sweep["scenario"]]
    for amplitude in sweep["amplitudes"]:  # every sweep point's override is checked up front
        load_scenario(sweep_path, overrides={sweep["key"]: amplitude})
    return sweep_path


def _baseline(baseline_name, baseline_root, require_baseline):
    """The baseline judged against, or None when it was never accepted (bad input if required)."""
    folder = baseline_store.baseline_dir(baseline_name, baseline_root)
    baseline = baseline_store.load_baseline(
        folder
    )  # a broken baseline (a golden file missing) is bad input
    if baseline is None and require_baseline:
        raise InputError(folder, "", f"baseline {baseline_name!r} has never been accepted")
    return baseline


def _fly_and_judge(scenarios, tasks, baseline, out_dir, store, executor, log, accepted, junit):
    """Fly the night's tasks on ``executor`` (:mod:`cosim.infra.executors`: the local pool or a Dask
    cluster); judge, record and print each as it finishes.

    Returns the summary entries in completion order. On an exception or an interrupt the night is
    closed as partial, its summary and index written with the entries so far, and the exception
    raised again.
    """
    entries = []
    try:
        for outcome in executor.map(_fly, tasks):
            path, scenario = scenarios[outcome.index]
            entry = _entry(
                path,
                scenario,
                {"ok": outcome.ok, "value": outcome.value, "error": outcome.error},
                baseline,
                out_dir,
            )
            store.call(
                "add_result",
                store.night_id,
                entry["name"],
                entry["scenario_hash"],
                entry["status"],
                entry["run_status"],
                entry["reasons"],
                entry["metrics"],
                None if entry["run_dir"] is None else out_dir / entry["run_dir"],
            )
            entries.append(entry)
            print(
                f"[{len(entries)}/{len(tasks)}] {entry['name']}: {entry['status']}"
                + (f" ({entry['reasons'][0]})" if entry["reasons"] else ""),
                file=log,
                flush=True,
            )
    except BaseException as exc:
        store.finish(
            "partial",
            note=f"interrupted after {len(entries)} of {len(tasks)} "
            f"scenarios: {type(exc).__name__}: {exc}",
        )
        try:
            _write_outputs(
                out_dir, store, entries, {"previous": None}, accepted=accepted, junit=junit
            )
        except (
            Exception
        ) as write_exc:  # the interruption is the news; a report failure must not mask it
            print(f"could not write the partial night's summary: {write_exc}", file=log)
        raise
    return entries


def run_night(
    scenario_dir,
    out_dir,
    history_path,
    baseline_name="default",
    baseline_root=None,
    workers=None,
    require_baseline=False,
    sweep=None,
    log=sys.stderr,
    force=False,
    explain_horizon_s=None,
    scheduler=None,
    junit=None,
):
    """Fly and judge one night. Returns the summary dict (``summary["exit_status"]`` is 0 or 1).

    Parameters
    ----------
    scenario_dir : path
        Folder of scenario TOML files.
    out_dir : path
        Night output: ``runs/<scenario>/`` (each run folder, kept whatever the verdict),
        ``summary.json``, ``index.html``.
    history_path : path
        SQLite history file (created when missing).
    baseline_name : str
        The baseline judged against, in ``baseline_root`` (default: ``baselines/`` at the project
        root, committed with the code).
    require_baseline : bool
        When True, a baseline that was never accepted is bad input; otherwise the night is judged on
        the scenarios' thresholds alone.
    workers : int, optional
        Worker processes (default: the local core count).
    scheduler : str, optional
        A Dask scheduler (``tcp://host:port``) to fly the night (and its sweep) on instead of the
        local workers; the verdicts are the same (the flights are deterministic). Connected to
        before anything is written: a bad address is bad input.
    sweep : dict, optional
        ``{scenario, key, amplitudes, bound_deg}``: after the night, fly an amplitude sweep of the
        named scenario (see :func:`cosim.runs.sweep.run_sweep`) into ``out_dir/validity_sweep`` and
        show its validity envelope in the index. Not recorded in the history (it is not a scenario
        verdict).
    force : bool
        Write into an ``out_dir`` that is not a night folder of the harness, keeping every file in
        it (see :func:`check_night_outputs`).
    explain_horizon_s : float, optional
        Also fly each run's assumption ladder (``cosim explain``, with this re-initialization
        horizon H in s), put into its run folder, and show each scenario's dominant effect in the
        index. None: no ladder.
    junit : path, optional
        Also write the night's JUnit XML here (``--junit``); it is always written as
        ``out_dir/junit.xml``, beside ``summary.md`` (see :mod:`cosim.nightly.ci_outputs`).
    """
    scenarios = discover(scenario_dir)
    sweep_path = None if sweep is None else _sweep_scenario(scenarios, sweep, scenario_dir)
    baseline = _baseline(baseline_name, baseline_root, require_baseline)
    check_history(
        history_path
    )  # a damaged history is bad input: refused before anything is written
    accepted = (
        None
        if baseline is None
        else [
            {
                "name": baseline_name,
                "accepted_at": baseline.get("accepted_at"),
                "reason": baseline.get("reason"),
            }
        ]
    )
    out_dir = Path(out_dir)
    run_dirs = check_night_outputs(
        out_dir, history_path, scenarios, sweep=sweep, force=force, junit=junit
    )
    if explain_horizon_s is not None:
        from cosim.explain.explanation import check_horizon

        for _, scenario in scenarios:
            check_horizon(explain_horizon_s, scenario, "--horizon")
    from cosim.infra.executors import make_executor

    executor = make_executor(workers, scheduler)  # a bad scheduler address: nothing written yet
    night = Night(
        scenarios=scenarios,
        scenario_dir=scenario_dir,
        out_dir=out_dir,
        run_dirs=run_dirs,
        history_path=history_path,
        baseline=baseline,
        baseline_name=baseline_name,
        accepted=accepted,
        sweep=sweep,
        sweep_path=sweep_path,
        force=force,
        explain_horizon_s=explain_horizon_s,
        workers=workers,
        scheduler=scheduler,
        junit=junit,
    )
    try:
        return _fly_night(night, executor, log)
    finally:
        executor.close()


@dataclass(frozen=True)
class Night:
    """A night as :func:`run_night` checked it before its first write: the scenarios
    (``[(path, Scenario)]``) and where each run folder goes, the baseline (None: thresholds only)
    and how the index names it (``accepted``), the history file, the sweep (and the scenario file it
    sweeps), the output rules (``force``, ``junit``), the ladder's horizon (s) and where the flights
    run (``workers``, ``scheduler``). The parameters are those of :func:`run_night`."""

    scenarios: list
    scenario_dir: Path
    out_dir: Path
    run_dirs: dict
    history_path: Path
    baseline: dict | None
    baseline_name: str
    accepted: list | None
    sweep: dict | None
    sweep_path: Path | None
    force: bool
    explain_horizon_s: float | None
    workers: int | None
    scheduler: str | None
    junit: Path | None


def _fly_night(night, executor, log):
    """The night from its first write: the history opened, the scenarios flown on ``executor`` and
    judged, the outputs written, the sweep flown (see :func:`run_night`)."""
    out_dir, accepted, junit = night.out_dir, night.accepted, night.junit
    (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    tasks = [
        {
            "path": str(path),
            "run_dir": str(night.run_dirs[scenario.name]),
            "force": night.force,
            "explain_horizon_s": night.explain_horizon_s,
        }
        for path, scenario in night.scenarios
    ]
    with History(night.history_path) as history:
        try:
            night_id = history.begin_night(
                git_revision(),
                package_versions(),
                baseline=night.baseline_name if night.baseline else None,
                scenario_dir=Path(night.scenario_dir).resolve(),
                out_dir=out_dir.resolve(),
            )
            store = _NightHistory(history, night_id, log)
        except HistoryError as exc:  # failed since the check, before anything was flown
            raise InputError(
                night.history_path, "", f"the history cannot be written: {exc}"
            ) from None
        entries = _fly_and_judge(
            night.scenarios, tasks, night.baseline, out_dir, store, executor, log, accepted, junit
        )
        store.finish("complete")
        previous = store.call("previous_complete_night", night_id)
        changes = changes_since(
            previous,
            store.call("results", previous["id"], default=[]) if previous else [],
            store.night(),
            entries,
        )
        summary = _write_outputs(out_dir, store, entries, changes, accepted=accepted, junit=junit)
        sweep = night.sweep
        if sweep is None:
            return summary
        from cosim.runs.sweep import run_sweep

        # After the night's own outputs, so an interrupted sweep leaves the night's summary whole.
        print(f"validity sweep of {sweep['scenario']} over {sweep['key']}", file=log, flush=True)
        sweep_result = run_sweep(
            night.sweep_path,
            sweep["key"],
            sweep["amplitudes"],
            out_dir / "validity_sweep",
            bound_deg=sweep["bound_deg"],
            workers=night.workers,
            scheduler=night.scheduler,
        )
        return _write_outputs(
            out_dir, store, entries, changes, sweep_result, accepted=accepted, junit=junit
        )
