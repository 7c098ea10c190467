"""What a run prints on the terminal: the progress bar over its three flights (only on a terminal,
and not from a worker process), and the summary lines of its verdict and key metrics."""

import math
import sys


def interactive():
    """Show a bar only on a terminal, and not from a worker process (campaigns, nightly pools),
    which would inherit the terminal and interleave their bars."""
    import multiprocessing

    return sys.stderr.isatty() and multiprocessing.parent_process() is None


class Progress:
    """A tqdm bar over the three flights (simulated seconds), only on a terminal."""

    def __init__(self, enabled, total_s, rate_hz):
        self.bar = None
        self.rate_hz = rate_hz
        self.base = 0
        if enabled:
            import shutil

            from tqdm import tqdm

            # No monitor thread: this bar is refreshed by hand, and a live thread would keep the
            # report from drawing on two cores (cosim.report.two_cores forks only single-threaded).
            tqdm.monitor_interval = 0
            # A terminal reporting a zero size (some ptys) makes tqdm print nothing: fall back.
            size = shutil.get_terminal_size((100, 24))
            self.bar = tqdm(
                total=round(total_s, 3),
                unit="sim s",
                leave=False,
                file=sys.stderr,
                ncols=min(size.columns, 120),
                nrows=max(size.lines, 4),
                bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim s [{elapsed}<{remaining}]",
            )

    def flight(self, label):
        if self.bar is None:
            return None
        self.bar.set_description(label)
        start = self.bar.n

        def update(ticks):
            # n_ticks rows span n_ticks - 1 periods: clamp so the last row does not overshoot.
            self.bar.n = min(start + ticks / self.rate_hz, self.bar.total)
            self.bar.refresh()

        return update

    def close(self):
        if self.bar is not None:
            self.bar.close()


def summary_lines(result):
    """Key metrics as short lines for the terminal."""
    m = result.metrics

    def fmt(name, unit):
        v = m.get(name)
        return (
            f"{name} = {v:.3f} {unit}"
            if isinstance(v, (int, float)) and math.isfinite(v)
            else f"{name} = n/a"
        )

    lines = [f"status: {result.status}" + (f" ({result.reason})" if result.reason else "")]
    lines.append(f"verdict: {'PASSED' if m.get('passed') else 'FAILED'}")
    lines += [f"  FAILED: {text}" for text in m.get("failure_reasons", [])]
    lines += [f"  warning: {text}" for text in m.get("warnings", [])]
    for name, unit in (
        ("fpa_max_error_deg", "deg"),
        ("fpa_rms_error_deg", "deg"),
        ("fpa_max_dev_from_nominal_deg", "deg"),
        ("vtas_max_dev_mps", "m/s"),
        ("max_abs_sigma", ""),
        ("lin_vs_nonlin_fpa_rms_deg", "deg"),
    ):
        if name == "max_abs_sigma" and m.get(name) is None:
            continue  # a controller kind without a switching function
        lines.append("  " + fmt(name, unit).rstrip())
    for name, judged in m.get("thresholds", {}).items():
        if judged.get("source") == "default" and judged.get("pass"):
            continue  # the defaults met are counted below, not listed
        value = judged.get("value")
        shown = f"{value:.4g}" if isinstance(value, (int, float)) else "n/a"
        lines.append(
            f"  threshold {name}: {shown} <= {judged.get('limit')}: "
            f"{'pass' if judged.get('pass') else 'FAIL'} ({judged.get('source', 'scenario')})"
        )
    met = sum(
        1
        for j in m.get("thresholds", {}).values()
        if j.get("source") == "default" and j.get("pass")
    )
    if met:
        lines.append(
            f"  {met} default limits met (oscillation, growth, command authority; "
            "scenarios/README.md)"
        )
    return lines
