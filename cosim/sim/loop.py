"""The one fixed-step loop: owns time and the order of a step.

Time is ``t = k / plant_rate_hz`` from an integer frame counter ``k`` (never accumulated); the
controller runs every ``plant_rate_hz // controller_rate_hz`` frames. One controller tick, in order:

1. read the plant outputs at t (absolute);
2. measurements y = [q, V_tas, theta] (+ seeded sensor noise; then, when the scenario sets a cutoff,
   the first-order low-pass of :func:`_input_filter`); x_r is the controller's own state;
3. controller step with the reference at t -> commands;
4. faults between controller and plant (may override commands, call the plant's fault hooks; the
   aerodynamic ones, effectiveness and damage, are noted with their frame for the lock-step model);
5. record the row for t (plant, measurements, filtered measurements, commands, controller); the
   monitor judges outputs and
   commands, and a stop ends the run with this row kept;
6. ``plant.set_inputs``; then ``plant.step()`` for each plant frame until the next tick (the surface
   positions and EPR at each frame's start are kept when the plant rate is above the controller's).

The lock-step linear model is driven open loop by those positions, so it is computed after the
flight, frame by frame in effect (``LinearPlant.replay``: each frame advanced with the positions
read at its start, the noted fault changes applied at their frames), and recorded as ``linear.*``.

JSBSim's frame timing: a command written before ``step()`` moves the actuator within that frame but
reaches the rigid-body state one frame later (the integrator runs first in a JSBSim frame). The
positions read at the start of a frame are those that drive the state over the frame, which is why
the lock-step model is advanced with them. The linear plant copies this timing.

A monitor stops a run that leaves the envelope and says why; the data up to that moment are kept.
"""

import functools
import math
from dataclasses import dataclass

import numpy as np

from cosim.config.names import COMMAND_COLUMNS, LINEAR_NAMES
from cosim.controllers.protocol import MEASURED_SIGNALS
from cosim.infra import interrupts
from cosim.infra.errors import ControllerFailure, PlantFailure
from cosim.infra.outcomes import RunStatus
from cosim.infra.units import RAD_PER_DEG
from cosim.plants.interface import OUTPUT_NAMES
from cosim.sim.flight_table import FlightTable
from cosim.sim.record import Recorder

_OUT = {name: i for i, name in enumerate(OUTPUT_NAMES)}
_POS = slice(_OUT["elevator_rad"], _OUT["epr"] + 1)  # [elevator, stabilizer, epr]
_SURF = slice(_OUT["elevator_rad"], _OUT["stabilizer_rad"] + 1)
_I_Q, _I_VTAS, _I_THETA = _OUT["q_rad_s"], _OUT["vtas_mps"], _OUT["theta_rad"]
_I_ALPHA, _I_ALT = _OUT["alpha_rad"], _OUT["altitude_m"]
_LIN = [_OUT[name] for name in LINEAR_NAMES]


@dataclass(frozen=True)
class Monitor:
    """Stop conditions of a run. Values are envelope guards for the B747 at the design point, not a
    stall or structural model: leaving them means the flight is lost for the purpose of the harness.

    The loop asks :meth:`compile` once per run for the check it calls every tick; :meth:`check`
    is that same function. A monitor with other stop conditions overrides :meth:`compile`.
    """

    alpha_min_rad: float = (
        -10.0 * RAD_PER_DEG
    )  # end of the table's linear range on the negative side
    # The airframe's lift-curve table breaks at CL max "near 14-15 deg" (aircraft/b747_ftc/
    # aerodynamics.xml, aero/alpha-lift-rad); beyond 15 deg the wing is stalled.
    alpha_max_rad: float = 15.0 * RAD_PER_DEG
    altitude_min_m: float = 30.0  # ground contact imminent (runs start at ~600 m)
    vtas_max_mps: float = 180.0  # ~350 kt TAS at low altitude, above the B747's VMO
    vtas_min_mps: float = 40.0  # far below a flaps-20 stall speed (~65 m/s at 263 t)

    def compile(self):
        """This monitor's check as one function with its limits bound (the loop's per-tick call).

        Returns
        -------
        callable
            ``check(outputs, commands) -> str | None``: ``outputs`` (OUTPUT_NAMES order) and
            ``commands`` are sequences of floats; the reason the run must stop, or None. Inside
            the envelope it costs a few comparisons and one sum; the reason is worded only when
            a limit is crossed.
        """
        a_lo, a_hi = self.alpha_min_rad, self.alpha_max_rad
        h_lo, v_lo, v_hi = self.altitude_min_m, self.vtas_min_mps, self.vtas_max_mps
        isfinite, reason = math.isfinite, self._reason

        def check(outputs, commands):
            if (
                a_lo <= outputs[_I_ALPHA] <= a_hi
                and outputs[_I_ALT] >= h_lo
                and v_lo <= outputs[_I_VTAS] <= v_hi
                and isfinite(sum(outputs) + sum(commands))
            ):
                return None
            return reason(outputs, commands)  # a limit crossed, or a NaN among the outputs

        return check

    def check(self, outputs, commands):
        """Reason the run must stop (a string) or None: the :meth:`compile`\\ d check.

        ``outputs`` (OUTPUT_NAMES order) and ``commands``: sequences of floats, or arrays.
        """
        vals = outputs.tolist() if isinstance(outputs, np.ndarray) else list(outputs)
        cmds = commands.tolist() if isinstance(commands, np.ndarray) else list(commands)
        return self.compile()(vals, cmds)

    def _reason(self, vals, cmds):
        """The words for the first limit crossed (in this order), or None inside the envelope."""
        if not math.isfinite(sum(vals) + sum(cmds)):  # inf - inf is nan: caught too
            return "non-finite plant output or command"
        vtas, alpha, altitude = vals[_I_VTAS], vals[_I_ALPHA], vals[_I_ALT]
        if alpha > self.alpha_max_rad:
            return (
                f"stall: alpha {math.degrees(alpha):.1f} deg above "
                f"{math.degrees(self.alpha_max_rad):.0f} deg"
            )
        if alpha < self.alpha_min_rad:
            return (
                f"alpha {math.degrees(alpha):.1f} deg below "
                f"{math.degrees(self.alpha_min_rad):.0f} deg"
            )
        if altitude < self.altitude_min_m:
            return f"altitude {altitude:.0f} m below the {self.altitude_min_m:.0f} m floor"
        if vtas > self.vtas_max_mps:
            return f"overspeed: {vtas:.1f} m/s above {self.vtas_max_mps:.0f} m/s"
        if vtas < self.vtas_min_mps:
            return f"airspeed {vtas:.1f} m/s below {self.vtas_min_mps:.0f} m/s"
        return None


@dataclass
class Flight:
    """What one flight produced.

    ``status`` is ``RunStatus.OK``, ``DIVERGED`` (the monitor stopped it) or ``FAILED`` (the plant
    raised); ``stop_time_s`` is the time of the last recorded row; ``data`` the recorded rows (a
    :class:`~cosim.sim.flight_table.FlightTable`), ``table`` the same as a pandas DataFrame (built
    at its first use: a run reads ``data`` and does not import pandas).
    """

    status: RunStatus
    reason: str
    stop_time_s: float
    data: FlightTable

    @functools.cached_property
    def table(self):
        """The recorded rows as a ``pandas.DataFrame`` (built once, from ``data``)."""
        return self.data.to_pandas()


class _FaultTee:
    """The plant as the fault block sees it, noting the aerodynamic hooks for the lock-step model.

    Loss of effectiveness and airframe damage change the aerodynamics, which the airframe's surface
    positions do not carry; replaying them on the lock-step model at the same frame keeps its gap to
    the airframe model error and nonlinearity alone. A stuck surface needs no copy: the lock-step
    model is driven by the airframe's positions. The loop sets ``frame`` to the plant frame of the
    tick before it hands the tee to the fault block (the hooks are called from there only).
    """

    def __init__(self, plant):
        self._plant = plant
        self.frame = 0
        self.changes = []  # (frame, hook name, args), in order

    def surface_limits(self, surface):
        return self._plant.surface_limits(surface)

    def set_stuck(self, surface, stuck):
        self._plant.set_stuck(surface, stuck)

    def set_effectiveness(self, surface, k):
        self._plant.set_effectiveness(surface, k)
        self.changes.append((self.frame, "set_effectiveness", (surface, k)))

    def set_damage(self, fraction):
        self._plant.set_damage(fraction)
        self.changes.append((self.frame, "set_damage", (fraction,)))


class _RowLayout:
    """The recorder's columns and the one staging row a tick's producers write straight into.

    A zero-copy controller's result vector (the paper's law: ``[x_next, u, sigma, x_hat, v_l]``)
    is a view of the row starting ``lead`` entries before the row proper, laid out by its
    ``record_groups``; any other controller's step result ``[commands, *diagnostics]`` is copied
    into the ``ctrl`` group. The plant outputs are read into the row, so a tick records with one
    row copy. Columns known without the flight (time, reference), or equal to recorded ones
    (noise-free meas.*, fault-free cmd.*), are not recorded: they go straight into the table
    (:func:`_flight_table`'s ``derived`` and ``alias``).
    """

    def __init__(self, n_ticks, controller, measured, noisy, faulted, filtered=False):
        zero_copy = hasattr(controller, "record_groups")
        self.lead = lead = controller.lead if zero_copy else 0
        rec = self.rec = Recorder(n_ticks)
        ctrl_names = list(COMMAND_COLUMNS)
        if zero_copy:
            first = None
            for prefix, names, internal in controller.record_groups:
                group = rec.group(prefix, list(names), internal=internal)
                first = group if first is None else first
                if prefix == "ctrl" and not internal and tuple(names) != COMMAND_COLUMNS:
                    ctrl_names += list(names)
            # The result starts ``lead`` entries before its first group's column (buffer index
            # lead + column): buffer[first.start : first.start + result_size].
            c_result = slice(first.start, first.start + controller.result_size)
        else:
            diag = list(controller.diagnostic_names)
            c_result = rec.group("ctrl", list(COMMAND_COLUMNS) + diag)
            ctrl_names += diag
        first_cmd = rec.columns.index(f"ctrl.{COMMAND_COLUMNS[0]}")
        c_ctrl_u = slice(first_cmd, first_cmd + len(COMMAND_COLUMNS))
        self.c_plant = rec.group("plant", OUTPUT_NAMES)
        c_meas = rec.group("meas", measured) if noisy else None
        c_filt = rec.group("filt", measured) if filtered else None
        c_cmd = rec.group("cmd", COMMAND_COLUMNS) if faulted else None
        attrs = tuple(getattr(controller, "recorded_attributes", ()))
        c_attrs = rec.group("ctrl", list(attrs)) if attrs else None
        c_fault = rec.group("fault", ["active"], boolean=True).start
        self.data = rec.allocate()
        self.buf, self.row = rec.staging_row(lead)
        derived_ctrl = [name for name in getattr(controller, "derived_ctrl_names", ())]
        self.columns = (
            ["time_s", "ref.fpa_rad"]
            + [f"plant.{s}" for s in OUTPUT_NAMES]
            + [f"meas.{s}" for s in measured]
            + [f"filt.{s}" for s in measured if filtered]
            + [f"cmd.{s}" for s in COMMAND_COLUMNS]
            + [f"ctrl.{s}" for s in ctrl_names]
            + derived_ctrl
            + [f"ctrl.{a}" for a in attrs]
            + ["fault.active"]
        )
        self.alias = {}
        if not noisy:
            self.alias.update({f"meas.{s}": f"plant.{s}" for s in measured})
        if not faulted:
            self.alias.update({f"cmd.{s}": f"ctrl.{s}" for s in COMMAND_COLUMNS})
        # Views of the row, made once: where each producer writes.
        self.out = self._view(self.c_plant)
        self.meas = self._view(c_meas) if noisy else None
        self.filt = self._view(c_filt) if filtered else None
        self.cmd = self._view(c_cmd) if faulted else None
        self.u_ctrl = self._view(c_ctrl_u)
        self.result = (
            self.buf[c_result.start : c_result.stop] if zero_copy else self._view(c_result)
        )
        self.attrs = tuple((a, lead + c_attrs.start + i) for i, a in enumerate(attrs))
        self.i_fault = lead + c_fault

    def _view(self, group):
        return self.buf[self.lead + group.start : self.lead + group.stop]


def recorded_widths(measured, noisy, faulted, filtered, states, adaptive=False, sliding=1):
    """Columns per row of a flight of the paper's law as :class:`_RowLayout` lays it out and
    :func:`_flight_table` builds it: ``{"recorder": ..., "table": ...}`` (float64 values each).

    ``measured``: the measured signals the controller reads (:func:`measured_signals`); ``noisy``,
    ``faulted``, ``filtered``: the groups recorded only then (``meas.*``, ``cmd.*``, ``filt.*``);
    ``states``, ``sliding``: the design's states and sliding channels (the paper's: 5, 1);
    ``adaptive``: the adaptive gain recorded (``ctrl.rho``). The assembly's memory estimate reads
    it; a change of the layout above changes it here.
    """
    n_out, n_cmd, n_meas = len(OUTPUT_NAMES), len(COMMAND_COLUMNS), len(measured)
    # next.x_r/eps, ctrl commands, sigma, obs_d, v_l, plant, meas?, filt?, cmd?, rho?, fault.active
    recorder = (
        2
        + n_cmd
        + sliding
        + states
        + sliding
        + n_out
        + (n_meas if noisy else 0)
        + (n_meas if filtered else 0)
        + (n_cmd if faulted else 0)
        + (1 if adaptive else 0)
        + 1
    )
    # time, ref, plant, meas, filt?, cmd, ctrl commands and sigma, x_r, rho, fault, obs and obs.err
    # per state, error_norm
    table = (
        2
        + n_out
        + n_meas
        + (n_meas if filtered else 0)
        + n_cmd
        + n_cmd
        + sliding
        + 3
        + 2 * states
        + 1
    )
    return {"recorder": recorder, "table": table}


def _sensor(noise, measured):
    """The measurement function: ``y(out)`` = the ``measured`` outputs of ``out`` plus the seeded
    Gaussian noise (one draw per measured signal per call, in ``measured`` order) plus each signal's
    constant bias (``noise.bias_<signal>``), or None when noise and bias are off. A signal read
    without noise (standard deviation 0) still takes its draw, so the draws of one signal do not
    depend on which others are noisy; without a bias the sum is the noisy one bit for bit."""
    if noise is None or not noise.enabled or not measured:
        return None
    rng = np.random.default_rng(noise.seed)
    idx = np.array([_OUT[name] for name in measured])
    noise_std = np.array([float(getattr(noise, name, 0.0)) for name in measured])
    bias = np.array([float(getattr(noise, f"bias_{name}", 0.0)) for name in measured])
    normal, k = rng.standard_normal, len(measured)

    if not bias.any():

        def measure(out):
            return out[idx] + noise_std * normal(k)
    else:

        def measure(out):
            return out[idx] + noise_std * normal(k) + bias

    return measure


def _input_filter(cutoff_hz, period_s, measured=(), signals=None):
    """The first-order low-pass on the controller's measured inputs, or None when ``cutoff_hz`` is
    None.

    Each filtered signal ``y`` (after the sensor noise) passes through ``1 / (tau s + 1)`` with
    ``tau = 1 / (2 pi cutoff_hz)``, sampled at the controller period ``period_s`` (s):

        y_f[0] = y[0],    y_f[k] = a y_f[k-1] + (1 - a) y[k],    a = exp(-period_s / tau).

    The pole ``a`` and the unit DC gain are those of the exact (zero-order-hold) discretization; the
    newest sample enters at once, so the filter adds its own lag and no whole-period delay (the
    zero-order-hold form ``y_f[k] = a y_f[k-1] + (1 - a) y[k-1]`` would delay every measurement by
    one period, an effect the design model lacks too): a step of ``y`` at tick ``m`` gives
    ``y_f[m + j] = y_new + (y_old - y_new) a^(j+1)``, the continuous step response at ``(j + 1)
    period_s``. Started at the first measurement, so tick 0's inputs are those of the unfiltered
    loop.

    Parameters
    ----------
    cutoff_hz : float or None
        The cutoff (Hz).
    period_s : float
        The controller period (s).
    measured : sequence of str
        The measured signals of ``y``, in order (the loop's ``measured``).
    signals : sequence of str, optional
        Those filtered; the others pass unchanged (``a = 0``: ``y_f = y`` exactly). None: all.

    Returns
    -------
    callable or None
        ``filt(y) -> y_f``: ``y`` an array of the ``measured`` signals; the result is the filter's
        state array (updated in place by the next call). One call per tick.
    """
    if cutoff_hz is None:
        return None
    pole = math.exp(-2.0 * math.pi * float(cutoff_hz) * float(period_s))
    a = np.array([pole if signals is None or name in signals else 0.0 for name in measured])
    b = 1.0 - a
    x = None  # the filter's state, set by the first measurement

    def filt(y):
        nonlocal x
        if x is None:
            x = np.array(y, dtype=float)
            return x
        x *= a
        x += b * y
        return x

    return filt


def _airspeed_filter(tau_s, period_s, measured, inertial_speed, accel_noise=None):
    """The complementary airspeed filter, or None when ``tau_s`` is None or the controller reads
    no airspeed.

    Air data at low frequency, inertial at high: ``V_cf' = a + (V_air - V_cf) / tau`` with ``a``
    the inertial along-track acceleration. With ``a = dV_i/dt + n`` (``V_i`` the inertial
    along-track speed, ``n`` the accelerometer's noise and bias) and ``z = V_cf - V_i``:
    ``z' = n + (V_air - V_i - z) / tau``, sampled exactly (zero-order hold) at ``period_s``::

        z[k] = a z[k-1] + (1 - a) (V_air[k] - V_i[k]) + tau (1 - a) n[k],   a = exp(-period_s / tau)

    and ``V_cf[k] = V_i[k] + z[k]``, started at ``z[0] = V_air[0] - V_i[0]``. ``V_air`` is the
    measured (noisy) airspeed; in still air ``V_air = V_i`` and the filter returns the air data
    plus the integrated accelerometer error.

    Parameters
    ----------
    tau_s : float or None
        Time constant (s).
    period_s : float
        Controller period (s).
    measured : sequence of str
        The measured signals of ``y`` (the loop's ``measured``); ``vtas_mps`` is the one replaced.
    inertial_speed : callable
        ``() -> float``: the plant's inertial along-track speed (m/s) now.
    accel_noise : (std_mps2, bias_mps2, seed), optional
        The accelerometer's white noise (per controller sample), bias and the seed of its own draw
        stream (the other signals' draws are unchanged by it).

    Returns
    -------
    callable or None
        ``cf(y) -> y'``: ``y`` with its airspeed replaced by ``V_cf`` (a new array).
    """
    if tau_s is None or "vtas_mps" not in measured:
        return None
    i = list(measured).index("vtas_mps")
    a = math.exp(-float(period_s) / float(tau_s))
    gain = float(tau_s) * (1.0 - a)
    std, bias, seed = accel_noise if accel_noise is not None else (0.0, 0.0, 0)
    normal = np.random.default_rng([int(seed), 20]).standard_normal
    z = None

    def cf(y):
        nonlocal z
        vi = inertial_speed()
        y = np.array(y, dtype=float)
        if z is None:
            z = y[i] - vi
        else:
            z = a * z + (1.0 - a) * (y[i] - vi) + gain * (std * normal() + bias)
        y[i] = vi + z
        return y

    return cf


def _chain(first, second):
    """``second(first(y))``, either may be None."""
    if first is None or second is None:
        return first or second
    return lambda y: second(first(y))


def _reader(input_names, measured, vtas_ref_mps):
    """``read(vals, y, ref) -> inputs``: the controller's input signals (``input_names`` order, a
    tuple) from the plant outputs ``vals`` (a list, OUTPUT_NAMES order), the measurement ``y`` (the
    ``measured`` signals, noisy, as a list; or None: then read from ``vals``) and the FPA reference
    ``ref`` (rad).

    It runs every tick, so it is compiled into one expression per noise case, e.g. ``(vals[0], ref -
    vals[4])``: a tuple display costs a fraction of a loop over per-signal functions.
    """
    pos = {name: i for i, name in enumerate(measured)}

    def source(name, noisy):
        if name in pos or name in ("fpa_rad", "vtas_mps"):
            return f"y[{pos[name]}]" if noisy and name in pos else f"vals[{_OUT[name]}]"
        raise ValueError(f"unknown controller input signal {name!r}")

    def expression(name, noisy):
        if name == "fpa_ref_rad":
            return "ref"
        if name == "vtas_ref_mps":
            return "vtas_ref"
        if name == "fpa_error_rad":
            return f"ref - {source('fpa_rad', noisy)}"
        if name == "vtas_error_mps":
            return f"vtas_ref - {source('vtas_mps', noisy)}"
        return source(name, noisy)

    compiled = {}
    for noisy in (False, True):
        body = "".join(f"{expression(name, noisy)}, " for name in input_names)  # "()" for no input
        compiled[noisy] = eval(f"lambda vals, y, ref: ({body})", {"vtas_ref": float(vtas_ref_mps)})
    clean, noisy = compiled[False], compiled[True]

    def read(vals, y, ref):
        return clean(vals, y, ref) if y is None else noisy(vals, y, ref)

    read.clean, read.noisy = clean, noisy
    return read


def measured_signals(controller):
    """The measured signals a controller reads (its inputs that are plant outputs, in its order),
    plus those its tracking errors are made of."""
    return measured_of(controller.input_names)


def measured_of(input_names):
    """The measured signals a controller reading ``input_names`` reads (see
    :func:`measured_signals`): known before it is built."""
    names = list(input_names)
    wanted = [n for n in names if n in MEASURED_SIGNALS]
    for error, signal in (("fpa_error_rad", "fpa_rad"), ("vtas_error_mps", "vtas_mps")):
        if error in names and signal not in wanted:
            wanted.append(signal)
    return tuple(wanted)


def fly(
    plant,
    controller,
    reference_rad,
    trim,
    *,
    controller_rate_hz,
    faults=None,
    lockstep=None,
    noise=None,
    monitor=Monitor(),
    progress=None,
    vtas_ref_mps=None,
    input_filter_hz=None,
    input_filter_signals=None,
    airspeed_filter_tau_s=None,
    accel_noise=None,
):
    """Fly one closed-loop run from the plant's trimmed state.

    Parameters
    ----------
    plant : cosim.plants.protocol.Plant
        Trimmed plant (JSBSim or linear), at t = 0.
    controller : cosim.controllers.protocol.Controller
        Sampled at ``controller_rate_hz``, speaking absolute values; the flight runs in a context of
        its own (``controller.new_context``), closed when the flight ends whatever happened, so the
        controller may fly other flights before or after.
    reference_rad : ndarray (n_ticks,)
        Absolute FPA reference per controller tick (rad); the run has ``n_ticks - 1`` controller
        periods and records ``n_ticks`` rows, at t = 0 .. duration.
    trim : TrimPoint
        The plant's trim (for the controller's derived columns, e.g. the observer error).
    faults : cosim.sim.faults.FaultHooks, optional
        Applied between controller and plant each tick; its ``apply(t_s, u_cmd, positions, plant,
        out)`` writes the commands to send into ``out`` (a view of the tick's row).
    lockstep : cosim.plants.protocol.LockstepModel, optional
        Linear model driven with the airframe's positions of every frame, computed after the flight
        (recorded as ``linear.*``).
    noise : cosim.config.scenario.NoiseSpec, optional
        Seeded Gaussian sensor noise on the measured signals the controller reads.
    monitor : Monitor
        Stop conditions (its :meth:`Monitor.compile`\\ d check is asked every tick).
    progress : callable, optional
        Called with the number of controller ticks done, every few hundred ticks.
    vtas_ref_mps : float, optional
        The airspeed reference (m/s, absolute) of the ``vtas_ref_mps`` and ``vtas_error_mps``
        signals; default: the trim airspeed.
    input_filter_hz : float, optional
        Cutoff (Hz) of the first-order low-pass on the measured signals the controller reads
        (:func:`_input_filter`), after the noise; recorded as ``filt.*`` (what the controller
        read; ``meas.*`` stays the sensor's output). None: no filter, the loop as without it.
    input_filter_signals : sequence of str, optional
        The measured signals the filter acts on (the others reach the controller unfiltered);
        None: every measured signal the controller reads.
    airspeed_filter_tau_s : float, optional
        The controller reads the complementary-filtered airspeed (:func:`_airspeed_filter`, time
        constant in s, from ``plant.inertial_speed_mps()``) in place of the air data, before the
        input filter; recorded as ``filt.*``. None: the air data.
    accel_noise : (float, float, int), optional
        The along-track accelerometer's noise (m/s², per sample), bias (m/s²) and seed.

    Returns
    -------
    Flight
    """
    ratio, rem = divmod(plant.rate_hz, int(controller_rate_hz))
    if rem or ratio < 1:
        raise ValueError(
            f"controller rate {controller_rate_hz} Hz must divide plant rate {plant.rate_hz} Hz"
        )
    n_ticks = len(reference_rad)
    measured = measured_signals(controller)
    sensor = _sensor(noise, measured)
    filt = _input_filter(input_filter_hz, ratio / plant.rate_hz, measured, input_filter_signals)
    if airspeed_filter_tau_s is not None:
        cf = _airspeed_filter(
            airspeed_filter_tau_s,
            ratio / plant.rate_hz,
            measured,
            plant.inertial_speed_mps,
            accel_noise,
        )
        filt = _chain(cf, filt)
    lay = _RowLayout(
        n_ticks,
        controller,
        measured,
        noisy=sensor is not None,
        faulted=faults is not None,
        filtered=filt is not None,
    )
    # The lock-step model is driven open loop by the airframe's positions, so it is computed after
    # the flight from the positions of every frame (at ratio 1 those are the recorded plant.* ones).
    frame_pos = (
        np.empty(((n_ticks - 1) * ratio + 1, 3)) if lockstep is not None and ratio > 1 else None
    )
    tee = None if lockstep is None else _FaultTee(plant)
    vtas_ref = float(trim.vtas_mps if vtas_ref_mps is None else vtas_ref_mps)
    ref = np.asarray(reference_rad, dtype=float).tolist()  # Python floats: cheaper per tick

    plant.outputs(lay.out)  # the first measurement sets the initial state
    y = None if sensor is None else sensor(lay.out)
    read = _reader(controller.input_names, measured, vtas_ref)
    inputs0 = read(lay.out.tolist(), None if y is None else y.tolist(), ref[0])
    zero_copy = hasattr(controller, "record_groups")
    context = None
    try:
        context = (
            controller.flight_context(inputs0, result=lay.result)
            if zero_copy
            else controller.new_context(inputs0)
        )
        control = _control(
            controller,
            context,
            lay,
            read,
            zero_copy,
            sensor,
            y,
            ratio / plant.rate_hz,
            filt=filt,
            measured=measured,
        )
        status, reason, rows = _tick_loop(
            plant,
            control,
            context,
            lay,
            ref,
            ratio,
            faults=faults,
            fault_target=plant if tee is None else tee,
            check=monitor.compile(),
            frame_pos=frame_pos,
            progress=progress,
        )
    except ControllerFailure as exc:  # the controller could not start its flight
        status, reason, rows = RunStatus.FAILED, f"controller failure at t = 0.000 s: {exc}", 0
    finally:
        close = getattr(context, "close", None)
        if close is not None:
            close()
    if progress is not None:
        progress(n_ticks)
    lay.rec.n = rows
    derived = _derived_columns(rows, ratio, plant.rate_hz, reference_rad)
    extra_names, extra = (), None
    if lockstep is not None:
        positions = (
            lay.data[: rows - 1, lay.c_plant][:, _POS]
            if frame_pos is None
            else frame_pos[: (rows - 1) * ratio]
        )
        extra_names = [f"linear.{name}" for name in LINEAR_NAMES]
        extra = lockstep.replay(positions, tee.changes)[::ratio][:rows, _LIN]
    table = _flight_table(
        lay.rec, lay.columns, derived, lay.alias, controller, context, trim, extra_names, extra
    )
    stop = float(table["time_s"][-1]) if len(table) else 0.0
    return Flight(status=status, reason=reason, stop_time_s=stop, data=table)


def _control(
    controller, context, lay, read, zero_copy, sensor, y0, period_s, filt=None, measured=()
):
    """The controller's part of a tick as one function ``control(vals, out, j, ref) -> commands``
    (absolute, a sequence of 3 floats): measure (noise drawn here, tick 0's draw is ``y0``), record
    the measurement, filter it (``filt`` of :func:`_input_filter`, or None) and record what the
    controller reads, step the controller, record its result.

    The paper's law takes the zero-copy path (its result is a view of the row; its stepper is
    called with the measurements as floats). Any other controller's ``step`` result is checked
    for length and copied into the row; a result of the wrong shape is a ControllerFailure.
    """
    meas, result, attrs, buf = lay.meas, lay.result, lay.attrs, lay.buf
    pending = [y0]  # tick 0's measurement, drawn before the flight

    def measure(out):
        """This tick's measurement as a list, recorded as meas.*; None without noise."""
        if sensor is None:
            return None
        y = pending.pop() if pending else sensor(out)
        meas[:] = y
        return y.tolist()

    if filt is not None:
        measure = _filtered_measure(measure, filt, lay.filt, measured)
    read = read.clean if sensor is None and filt is None else read.noisy
    if zero_copy:
        step = controller.stepper(context)
        if (
            sensor is None
            and filt is None
            and tuple(controller.input_names) == ("q_rad_s", "vtas_mps", "theta_rad", "fpa_ref_rad")
        ):

            def control(vals, out, j, ref):
                u = step(vals[_I_Q], vals[_I_VTAS], vals[_I_THETA], ref)
                for name, i in attrs:
                    buf[i] = getattr(context, name)
                return u
        else:

            def control(vals, out, j, ref):
                u = step(*read(vals, measure(out), ref))
                for name, i in attrs:
                    buf[i] = getattr(context, name)
                return u

        return control

    width = len(result)
    ctx_step = context.step
    asarray = np.asarray

    def control(vals, out, j, ref):
        res = ctx_step(j * period_s, read(vals, measure(out), ref))
        try:
            # through an array, so numpy complex values are seen: copied into the row they would
            # lose their imaginary part with a mere ComplexWarning and fly on as real
            values = asarray(res)
            if values.dtype.kind == "c":
                raise ControllerFailure(
                    f"the controller's step returned complex values ({res!r:.80}), not real "
                    f"numbers ({width} values: 3 commands and {width - 3} diagnostics)"
                )
            result[:] = values
        except (ValueError, TypeError) as exc:
            count = len(res) if hasattr(res, "__len__") and not isinstance(res, str) else None
            what = (
                f"{count} values, not all of them real numbers"
                if count == width
                else f"{res!r}, not {width} values"
                if count is None
                else f"{count} values, not {width}"
            )
            raise ControllerFailure(
                f"the controller's step returned {what} (3 commands and {width - 3} "
                f"diagnostics): {exc}"
            ) from None
        return res[0], res[1], res[2]

    return control


def _filtered_measure(measure, filt, filt_view, measured):
    """``measure`` followed by the input filter: the measurement (the noisy one, or the plant's
    measured outputs without noise) through ``filt``, recorded as ``filt.*``, as a list."""
    idx = np.array([_OUT[name] for name in measured])

    def filtered(out):
        y = measure(out)
        y_f = filt(out[idx] if y is None else np.array(y))
        filt_view[:] = y_f
        return y_f.tolist()

    return filtered


def _tick_loop(
    plant, control, context, lay, ref, ratio, *, faults, fault_target, check, frame_pos, progress
):
    """Run the ticks (the order of the module docstring), recording one row per tick into ``lay``.

    Every name the tick reads is bound to a local once (this runs ~10^4-10^5 times a flight).
    A plant failure (:class:`PlantFailure`) or a controller failure (:class:`ControllerFailure`)
    ends the flight as "failed"; any other exception is a bug and propagates.

    Returns
    -------
    (status, reason, rows) : str, str, int
    """
    out, buf, data, row = lay.out, lay.buf, lay.data, lay.row
    surf, pos = out[_SURF], out[_POS]  # views, made once
    cmd, u_ctrl, i_fault = lay.cmd, lay.u_ctrl, lay.i_fault
    read_outputs, set_inputs, step, outputs = (
        plant.read_outputs,
        plant.set_inputs,
        plant.step,
        plant.outputs,
    )
    apply = None if faults is None else faults.apply
    tee = fault_target if isinstance(fault_target, _FaultTee) else None
    rate_hz = plant.rate_hz
    last = len(ref) - 1
    buf[i_fault] = was_active = False  # fault.active: written when it changes
    vals = out.tolist()  # tick 0's outputs, read by fly()
    k = rows = 0  # plant frame counter: t = k / plant.rate_hz
    try:
        for j in range(len(ref)):
            if j:
                vals = read_outputs(out)
            u = control(vals, out, j, ref[j])
            if apply is not None:
                if tee is not None:
                    tee.frame = k
                active = apply(k / rate_hz, u_ctrl, surf, fault_target, cmd)[1]  # fills cmd
                u = cmd.tolist()
                if active is not was_active:
                    buf[i_fault] = was_active = active
            data[j] = row
            rows = j + 1
            why = check(vals, u)
            if why is not None:
                return RunStatus.DIVERGED, f"{why} at t = {k / rate_hz:.3f} s", rows
            if j == last:
                break
            set_inputs(u)
            if frame_pos is None:
                for _ in range(ratio):
                    step()
                    k += 1
            else:  # keep every frame's starting positions
                for i in range(ratio):
                    if i:
                        outputs(out)
                    frame_pos[k] = pos
                    step()
                    k += 1
            if progress is not None and j % 256 == 255:
                progress(j + 1)
    except PlantFailure as exc:
        return RunStatus.FAILED, f"plant failure at t = {k / rate_hz:.3f} s: {exc}", rows
    except ControllerFailure as exc:
        return RunStatus.FAILED, f"controller failure at t = {k / rate_hz:.3f} s: {exc}", rows
    except BaseException as exc:
        # A SystemExit, or a KeyboardInterrupt no signal raised, or any other BaseException out
        # of a flight is code (a user's controller) ending it: a failed flight, its data kept. A
        # real Ctrl-C (cosim.infra.interrupts saw the signal) and an Exception (a bug) propagate.
        if isinstance(exc, Exception) or interrupts.signalled(exc):
            raise
        return (
            RunStatus.FAILED,
            f"flight ended at t = {k / rate_hz:.3f} s by {type(exc).__name__}({exc}) raised "
            "inside it (not a signal): treated as a controller failure",
            rows,
        )
    return RunStatus.OK, "", rows


def _derived_columns(rows, ratio, rate_hz, reference_rad):
    """The table columns known without recording them: time and reference."""
    return {
        "time_s": np.arange(rows) * ratio / rate_hz,  # exactly k / rate, k = j * ratio
        "ref.fpa_rad": np.asarray(reference_rad[:rows], dtype=float),
    }


def _flight_table(
    rec, columns, derived, alias, controller, context, trim, extra_names=(), extra=None
):
    """The recorded rows, ``extra`` columns and the controller's derived columns as one
    :class:`FlightTable` built once from one float array (plus the boolean columns).

    Column order: ``columns`` (the controller's derived ``ctrl.*`` among them), then
    ``extra_names`` (the columns of ``extra``, an array with a row per recorded row), then the
    controller's other derived columns (the paper's law: ``obs.*``). A column of ``columns`` is
    ``derived[name]`` (an array over the rows, or a constant), else the recorder's column
    ``alias.get(name, name)``.
    """
    rows = rec.n
    data = rec.data[:rows]
    col = {name: i for i, name in enumerate(rec.columns)}

    def column(name):
        return derived[name] if name in derived else data[:, col[alias.get(name, name)]]

    trailing = {}
    table_columns = getattr(controller, "table_columns", None)
    if table_columns is not None:
        with_ctrl, trailing = table_columns(context, column, trim)
        derived.update(with_ctrl)
    bools = [c for c in columns if c in rec.bool_columns]
    floats = [c for c in columns if c not in rec.bool_columns]
    names = floats + list(extra_names) + list(trailing)
    values = np.empty((rows, len(names)))
    # Recorded columns are copied as runs of adjacent recorder columns (a few block copies).
    src = [None if c in derived else col[alias.get(c, c)] for c in floats]
    start = 0
    while start < len(src):
        stop = start + 1
        if src[start] is None:
            values[:, start] = derived[floats[start]]
        else:
            while stop < len(src) and src[stop] is not None and src[stop] == src[stop - 1] + 1:
                stop += 1
            values[:, start:stop] = data[:, src[start] : src[stop - 1] + 1]
        start = stop
    j = len(floats)
    if len(extra_names):
        values[:, j : j + len(extra_names)] = extra
        j += len(extra_names)
    for name, value in trailing.items():
        values[:, j] = value
        j += 1
    # The boolean columns at their place among the recorded columns.
    inserts = [(columns.index(name), name, data[:, col[name]] > 0.5) for name in bools]
    return FlightTable(names, values, inserts)
