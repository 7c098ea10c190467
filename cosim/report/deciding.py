"""What decides a run's verdict, for pages read at a glance: its reasons in order (the deciding one
first, in a short form that fits one line), the figure that decides with its limit, and the two
headline tracking figures.

Pure functions of a run's metrics (``metrics.json``) and the night's reasons; nothing here reads
files. Used by the nightly index, the run report, the JUnit file and the markdown summary, so all
four name the same deciding reason and figure.
"""

import math
import re

from cosim.analysis.metrics import OSC_SIGNALS, SURFACES, _signal_words

#: The headline tracking figures shown beside the deciding one (metric, label, unit).
HEADLINE_FIGURES = (
    ("fpa_max_error_deg", "FPA max error", "deg"),
    ("fpa_max_dev_from_nominal_deg", "FPA max dev. from fault-free twin", "deg"),
)

#: Shown instead of a deviation from the fault-free twin when both flights were lost: the
#: deviation is then measured over a stub of flight before both ended, and reads as a perfect 0.
BOTH_LOST = "n/a: both flights lost"

_THRESHOLD = re.compile(r"^threshold (\S+) = (\S+) exceeds its limit (\S+) \((\w+)\)$")
_LOST = re.compile(r"^(run|fault-free twin) (\w+): (.*?)(?: at t = ([0-9.eE+-]+) s)?$")


def finite(value):
    """True for an int or float that is finite (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def fmt(value, digits=4):
    """A number in ``digits`` significant figures; "n/a" for a missing or non-finite one."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.{digits}g}" if finite(value) else "n/a"


def run_lost(metrics, run_status=None):
    """True when the airframe flight did not fly to the end (diverged, failed, crashed)."""
    status = run_status or (metrics or {}).get("status", "ok")
    return status != "ok"


def twin_lost(metrics):
    """True when the fault-free twin did not fly to the end."""
    twin = ((metrics or {}).get("twins") or {}).get("nominal")
    return isinstance(twin, dict) and twin.get("status", "ok") != "ok"


def both_lost(metrics, run_status=None):
    """The run and its fault-free twin were both lost: their deviation from each other means
    nothing."""
    return run_lost(metrics, run_status) and twin_lost(metrics)


def night_reasons(entry):
    """A night entry's reasons in order, the deciding one first: why it failed or regressed, or an
    expected failure's own reasons (``known_failures``; older summaries: the run's
    ``failure_reasons``). Empty for a pass."""
    if entry.get("reasons"):
        return list(entry["reasons"])
    if entry.get("status") == "xfail":
        known = entry.get("known_failures")
        if known:
            return list(known)
        reasons = list((entry.get("metrics") or {}).get("failure_reasons") or [])
        if not reasons and entry.get("run_status") not in (None, "ok"):
            reasons = [f"run {entry['run_status']}: {entry.get('run_reason') or ''}".rstrip(": ")]
        return reasons
    return []


def short_reason(reasons):
    """The deciding (first) reason in a form that fits one line: a lost run with when and why (and
    "fault-free twin too" when the twin was lost the same way), a missed threshold as ``metric =
    value > limit``; other reasons as they are."""
    if not reasons:
        return ""
    first = reasons[0]
    lost = _LOST.match(first)
    if lost and lost.group(1) == "run":
        _, status, cause, at = lost.groups()
        text = f"{status} at {float(at):.2f} s: {cause}" if at else f"{status}: {cause}"
        for other in reasons[1:2]:
            twin = _LOST.match(other)
            if twin and twin.group(1) == "fault-free twin":
                same = twin.group(3) == cause and twin.group(4) == at
                text += "; fault-free twin too" if same else f"; fault-free twin {twin.group(2)}"
        return text
    threshold = _THRESHOLD.match(first)
    if threshold:
        metric, value, limit, source = threshold.groups()
        return f"{metric} = {value} > {limit} ({source} limit)"
    return first


def _reason_metrics(reason):
    """The threshold metrics a reason of :func:`cosim.analysis.metrics.failure_reasons` is about
    (its wording: "threshold NAME = ...", "<signal words> oscillates ...: above ...", "<surface>
    command beyond its travel ...", each with "fault-free twin: " first for the twin's)."""
    threshold = _THRESHOLD.match(reason)
    if threshold:
        return [threshold.group(1)]
    for prefix in ("nominal_", ""):
        twin = "fault-free twin: " if prefix else ""
        if not prefix and reason.startswith(twin or "fault-free twin: "):
            continue
        for s in SURFACES:
            if reason.startswith(f"{twin}{s} command beyond its travel"):
                return [f"{prefix}{s}_cmd_beyond_travel_fraction"]
        for sig, (unit, _, _) in OSC_SIGNALS.items():
            words = _signal_words(prefix + sig)
            rest = reason[len(words) :]
            if (
                reason.startswith(words + " ")
                and not rest.startswith(" command")
                and ": above" in rest
            ):
                return [f"{prefix}{sig}_osc_amplitude_{unit}", f"{prefix}{sig}_osc_growth"]
    return []


def deciding_figure(metrics, reasons, run_status=None):
    """The figure that decides: ``{metric, label, value, limit, text, severity, failed}``.

    A lost run: when it was lost (``status_time_s``). A missed limit: the first failing threshold
    the deciding reason names (else the first failing one). A pass: the threshold closest to its
    limit (the smallest margin). ``severity`` is value / limit (infinite for a lost run), for
    sorting. None when the run has no metrics to show.
    """
    metrics = metrics or {}
    if run_lost(metrics, run_status):
        at = metrics.get("status_time_s")
        return {
            "metric": "status_time_s",
            "label": "lost at t",
            "value": at,
            "limit": None,
            "text": f"{fmt(at, 3)} s" if finite(at) else "no data",
            "severity": math.inf,
            "failed": True,
        }
    judged = metrics.get("thresholds") or {}
    failing = [n for n, j in judged.items() if not j.get("pass")]
    named = [n for n in (_reason_metrics(reasons[0]) if reasons else []) if n in failing]
    candidates = named or failing
    if candidates:
        name = max(candidates, key=lambda n: _severity(judged[n]))
    else:
        ratios = [n for n in judged if finite(_severity(judged[n]))]
        if not ratios:
            return None
        name = max(ratios, key=lambda n: _severity(judged[n]))
    j = judged[name]
    return {
        "metric": name,
        "label": name,
        "value": j.get("value"),
        "limit": j.get("limit"),
        "text": f"{fmt(j.get('value'))} {'>' if not j.get('pass') else '≤'} {fmt(j.get('limit'))}",
        "severity": _severity(j),
        "failed": not j.get("pass"),
    }


def _severity(judged):
    value, limit = judged.get("value"), judged.get("limit")
    if not finite(value):
        return math.inf
    if not finite(limit) or limit <= 0:
        return math.inf if value > (limit or 0) else 0.0
    return value / limit


def headline_figures(metrics, run_status=None):
    """The headline tracking figures: ``[{metric, label, unit, value, text, limit, failed}]``; the
    deviation from the fault-free twin reads :data:`BOTH_LOST` when both flights were lost."""
    metrics = metrics or {}
    judged = metrics.get("thresholds") or {}
    out = []
    for metric, label, unit in HEADLINE_FIGURES:
        value = metrics.get(metric)
        j = judged.get(metric) or {}
        lost = metric == "fpa_max_dev_from_nominal_deg" and both_lost(metrics, run_status)
        out.append(
            {
                "metric": metric,
                "label": label,
                "unit": unit,
                "value": None if lost else value,
                "text": BOTH_LOST if lost else fmt(value),
                "limit": j.get("limit"),
                "failed": bool(j) and not j.get("pass"),
            }
        )
    return out
