"""One assembly before anything flies: a scenario's blocks, built and checked once.

:func:`assemble` turns a parsed scenario (values and file hashes only) into a :class:`FlightPlan`:
the design (its artifact read, or synthesized), the controller loaded and checked once (an FMU's
check plan, a user's class constructed: :func:`cosim.controllers.kinds.prepare_controller`), the
input filter checked against what that controller reads, the FPA reference series, the sensor
noise, and the run's memory estimate from the loop's row layout. The plants, the trim, the faults
and the controller about a trim are built by the plan's methods, the same way for every flight.

Everything that flies a scenario flies a plan: the run's three flights (:mod:`cosim.runs.runner`),
the assumption ladder's rungs (:mod:`cosim.explain.ladder`), the bench
(:mod:`cosim.benchmark.bench`), the FMU export (:mod:`cosim.runs.fmu_export`), the campaign worker
and the nightly. A new scenario key therefore touches its table model and this module, nothing
else.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from cosim.controllers.kinds import prepare_controller
from cosim.infra.errors import ScenarioError
from cosim.infra.units import RAD_PER_DEG
from cosim.plants.linear_plant import LinearPlant
from cosim.sim.loop import fly, measured_of, recorded_widths

#: The pitch surfaces whose limits a run records.
SURFACES = ("elevator", "stabilizer")
#: A run may take at most this fraction of the machine's physical memory: the rest is left for the
#: system, other runs and the report.
RUN_MEMORY_FRACTION = 0.5
#: What a run's process holds besides its arrays (imports, three JSBSim instances, the design):
#: measured peak RSS 262 MiB for nominal.toml's 60 s run, whose arrays the estimate puts at 18 MiB.
RUN_PROCESS_BYTES = 256 * 2**20


#: What a flight imports on its first run: the flight's table writer (pyarrow; no pandas, see
#: :mod:`cosim.sim.flight_table`, and no scipy.linalg, whose ZOHs come from their disk cache,
#: :mod:`cosim.infra.discretize`), the airframe, faults, references, metrics, the design artifact.
FLIGHT_MODULES = (
    "pyarrow.parquet",
    "cosim.analysis.metrics",
    "cosim.config.scenario",
    "cosim.design.artifact",
    "cosim.plants.jsbsim_plant",
    "cosim.runs.runner",
    "cosim.sim.faults",
    "cosim.sim.references",
)


def import_flight_code():
    """Import :data:`FLIGHT_MODULES` (a worker at its start; a contained run before its fork, so
    its children do not each import them again). Later calls cost a dict lookup each."""
    import importlib

    for name in FLIGHT_MODULES:
        importlib.import_module(name)


class Design(NamedTuple):
    """The design a scenario flies: ``arrays`` (matrices as numpy arrays, for the controller and the
    linear plants), ``json`` (its JSON form, ``design.json``) and ``source`` (an artifact path or
    ``build_design(<gains>...)``). A plain triple, so it pickles to a campaign's workers."""

    arrays: dict
    json: dict
    source: str


def design_key(scenario):
    """What decides the design a scenario flies: ``("artifact", path)`` or ``("gains", name)``, the
    allocation weights, the gain bound and the design options (issue 20:
    :attr:`~cosim.config.scenario.Scenario.design_options`) appended when the scenario sets them.

    Runs with equal keys fly the same design, so a campaign builds each key's design once.
    """
    path = scenario.artifact_path()
    if path is not None:
        return ("artifact", str(path))
    weights, bound = scenario.allocation_weights, scenario.gain_bound
    key = (
        ("gains", scenario.design_gains)
        if weights is None
        else ("gains", scenario.design_gains, weights)
    )
    key = key if bound is None else key + (("gain_bound", bound),)
    return key + tuple(sorted(scenario.design_options.items()))


def load_design(scenario):
    """The design the scenario flies (a :class:`Design`): its artifact file, or
    ``build_design(gains, <the scenario's weights, bound and design options>)``; a synthesis the
    scenario's choices leave without a solution is a ScenarioError naming the key."""
    import json

    from cosim.design.artifact import load_artifact

    path = scenario.artifact_path()
    if path is not None:
        with open(path, encoding="utf-8") as fh:
            as_json = json.load(fh)
        return Design(load_artifact(path), as_json, str(path))
    from cosim.design import build_design
    from cosim.design.lmi import SynthesisError

    gains, weights, bound = scenario.design_gains, scenario.allocation_weights, scenario.gain_bound
    kwargs = {}
    if weights is not None:
        kwargs["allocation_weights"] = weights
    if bound is not None:
        kwargs["gain_bound"] = bound
    kwargs.update(scenario.design_options)
    try:
        design = build_design(gains, **kwargs)
    except SynthesisError as exc:
        # A bound too tight, weights or options inside their bounds that the solver cannot meet,
        # are the scenario's choice: one line naming the key, like any bad value (so is any
        # synthesis that fails).
        key, what = _unsolved(kwargs)
        raise ScenarioError(
            scenario.source, key, f"no synthesized design with {what}: {exc}"
        ) from None
    shown = "".join(
        f", {k}={list(v) if k == 'allocation_weights' else v!r}" for k, v in kwargs.items()
    )
    source = f"build_design({gains!r}{shown})"
    data = design.data if hasattr(design, "data") else dict(design)
    return Design(data, design.to_dict(), source)


def _unsolved(kwargs):
    """``(key, what)`` of a synthesis the scenario's choices leave without a solution: the most
    specific key that asked for it, so the failure is one line naming it, like any bad value."""
    if "gain_bound" in kwargs:
        return "controller.gain_bound", f"||F||_2 <= {kwargs['gain_bound']:g}"
    if "airspeed_gain_bound" in kwargs:
        bound = kwargs["airspeed_gain_bound"]
        return "controller.airspeed_gain_bound", f"|(F + GCA) H e_V| <= {bound:g}"
    if "gamma_slack" in kwargs:
        return "controller.gamma_slack", f"gamma_slack {kwargs['gamma_slack']:g}"
    if "allocation_weights" in kwargs:
        weights = list(kwargs["allocation_weights"])
        return "controller.allocation_weights", f"allocation weights {weights}"
    return "controller.gains", "these design options"


@dataclass(frozen=True)
class FlightPlan:
    """A scenario's blocks, checked: what every flight of it is built from and flown with.

    Attributes
    ----------
    scenario : cosim.config.scenario.Scenario
    design : Design
    controller : cosim.controllers.kinds.ControllerRecipe
        The controller loaded and checked once; :meth:`build_controller` makes it about a trim.
    reference : ndarray (n_ticks,)
        The absolute FPA reference per controller tick (rad).
    noise : cosim.config.scenario.NoiseSpec or None
        The sensor errors, None when the measurements are the plant outputs.
    ctrl_rate_hz : int
        The controller rate (Hz); the loop records one row per controller tick.
    input_filter_hz : float or None
        Cutoff (Hz) of the loop's first-order filter on the controller's measured inputs.
    input_filter_signals : tuple or None
        The measured signals it filters (None: every one the controller reads).
    airspeed_filter_tau_s : float or None
        ``[controller] airspeed = "complementary"``: the complementary airspeed filter's time
        constant (s); None: the controller reads the air data.
    accel_noise : tuple or None
        With the filter: the along-track accelerometer's (noise m/s^2, bias m/s^2, seed).
    run_bytes : int
        The run's peak memory estimate (bytes, process included; :func:`estimate_run_bytes`).
    """

    scenario: object
    design: Design
    controller: object
    reference: np.ndarray
    noise: object
    ctrl_rate_hz: int
    input_filter_hz: float | None
    input_filter_signals: tuple | None
    airspeed_filter_tau_s: float | None
    accel_noise: tuple | None
    run_bytes: int

    # -- blocks ----------------------------------------------------------------------------------

    def airframe(self, ladder=None):
        """The scenario's airframe (untrimmed): its rates, actuators, turbulence and engine lag.

        ``ladder``: the assumption ladder's switches (``JSBSimPlant(ladder=...)``); None is the full
        airframe.
        """
        from cosim.plants.jsbsim_plant import JSBSimPlant

        sc = self.scenario
        turbulence = None if sc.turbulence is None else sc.turbulence.as_plant_dict()
        return JSBSimPlant(
            aircraft=sc.airframe,
            rate_hz=sc.timing.plant_rate_hz,
            actuators=sc.actuator_overrides() or None,
            turbulence=turbulence,
            epr_lag_s=sc.engine_lag_s,
            ladder=ladder,
        )

    def linear(self, trim, rate_hz=None, ladder=None):
        """The paper's linear model about ``trim`` with the scenario's actuators and engine lag,
        stepped at ``rate_hz`` (default: the scenario's plant rate); ``ladder``: its switches."""
        sc = self.scenario
        return LinearPlant(
            self.design.arrays,
            trim,
            sc.timing.plant_rate_hz if rate_hz is None else rate_hz,
            actuators=sc.actuator_overrides() or None,
            epr_lag_s=sc.engine_lag_s,
            ladder=ladder,
        )

    def trim(self, plant):
        """Trim ``plant`` at the scenario's initial condition; a failure names the scenario file
        and its keys."""
        return trim_airframe(plant, self.scenario)

    def faults(self, plant=None):
        """Fresh fault hooks of the scenario, checked on ``plant`` when given (a fault the plant
        cannot apply is a ScenarioError before anything flies)."""
        from cosim.sim.faults import FaultHooks

        hooks = FaultHooks(self.scenario.faults)
        if plant is not None:
            hooks.validate(plant)
        return hooks

    def build_controller(self, trim):
        """The scenario's controller about ``trim``; with ``rho_authority`` its rho (the adaptive
        rho's cap) is sized about ``trim`` first (:func:`sized_rho`)."""
        recipe = self.controller
        if getattr(recipe.spec, "rho_authority", None) is not None:
            rho = sized_rho(self.design.arrays, trim, self.scenario)
            recipe = replace(recipe, spec=replace(recipe.spec, rho=rho))
        return recipe.build(trim)

    def airframe_blocks(self, plant):
        """Trim the airframe ``plant`` and build what its flight and the linear twin's need, every
        fault checked on both plants before anything flies (a :class:`AirframeBlocks`)."""
        trim = self.trim(plant)
        faults = self.faults(plant)
        linear = self.linear(trim)
        linear_faults = self.faults(linear)  # the linear twin's faults refused now too
        return AirframeBlocks(
            trim=trim,
            faults=faults,
            lockstep=self.linear(trim, rate_hz=plant.rate_hz),
            controller=self.build_controller(trim),
            linear=linear,
            linear_faults=linear_faults,
            surface_limits={s: plant.surface_limits(s) for s in SURFACES},
            airframe_info=plant.airframe_info(),
        )

    # -- flying ----------------------------------------------------------------------------------

    def fly(
        self,
        plant,
        controller,
        trim,
        *,
        faults=None,
        lockstep=None,
        monitor=None,
        progress=None,
        sensors=True,
    ):
        """One flight of ``plant`` under ``controller`` from ``trim`` with the scenario's reference
        and rate (:func:`cosim.sim.loop.fly`); ``sensors``: with the scenario's noise, input
        filter and complementary airspeed (False: the controller reads the plant's outputs, e.g.
        a replay of commands)."""
        from cosim.sim.loop import Monitor

        sensing = (
            {
                "noise": self.noise,
                "input_filter_hz": self.input_filter_hz,
                "input_filter_signals": self.input_filter_signals,
            }
            if sensors
            else {}
        )
        if sensors and self.airspeed_filter_tau_s is not None:
            sensing.update(
                airspeed_filter_tau_s=self.airspeed_filter_tau_s, accel_noise=self.accel_noise
            )
        return fly(
            plant,
            controller,
            self.reference,
            trim,
            controller_rate_hz=self.ctrl_rate_hz,
            faults=faults,
            lockstep=lockstep,
            monitor=Monitor() if monitor is None else monitor,
            progress=progress,
            **sensing,
        )


@dataclass(frozen=True)
class AirframeBlocks:
    """The blocks of a scenario's airframe flight (:meth:`FlightPlan.airframe_blocks`): its
    ``trim``, checked ``faults``, the ``lockstep`` linear model stepped at the plant's rate and the
    ``controller`` about the trim; the closed-loop ``linear`` twin with its ``linear_faults``; the
    airframe's ``surface_limits`` (surface -> limits as flown) and ``airframe_info``."""

    trim: object
    faults: object
    lockstep: object
    controller: object
    linear: object
    linear_faults: object
    surface_limits: dict
    airframe_info: dict


def assemble(scenario, design=None):
    """Build and check every block of ``scenario`` once, before anything flies.

    Parameters
    ----------
    scenario : cosim.config.scenario.Scenario
    design : Design or triple, optional
        The design when the caller has built it already (a campaign builds each design once); by
        default it is loaded here (:func:`load_design`).

    Returns
    -------
    FlightPlan

    Raises
    ------
    ScenarioError
        A controller that cannot fly (an FMU its mapping does not fit, a class that does not load or
        construct), an input filter naming a signal the controller does not read, a run too large
        for this machine's memory, design options (a gain bound, an airspeed feed-through bound,
        a gamma slack, allocation weights) the synthesis cannot meet.
    """
    from cosim.sim.references import reference_series

    rate_hz = scenario.timing.controller_rate_hz
    # The cheap checks first: a run too large for this machine is refused before its design is
    # built or its reference series allocated.
    recipe = prepare_controller(scenario.controller, None, rate_hz, scenario.source)
    measured = measured_of(recipe.input_names)
    run_bytes = RUN_PROCESS_BYTES + estimate_run_bytes(scenario, measured)
    _check_memory(scenario, run_bytes)
    _check_filter_signals(scenario, measured)
    design = load_design(scenario) if design is None else Design(*design)
    return FlightPlan(
        scenario=scenario,
        design=design,
        controller=replace(recipe, design=design.arrays),
        reference=reference_series(scenario.reference, 1.0 / rate_hz, scenario.n_control_steps + 1),
        noise=scenario.noise if scenario.noise.enabled else None,
        ctrl_rate_hz=rate_hz,
        input_filter_hz=scenario.input_filter_hz,
        input_filter_signals=scenario.input_filter_signals,
        **_airspeed_args(scenario),
        run_bytes=run_bytes,
    )


def _airspeed_args(scenario):
    """The complementary airspeed filter's plan fields (both None: the air data)."""
    c = scenario.controller
    if getattr(c, "airspeed", None) != "complementary":
        return {"airspeed_filter_tau_s": None, "accel_noise": None}
    from cosim.config.fields import DEFAULT_AIRSPEED_FILTER_TAU_S

    n = scenario.noise
    return {
        "airspeed_filter_tau_s": c.airspeed_filter_tau_s or DEFAULT_AIRSPEED_FILTER_TAU_S,
        "accel_noise": (n.along_track_accel_mps2, n.bias_along_track_accel_mps2, n.seed),
    }


def sized_rho(design, trim, scenario):
    """``rho_authority`` times the largest rho whose sliding term alone keeps every surface within
    its travel from ``trim`` (the scenario's actuators; :func:`cosim.design.options.rho_authority`):
    the fixed rho flown, or the cap of the adaptive one (rad of virtual control)."""
    from cosim.design.options import rho_authority
    from cosim.design.weights import allocation_split
    from cosim.plants.actuators import DEFAULT_ACTUATORS, with_overrides

    overrides = scenario.actuator_overrides()
    inputs = list(design["input_names"])  # "elevator_rad", "stabilizer_rad"
    surfaces = [name.removesuffix("_rad") for name in inputs]
    limits = [with_overrides(DEFAULT_ACTUATORS[s], overrides.get(s)) for s in surfaces]
    share = allocation_split(design)["u_per_v"]
    gains = [np.abs(np.asarray(share[name], dtype=float)) for name in inputs]
    split = design.get("allocation_split")
    if split is not None:  # the fast part of the stabilizer's share goes to the elevator, times k
        ie, i_s = surfaces.index("elevator"), surfaces.index("stabilizer")
        gains[ie] = gains[ie] + abs(float(split["k_stabilizer_to_elevator"])) * gains[i_s]
    trim_rad = [trim.elevator_rad if s == "elevator" else trim.stabilizer_rad for s in surfaces]
    full = rho_authority(gains, trim_rad, [(lim.min_rad, lim.max_rad) for lim in limits])
    return float(scenario.controller.rho_authority * full)


def trim_airframe(plant, scenario):
    """Trim at the scenario's initial condition; a failure names the scenario file and its keys."""
    from cosim.infra.errors import InputError, TrimError

    ini = scenario.initial
    try:
        return plant.trim(
            mass_kg=ini.mass_kg,
            vtas_mps=ini.vtas_mps,
            altitude_m=ini.altitude_m,
            fpa_rad=ini.fpa_deg * RAD_PER_DEG,
        )
    except InputError as exc:  # TrimError, or a value the airframe refuses (its empty mass)
        key = "initial" if isinstance(exc, TrimError) or not exc.key else f"initial.{exc.key}"
        condition = (
            f"mass_kg = {ini.mass_kg:g}, vtas_mps = {ini.vtas_mps:g}, "
            f"altitude_m = {ini.altitude_m:g}, fpa_deg = {ini.fpa_deg:g}"
        )
        raise TrimError(
            f"cannot trim at {condition}: {exc.reason}", source=scenario.source, key=key
        ) from None


def _check_filter_signals(scenario, reads):
    """Every signal ``controller.input_filter_signals`` names must be one of the measured signals
    the controller ``reads``."""
    names = scenario.input_filter_signals
    if names is None:
        return
    unread = [name for name in names if name not in reads]
    if unread:
        raise ScenarioError(
            scenario.source,
            "controller.input_filter_signals",
            f"{unread[0]!r} is not a measured signal this controller reads ({', '.join(reads)})",
        )


def estimate_run_bytes(scenario, measured=None):
    """Memory a run of ``scenario`` needs at its peak (bytes), its process aside, from the loop's
    row layout (:func:`cosim.sim.loop.recorded_widths`) and the merged table of the runner.

    Every recorded value is a float64 (8 bytes). Per controller tick and per flight (three flights:
    airframe, fault-free twin, closed-loop linear twin) the recorder row, the flight's table and the
    table's working arrays; the airframe flight's lock-step replay holds a few arrays per plant
    frame; the merged table gains the twins' columns, and writing it to parquet copies it once.
    Counted as if all were alive at once, so it errs high. ``measured``: the measured signals the
    controller reads (default: the paper's law's).
    """
    from cosim.config.names import LINEAR_NAMES, OBS_NAMES, OUTPUT_NAMES

    if measured is None:
        from cosim.controllers.ism_uio import IsmUioController

        measured = measured_of(IsmUioController.input_names)
    rows = scenario.n_control_steps + 1
    frames = scenario.n_control_steps * scenario.timing.plant_steps_per_control + 1
    n = len(OBS_NAMES)  # the design's states (the paper's: 5)
    # filt.* is recorded with the input filter, and with the complementary airspeed when the
    # controller reads an airspeed (cosim.sim.loop.fly)
    complementary = getattr(scenario.controller, "airspeed", None) == "complementary"
    filtered = scenario.input_filter_hz is not None or (complementary and "vtas_mps" in measured)
    widths = recorded_widths(
        measured=measured,
        noisy=scenario.noise.enabled,
        faulted=bool(scenario.faults),
        filtered=filtered,
        states=n,
        adaptive=getattr(scenario.controller, "adaptive_rho", False),
    )
    recorder, table = widths["recorder"], widths["table"]
    working = 4 * n  # the table's working arrays: the estimate twice, the true state, the error
    twin_signals = len(OUTPUT_NAMES) + 1  # cosim.runs.runner.TWIN_SIGNALS: outputs and sigma
    merged = table + len(LINEAR_NAMES) + 2 * twin_signals
    per_row = 3 * (recorder + table + working) + len(LINEAR_NAMES) + merged  # + merged: parquet
    # Replay: the frame positions (3), the model states (4), its outputs and the modal filters'
    # work.
    per_frame = 3 + 4 + len(OUTPUT_NAMES) + 2 * 4
    return 8 * (rows * per_row + frames * per_frame)


def physical_memory_bytes():
    """The machine's physical memory (bytes), or None where the system does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):
        return None


def _check_memory(sc, run_bytes):
    """Refuse a run whose memory estimate exceeds RUN_MEMORY_FRACTION of the physical memory."""
    total = physical_memory_bytes()
    if total is None:
        return
    if run_bytes > RUN_MEMORY_FRACTION * total:
        key = "scenario.duration_s"
        if any(k == key for k, _ in sc.overrides):
            key += " (override)"
        raise ScenarioError(
            sc.source,
            key,
            f"a run of {sc.duration_s:g} s at {sc.timing.plant_rate_hz} Hz "
            f"needs about {run_bytes / 2**30:.3g} GiB, more than {RUN_MEMORY_FRACTION:.0%} "
            f"of this machine's {total / 2**30:.3g} GiB of memory; shorten the run",
        )
