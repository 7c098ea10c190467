"""Fly one scenario's three flights from its :class:`~cosim.runs.assemble.FlightPlan`, and write
its run folder (:mod:`cosim.runs.run_folder`).

Three flights, each from the same trim with the same controller, reference and sensor noise:

1. the airframe (JSBSim) with the scenario's faults, with the lock-step linear prediction alongside
   (the paper's model driven by the airframe's own surface positions and EPR) -> ``plant.*``,
   ``linear.*``;
2. the fault-free twin: the airframe without faults -> ``nominal.*``;
3. the closed-loop linear twin: the linear model with the same actuators and faults ->
   ``linear_cl.*``.

They are merged on the common time grid into one table. The fault-free twin can be reused from a
:class:`TwinCache` (a campaign's or a night's worker keeps one per process).
"""

import functools
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.controllers.kinds import describe
from cosim.infra.outcomes import Outcome, RunStatus
from cosim.infra.outputs import check_output_dir
from cosim.infra.parallel import per_process
from cosim.infra.provenance import hash_object
from cosim.runs.assemble import SURFACES, AirframeBlocks, assemble
from cosim.runs.run_folder import build_manifest, default_run_dir, write_run_folder
from cosim.runs.terminal import Progress, interactive
from cosim.sim.flight_table import FlightTable
from cosim.sim.loop import OUTPUT_NAMES, Monitor

#: Signals of the twins copied into the merged table under their prefix.
TWIN_SIGNALS = OUTPUT_NAMES + ("sigma",)


@dataclass
class RunResult:
    """Outcome of :func:`run_scenario`: the airframe flight's ``status`` (a :class:`RunStatus`), its
    ``reason``, the ``metrics`` dict (as in metrics.json) and the finished ``run_dir``."""

    status: RunStatus
    reason: str
    metrics: dict
    run_dir: Path


def _twin_columns(table, flight, prefix):
    """Copy a twin's signals into ``table`` under ``prefix``, row-aligned, NaN where it has no
    row."""
    n = len(table)
    src = flight.data
    m = min(n, len(src))
    for name in TWIN_SIGNALS:
        col = f"plant.{name}" if name != "sigma" else "ctrl.sigma"
        if col not in src:  # a controller without a switching function
            continue
        values = np.full(n, np.nan)
        values[:m] = src[col][:m]
        table[f"{prefix}.{name}"] = values
    for surface in SURFACES:  # what its actuators were told, for its command-authority metrics
        values = np.full(n, np.nan)
        values[:m] = src[f"cmd.{surface}_rad"][:m]
        table[f"{prefix}.cmd_{surface}_rad"] = values


#: Scenario fields the fault-free twin does not depend on: what the scenario is called and how it is
#: judged, and its faults (the twin has none). Every other field, and the design, keys the twin.
_NOT_TWIN_INPUTS = (
    "source",
    "overrides",
    "name",
    "verifies",
    "expect",
    "expect_reason",
    "thresholds",
    "faults",
)


def twin_key(scenario, design_json):
    """Hash of everything the fault-free twin flight depends on (see ``_NOT_TWIN_INPUTS``)."""
    inputs = {k: v for k, v in scenario.as_dict().items() if k not in _NOT_TWIN_INPUTS}
    return hash_object({"scenario": inputs, "design": hash_object(design_json)})


class TwinCache:
    """Fault-free twin flights kept for reuse, keyed by :func:`twin_key`: ``key -> (trim, Flight)``.

    A process that flies many scenarios differing in their faults (a campaign or nightly worker)
    creates one and passes it to :func:`fly_scenario` (``twins=``). JSBSim is deterministic, so a
    twin with the same key is the same flight: reusing it saves about a third of a run. The cache
    knows what the key hashes (the scenario and the design), not what else a caller may have changed
    in between, which is why nothing reuses a twin unless its caller hands it a cache.

    Parameters
    ----------
    max_entries : int
        Twins kept; the oldest stored is dropped first. A campaign's runs come in grid order, so its
        runs sharing a twin mostly follow one another: two entries cover a change of twin.
    """

    def __init__(self, max_entries=2):
        if max_entries < 1:
            raise ValueError(f"max_entries must be at least 1, not {max_entries!r}")
        self.max_entries = int(max_entries)
        self._entries = {}
        self._lock = threading.Lock()  # a Dask worker runs tasks on several threads of one process

    def __len__(self):
        return len(self._entries)

    def get(self, key):
        """The ``(trim, Flight)`` stored under ``key``, or None."""
        with self._lock:
            return self._entries.get(key)

    def put(self, key, trim, flight):
        """Store a twin flown from ``trim``; drop the oldest entries beyond ``max_entries``."""
        with self._lock:
            self._entries[key] = (trim, flight)
            while len(self._entries) > self.max_entries:
                self._entries.pop(next(iter(self._entries)))


#: Fault-free twins a worker process keeps: a campaign's runs change twin every few rows, and the
#: night's shipped cases share one flight configuration.
WORKER_TWINS_KEPT = 2


def worker_twins():
    """This process's :class:`TwinCache`, created at its first use and kept as long as the process
    (a local pool process, or a Dask worker, whose threads share it): the campaign's and the
    night's workers pass it to :func:`run_scenario` so runs differing in their faults fly their
    fault-free twin once."""
    return per_process("cosim.runs.runner.twins", lambda: TwinCache(WORKER_TWINS_KEPT))


@dataclass(frozen=True)
class ScenarioFlight:
    """What :func:`fly_scenario` flew: the three flights merged, and what they were flown with.

    Attributes
    ----------
    data : cosim.sim.flight_table.FlightTable
        The merged time series, one row per controller tick: ``time_s`` (s), the airframe's
        ``plant.*``, ``cmd.*``, ``ctrl.*``, ``meas.*``, ``ref.*`` and lock-step ``linear.*``
        columns, and the twins' ``nominal.*`` and ``linear_cl.*`` (angles in rad, rates in rad/s,
        speeds in m/s, altitude in m; NaN where a twin stopped early). ``table`` is the same as a
        pandas DataFrame, built at its first use (a run itself reads ``data``, without pandas).
    outcome : Outcome
        How the airframe flight ended (the run's status).
    twins : dict
        ``"nominal"`` (fault-free airframe) and ``"linear_cl"`` (closed-loop linear model) ->
        Outcome.
    trim, trim_twin : cosim.plants.actuators.TrimPoint
        The airframe's trim, and the fault-free twin's (equal unless the trim is not reproducible).
    twin_reused : bool
        The fault-free twin was taken from the :class:`TwinCache` instead of flown.
    design : dict
        The design flown, in its JSON form (``design.json``).
    design_source : str
        Where the design came from (an artifact path or ``build_design(<gains>)``).
    airframe_info, linear_info : dict
        What the airframe and the linear plant say about themselves (model, files, versions).
    surface_limits : dict
        Surface -> its limits as flown (``min_rad``, ``max_rad``, ``rate_limit_rad_s``, ``lag_s``).
    monitor : cosim.sim.loop.Monitor
        The envelope monitor the three flights were checked against.
    controller : dict
        The law flown: ``mode``, ``rho``, ``delta``, ``rate_hz`` (Hz), ``discretization``.
    """

    data: FlightTable
    outcome: Outcome
    twins: dict
    trim: object
    trim_twin: object
    twin_reused: bool
    design: dict
    design_source: str
    airframe_info: dict
    linear_info: dict
    surface_limits: dict
    monitor: Monitor
    controller: dict

    @functools.cached_property
    def table(self):
        """The merged time series as a ``pandas.DataFrame`` (built once, from ``data``)."""
        return self.data.to_pandas()

    def twin_outcomes(self):
        """The twins' outcomes as plain dicts (as in metrics.json and manifest.json)."""
        return {name: outcome.as_dict() for name, outcome in self.twins.items()}


@dataclass(frozen=True)
class _Airframe:
    """The airframe flight and the blocks it was flown with (the later flights take its trim and
    controller, and the closed-loop linear plant with its faults)."""

    flight: object
    blocks: AirframeBlocks

    @property
    def trim(self):
        return self.blocks.trim

    @property
    def controller(self):
        return self.blocks.controller


def _fly_airframe(plan, monitor, bar, notify=None):
    """Trim the airframe, build and check its blocks (:meth:`FlightPlan.airframe_blocks`), fly it
    with the faults and the lock-step linear prediction alongside. ``notify(kind, value)``: a
    contained run's child telling its parent the blocks, then the flight
    (:mod:`cosim.runs.contained`)."""
    with plan.airframe() as plant:
        blocks = plan.airframe_blocks(plant)
        if notify is not None:
            from cosim.runs.contained import blocks_info

            notify("blocks", blocks_info(plan, blocks))
        flight = plan.fly(
            plant,
            blocks.controller,
            blocks.trim,
            faults=blocks.faults,
            lockstep=blocks.lockstep,
            monitor=monitor,
            progress=bar.flight("airframe"),
        )
    if notify is not None:
        notify("airframe", flight)
    return _Airframe(flight=flight, blocks=blocks)


def _fly_twin(plan, airframe, monitor, bar):
    """The fault-free twin: the airframe trimmed afresh and flown without faults. Returns
    ``(trim, Flight)``."""
    with plan.airframe() as plant:
        trim_twin = plan.trim(plant)
        # The controller is immutable (each flight's state is a context of its own): reuse it when
        # the twin trimmed to the same point, as JSBSim's trim is deterministic.
        twin_controller = (
            airframe.controller if trim_twin == airframe.trim else plan.build_controller(trim_twin)
        )
        nominal = plan.fly(
            plant,
            twin_controller,
            trim_twin,
            monitor=monitor,
            progress=bar.flight("fault-free twin"),
        )
    return trim_twin, nominal


def _fly_linear_twin(plan, airframe, monitor, bar):
    """The closed-loop linear twin: the linear model with the airframe's actuators and faults.
    Returns ``(Flight, linear plant info)``."""
    lin = airframe.blocks.linear
    with lin:
        linear_cl = plan.fly(
            lin,
            airframe.controller,
            airframe.trim,
            faults=airframe.blocks.linear_faults,
            monitor=monitor,
            progress=bar.flight("linear twin"),
        )
        return linear_cl, lin.airframe_info()


def _outcome(flight):
    return Outcome(status=flight.status, reason=flight.reason, time_s=flight.stop_time_s)


def fly_scenario(scenario, progress=None, design=None, twins=None, plan=None):
    """Assemble (unless ``plan`` is given) and fly the three flights; nothing is written.

    ``design``: the :class:`~cosim.runs.assemble.Design` of this scenario when the caller has it
    already (a campaign builds it once for all its runs); by default it is loaded here. ``plan``:
    the scenario's :class:`~cosim.runs.assemble.FlightPlan`, when the caller assembled it.

    ``twins``: a :class:`TwinCache` to take the fault-free twin from (when it holds one with the
    same :func:`twin_key`) and to store it in; ``ScenarioFlight.twin_reused`` says which happened.
    None (the default) flies the twin every time.

    Returns
    -------
    ScenarioFlight

    Raises
    ------
    ScenarioError
        A block that cannot fly (:func:`cosim.runs.assemble.assemble`), a fault the airframe cannot
        apply (before any flight starts).
    TrimError
        The airframe cannot be trimmed at the scenario's initial condition.

    A controller that is user code (a class, an FMU, a nonlinear system function) is assembled and
    flown in a forked child process (:mod:`cosim.runs.contained`), so the code ending its process
    is a failed run, not the caller's end; the paper's law and a linear system fly here.
    """
    from cosim.runs import contained

    if contained.applies(scenario):
        flown = contained.fly_scenario(
            scenario,
            lambda notify: fly_in_process(scenario, progress, design, twins, plan, notify),
            keep_twin=None if twins is None else lambda entry: twins.put(*entry),
        )
        return _lost_flight(flown) if isinstance(flown, contained.Lost) else flown
    return fly_in_process(scenario, progress, design, twins, plan)


def _lost_flight(lost):
    """The failed ScenarioFlight of a contained run whose process ended mid-run
    (:class:`cosim.runs.contained.Lost`): the airframe's rows kept, the twins not flown (their
    columns NaN, their outcomes saying why)."""
    info, table = lost.info, lost.table
    not_flown = Outcome(RunStatus.FAILED, f"not flown: the run's process ended ({lost.how})", 0.0)
    nan = np.full(len(table), np.nan)
    for prefix in ("nominal", "linear_cl"):
        for name in TWIN_SIGNALS:
            if name != "sigma" or "ctrl.sigma" in table:
                table[f"{prefix}.{name}"] = nan
        for surface in SURFACES:
            table[f"{prefix}.cmd_{surface}_rad"] = nan
    return ScenarioFlight(
        data=table,
        outcome=lost.outcome,
        twins={"nominal": not_flown, "linear_cl": not_flown},
        trim=info["trim"],
        trim_twin=info["trim"],
        twin_reused=False,
        design=info["design_json"],
        design_source=info["design_source"],
        airframe_info=info["airframe_info"],
        linear_info=info["linear_info"],
        surface_limits=info["surface_limits"],
        monitor=Monitor(),
        controller=info["controller"],
    )


def fly_in_process(scenario, progress=None, design=None, twins=None, plan=None, notify=None):
    """:func:`fly_scenario` in this process, whatever the controller (``notify``: a contained
    run's child reporting to its parent; a test that counts what this process did)."""
    plan = assemble(scenario, design) if plan is None else plan
    if progress is None:
        progress = interactive()
    bar = Progress(bool(progress), 3 * scenario.duration_s, plan.ctrl_rate_hz)
    monitor = Monitor()
    try:
        airframe = _fly_airframe(plan, monitor, bar, notify)
        key = twin_key(scenario, plan.design.json) if twins is not None else None
        cached = twins.get(key) if twins is not None else None
        if cached is not None:
            trim_twin, nominal = cached
        else:
            trim_twin, nominal = _fly_twin(plan, airframe, monitor, bar)
            if twins is not None:
                twins.put(key, trim_twin, nominal)
                if notify is not None:  # a contained child: the parent's cache keeps it
                    notify("twin", (key, trim_twin, nominal))
        linear_cl, linear_info = _fly_linear_twin(plan, airframe, monitor, bar)
    finally:
        bar.close()

    table = airframe.flight.data
    _twin_columns(table, nominal, "nominal")
    _twin_columns(table, linear_cl, "linear_cl")
    controller = airframe.controller
    return ScenarioFlight(
        data=table,
        outcome=_outcome(airframe.flight),
        twins={"nominal": _outcome(nominal), "linear_cl": _outcome(linear_cl)},
        trim=airframe.trim,
        trim_twin=trim_twin,
        twin_reused=cached is not None,
        design=plan.design.json,
        design_source=plan.design.source,
        airframe_info=airframe.blocks.airframe_info,
        linear_info=linear_info,
        surface_limits=airframe.blocks.surface_limits,
        monitor=monitor,
        controller=describe(controller, scenario.controller),
    )


def fly_and_score(scenario, progress=None, design=None, twins=None, plan=None):
    """Fly ``scenario`` (:func:`fly_scenario`, ``twins`` its :class:`TwinCache` or None) and compute
    its metrics; nothing is written.

    Returns
    -------
    (flown, metrics) : ScenarioFlight, dict
        What :func:`fly_scenario` returns, and the metrics as in ``metrics.json``.
    """
    from cosim.analysis.metrics import compute_metrics

    flown = fly_scenario(scenario, progress=progress, design=design, twins=twins, plan=plan)
    metrics = compute_metrics(
        flown.data,
        scenario,
        flown.outcome.as_dict(),
        surface_limits=flown.surface_limits,
        twins=flown.twin_outcomes(),
    )
    metrics["twins"] = flown.twin_outcomes()
    return flown, metrics


def run_scenario(
    scenario,
    out_dir=None,
    progress=None,
    write_report=True,
    design=None,
    twins=None,
    force=False,
    plan=None,
):
    """Fly ``scenario`` and write its run folder.

    Parameters
    ----------
    scenario : cosim.config.scenario.Scenario
    out_dir : path, optional
        The run folder; default ``reports/runs/<scenario name>``. Checked before anything flies
        (:func:`cosim.infra.outputs.check_output_dir`): a previous run folder is replaced, a folder
        that is not the harness's own is refused.
    progress : bool, optional
        Show a progress bar; default: only when stderr is a terminal and this is not a worker
        process.
    write_report : bool
        Also write ``report.html``.
    design : cosim.runs.assemble.Design, optional
        The scenario's design, when the caller has built it already.
    twins : TwinCache, optional
        Fault-free twins to reuse (see :func:`fly_scenario`); the manifest records whether the twin
        was reused. None: the twin is flown.
    force : bool
        Write into a folder that is not a run folder of the harness, file by file, keeping every
        other file in it.
    plan : cosim.runs.assemble.FlightPlan, optional
        The scenario assembled, when the caller has it (the bench times exactly this).

    Returns
    -------
    RunResult
        A diverged run still returns (status ``RunStatus.DIVERGED``) with its folder written; a bad
        input, a trim failure or an interruption raises and leaves no folder.
    """
    run_dir = Path(out_dir) if out_dir is not None else default_run_dir(scenario)
    mode = check_output_dir(run_dir, "run", force=force)
    flown, metrics = fly_and_score(
        scenario, progress=progress, design=design, twins=twins, plan=plan
    )
    manifest = build_manifest(scenario, flown)
    write_run_folder(run_dir, mode, flown, metrics, manifest, write_report=write_report)
    return RunResult(
        status=flown.outcome.status, reason=flown.outcome.reason, metrics=metrics, run_dir=run_dir
    )
