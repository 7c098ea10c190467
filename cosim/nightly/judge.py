"""Verdicts for one scenario of a night: its own thresholds, the baseline's metrics, its golden
series.

Pure functions of numbers and tables; nothing here reads files or runs anything.

Verdicts (``Verdict.status``):

- ``pass``       flew, met every threshold, no regression against the baseline;
- ``improved``   as pass, and at least one metric better than the baseline beyond its tolerance;
- ``regressed``  met its thresholds but a metric or a golden series is worse than the baseline;
- ``fail``       the run did not finish (diverged, failed, crashed), the run's own verdict failed (a
                 threshold of the scenario or a default limit: oscillation, growth, command beyond
                 travel, unhealthy fault-free twin), or the time grid differs from the golden one (a
                 changed grid cannot be compared);
- ``xfail``      marked ``expect = "fail"`` (a known limit) and failed: passes the night;
- ``fixed?``     marked ``expect = "fail"`` but passed: reported, does not fail the night.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from cosim.infra.outcomes import RunStatus
from cosim.infra.units import RAD_PER_DEG
from cosim.nightly.history import numeric_metrics

#: Verdicts that let the night pass (exit status 0).
PASSING = ("pass", "improved", "xfail", "fixed?")

#: Default per-metric tolerance against the baseline: a metric is regressed when it is worse than
# the : baseline by more than max(abs, rel * |baseline|). Runs are deterministic fixed-step
# simulations, so an : unchanged build reproduces every metric to rounding (~1e-12 relative); 5 % is
# far above that yet well : below the margins the scenario thresholds leave (order 0.1-0.5 deg on
# FPA). ``abs`` keeps metrics whose : baseline is zero (a saturation fraction of an idle surface)
# from flagging at rounding level.
DEFAULT_TOLERANCE = {"rel": 0.05, "abs": 1e-3, "better": "lower"}

#: Metrics whose sign or size is not "lower is better": any change beyond tolerance is a regression.
#: (Altitude change and end-of-run sag are signed; the flown duration and status time move only when
# the : run's end moves, which the run status already judges, but a change is still news.)
EITHER_WAY = ("altitude_change_m", "fpa_end_sag_deg", "duration_flown_s", "status_time_s")

#: Metrics that are not performance figures and are never compared against the baseline.
NOT_COMPARED = ("wall", "elapsed", "runtime", "run_time", "cpu", "seed")

#: Golden series kept in a baseline, with their tolerance-tube half-widths (column units). The tubes
#: admit rounding and library-version noise on a deterministic run (well under 1e-3 deg) and stay an
# order : of magnitude below the 0.5 deg FPA thresholds, so a real change in the flight shows.
DEFAULT_TUBES = {
    "plant.fpa_rad": 0.02 * RAD_PER_DEG,
    "plant.q_rad_s": 0.05 * RAD_PER_DEG,
    "plant.vtas_mps": 0.05,
    "plant.altitude_m": 0.5,
    "plant.elevator_rad": 0.05 * RAD_PER_DEG,
    "plant.stabilizer_rad": 0.05 * RAD_PER_DEG,
}


@dataclass
class Verdict:
    """A scenario's verdict for one night: ``status`` plus the evidence behind it."""

    name: str
    status: str
    reasons: list = field(default_factory=list)  # why it failed or regressed
    notes: list = field(default_factory=list)  # information that does not change the verdict
    thresholds: list = field(default_factory=list)  # [{metric, limit, value, passed}]
    metric_changes: list = field(
        default_factory=list
    )  # [{metric, baseline, value, tolerance, change}]
    golden: dict = field(default_factory=dict)  # {grid_ok, reason, columns: [...]}
    known_failures: list = field(default_factory=list)  # an expected failure's own reasons

    @property
    def passed(self):
        return self.status in PASSING

    def to_dict(self):
        return {
            "name": self.name,
            "status": self.status,
            "reasons": list(self.reasons),
            "notes": list(self.notes),
            "thresholds": list(self.thresholds),
            "metric_changes": list(self.metric_changes),
            "golden": dict(self.golden),
            "known_failures": list(self.known_failures),
        }


def _finite(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_thresholds(flat_metrics, thresholds):
    """Each threshold (metric -> upper limit) against the run's metrics, judged by
    :func:`cosim.analysis.metrics.judge_thresholds` (the one place thresholds are judged).

    A metric that is missing or not finite fails its threshold: a check that cannot be evaluated is
    not a pass.
    """
    from cosim.analysis.metrics import judge_thresholds

    judged = judge_thresholds(
        {k: v if _finite(v) else None for k, v in flat_metrics.items()}, thresholds or {}
    )
    return [
        {
            "metric": name,
            "limit": j["limit"],
            "value": flat_metrics.get(name),
            "passed": j["pass"],
            "source": j["source"],
        }
        for name, j in sorted(judged.items())
    ]


def _judged_by_run(metrics):
    """The run's own verdict when its metrics carry one (``metrics.json`` of cosim.analysis.metrics:
    every
    threshold judged, the scenario's and the defaults, ``failure_reasons``), else None."""
    judged = metrics.get("thresholds")
    if "passed" not in metrics or not isinstance(judged, dict) or "failure_reasons" not in metrics:
        return None
    checks = [
        {
            "metric": name,
            "limit": j.get("limit"),
            "value": j.get("value"),
            "passed": bool(j.get("pass")),
            "source": j.get("source", "scenario"),
        }
        for name, j in sorted(judged.items())
    ]
    return checks, list(metrics.get("failure_reasons") or []), bool(metrics["passed"])


def _tolerance_for(metric, tolerances):
    tol = dict(DEFAULT_TOLERANCE)
    if metric in EITHER_WAY or metric.endswith(
        "_osc_freq_hz"
    ):  # a frequency is neither better nor worse
        tol["better"] = "either"
    tol.update((tolerances or {}).get("default", {}))
    tol.update((tolerances or {}).get(metric, {}))
    return tol


def compare_metrics(flat_metrics, baseline_metrics, tolerances=None):
    """Each metric of the baseline against tonight's value.

    Returns ``[{metric, baseline, value, tolerance, change}]`` with change one of ``same``,
    ``improved``, ``regressed`` (a metric that vanished or turned non-finite is ``regressed``).
    ``better`` in a tolerance is ``lower`` (default), ``higher`` or ``either`` (any change beyond
    tolerance regresses).
    """
    changes = []
    for metric, base in sorted(baseline_metrics.items()):
        if any(word in metric for word in NOT_COMPARED) or not _finite(base):
            continue
        tol = _tolerance_for(metric, tolerances)
        allowed = max(float(tol["abs"]), float(tol["rel"]) * abs(base))
        value = flat_metrics.get(metric)
        if not _finite(value):
            change = "regressed"
        else:
            delta = value - base
            worse = {"lower": delta, "higher": -delta, "either": abs(delta)}[tol["better"]]
            better = {"lower": -delta, "higher": delta, "either": -math.inf}[tol["better"]]
            change = "regressed" if worse > allowed else "improved" if better > allowed else "same"
        changes.append(
            {
                "metric": metric,
                "baseline": base,
                "value": value,
                "tolerance": allowed,
                "change": change,
            }
        )
    return changes


def compare_golden(table, golden, tubes=None):
    """Tonight's table against the golden series, column by column, on the exact same time grid.

    Parameters
    ----------
    table, golden : pandas.DataFrame
        Both with ``time_s`` and the golden's columns. Time is ``k / rate_hz`` from an integer
        counter, so an unchanged grid is bitwise identical; any difference (length, rate, start) is
        a changed grid.
    tubes : dict, optional
        Column -> tube half-width in the column's units (default: :data:`DEFAULT_TUBES`).

    Returns
    -------
    dict
        ``{grid_ok, reason, columns: [{column, tube, max_dev, first_exit_time_s, passed}]}``.
    """
    explicit = tubes is not None
    tubes = dict(DEFAULT_TUBES if tubes is None else tubes)
    t_gold = golden["time_s"].to_numpy(dtype=float)
    if "time_s" not in table:
        return {
            "grid_ok": False,
            "reason": "time grid changed: tonight's table has no time_s column",
            "columns": [],
        }
    t_now = table["time_s"].to_numpy(dtype=float)
    if t_now.shape != t_gold.shape or not np.array_equal(t_now, t_gold):
        return {
            "grid_ok": False,
            "reason": "time grid changed: " + _describe_grid_change(t_gold, t_now),
            "columns": [],
        }
    columns = []
    # A tube named for a column the golden series lacks is a failure: the column was meant to be
    # compared (cosim.nightly.baseline refuses such a baseline before flying; this is the guard).
    for column in [c for c in tubes if explicit and c not in golden.columns]:
        columns.append(
            {
                "column": column,
                "tube": tubes[column],
                "max_dev": None,
                "first_exit_time_s": None,
                "passed": False,
                "reason": f"{column} has a tube but is missing from the golden series",
            }
        )
    for column in [c for c in golden.columns if c != "time_s"]:
        tube = float(tubes.get(column, 0.0))
        if column not in table:
            columns.append(
                {
                    "column": column,
                    "tube": tube,
                    "max_dev": None,
                    "first_exit_time_s": None,
                    "passed": False,
                    "reason": f"{column} is no longer recorded",
                }
            )
            continue
        dev = np.abs(table[column].to_numpy(dtype=float) - golden[column].to_numpy(dtype=float))
        outside = ~(dev <= tube)  # NaN counts as outside
        first = int(np.argmax(outside)) if outside.any() else None
        finite_dev = dev[np.isfinite(dev)]
        entry = {
            "column": column,
            "tube": tube,
            "max_dev": float(finite_dev.max()) if finite_dev.size else None,
            "first_exit_time_s": None if first is None else float(t_now[first]),
            "passed": first is None,
        }
        if first is not None:
            entry["reason"] = (
                f"{column} left the golden tube (±{tube:.3g}) at t = {t_now[first]:.3f} s; "
                f"largest deviation {entry['max_dev']:.3g}"
            )
        columns.append(entry)
    return {"grid_ok": True, "reason": None, "columns": columns}


def _describe_grid_change(t_gold, t_now):
    def describe(t):
        if t.size < 2:
            return f"{t.size} samples"
        return (
            f"{t.size} samples, t0 = {t[0]:.6g} s, dt = {np.median(np.diff(t)):.6g} s, end "
            f"{t[-1]:.6g} s"
        )

    return f"golden has {describe(t_gold)}; tonight has {describe(t_now)}"


def judge(
    name,
    run_status,
    run_reason,
    metrics,
    thresholds,
    expect="pass",
    scenario_hash=None,
    baseline=None,
    table=None,
    golden=None,
):
    """The verdict for one scenario.

    Parameters
    ----------
    name : str
    run_status, run_reason : str
        The run's own status, a :class:`cosim.infra.outcomes.RunStatus` or its word (``ok``,
        ``diverged``, ``failed``, or ``error`` when the worker crashed).
    metrics : dict
        The run's metrics (``metrics.json``); nested blocks are compared by dotted name. When they
        carry the run's own verdict (``passed``, judged ``thresholds``, ``failure_reasons``: every
        run written by cosim.analysis.metrics), that verdict is the night's, default limits
        included.
    thresholds : dict
        The scenario's ``[thresholds]``: metric -> upper limit; judged here only for metrics without
        the run's verdict (a crashed run, hand-made metrics).
    expect : {"pass", "fail"}
    scenario_hash : str
    baseline : dict, optional
        This scenario's baseline entry: ``{scenario_hash, metrics, tolerances, tubes}``; None when
        there is no baseline for it.
    table, golden : pandas.DataFrame, optional
        Tonight's time series and the baseline's golden series (both needed for the tube check).
    """
    flat = numeric_metrics(metrics)
    verdict = Verdict(name=name, status="pass")
    own = _own_reasons(verdict, run_status, run_reason, metrics, flat, thresholds)
    if expect == "fail":
        if own:
            verdict.status = "xfail"
            verdict.known_failures = list(own)
            verdict.notes.append("failed as expected (known limit): " + "; ".join(own))
        else:
            verdict.status = "fixed?"
            verdict.notes.append(
                'marked expect = "fail" but flew and met every threshold: fixed? '
                'If so, change the scenario\'s expect to "pass"'
            )
        return verdict
    if own:
        verdict.status = "fail"
        verdict.reasons += own
        return verdict
    if baseline is None:
        verdict.notes.append("no baseline for this scenario: judged on its thresholds only")
        return verdict
    if scenario_hash is not None and baseline.get("scenario_hash") not in (None, scenario_hash):
        verdict.notes.append(
            "scenario changed since the baseline was accepted (hash differs): baseline not "
            "applicable, judged on its thresholds only; accept a new baseline"
        )
        return verdict
    return _against_baseline(verdict, flat, baseline, table, golden)


def _own_reasons(verdict, run_status, run_reason, metrics, flat, thresholds):
    """Why the run fails on its own (its status, its verdict or the scenario's thresholds), before
    any baseline; sets ``verdict.thresholds``."""
    own = []
    if run_status != RunStatus.OK:
        own.append(f"run {run_status}: {run_reason}" if run_reason else f"run {run_status}")
    by_run = _judged_by_run(metrics or {})
    if by_run is not None:
        # The run judged itself (its scenario's thresholds, the default limits, the fault-free
        # twin): the night takes that verdict rather than judging the scenario's thresholds a second
        # time.
        verdict.thresholds, reasons, passed = by_run
        own += [
            r
            for r in reasons
            if not (run_status != RunStatus.OK and r.startswith(f"run {run_status}"))
        ]
        if not passed and not own:
            own.append("the run's verdict is failed")
    else:
        verdict.thresholds = check_thresholds(flat, thresholds)
        own += [
            f"threshold {c['metric']} = {_fmt(c['value'])} exceeds its limit {c['limit']:g}"
            for c in verdict.thresholds
            if not c["passed"]
        ]
    return own


def _against_baseline(verdict, flat, baseline, table, golden):
    """The verdict of a run that passed on its own: its metrics and golden series against the
    baseline's (regressed, improved or pass)."""
    verdict.metric_changes = compare_metrics(
        flat, baseline.get("metrics", {}), baseline.get("tolerances")
    )
    regressions = [
        f"metric {c['metric']} regressed: {_fmt(c['value'])} vs baseline {_fmt(c['baseline'])} "
        f"(tolerance {c['tolerance']:.3g})"
        for c in verdict.metric_changes
        if c["change"] == "regressed"
    ]
    if golden is not None:
        if table is None:
            verdict.golden = {
                "grid_ok": False,
                "reason": "no time series to compare with the golden series",
                "columns": [],
            }
        else:
            verdict.golden = compare_golden(table, golden, baseline.get("tubes"))
        if not verdict.golden["grid_ok"]:
            verdict.status = "fail"
            verdict.reasons.append(verdict.golden["reason"])
            verdict.reasons += regressions
            return verdict
        regressions += [c["reason"] for c in verdict.golden["columns"] if not c["passed"]]
    if regressions:
        verdict.status = "regressed"
        verdict.reasons += regressions
        improved = [c["metric"] for c in verdict.metric_changes if c["change"] == "improved"]
        if improved:
            verdict.notes.append(
                f"metrics improved ({', '.join(improved)}): if the changed flight is "
                "intended, accept a new baseline"
            )
    elif any(c["change"] == "improved" for c in verdict.metric_changes):
        verdict.status = "improved"
        verdict.notes += [
            f"metric {c['metric']} improved: {_fmt(c['value'])} vs baseline {_fmt(c['baseline'])}"
            for c in verdict.metric_changes
            if c["change"] == "improved"
        ]
    return verdict


def _fmt(value):
    return f"{value:.4g}" if _finite(value) else repr(value)
