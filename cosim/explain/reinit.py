"""The re-initialized linear prediction: the paper's model restarted from the airframe's state every
H s.

The lock-step prediction (``linear.*``) runs open loop from t = 0, so its error grows through the
lightly damped phugoid whatever its cause. Restarted from the airframe's recorded state at t = 0, H,
2H, ... and driven in between by the airframe's surface positions and EPR (and the paper's fault
model, as the lock-step one), its gap is the model's local error over H seconds, told apart from
drift.

Sampling: the model steps at the plant rate; the positions are the recorded ones per controller
tick, held over the tick's frames (exactly the frames' when the rates are equal, as in every shipped
scenario). The prediction is recorded per tick; the value at a restart tick is the end of the
segment before it (at the restart itself the gap is zero by construction).
"""

import numpy as np

from cosim.config.names import OUTPUT_NAMES

#: The signals the re-initialized prediction is compared in (the lock-step model has no surfaces).
REINIT_SIGNALS = ("fpa_rad", "alpha_rad", "vtas_mps")


class _ChangeLog:
    """The fault block's view of a plant that only notes the aerodynamic changes (frame, hook,
    args)."""

    def __init__(self, plant):
        self._plant = plant
        self.frame = 0
        self.changes = []

    def surface_limits(self, surface):
        return self._plant.surface_limits(surface)

    def set_stuck(self, surface, stuck):
        pass  # the recorded positions carry a stuck surface

    def set_effectiveness(self, surface, k):
        self.changes.append((self.frame, "set_effectiveness", (surface, k)))

    def set_damage(self, fraction):
        self.changes.append((self.frame, "set_damage", (fraction,)))


def _aero_changes(scenario, table, plant, ratio):
    """The paper-model fault changes of the run, found by replaying its fault block over the
    recorded controller commands and positions (the airframe's frame of each change)."""
    from cosim.sim.faults import FaultHooks

    faults = FaultHooks(scenario.faults)
    if not len(faults):
        return []
    faults.validate(plant)
    log = _ChangeLog(plant)
    commands = table[["ctrl.elevator_rad", "ctrl.stabilizer_rad", "ctrl.epr"]].to_numpy()
    positions = table[["plant.elevator_rad", "plant.stabilizer_rad"]].to_numpy()
    times = table["time_s"].to_numpy()
    for k in range(len(table)):
        log.frame = k * ratio
        faults.apply(float(times[k]), commands[k], positions[k], log)
    return log.changes


def reinitialized_prediction(scenario, table, design, trim, horizon_s):
    """The linear model restarted from the airframe's state every ``horizon_s``.

    Parameters
    ----------
    scenario : cosim.config.scenario.Scenario
    table : pandas.DataFrame
        The run's merged time series (``timeseries.parquet``).
    design : dict
        The run's design (``A_p``, ``B_p``, ``A_delta``).
    trim : cosim.plants.actuators.TrimPoint
        The airframe's trim.
    horizon_s : float
        H (s): a whole number of controller periods, at least one.

    Returns
    -------
    (signals, segments) : dict, int
        :data:`REINIT_SIGNALS` -> ndarray per tick (NaN past the airframe's last row), and the
        number of segments flown.
    """
    from cosim.runs.assemble import Design, assemble

    ctrl_rate = scenario.timing.controller_rate_hz
    ratio = scenario.timing.plant_rate_hz // ctrl_rate
    horizon_ticks = max(1, round(horizon_s * ctrl_rate))
    plant = assemble(scenario, Design(design, {}, "the run's design.json")).linear(trim)
    airframe = table[[f"plant.{name}" for name in OUTPUT_NAMES]].to_numpy()
    n = len(table)
    frame_pos = np.repeat(airframe[:-1, 6:9], ratio, axis=0)
    pending = sorted(_aero_changes(scenario, table, plant, ratio), key=lambda c: c[0])
    index = [OUTPUT_NAMES.index(name) for name in REINIT_SIGNALS]
    predicted = np.full((n, len(index)), np.nan)
    if n:
        predicted[0] = airframe[0, index]
    segments = 0
    for start in range(0, n - 1, horizon_ticks):
        end = min(start + horizon_ticks, n - 1)
        a, b = start * ratio, end * ratio
        while pending and pending[0][0] < a:  # changes before this segment: its fault state
            _, hook, args = pending.pop(0)
            getattr(plant, hook)(*args)
        inside = []
        while pending and pending[0][0] < b:
            frame, hook, args = pending.pop(0)
            inside.append((frame - a, hook, args))
        plant.restart(airframe[start])
        out = plant.replay(frame_pos[a:b], inside)
        predicted[start + 1 : end + 1] = out[ratio::ratio][:, index]
        segments += 1
    return {name: predicted[:, i] for i, name in enumerate(REINIT_SIGNALS)}, segments
