"""Time of the offline design: the full synthesis, its parts, and where its time goes.

    .venv/bin/python benchmarks/bench_design.py [--repeats N] [--json PATH]

Measures, each as the median over ``--repeats`` runs in this process:

* ``build_design("synthesized")``: the whole pipeline (model, assumptions, UIO, the feasibility
  checks at both bounds and the SCS second opinion, the min gamma_2 SDP, min trace(Z), the
  LQR-only problem, robustness figures, table): wall time, this process's CPU time (every thread)
  and the calling thread's CPU time (the feasibility checks and the SCS second opinion solve in a
  background thread; with a free second core the wall time approaches the calling thread's);
* one solve of (37), (41)-(43) at a fixed feasible gamma_2 (problem already compiled), the unit
  the fallback bisection repeats and the cost of the min trace(Z) solve;
* the min gamma_2 SDP, built and compiled afresh each time as the pipeline does;
* ``build_design("paper")``: the printed gains (no SDP);
* a repeated ``build_design("synthesized")`` served from the in-process cache (what a campaign's
  later runs pay);
* the breakdown of one full synthesis (median over the repeats of each part): cvxpy's compilation
  (``Problem.get_problem_data``, per solver), the solver calls (per solver; ``background`` is the
  part that ran in the background thread), the calling thread's waits for the background, and
  everything else in the calling thread.

The first three and the breakdown bypass the cache (``use_cache=False``).

The load average is printed with the result: on a shared machine the numbers are only as steady
as the machine.
"""

import argparse
import json
import os
import statistics
import threading
import time
import warnings
from collections import defaultdict

import numpy as np

from cosim.design import build_design
from cosim.design.lmi import PendingStatus, Synthesis
from cosim.design.model import augment, design_coordinates, load_design_model, to_design
from cosim.design.uio import gain_G, normalise_E
from cosim.infra.provenance import machine, stamp


def _median_s(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), max(times)


def _cpu_s(fn, repeats):
    """Median (process CPU, calling-thread CPU) seconds of ``fn``."""
    process, thread = [], []
    for _ in range(repeats):
        t0, m0 = time.process_time(), time.thread_time()
        fn()
        process.append(time.process_time() - t0)
        thread.append(time.thread_time() - m0)
    return statistics.median(process), statistics.median(thread)


def breakdown(repeats):
    """Median seconds of each part of ``build_design("synthesized", use_cache=False)``: cvxpy
    compilation and solver calls per solver (wrapped at ``Problem.get_problem_data`` and at the
    CLARABEL and SCS interfaces' ``solve_via_data``), the calling thread's waits for background
    results (``PendingStatus.result``), the rest of the calling thread, and the whole."""
    import cvxpy as cp
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL
    from cvxpy.reductions.solvers.conic_solvers.scs_conif import SCS

    main = threading.get_ident()
    parts = defaultdict(float)
    orig_compile = cp.Problem.get_problem_data
    orig_solve = {cls: cls.solve_via_data for cls in (CLARABEL, SCS)}

    def compile_(self, solver, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return orig_compile(self, solver, *args, **kwargs)
        finally:
            parts[f"compile {solver}"] += time.perf_counter() - t0

    def solver_call(cls):
        def solve(self, *args, **kwargs):
            t0 = time.perf_counter()
            try:
                return orig_solve[cls](self, *args, **kwargs)
            finally:
                where = "" if threading.get_ident() == main else " (background)"
                parts[f"solve {self.name()}{where}"] += time.perf_counter() - t0

        return solve

    orig_result = PendingStatus.result

    def result(self):
        t0 = time.perf_counter()
        try:
            return orig_result(self)
        finally:
            parts["waiting for the background"] += time.perf_counter() - t0

    runs = []
    cp.Problem.get_problem_data = compile_
    PendingStatus.result = result
    for cls in orig_solve:
        cls.solve_via_data = solver_call(cls)
    try:
        for _ in range(repeats):
            parts.clear()
            t0 = time.perf_counter()
            build_design("synthesized", use_cache=False)
            total = time.perf_counter() - t0
            run = dict(parts)
            run["rest of the calling thread"] = total - sum(
                v for k, v in parts.items() if "background" not in k
            )
            run["total"] = total
            runs.append(run)
    finally:
        cp.Problem.get_problem_data = orig_compile
        PendingStatus.result = orig_result
        for cls, fn in orig_solve.items():
            cls.solve_via_data = fn
    keys = sorted({k for run in runs for k in run}, key=lambda k: (k == "total", k))
    return {k: statistics.median(run.get(k, 0.0) for run in runs) for k in keys}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", default=None, help="also write the result here")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", UserWarning)

    load_before = os.getloadavg()
    build_design("synthesized", use_cache=False)  # warm imports once
    full = _median_s(lambda: build_design("synthesized", use_cache=False), args.repeats)
    full_cpu = _cpu_s(lambda: build_design("synthesized", use_cache=False), args.repeats)
    paper = _median_s(lambda: build_design("paper", use_cache=False), args.repeats)
    cached = _median_s(lambda: build_design("synthesized"), args.repeats)

    model = load_design_model()
    phys = augment(model)
    coords = design_coordinates(model, phys)
    dp = to_design(phys, coords, model.A_delta, model.l)
    G = gain_G(dp.B2, dp.C, dp.B)
    Ti = np.linalg.inv(coords.T_x)
    synth_args = (dp, G, normalise_E(model.E, dp.C, dp.B), Ti.T @ model.Q @ Ti, model.R)
    synth = Synthesis(*synth_args)
    gamma = build_design("synthesized", use_cache=False)["solver"]["gamma_2_lmi"]
    synth.solve(gamma)  # compile once
    one = _median_s(lambda: synth.solve(gamma), args.repeats)
    evp = _median_s(
        lambda: Synthesis(*synth_args, gamma_free=True).smallest_gamma_2(), args.repeats
    )
    parts = breakdown(args.repeats)

    result = {
        "full_synthesis_s": {
            "median": full[0],
            "min": full[1],
            "max": full[2],
            "cpu_median": full_cpu[0],
            "calling_thread_cpu_median": full_cpu[1],
        },
        "one_lmi_solve_s": {"median": one[0], "min": one[1], "max": one[2], "gamma_2": gamma},
        "min_gamma_sdp_s": {"median": evp[0], "min": evp[1], "max": evp[2]},
        "paper_design_s": {"median": paper[0], "min": paper[1], "max": paper[2]},
        "cached_design_s": {"median": cached[0], "min": cached[1], "max": cached[2]},
        "breakdown_s": parts,
        "repeats": args.repeats,
        "load_average_before": load_before,
        "load_average": os.getloadavg(),
        "machine": machine(),
        **stamp(),
    }
    print(
        f"full synthesis  build_design('synthesized'): median {full[0]:.3f} s (min {full[1]:.3f}, "
        f"max {full[2]:.3f}); "
        f"CPU {full_cpu[0]:.3f} s, of it {full_cpu[1]:.3f} s in the calling thread"
    )
    print(f"one LMI solve   (37),(41)-(43) at gamma_2 = {gamma:.3f}: median {one[0] * 1e3:.1f} ms")
    print(f"min gamma_2 SDP (built, compiled, solved): median {evp[0] * 1e3:.1f} ms")
    print(f"paper gains     build_design('paper'): median {paper[0] * 1e3:.1f} ms")
    print(
        "cached          build_design('synthesized') again in-process: median "
        f"{cached[0] * 1e3:.1f} ms"
    )
    print("breakdown of one full synthesis (medians):")
    for key, value in parts.items():
        print(f"  {key:34s} {value:.3f} s")
    print(
        f"repeats {args.repeats}, load average {load_before[0]:.2f} before, "
        f"{os.getloadavg()[0]:.2f} after, "
        f"on {os.cpu_count()} cores"
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
