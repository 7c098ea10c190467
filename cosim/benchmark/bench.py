"""Speed of the harness against the physics it drives (issue 7), as plain functions.

Every function returns a dict of figures (and what was measured); none asserts anything about speed
(the machine is shared, so timings belong here and not in tests). ``quick=True`` shrinks every
measurement (2 s of bare stepping, 20 s flights with the first FPA step, one design, a 4-run
campaign of 12 s flights) so the functions can be exercised in tests; its figures are rough.

Figures, all on the project's airframe at 120 Hz:

* ``bare_steps_per_s``: JSBSim stepping alone through :class:`JSBSimPlant` with the property traffic
  the loop does per frame (3 command writes, 9 output reads through the plant's cached nodes);
* ``cosim_steps_per_s``: the airframe flight of ``stab_runaway`` (controller, faults, lock-step
  linear model, recording and the final table) from a trimmed plant; trim and files excluded;
* ``ratio`` = cosim / bare (goal >= 0.5);
* ``run_wall_s``: ``run_scenario`` of ``stab_runaway`` without the HTML report (design, trim, the
  three flights, metrics, run folder), imports already done;
* ``ratio_by_controller``: the ratio per controller kind (``ism_uio`` as shipped, ``statespace``
  the LQR baseline, ``fmu`` the paper's law exported and flown through FMPy; goal >= 0.5 for the
  first two), with each kind's step cost alone in the details (:func:`ratio_by_controller`);
* ``design_s``: ``build_design("synthesized")`` without the in-process cache (goal < 0.5 s);
* ``campaign_efficiency_2w``: campaign throughput on 2 workers over 2 x the 1-worker throughput,
  both measured in this call, once the workers have started (goal >= 0.85); the efficiency with
  the start-up included is in the details (:func:`campaign_efficiency_2w`);
* ``peak_rss_mb``: peak resident memory of a child process running a 600 s ``nominal`` (all three
  flights fly the whole 600 s; stab_runaway would be lost at 151 s).
"""

import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim import PROJECT_ROOT

SCENARIO = PROJECT_ROOT / "scenarios" / "stab_runaway.toml"
#: What peak_rss_mb flies for 600 s: a case that flies the whole time (see peak_rss_mb).
RSS_SCENARIO = PROJECT_ROOT / "scenarios" / "nominal.toml"
CAMPAIGN = PROJECT_ROOT / "campaigns" / "runaway_envelope.toml"
#: Overrides of every benchmarked scenario: none, the scenarios fly as shipped. A flight the monitor
#: stops early is still measured (frames per second over the frames flown); its status and stop time
#: are in the details, so a figure from a shortened flight is visible as such.
SCENARIO_OVERRIDES = {}
RATE_HZ = 120
#: ``--quick`` flights (s): long enough for stab_runaway's runaway at 15 s, flown with the first of
#: its FPA steps only (:data:`QUICK_REFERENCE`; a step past the end is bad input). The quick mode
#: checks that every measurement runs, not what it measures.
QUICK_DURATION_S = 20.0
#: The scenarios' first FPA step (3 deg at 5 s), the only one inside a quick flight.
QUICK_REFERENCE = [{"time_s": 5.0, "fpa_deg": 3.0}]
#: The same as a ``--set`` argument of ``cosim run``.
QUICK_REFERENCE_SET = "reference.fpa=[{time_s = 5.0, fpa_deg = 3.0}]"


def _scenario(duration_s=None, extra_overrides=None):
    """stab_runaway as shipped, or flown for ``duration_s`` (a quick flight: its first FPA step
    only)."""
    from cosim.config.scenario import load_scenario

    overrides = {**SCENARIO_OVERRIDES, **dict(extra_overrides or {})}
    if duration_s is not None:
        overrides["scenario.duration_s"] = float(duration_s)
        overrides["reference.fpa"] = QUICK_REFERENCE
    return load_scenario(SCENARIO, overrides=overrides or None)


def bare_steps_per_s(quick=False, seconds_simulated=60.0):
    """JSBSim stepping with the loop's per-frame property traffic, from trim.

    Returns
    -------
    dict
        ``bare_steps_per_s``, ``steps``, ``wall_s``.
    """
    from cosim.plants.jsbsim_plant import JSBSimPlant

    seconds = 2.0 if quick else float(seconds_simulated)
    n = int(round(seconds * RATE_HZ))
    with JSBSimPlant(rate_hz=RATE_HZ) as plant:
        trim = plant.trim()
        u = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])
        out = np.empty(9)
        t0, c0 = time.perf_counter(), time.thread_time()
        for _ in range(n):
            plant.outputs(out)
            plant.set_inputs(u)
            plant.step()
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    return {"bare_steps_per_s": n / wall, "steps": n, "wall_s": wall, "cpu_s": cpu}


def cosim_steps_per_s(quick=False, controller=None):
    """The airframe flight of stab_runaway as ``cosim run`` flies it (its
    :class:`~cosim.runs.assemble.FlightPlan`), timed from the trimmed plant.

    ``controller``: a ``[controller]`` table (dict) flown instead of the scenario's own.

    Returns
    -------
    dict
        ``cosim_steps_per_s``, ``steps`` (plant frames flown), ``wall_s``, ``status`` of the flight.
    """
    from cosim.runs.assemble import assemble

    sc = _scenario(
        QUICK_DURATION_S if quick else None,
        None if controller is None else {"controller": controller},
    )
    plan = assemble(sc)
    # The runner's airframe flight (cosim.runs.runner._fly_airframe): the same plan builds the same
    # blocks (FlightPlan.airframe_blocks) and flies them.
    with plan.airframe() as plant:
        blocks = plan.airframe_blocks(plant)
        t0, c0 = time.perf_counter(), time.thread_time()
        flight = plan.fly(
            plant, blocks.controller, blocks.trim, faults=blocks.faults, lockstep=blocks.lockstep
        )
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
        steps = plant.step_count
    return {
        "cosim_steps_per_s": steps / wall,
        "steps": steps,
        "wall_s": wall,
        "cpu_s": cpu,
        "status": flight.status.value,
        "stop_time_s": flight.stop_time_s,
    }


def run_wall_s(quick=False):
    """``run_scenario`` of stab_runaway end to end, without the HTML report (output to a temp
    folder)."""
    from cosim.runs.runner import run_scenario

    sc = _scenario(QUICK_DURATION_S if quick else None)
    with tempfile.TemporaryDirectory(prefix="cosim_bench_run_") as tmp:
        t0 = time.perf_counter()
        result = run_scenario(sc, os.path.join(tmp, "run"), progress=False, write_report=False)
        wall = time.perf_counter() - t0
    return {
        "run_wall_s": wall,
        "duration_s": sc.duration_s,
        "status": result.status.value,
        "reason": result.reason,
    }


def _timed_process(command, env):
    """Wall seconds of one whole process, from its start to its exit (output thrown away)."""
    t0 = time.perf_counter()
    proc = subprocess.run(command, env=env, cwd=PROJECT_ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1):  # 1: the run flew and did not pass, still a measurement
        raise RuntimeError(f"{' '.join(command)} exited {proc.returncode}: {proc.stderr[-300:]}")
    return wall


def run_process(quick=False, repeats=5):
    """``python -m cosim run stab_runaway.toml`` as a user starts it, whole process (interpreter
    start, imports, design, trim, the three flights, metrics, run folder), without and with its
    HTML report, alternated ``repeats`` times after one warm-up of each (which also leaves the
    design in the design cache, as any earlier run would).

    Returns
    -------
    dict
        ``run_process_s`` (median without the report), ``report_over_run`` (median of each pair's
        with / without), every repeat's walls and the load average before.
    """
    repeats = 1 if quick else int(repeats)
    env = dict(os.environ, PYTHONPATH=str(PROJECT_ROOT))
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="cosim_bench_process_") as tmp:
        base = [sys.executable, "-m", "cosim", "run", str(SCENARIO)]
        if quick:
            base += ["--set", f"scenario.duration_s={QUICK_DURATION_S}"]
            base += ["--set", QUICK_REFERENCE_SET]
        without = base + ["--no-report", "--out", os.path.join(tmp, "plain")]
        with_report = base + ["--out", os.path.join(tmp, "report")]
        _timed_process(without, env)
        _timed_process(with_report, env)
        plain, report = [], []
        for _ in range(repeats):
            plain.append(_timed_process(without, env))
            report.append(_timed_process(with_report, env))
    return {
        "run_process_s": statistics.median(plain),
        "report_over_run": statistics.median(r / p for r, p in zip(report, plain)),
        "run_process_walls_s": plain,
        "with_report_walls_s": report,
        "with_report_s": statistics.median(report),
        "repeats": repeats,
        "loadavg_before": load_before,
    }


def explain_over_run(quick=False):
    """``explain_run`` of a stab_runaway run folder (no HTML) over ``run_scenario`` itself (no
    HTML), in
    this process and on 2 local workers (worker start-up included): what explaining a run costs."""
    from cosim.explain.explanation import explain_run
    from cosim.runs.runner import run_scenario

    sc = _scenario(QUICK_DURATION_S if quick else None)
    with tempfile.TemporaryDirectory(prefix="cosim_bench_explain_") as tmp:
        run_dir = os.path.join(tmp, "run")
        t0 = time.perf_counter()
        run_scenario(sc, run_dir, progress=False, write_report=False)
        run_s = time.perf_counter() - t0
        walls = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            explain = explain_run(run_dir, workers=workers, write_report=False)
            walls[workers] = time.perf_counter() - t0
    return {
        "explain_over_run": {"in_process": walls[1] / run_s, "workers_2": walls[2] / run_s},
        "run_s": run_s,
        "explain_s": walls[1],
        "explain_2w_s": walls[2],
        "flights": explain["timing"]["flights"],
        "duration_s": sc.duration_s,
    }


def design_s(quick=False, repeats=5):
    """Median wall time of ``build_design("synthesized")`` bypassing the cache, with its
    cross-checks (``design_s``) and without (``design_without_cross_checks_s``: what decides F
    only), alternated ``repeats`` times after one warm-up of each."""
    import warnings

    from cosim.design import build_design

    repeats = 1 if quick else int(repeats)
    walls = {True: [], False: []}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for checks in (True, False):  # imports and solver set-up, once
            build_design("synthesized", use_cache=False, cross_checks=checks)
        for _ in range(repeats):
            for checks in (True, False):
                t0 = time.perf_counter()
                build_design("synthesized", use_cache=False, cross_checks=checks)
                walls[checks].append(time.perf_counter() - t0)
    return {
        "design_s": statistics.median(walls[True]),
        "design_without_cross_checks_s": statistics.median(walls[False]),
        "design_min_s": min(walls[True]),
        "design_max_s": max(walls[True]),
        "design_walls_s": walls[True],
        "design_without_cross_checks_walls_s": walls[False],
        "repeats": repeats,
    }


def _campaign_pass(campaign, workers):
    """One execution of ``campaign`` on ``workers`` local processes, each result's arrival timed.

    ``runs_per_s`` counts the whole call (worker start-up included); ``steady_runs_per_s`` counts
    the runs after the first ``workers`` results over the time after them, when every worker has
    started and flown once: the pool's throughput without its start-up.
    """
    from cosim.campaign.flights import run_campaign

    arrivals = []
    with tempfile.TemporaryDirectory(prefix="cosim_bench_campaign_") as out:
        t0 = time.perf_counter()
        result = run_campaign(
            campaign,
            out,
            workers=workers,
            progress=False,
            write_report=False,
            on_outcome=lambda _: arrivals.append(time.perf_counter()),
        )
        wall = time.perf_counter() - t0
    run_s, run_cpu_s = result.table["wall_s"].astype(float), result.table["cpu_s"].astype(float)
    first = arrivals[workers - 1] - t0
    return {
        "workers": workers,
        "runs": result.executed,
        "failed": result.failed,
        "wall_s": wall,
        "runs_per_s": result.executed / wall,
        "mean_run_wall_s": float(run_s.mean()),
        "mean_run_cpu_s": float(run_cpu_s.mean()),
        "first_results_s": first,
        "steady_runs": result.executed - workers,
        "steady_wall_s": arrivals[-1] - arrivals[workers - 1],
    }


def campaign_efficiency_2w(quick=False, duration_s=None):
    """Throughput of the runaway-envelope campaign on 2 workers over twice that on 1 worker.

    The campaign flies as shipped (16 runs of 20 s) unless ``duration_s`` sets every flight's
    duration; ``quick`` flies its first 4 runs for 12 s (the grid's latest fault onset is at 11 s).
    The passes run in the order 1, 2, 2, 1 workers (``quick``: 1, 2) and are pooled per worker
    count, so a load that drifts linearly over the measurement weighs on both alike.

    Two efficiencies, both returned:

    * ``campaign_efficiency_2w`` (the figure): steady-state throughput, the runs after each pass's
      first round of results over the time they took (see :func:`_campaign_pass`): what the pool
      delivers per second once started, which is what a campaign of any length approaches;
    * ``end_to_end_efficiency``: runs over the whole call's wall time, worker start-up included, as
      a user sees this particular 16-run campaign. ``first_results_s`` of each pass says how long
      the start-up and first round took.
    """
    from cosim.config.campaign import load_campaign

    overrides = dict(SCENARIO_OVERRIDES)
    if duration_s is not None:
        overrides["scenario.duration_s"] = float(duration_s)
    campaign = load_campaign(CAMPAIGN, overrides=overrides or None)
    if quick:
        campaign = load_campaign(
            CAMPAIGN, overrides={**SCENARIO_OVERRIDES, "scenario.duration_s": 12.0}
        )
        campaign = dataclasses.replace(campaign, runs=campaign.runs[:4])
    load_before = os.getloadavg()[0]
    order = (1, 2) if quick else (1, 2, 2, 1)
    machine_before = machine_parallel_efficiency(quick=quick)
    passes = [_campaign_pass(campaign, workers) for workers in order]
    machine_after = machine_parallel_efficiency(quick=quick)

    def pooled(workers):
        mine = [p for p in passes if p["workers"] == workers]
        runs, wall = sum(p["runs"] for p in mine), sum(p["wall_s"] for p in mine)
        steady_runs, steady_wall = (
            sum(p["steady_runs"] for p in mine),
            sum(p["steady_wall_s"] for p in mine),
        )
        return {
            "workers": workers,
            "runs": runs,
            "failed": sum(p["failed"] for p in mine),
            "wall_s": wall,
            "runs_per_s": runs / wall,
            "steady_runs_per_s": steady_runs / steady_wall,
            "first_results_s": statistics.fmean(p["first_results_s"] for p in mine),
            "mean_run_wall_s": statistics.fmean(p["mean_run_wall_s"] for p in mine),
            "mean_run_cpu_s": statistics.fmean(p["mean_run_cpu_s"] for p in mine),
        }

    one, two = pooled(1), pooled(2)
    return {
        "campaign_efficiency_2w": two["steady_runs_per_s"] / (2.0 * one["steady_runs_per_s"]),
        "campaign_efficiency_2w_end_to_end": two["runs_per_s"] / (2.0 * one["runs_per_s"]),
        "end_to_end_efficiency": two["runs_per_s"] / (2.0 * one["runs_per_s"]),
        "one_worker": one,
        "two_workers": two,
        "passes": passes,
        "campaign": str(CAMPAIGN.relative_to(PROJECT_ROOT)),
        "runs_per_pass": len(campaign.runs),
        "run_duration_s": _flight_duration_s(campaign),
        "loadavg_before": load_before,
        "machine_2_process_efficiency": 0.5 * (machine_before + machine_after),
        "machine_2_process_efficiency_before_after": [machine_before, machine_after],
        # Per-run wall time inside the workers, 1 vs 2 at once.
        "in_worker_efficiency": one["mean_run_wall_s"] / two["mean_run_wall_s"],
    }


def _flight_duration_s(campaign):
    """Flight duration (s) of the campaign's first run, as its scenario parses."""
    from cosim.config.scenario import load_scenario

    run = campaign.runs[0]
    return load_scenario(campaign.scenario_path, {**campaign.overrides, **run.values}).duration_s


_SPIN_CHILD = "import sys\nn = int(sys.argv[1])\nx = 0\nfor i in range(n):\n    x += i * i\n"


def machine_parallel_efficiency(quick=False):
    """What the machine gives two processes now: wall of one pure-Python spin alone over the wall of
    two identical spins at once (1.0: two free cores; 0.5: one core's worth). Not an issue figure:
    the ceiling the campaign efficiency is measured under."""
    n = str(2_000_000 if quick else 10_000_000)

    def spins(count):
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", _SPIN_CHILD, n]) for _ in range(count)]
        for proc in procs:
            proc.wait()
        return time.perf_counter() - t0

    return spins(1) / spins(2)


_RSS_CHILD = """
import json, resource, sys, tempfile
from cosim.runs.runner import run_scenario
from cosim.config.scenario import load_scenario
overrides = {"scenario.duration_s": float(sys.argv[1])}
if len(sys.argv) > 3:
    overrides["reference.fpa"] = json.loads(sys.argv[3])
sc = load_scenario(sys.argv[2], overrides=overrides)
with tempfile.TemporaryDirectory(prefix="cosim_bench_rss_") as tmp:
    result = run_scenario(sc, tmp + "/run", progress=False, write_report=False)
# Linux reports ru_maxrss in KiB.
print(json.dumps({"peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                  "status": result.status.value, "reason": result.reason}))
"""


def peak_rss_mb(quick=False, duration_s=600.0, scenario=RSS_SCENARIO):
    """Peak resident memory (MiB) of a fresh process flying ``scenario`` for ``duration_s``, no
    report.

    The default is the fault-free ``nominal`` case: stab_runaway held for 600 s is lost at 151 s
    (``scenarios/stab_runaway_long.toml``), and a run the monitor stops early builds its tables for
    the time flown only. ``status`` and ``reason`` say how the measured run ended.
    """
    duration = QUICK_DURATION_S if quick else float(duration_s)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(PROJECT_ROOT)] + [p for p in [env.get("PYTHONPATH")] if p]
    )
    proc = subprocess.run(
        [sys.executable, "-c", _RSS_CHILD, str(duration), str(scenario)]
        + ([json.dumps(QUICK_REFERENCE)] if quick else []),
        cwd=PROJECT_ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(
            f"peak_rss child failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}"
        )
    figures = json.loads(proc.stdout.strip().splitlines()[-1])
    return {
        **figures,
        "duration_s": duration,
        "scenario": str(Path(scenario).relative_to(PROJECT_ROOT)),
    }


#: The state-space kind's benchmark controller: the shipped LQR baseline (issue 13).
LQR_SYSTEM = PROJECT_ROOT / "controllers" / "lqr_servo.toml"


def _kind_tables(folder):
    """``[controller]`` tables of stab_runaway per kind: the paper's law as shipped, the LQR
    baseline as a state-space system, and the paper's law exported as an FMU (into ``folder``,
    trimmed and
    designed as stab_runaway flies it) flown through FMPy with its name = name mapping."""
    from cosim.runs.fmu_export import export_fmu

    fmu = Path(folder) / "ism_uio.fmu"
    export_fmu(fmu, scenario_path=SCENARIO)
    signals = ("q_rad_s", "vtas_mps", "theta_rad", "fpa_ref_rad")
    commands = ("elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd")
    return {
        "ism_uio": None,
        "statespace": {"kind": "statespace", "system": str(LQR_SYSTEM)},
        "fmu": {
            "kind": "fmu",
            "signals": "absolute",
            "fmu": str(fmu),
            "inputs": {n: n for n in signals},
            "outputs": {c: c for c in commands},
        },
    }


def controller_step_us(controller_table, repeats=2000):
    """Wall time (µs) of one ``context.step`` of a kind on trim-like inputs, alone (no plant): what
    a kind adds per controller tick besides JSBSim."""
    from cosim.runs.assemble import assemble

    sc = _scenario(None, None if controller_table is None else {"controller": controller_table})
    plan = assemble(sc)
    with plan.airframe() as plant:
        trim = plan.trim(plant)
    ctrl = plan.build_controller(trim)
    values = {
        "q_rad_s": 0.001,
        "vtas_mps": trim.vtas_mps + 0.1,
        "alpha_rad": trim.alpha_rad,
        "theta_rad": trim.theta_rad,
        "fpa_rad": trim.fpa_rad,
        "altitude_m": trim.altitude_m,
        "fpa_ref_rad": trim.fpa_rad + 0.01,
        "vtas_ref_mps": trim.vtas_mps,
        "fpa_error_rad": 0.01,
        "vtas_error_mps": -0.1,
    }
    inputs = [values[name] for name in ctrl.input_names]
    context = ctrl.new_context(inputs)
    try:
        dt = 1.0 / ctrl.rate_hz
        t0 = time.perf_counter()
        for k in range(repeats):
            context.step(k * dt, inputs)
        wall = time.perf_counter() - t0
    finally:
        close = getattr(context, "close", None)
        if close is not None:
            close()
    return 1e6 * wall / repeats


def ratio_by_controller(quick=False, repeats=3):
    """cosim / bare JSBSim per controller kind on stab_runaway, each kind's flights alternated with
    bare stepping like :func:`stepping_pair` (the fastest of each kept), plus each kind's step cost
    alone (:func:`controller_step_us`), so the ratio can be read against what the kind costs."""
    repeats = 1 if quick else int(repeats)
    out = {"ratio_by_controller": {}, "step_us": {}, "flights": {}}
    with tempfile.TemporaryDirectory(prefix="cosim_bench_kinds_") as tmp:
        tables = _kind_tables(tmp)
        for kind, table in tables.items():
            bare, loop = [], []
            for _ in range(repeats):
                bare.append(bare_steps_per_s(quick=quick))
                loop.append(cosim_steps_per_s(quick=quick, controller=table))
            best_bare = max(r["bare_steps_per_s"] for r in bare)
            best = max(loop, key=lambda r: r["cosim_steps_per_s"])
            out["ratio_by_controller"][kind] = best["cosim_steps_per_s"] / best_bare
            out["step_us"][kind] = controller_step_us(table, repeats=200 if quick else 2000)
            out["flights"][kind] = {
                "status": best["status"],
                "stop_time_s": best["stop_time_s"],
                "cosim_steps_per_s": best["cosim_steps_per_s"],
                "bare_steps_per_s": best_bare,
            }
    return out


#: The rest of :func:`run_all` after the stepping pair: figure name -> function.
#: (figures each returns, function), in the order they run.
MEASUREMENTS = (
    (("run_wall_s",), run_wall_s),
    (("run_process_s", "report_over_run"), run_process),
    (("explain_over_run",), explain_over_run),
    (("design_s", "design_without_cross_checks_s"), design_s),
    (("ratio_by_controller",), ratio_by_controller),
    (("campaign_efficiency_2w", "campaign_efficiency_2w_end_to_end"), campaign_efficiency_2w),
    (("peak_rss_mb",), peak_rss_mb),
)
GOALS = {
    "ratio": (">=", 0.75),
    "run_process_s": ("<", 1.5),
    "report_over_run": ("<", 1.5),
    "explain_over_run.in_process": ("<", 3.0),
    "design_s": ("<", 0.5),
    "design_without_cross_checks_s": ("<", 0.5),
    "campaign_efficiency_2w": (">=", 0.85),
    "campaign_efficiency_2w_end_to_end": (">=", 0.85),
    "ratio_by_controller.ism_uio": (">=", 0.75),
    "ratio_by_controller.statespace": (">=", 0.5),
}
FIGURES = (
    "bare_steps_per_s",
    "cosim_steps_per_s",
    "ratio",
    "ratio_by_controller",
    "run_wall_s",
    "run_process_s",
    "report_over_run",
    "explain_over_run",
    "design_s",
    "design_without_cross_checks_s",
    "campaign_efficiency_2w",
    "campaign_efficiency_2w_end_to_end",
    "peak_rss_mb",
)


def stepping_pair(quick=False, repeats=3):
    """bare and cosim stepping, alternated ``repeats`` times; the fastest of each is kept.

    Alternating puts both under the same background load; the fastest repeat is the one least
    disturbed by other processes on a shared machine. Every repeat's figures are kept in the result.
    """
    repeats = 1 if quick else int(repeats)
    bare, loop = [], []
    for _ in range(repeats):
        bare.append(bare_steps_per_s(quick=quick))
        loop.append(cosim_steps_per_s(quick=quick))
    best_bare = max(bare, key=lambda r: r["bare_steps_per_s"])
    best_loop = max(loop, key=lambda r: r["cosim_steps_per_s"])

    def cpu_us(r):
        return 1e6 * r["cpu_s"] / r["steps"]

    return {
        "bare_steps_per_s": best_bare["bare_steps_per_s"],
        "cosim_steps_per_s": best_loop["cosim_steps_per_s"],
        "ratio": best_loop["cosim_steps_per_s"] / best_bare["bare_steps_per_s"],
        "bare": bare,
        "cosim": loop,
        # CPU time of the stepping thread: leaves out waiting for a core (a loaded machine) and the
        # CPU of BLAS helper threads spinning beside it; not the figure, a cross-check.
        "cpu_us_per_step": {"bare": min(map(cpu_us, bare)), "cosim": min(map(cpu_us, loop))},
    }


def run_all(quick=False, report=None):
    """Every measurement in one process; returns {"figures": {...}, "details": {...}, "goals":
    {...}}.

    ``report`` (callable) is given each figure name and value as soon as it is measured.
    """
    figures, details = {}, {}

    def put(name, value):
        figures[name] = (
            {k: float(v) for k, v in value.items()} if isinstance(value, dict) else float(value)
        )
        if report is not None:
            report(name, figures[name])

    pair = stepping_pair(quick=quick)
    for name in ("bare_steps_per_s", "cosim_steps_per_s", "ratio"):
        put(name, pair.pop(name))
    details["stepping"] = pair
    for names, fn in MEASUREMENTS:
        result = fn(quick=quick)
        for name in names:
            put(name, result.pop(name))
        details[names[0]] = result
    figures = {name: figures[name] for name in FIGURES}
    goals = {}
    for name, (op, limit) in GOALS.items():
        head, _, kind = name.partition(".")
        value = figures[head][kind] if kind else figures[name]
        goals[name] = {
            "goal": f"{op} {limit}",
            "met": value >= limit if op == ">=" else value < limit,
        }
    return {
        "figures": figures,
        "details": details,
        "goals": goals,
        "quick": bool(quick),
        "scenario": str(SCENARIO.relative_to(PROJECT_ROOT)),
        "scenario_overrides": SCENARIO_OVERRIDES,
        "loadavg_after": os.getloadavg(),
    }
