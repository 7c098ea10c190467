"""``cosim explain``: fly a finished run's assumption ladder and attribute its linear-vs-nonlinear
gap.

For a run folder: rebuild what it flew (the scenario from its manifest, the design from its
``design.json``), fly the ladder's rungs (:mod:`cosim.explain.ladder`) in parallel, locally or on
Dask, compare each rung with the one below it (:mod:`cosim.explain.gaps`), restart the linear model
every H seconds (:mod:`cosim.explain.reinit`), and write ``explain.json``, ``explain.parquet`` and
the report's "Explaining the gap" section into the run folder.

The closed-loop ladder's last rung and the lock-step ladder's last rung are the run's own recorded
flight, and the lock-step ladder's first rung its recorded ``linear.*`` prediction: JSBSim is
deterministic, and the airframe's files are checked to be those the run flew.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from cosim.explain.gaps import SHARE_BASIS, gaps, with_shares
from cosim.explain.ladder import (
    ACTUATOR_EFFECTS,
    DESIGN_MODEL,
    EFFECTS,
    SIGNALS,
    closed_loop_tasks,
    fly_rung,
    lock_step_tasks,
)
from cosim.explain.reinit import REINIT_SIGNALS, reinitialized_prediction
from cosim.infra.errors import InputError

#: H of the re-initialized prediction (s) unless the user gives one: a few short-period time
#: constants, well under the phugoid's period (~50 s at the design point).
DEFAULT_HORIZON_S = 5.0
EXPLAIN_FILES = ("explain.json", "explain.parquet")
_COMMANDS = ("ctrl.elevator_rad", "ctrl.stabilizer_rad", "ctrl.epr")


class RunFolder:
    """A finished run folder, checked for what ``explain`` needs.

    Raises
    ------
    InputError
        Not a run folder of the harness, unreadable files, a run of an airframe without the ladder's
        switches or whose files changed since, a missing design, a scenario that no longer rebuilds,
        a file or controller file that is not the one the manifest records.
    """

    def __init__(self, run_dir):
        from cosim.infra.outputs import MARKER_KEY

        self.path = Path(run_dir)
        where = str(self.path)
        if not self.path.is_dir():
            raise InputError(
                where, "", "is not a folder (explain takes a run folder, reports/runs/<name>)"
            )
        self.manifest = self._json("manifest.json", "is not a run folder of the harness")
        marker = self.manifest.get(MARKER_KEY)
        if not isinstance(marker, dict) or marker.get("kind") != "run":
            raise InputError(
                where, "manifest.json", "is not a run folder's manifest (no run marker)"
            )
        self.marker = marker
        self.scenario = self._scenario()
        self._check_airframe()
        design_json = self._json(
            "design.json", "the run's design is missing: explain flies the design the run flew"
        )
        from cosim.design.artifact import arrays_from_dict

        try:
            self.design = arrays_from_dict(design_json)
            for key in ("A_p", "B_p", "A_delta"):
                if np.asarray(self.design[key]).ndim != 2:
                    raise ValueError(key)
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(self.path / "design.json", str(exc), "not a design artifact") from None
        self._check_design(design_json)
        self.design_json = design_json
        self.metrics = self._json(
            "metrics.json", "the run's metrics are missing: not a finished run"
        )
        self.table = self._table()
        from cosim.runs.recorded_files import check_recorded_files

        # every file explain reads is the run's (issue 24): its folder's files, the controller's
        check_recorded_files(self.path, self.manifest, self.scenario.controller)
        self.trim = self.manifest.get("trim")
        if not isinstance(self.trim, dict):
            raise InputError(self.path / "manifest.json", "trim", "missing: the run's trim point")

    def _check_design(self, design_json):
        """The design explain flies is the one the run flew (its hash in the manifest), and every
        matrix in it is finite (a NaN would fly every rung to a meaningless gap)."""
        from cosim.infra.provenance import hash_object

        path = self.path / "design.json"
        recorded = (self.manifest.get("design") or {}).get("hash")
        if hash_object(design_json) != recorded:
            raise InputError(
                path,
                "",
                "is not the design the run flew (its hash differs from the manifest's "
                "design.hash): explain would fly another design",
            )
        matrices = [(k, v) for k, v in self.design.items()]
        matrices += [
            (f"{k}.{k2}", v2)
            for k, v in self.design.items()
            if isinstance(v, dict)
            for k2, v2 in v.items()
        ]
        for key, value in matrices:
            if isinstance(value, np.ndarray) and value.dtype.kind == "f":
                if not np.isfinite(value).all():
                    raise InputError(path, key, "holds non-finite values (NaN or inf)")

    def _json(self, name, missing):
        path = self.path / name
        if not path.is_file():
            raise InputError(path, "", missing)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise InputError(path, "", f"cannot be read as JSON ({type(exc).__name__})") from None
        if not isinstance(data, dict):
            raise InputError(path, "", "is not a JSON object")
        return data

    def _scenario(self):
        from cosim.config.scenario import scenario_from_dict

        source = self.path / "manifest.json"
        try:
            scenario = scenario_from_dict(self.manifest["scenario"], source=str(source))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(
                source, "scenario", f"cannot be rebuilt ({type(exc).__name__}: {exc})"
            ) from None
        if scenario.hash != self.manifest.get("scenario_hash"):
            raise InputError(
                source,
                "scenario_hash",
                "does not match the scenario recorded beside it: the "
                "manifest was edited or written by another version",
            )
        return scenario

    def _check_airframe(self):
        from cosim.plants.jsbsim_plant import _file_hashes, aircraft_folder

        source = self.path / "manifest.json"
        info = self.manifest.get("airframe_info") or {}
        name = self.scenario.airframe
        folder = aircraft_folder(name)
        check_ladder_airframe(name, source, "scenario.airframe")
        recorded, now = info.get("files") or {}, _file_hashes(folder)
        if recorded != now:
            changed = sorted(k for k in set(recorded) | set(now) if recorded.get(k) != now.get(k))
            raise InputError(
                source,
                "airframe_info.files",
                f"the run flew other airframe files than aircraft/{name} holds now "
                f"({', '.join(changed) or 'none recorded'}): its ladder would not end at its "
                "flight",
            )

    def _table(self):
        import pandas as pd

        path = self.path / "timeseries.parquet"
        if not path.is_file():
            raise InputError(path, "", "missing: the run's time series")
        try:
            table = pd.read_parquet(path)
        except Exception as exc:  # pyarrow raises its own types for a damaged file
            raise InputError(path, "", f"cannot be read ({type(exc).__name__})") from None
        needed = {
            "time_s",
            *_COMMANDS,
            *(f"plant.{s}" for s in SIGNALS),
            *(f"linear.{s}" for s in REINIT_SIGNALS),
        }
        missing = sorted(needed - set(table.columns))
        if missing:
            raise InputError(path, missing[0], "missing column: not a run's time series")
        return table


def check_ladder_airframe(name, source, key):
    """Refuse an airframe without the assumption ladder's switches (InputError naming ``source``,
    ``key``)."""
    from cosim.plants.jsbsim_plant import aircraft_folder

    aero = aircraft_folder(name) / "aerodynamics.xml"
    if not aero.is_file() or "cosim/ladder/" not in aero.read_text(encoding="utf-8"):
        raise InputError(
            source,
            key,
            f"airframe {name!r} has no assumption-ladder switches "
            '(aircraft/b747_ftc/README.md, "Assumption ladder"); explain needs them',
        )


def explain_run(run_dir, workers=1, scheduler=None, horizon_s=DEFAULT_HORIZON_S, write_report=True):
    """Fly the ladder for the run in ``run_dir`` and write its explanation there.

    Parameters
    ----------
    run_dir : path
        A finished run folder (``cosim run``'s output).
    workers : int or None
        Local worker processes; 1 (the default) flies every rung in this process, None one per core.
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:port``) to fly the rungs on instead.
    horizon_s : float
        H (s) of the re-initialized prediction: positive, a whole number of controller periods, at
        most the run's duration.
    write_report : bool
        Rewrite the run's ``report.html`` with the "Explaining the gap" section.

    Returns
    -------
    dict
        What ``explain.json`` holds.

    Raises
    ------
    InputError
        A bad run folder (:class:`RunFolder`) or horizon; nothing is written.
    """
    run = RunFolder(run_dir)
    scenario = run.scenario
    check_horizon(horizon_s, scenario, "--horizon")
    _check_writable(run)
    start = time.perf_counter()
    table = run.table
    commands = table[list(_COMMANDS)].to_numpy()
    tasks = closed_loop_tasks(scenario, run.design, run.trim) + lock_step_tasks(
        scenario, run.design, run.trim, commands
    )
    results, executor_info = _fly(tasks, workers, scheduler)

    # The scenario's whole length, so rungs that fly on past a lost airframe are compared with each
    # other over it; the run's own rows are NaN after its stop.
    n = scenario.n_control_steps + 1
    airframe = {s: _fit(table[f"plant.{s}"].to_numpy(), n) for s in SIGNALS}
    lock_linear = {
        s: _fit(table[f"linear.{s}"].to_numpy(), n) if s in REINIT_SIGNALS else airframe[s]
        for s in SIGNALS
    }
    series = {"time_s": np.arange(n) / scenario.timing.controller_rate_hz}
    for label, result in results.items():
        # A lock-step rung replays the run's commands, which end where the run stopped: past that it
        # would fly a held command, so it is kept only over the run's own rows.
        kept = len(table) if label.startswith("lock_step") else n
        for s in SIGNALS:
            series[f"{label}.{s}"] = _fit(_fit(result.signals[s], kept), n)
    for s in SIGNALS:
        series[f"closed_loop.fault_model.{s}"] = airframe[s]
        series[f"lock_step.{DESIGN_MODEL}.{s}"] = lock_linear[s]
        series[f"lock_step.fault_model.{s}"] = airframe[s]

    from cosim.plants.actuators import TrimPoint

    reinit, segments = reinitialized_prediction(
        scenario, table, run.design, TrimPoint(**run.trim), horizon_s
    )
    reinit = {s: _fit(reinit[s], n) for s in REINIT_SIGNALS}
    for s in REINIT_SIGNALS:
        series[f"reinitialized.{s}"] = reinit[s]

    explain = {
        "schema": 1,
        "scenario": scenario.name,
        "scenario_hash": scenario.hash,
        "share_basis": SHARE_BASIS,
        "closed_loop": _view(series, results, "closed_loop", EFFECTS, run),
        "lock_step": _view(series, results, "lock_step", EFFECTS[2:], run),
        "reinitialized": {
            "horizon_s": float(horizon_s),
            "segments": segments,
            "positions": (
                "the airframe's, per frame"
                if scenario.timing.plant_steps_per_control == 1
                else "the airframe's per controller tick, held over the tick's frames"
            ),
            **gaps(airframe, reinit, REINIT_SIGNALS),
            "open_loop": gaps(airframe, lock_linear, REINIT_SIGNALS),
        },
        "timing": {
            "wall_s": time.perf_counter() - start,
            "flights": len(tasks),
            "flight_wall_s": sum(r.wall_s for r in results.values()),
            "executor": executor_info,
        },
        "provenance": _provenance(run),
    }
    explain["lock_step"]["not_applicable"] = list(ACTUATOR_EFFECTS)
    _write(run, explain, series, write_report)
    return explain


def check_horizon(horizon_s, scenario, where):
    """Refuse an H that is not a positive whole number of controller periods within the run."""
    rate = scenario.timing.controller_rate_hz
    ticks = (
        horizon_s * rate
        if isinstance(horizon_s, (int, float)) and math.isfinite(horizon_s)
        else math.nan
    )
    if not (ticks >= 1 and abs(ticks - round(ticks)) < 1e-6 and horizon_s <= scenario.duration_s):
        raise InputError(
            where,
            str(horizon_s),
            f"must be a whole number of controller periods "
            f"(1/{rate} s), at least one, and at most the run's {scenario.duration_s:g} s",
        )


def _check_writable(run):
    """The run folder may take explain's files: it is writable (by its mode bits too, which root
    ignores), and each file is absent or one the run's manifest lists."""
    from cosim.infra.outputs import read_only

    for path in (run.path, run.path / "manifest.json"):
        if read_only(path):
            raise InputError(
                path,
                "",
                "is read-only: explain writes its files into the run folder; nothing written",
            )
    listed = set(run.marker.get("files", ()))
    for name in (*EXPLAIN_FILES, "report.html"):
        path = run.path / name
        if path.exists() and name not in listed:
            raise InputError(
                path,
                "",
                "exists and is not the harness's (not listed in manifest.json); nothing written",
            )


def _fly(tasks, workers, scheduler):
    """Fly every task; returns ({label: RungResult}, executor description)."""
    if scheduler is None and workers == 1:
        return {t.label: fly_rung(t) for t in tasks}, {"kind": "in-process", "workers": 1}
    from cosim.infra.executors import make_executor
    from cosim.runs.flight_worker import setup_flight_worker

    executor = make_executor(workers, scheduler, initializer=setup_flight_worker)
    try:
        info = executor.describe()
        results = {}
        for outcome in executor.map(fly_rung, tasks):
            if not outcome.ok:  # e.g. a user's controller ended the worker's process
                from cosim.infra.errors import CommandFailure

                raise CommandFailure(
                    f"explain: rung {outcome.task.label} could not be flown: {outcome.error}; "
                    "nothing written"
                )
            results[outcome.task.label] = outcome.value
    finally:
        executor.close()
    return {t.label: results[t.label] for t in tasks}, info


def _fit(values, n):
    out = np.full(n, np.nan)
    m = min(n, len(values))
    out[:m] = values[:m]
    return out


def _signals(series, prefix):
    return {s: series[f"{prefix}.{s}"] for s in SIGNALS}


def _view(series, results, view, effects, run):
    """One view's rungs, its effects' gaps and shares, the total, and the one-at-a-time view."""
    rungs = [DESIGN_MODEL, *effects]
    rung_info = []
    for rung in rungs:
        result = results.get(f"{view}.{rung}")
        if result is None:  # a recorded flight of the run
            flights = run.manifest.get("flights", {})
            status = (
                flights.get("airframe", {})
                if rung == "fault_model"
                else {"status": "ok", "reason": ""}
            )
            rung_info.append(
                {
                    "name": rung,
                    "plant": "recorded" if rung == "fault_model" else "recorded linear.*",
                    "status": status.get("status", "ok"),
                    "reason": status.get("reason", ""),
                    "stop_time_s": float(run.table["time_s"].iloc[-1]),
                }
            )
        else:
            rung_info.append(
                {
                    "name": rung,
                    "plant": "linear" if rung in (DESIGN_MODEL, *ACTUATOR_EFFECTS) else "jsbsim",
                    "status": result.status,
                    "reason": result.reason,
                    "stop_time_s": result.stop_time_s,
                    "trim_error": result.trim_error,
                }
            )

    def compare(name, a, b):
        both = np.isfinite(series[f"{a}.fpa_rad"]) & np.isfinite(series[f"{b}.fpa_rad"])
        until = float(series["time_s"][both].max()) if both.any() else None
        return {
            "name": name,
            **gaps(_signals(series, a), _signals(series, b)),
            "compared_until_s": until,
        }

    entries = [
        compare(effect, f"{view}.{effect}", f"{view}.{below}")
        for below, effect in zip(rungs[:-1], rungs[1:])
    ]
    entries, dominant = with_shares(entries)
    removable = [e for e in effects if e != "rigid_body"]
    alone = [compare(e, f"{view}.fault_model", f"{view}_without.{e}") for e in removable]
    alone, alone_dominant = with_shares(alone)
    out = {
        "rungs": rung_info,
        "effects": entries,
        "dominant": dominant,
        "total": compare("total", f"{view}.fault_model", f"{view}.{DESIGN_MODEL}"),
        "one_at_a_time": alone,
        "one_at_a_time_dominant": alone_dominant,
        "one_at_a_time_not_applicable": ["rigid_body"],
    }
    if view == "lock_step":
        out["drive_error_deg"] = max(
            (
                float(
                    np.nanmax(np.abs(series[f"{label}.{s}"] - series[f"lock_step.fault_model.{s}"]))
                )
                * 180
                / math.pi
                for label in results
                if label.startswith("lock_step")
                for s in ("elevator_rad", "stabilizer_rad")
                if np.isfinite(series[f"{label}.{s}"]).any()
            ),
            default=0.0,
        )
    return out


def _provenance(run):
    from cosim.infra.provenance import hash_object, stamp

    return {
        **stamp(),
        "run_scenario_hash": run.manifest.get("scenario_hash"),
        "run_git_revision": run.manifest.get("git_revision"),
        "design_hash": hash_object(run.design_json),
    }


def _write(run, explain, series, write_report):
    """Manifest first (listing the new files, so the folder stays the harness's whatever happens
    next), then each file atomically."""
    import pandas as pd

    from cosim.infra.outputs import atomic_path, write_json_atomic
    from cosim.runs.run_folder import add_run_files
    from cosim.runs.run_folder import write_report as write_run_report

    add_run_files(run.path, EXPLAIN_FILES, manifest=run.manifest)
    frame = pd.DataFrame(series)
    with atomic_path(run.path / "explain.parquet") as tmp:
        frame.to_parquet(tmp, index=False)
    write_json_atomic(run.path / "explain.json", explain)
    if write_report:
        write_run_report(run.path, explain=explain, explain_series=frame)
