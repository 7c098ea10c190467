"""The assumption ladder's flights: one plant per rung, from the paper's design model to the full
airframe.

Effects (issue 14), in ladder order; each rung adds one to the rung below it:

======================  ===========================================================================
``design_model``        the paper's linear model, no actuator dynamics or limits (the first rung)
``actuator_dynamics``   + the actuators' lags (surfaces and EPR) ``actuator_limits``     + rate and
position limits: the linear model as the ``linear_cl`` twin flies it ``rigid_body``          the
JSBSim airframe with density, thrust lapse and aerodynamics held about trim
                        and the paper's fault model
``atmosphere``          + density, speed of sound and thrust varying with altitude
``aero_nonlinearity``   + the aerodynamic tables away from trim
``fault_model``         + the airframe's physical faults: the full airframe, the run's own flight
======================  ===========================================================================

Two views. *Closed loop*: every rung flown by the run's controller with its reference, faults and
noise seed. *Lock-step*: every rung driven open loop by the run's controller commands through the
same faults and actuators, so its surface positions and EPR are the airframe's (checked: the
``drive_error`` of a rung); the actuator rungs do not apply, and the first rung is the run's own
``linear.*`` prediction. Besides the ladder, *one at a time*: the full airframe with one effect
removed.

A :class:`RungTask` holds everything its flight needs (picklable: it crosses to worker processes or
Dask workers); :func:`fly_rung` flies it and returns the rung's signals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Issue 14's effects in ladder order (design model -> full airframe).
EFFECTS = (
    "actuator_dynamics",
    "actuator_limits",
    "rigid_body",
    "atmosphere",
    "aero_nonlinearity",
    "fault_model",
)
#: The effects that live in the actuators: they do not apply to the lock-step view, which is driven
#: by the airframe's own surface positions.
ACTUATOR_EFFECTS = ("actuator_dynamics", "actuator_limits")
#: The first rung: the paper's design model.
DESIGN_MODEL = "design_model"
#: Rungs on the linear plant (below ``rigid_body``) and the linear switches that remove what they
# lack.
_LINEAR_RUNGS = {
    DESIGN_MODEL: {"no_actuator_lag": True, "no_actuator_limits": True},
    "actuator_dynamics": {"no_actuator_limits": True},
    "actuator_limits": {},
}
#: The signals compared per rung, recorded under ``<prefix>.<signal>`` (rad, m/s, absolute).
SIGNALS = ("fpa_rad", "alpha_rad", "vtas_mps", "elevator_rad", "stabilizer_rad")


def removed_above(rung):
    """The airframe effects a JSBSim rung lacks: every effect above it on the ladder."""
    return EFFECTS[EFFECTS.index(rung) + 1 :]


@dataclass(frozen=True)
class RungTask:
    """One flight of the ladder.

    Attributes
    ----------
    label : str
        Its column prefix: ``closed_loop.<rung>``, ``closed_loop_without.<effect>``,
        ``lock_step.<rung>`` or ``lock_step_without.<effect>``.
    plant : str
        ``"linear"`` or ``"jsbsim"``.
    switches : tuple
        ``((switch, bool), ...)`` for the plant's ``ladder=``.
    scenario : cosim.config.scenario.Scenario
        What the run flew.
    design : dict
        The run's design (arrays).
    trim : dict
        The run's trim (``TrimPoint.to_dict()``): the linear rungs' operating point.
    commands : ndarray or None
        Lock-step: the run's controller commands per tick (n_ticks, 3: elevator rad, stabilizer rad,
        EPR), replayed through the faults and actuators; None flies the controller (closed loop).
    """

    label: str
    plant: str
    switches: tuple
    scenario: object
    design: dict
    trim: dict
    commands: object = None


@dataclass(frozen=True)
class RungResult:
    """A rung's flight: ``status`` ("ok", "diverged", "failed"), ``reason``, ``stop_time_s`` (s),
    ``signals`` (name -> ndarray per controller tick, NaN after the flight stopped), ``trim_error``
    (largest difference of the rung's trim from the run's, in rad or m/s; None for the linear rungs)
    and ``wall_s`` (s)."""

    label: str
    status: str
    reason: str
    stop_time_s: float
    signals: dict
    trim_error: float | None
    wall_s: float


def closed_loop_tasks(scenario, design, trim):
    """The closed-loop ladder's flights (every rung but the last, which is the run's own flight) and
    the one-at-a-time flights (the full airframe without each removable effect)."""
    tasks = [
        RungTask(f"closed_loop.{rung}", "linear", tuple(sorted(sw.items())), scenario, design, trim)
        for rung, sw in _LINEAR_RUNGS.items()
    ]
    tasks += [
        RungTask(
            f"closed_loop.{rung}", "jsbsim", _switches(removed_above(rung)), scenario, design, trim
        )
        for rung in ("rigid_body", "atmosphere", "aero_nonlinearity")
    ]
    tasks += [
        RungTask(
            f"closed_loop_without.{effect}", "jsbsim", _switches((effect,)), scenario, design, trim
        )
        for effect in EFFECTS
        if effect != "rigid_body"
    ]
    return tasks


def lock_step_tasks(scenario, design, trim, commands):
    """The lock-step ladder's JSBSim flights and its one-at-a-time flights, driven by
    ``commands``."""
    tasks = [
        RungTask(
            f"lock_step.{rung}",
            "jsbsim",
            _switches(removed_above(rung)),
            scenario,
            design,
            trim,
            commands,
        )
        for rung in ("rigid_body", "atmosphere", "aero_nonlinearity")
    ]
    tasks += [
        RungTask(
            f"lock_step_without.{effect}",
            "jsbsim",
            _switches((effect,)),
            scenario,
            design,
            trim,
            commands,
        )
        for effect in EFFECTS[3:]
    ]
    return tasks


def _switches(removed):
    from cosim.plants.jsbsim_plant import ladder_switches

    return tuple(sorted(ladder_switches(removed).items()))


class ReplayController:
    """Plays back recorded commands, one row per tick: the lock-step rungs' "controller".

    Reads no signal, so no sensor noise is drawn; absolute commands (elevator rad, stabilizer rad,
    EPR).
    """

    input_names = ()
    diagnostic_names = ()

    def __init__(self, commands, rate_hz):
        self.rate_hz = int(rate_hz)
        self._commands = np.asarray(commands, dtype=float).tolist()

    def new_context(self, inputs0):
        return _Replay(self._commands)


class _Replay:
    def __init__(self, commands):
        self._commands = commands
        self._k = 0

    def step(self, t_s, inputs):
        row = self._commands[min(self._k, len(self._commands) - 1)]
        self._k += 1
        return row

    def close(self):
        pass


def fly_rung(task):
    """Fly one :class:`RungTask`; returns its :class:`RungResult`. Runs in a worker process.

    Raises what the run's own flight would raise (a trim failure, a fault the plant refuses): the
    run flew, so these mean the rung's plant differs from the run's, which is the caller's to
    report.
    """
    import time

    from cosim.plants.actuators import TrimPoint
    from cosim.runs.assemble import Design, assemble

    start = time.perf_counter()
    scenario = task.scenario
    plan = assemble(scenario, Design(task.design, {}, "the run's design.json"))
    n_ticks = scenario.n_control_steps + 1
    run_trim = TrimPoint(**task.trim)
    switches = dict(task.switches)
    trim_error = None
    plant = (
        plan.linear(run_trim, ladder=switches)
        if task.plant == "linear"
        else plan.airframe(ladder=switches)
    )
    with plant:
        trim = run_trim if task.plant == "linear" else plan.trim(plant)
        if task.plant != "linear":
            trim_error = max(
                abs(getattr(trim, k) - getattr(run_trim, k))
                for k in (
                    "vtas_mps",
                    "alpha_rad",
                    "theta_rad",
                    "elevator_rad",
                    "stabilizer_rad",
                    "epr",
                )
            )
        faults = plan.faults(plant)
        if task.commands is None:
            # the run's controller, seeing what it saw: its noise, its input filter
            controller, sensors = plan.build_controller(trim), True
        else:
            controller, sensors = ReplayController(task.commands, plan.ctrl_rate_hz), False
        flight = plan.fly(plant, controller, trim, faults=faults, sensors=sensors)
    table = flight.data  # the columns as numpy arrays (no pandas in a rung's worker)
    signals = {}
    for name in SIGNALS:
        values = np.full(n_ticks, np.nan)
        column = table[f"plant.{name}"]
        values[: len(column)] = column
        signals[name] = values
    return RungResult(
        label=task.label,
        status=str(flight.status),
        reason=flight.reason,
        stop_time_s=flight.stop_time_s,
        signals=signals,
        trim_error=trim_error,
        wall_s=time.perf_counter() - start,
    )
