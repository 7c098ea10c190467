"""A run's folder: where it goes, its manifest (the run's provenance), its files written
atomically, and its report rewritten with the "Explaining the gap" section spliced in.

The folder is built in a temporary folder and renamed when complete
(:func:`cosim.infra.outputs.output_folder`); it holds ``timeseries.parquet``, ``metrics.json``,
``design.json`` (the artifact flown), ``report.html`` and, written last, ``manifest.json``, whose
file list says what a later run may replace and whose ``recorded_files`` the SHA-256 of the files
and controller files a later ``explain`` reads (:mod:`cosim.runs.recorded_files`).
"""

import copy
import functools
import json
from dataclasses import asdict
from pathlib import Path

from cosim import PROJECT_ROOT
from cosim.infra.errors import ScenarioError
from cosim.infra.outputs import (
    MARKER_KEY,
    atomic_path,
    child_folder,
    output_folder,
    write_json_atomic,
)
from cosim.infra.provenance import hash_object, stamp
from cosim.runs.recorded_files import KEY as RECORDED_KEY
from cosim.runs.recorded_files import controller_file_records, run_file_records


def default_run_dir(scenario):
    """``reports/runs/<scenario name>`` under the project root.

    Raises ScenarioError when the name is not a plain folder name (``.``, ``..``, a path), which
    would put the run folder outside reports/runs or make it reports/runs itself.
    """
    root = PROJECT_ROOT / "reports" / "runs"
    path = child_folder(root, scenario.name)
    if path is None:
        raise ScenarioError(
            scenario.source,
            "scenario.name",
            f"{scenario.name!r} is not a plain folder name; the run folder "
            "reports/runs/<name> must be a folder inside reports/runs",
        )
    return path


def _limits_dict(lim):
    return {k: float(getattr(lim, k)) for k in ("min_rad", "max_rad", "rate_limit_rad_s", "lag_s")}


def _trim_dict(trim):
    return trim.to_dict() if hasattr(trim, "to_dict") else dict(vars(trim))


@functools.cache
def _stamp():
    """``provenance.stamp()`` once per process (two git subprocesses and the package lookups, ~40
    ms).

    A campaign or nightly worker runs many scenarios; the code it runs is what it imported when it
    started, so the revision and versions found at its first run are those of all its runs.
    """
    return stamp()


def build_manifest(scenario, flown):
    """The run's provenance (``flown``: a :class:`ScenarioFlight`): scenario as parsed and its hash,
    versions, revision, seeds, design."""
    return {
        "scenario": scenario.as_dict(),
        "scenario_hash": scenario.hash,
        **copy.deepcopy(_stamp()),
        "seeds": {
            "noise": scenario.noise.seed if scenario.noise.enabled else None,
            "turbulence": None if scenario.turbulence is None else scenario.turbulence.seed,
        },
        "design": {
            "source": flown.design_source,
            "file": "design.json",
            "hash": hash_object(flown.design),
            "gains": flown.design.get("gains"),
            "provenance": flown.design.get("provenance"),
        },
        "controller": flown.controller,
        "trim": _trim_dict(flown.trim),
        "trim_twin": _trim_dict(flown.trim_twin),
        "airframe_info": flown.airframe_info,
        "linear_info": flown.linear_info,
        "surface_limits": {s: _limits_dict(v) for s, v in flown.surface_limits.items()},
        "monitor": asdict(flown.monitor),
        "flights": {"airframe": flown.outcome.as_dict(), **flown.twin_outcomes()},
        # True when the fault-free twin was an earlier identical flight taken from a TwinCache
        "nominal_twin_reused": bool(flown.twin_reused),
        "timing": {
            "plant_rate_hz": scenario.timing.plant_rate_hz,
            "controller_rate_hz": scenario.timing.controller_rate_hz,
            "record_rate_hz": scenario.timing.controller_rate_hz,
        },
        # the run folder's own files are added by write_run_folder, once written
        RECORDED_KEY: {"controller": controller_file_records(scenario.controller)},
    }


def write_run_folder(run_dir, mode, flown, metrics, manifest, write_report=True):
    """Write a flown run's folder (``mode``: what :func:`cosim.infra.outputs.check_output_dir`
    said of ``run_dir``): the time series, metrics, design, report and, last, the manifest."""
    table = flown.data
    with output_folder(run_dir, "run", mode) as folder:
        # Each file atomically: with --force the folder is the user's, not a temporary one.
        with atomic_path(folder / "timeseries.parquet") as tmp:
            table.write_parquet(tmp)
        write_json_atomic(folder / "metrics.json", metrics)
        write_json_atomic(folder / "design.json", flown.design)
        files = ["timeseries.parquet", "metrics.json", "design.json", "manifest.json"]
        if write_report:
            from cosim.report.run_report import write_run_report

            write_run_report(folder / "report.html", table, metrics, manifest, design=flown.design)
            files.append("report.html")
        recorded = {**manifest.get(RECORDED_KEY, {}), "run": run_file_records(folder)}
        # Last, so a run folder with a manifest is complete; the list is what a later run may
        # replace.
        write_json_atomic(
            folder / "manifest.json",
            {
                **manifest,
                RECORDED_KEY: recorded,
                MARKER_KEY: {"kind": "run", "files": sorted(files)},
            },
        )


def add_run_files(run_dir, names, manifest=None):
    """List ``names`` among the run folder's files in its manifest (atomically), before they are
    written: the folder stays one the harness may replace whatever happens next.

    Returns the manifest as written.
    """
    run_dir = Path(run_dir)
    if manifest is None:
        manifest = json.loads((run_dir / "manifest.json").read_text(encoding="utf-8"))
    marker = manifest[MARKER_KEY]
    files = sorted(set(marker.get("files", ())) | set(names))
    manifest = {**manifest, MARKER_KEY: {**marker, "files": files}}
    write_json_atomic(run_dir / "manifest.json", manifest)
    return manifest


def write_report(run_dir, explain=None, explain_series=None):
    """(Re)write a finished run folder's ``report.html`` from its files, with the "Explaining the
    gap" section when ``explain`` (``explain.json``'s content) is given: into the present page's
    slot for it when there is one (the rest of the page is what the run wrote), else drawn anew."""
    import pandas as pd

    from cosim.infra.outputs import write_text_atomic
    from cosim.report.run_report import with_explain_section, write_run_report

    run_dir = Path(run_dir)
    manifest = add_run_files(run_dir, ["report.html"])
    report = run_dir / "report.html"
    if explain is not None and report.is_file():
        try:
            page = with_explain_section(report.read_text(encoding="utf-8"), explain, explain_series)
        except (OSError, UnicodeDecodeError):
            page = None
        if page is not None:
            write_text_atomic(report, page)
            return
    metrics, design = (
        json.loads((run_dir / name).read_text(encoding="utf-8"))
        for name in ("metrics.json", "design.json")
    )
    write_run_report(
        run_dir / "report.html",
        pd.read_parquet(run_dir / "timeseries.parquet"),
        metrics,
        manifest,
        design=design,
        explain=explain,
        explain_series=explain_series,
    )
