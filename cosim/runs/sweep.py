"""The validity sweep: fly a scenario at each amplitude of one key and find the validity envelope.

Orchestration (it flies scenarios in worker processes and writes run folders), so it lives with the
runner; what it measures on each table is the pure :mod:`cosim.analysis.validity`.
"""

import math
from pathlib import Path

import pandas as pd

from cosim.analysis.validity import (
    DEFAULT_BOUND_DEG,
    departure,
    prediction_error_deg,
    validity_envelope,
)
from cosim.config.scenario import load_scenario
from cosim.infra.executors import map_tasks
from cosim.infra.outputs import write_json_atomic
from cosim.runs.runner import run_scenario

#: Default FPA-step amplitudes of the sweep, degrees.
DEFAULT_FPA_AMPLITUDES_DEG = (0.5, 1.0, 2.0, 3.0, 5.0, 7.5, 10.0)


def _sweep_point(task):
    """Fly one sweep point (in a worker process) and return its prediction errors."""
    scenario = load_scenario(task["path"], overrides={task["key"]: task["amplitude"]})
    result = run_scenario(scenario, task["run_dir"], progress=None, write_report=False)
    row = {
        "amplitude": task["amplitude"],
        "status": result.status,
        "reason": result.reason,
        "run_dir": str(result.run_dir),
    }
    table = pd.read_parquet(Path(result.run_dir) / "timeseries.parquet")
    row["max_error_deg"], row["rms_error_deg"] = prediction_error_deg(table)
    dep = departure(table)
    row["first_exit_time_s"] = None if dep["first"] is None else dep["first"]["first_exit_time_s"]
    row["first_exit_signal"] = None if dep["first"] is None else dep["first"]["signal"]
    return row


def run_sweep(
    scenario_path,
    key,
    amplitudes,
    out_dir,
    bound_deg=DEFAULT_BOUND_DEG,
    workers=None,
    scheduler=None,
):
    """Fly a scenario at each amplitude of one key and find the validity envelope.

    Parameters
    ----------
    scenario_path : path
        Base scenario (TOML).
    key : str
        Dotted scenario key swept through ``load_scenario`` overrides, e.g.
        ``reference.fpa[0].fpa_deg`` (an FPA step amplitude) or ``faults[0].effectiveness`` /
        ``faults[0].target_deg`` (fault magnitude).
    amplitudes : sequence of float
        Values of ``key``, in order of increasing severity (see
        :func:`cosim.analysis.validity.validity_envelope`).
    out_dir : path
        Run folders go to ``out_dir/point_<i>``; ``sweep.json`` summarises.
    bound_deg : float
        The stated bound on the maximum FPA prediction error, degrees.
    workers : int, optional
        Parallel workers (:func:`cosim.infra.executors.map_tasks`' default when None).
    scheduler : str, optional
        A Dask scheduler to fly the points on instead of the local workers.

    Returns
    -------
    dict
        ``{key, bound_deg, points: [...], envelope: {...}}``; a point whose run crashed carries
        ``status = "error"`` and a NaN error (counted as outside the bound).
    """
    load_scenario(
        scenario_path, overrides={key: amplitudes[0]}
    )  # bad key or value: refused up front
    out_dir = Path(out_dir)
    tasks = [
        {
            "path": str(scenario_path),
            "key": key,
            "amplitude": float(a),
            "run_dir": str(out_dir / f"point_{i}"),
        }
        for i, a in enumerate(amplitudes)
    ]
    points = [None] * len(tasks)
    for outcome in map_tasks(_sweep_point, tasks, workers=workers, scheduler=scheduler):
        task = outcome.task
        if outcome.ok:
            points[outcome.index] = outcome.value
        else:
            points[outcome.index] = {
                "amplitude": task["amplitude"],
                "status": "error",
                "reason": outcome.error,
                "max_error_deg": math.nan,
                "rms_error_deg": math.nan,
                "first_exit_time_s": None,
                "first_exit_signal": None,
                "run_dir": None,
            }
    envelope = validity_envelope(
        [p["amplitude"] for p in points], [p["max_error_deg"] for p in points], bound_deg
    )
    result = {
        "scenario": str(scenario_path),
        "key": key,
        "bound_deg": float(bound_deg),
        "points": points,
        "envelope": envelope,
    }
    write_json_atomic(out_dir / "sweep.json", result)
    return result
