"""The paper's linear model as a plant with the airframe's interface: the closed-loop linear twin.

States x_p = [q, V_tas, alpha, theta] are deviations from a trim point (Section 4, A_p and B_p,
inputs [elevator, stabilizer, EPR] deviations). The model is discretized exactly (zero-order hold on
the surface positions and EPR) at the plant rate. Commands pass through the same actuator model as
the airframe's (figures from ``cosim.plants.actuators``; JSBSim's actuator order: first-order lag,
then rate limit, then position clip; EPR lagged and clipped to its range) with JSBSim's frame
timing: a step first integrates the state with the positions of the previous frame, then moves the
actuators toward the new commands. So a command reaches the state one frame after it is written, as
on the airframe.

Fault hooks: effectiveness scales a surface's B_p column; damage adds the paper's A^delta scaled by
``fraction / 0.1`` (A^delta is the printed 10 % change); stuck freezes a surface where it is.

:meth:`LinearPlant.step_with_positions` is the lock-step mode: the same model driven directly by
given surface positions and EPR (no actuator model).

Altitude is integrated from ``h' = V sin(gamma)`` with the absolute airspeed and flight-path angle
(trapezoidal rule), so climbs can be compared with the airframe's.
"""

import math

import numpy as np

from cosim.infra.discretize import zoh
from cosim.infra.errors import UnknownSurfaceError
from cosim.plants.interface import COMMAND_NAMES, OUTPUT_NAMES, SURFACES  # noqa: F401 (re-exported)

#: Reference level of the paper's A^delta: "a 10% change in the aerodynamic coefficients".
DAMAGE_REFERENCE_FRACTION = 0.1


def _default_actuators():
    # The airframe's actuator and engine-lag figures, shared with the JSBSim plant.
    from cosim.plants import actuators

    return dict(actuators.DEFAULT_ACTUATORS), float(actuators.EPR_LAG_S)


def _epr_range():
    from cosim.plants import actuators

    return float(actuators.EPR_MIN), float(actuators.EPR_MAX)


#: The assumption ladder's switches the linear model has (the airframe's actuator ones).
LINEAR_LADDER_SWITCHES = ("no_actuator_lag", "no_actuator_limits")

#: Rows per product in _matmul_rows: small enough that OpenBLAS runs each on the calling thread.
_MATMUL_ROWS = 1024


def _matmul_rows(a, b):
    """``a @ b`` (complex) for a tall ``a``, computed in blocks of rows.

    Each row of the product depends on that row of ``a`` alone, and the block products give the
    same numbers as one product; but one product over thousands of rows is big enough for OpenBLAS
    to hand to its worker threads, whose start and spin-wait cost more than the product itself on a
    flight's worth of frames (and take a core from whatever else runs).
    """
    out = np.empty((a.shape[0], b.shape[1]), dtype=complex)
    for i in range(0, a.shape[0], _MATMUL_ROWS):
        np.matmul(a[i : i + _MATMUL_ROWS], b, out=out[i : i + _MATMUL_ROWS])
    return out


class LinearPlant:
    """Paper's linear longitudinal model around ``trim``, stepped at ``rate_hz``.

    Parameters
    ----------
    design : dict
        Design artifact; uses ``A_p``, ``B_p`` (physical: states [q, V, alpha, theta], inputs
        [elevator, stabilizer, EPR]) and ``A_delta`` (augmented [x_r, q, V, alpha, theta]).
    trim : TrimPoint
        The operating point the deviations are taken about (normally the airframe's trim).
    rate_hz : int
        Fixed step rate (Hz).
    actuators : mapping, optional
        Surface -> overrides {"rate_limit_deg_s", "lag_s", "min_deg", "max_deg"} on the defaults.
    surface_limits : mapping, optional
        Surface -> SurfaceLimits, replacing ``cosim.plants.actuators.DEFAULT_ACTUATORS``.
    epr_lag_s : float, optional
        Engine EPR lag time constant (s); default from ``cosim.plants.actuators``.
    ladder : mapping, optional
        The assumption ladder's actuator switches, as the airframe's (``JSBSimPlant(ladder=...)``):
        ``no_actuator_lag`` drops every lag (surfaces and EPR), ``no_actuator_limits`` every rate
        limit, position clip and EPR clip. Missing names are False; None is the model as flown.
    """

    def __init__(
        self,
        design,
        trim,
        rate_hz=120,
        actuators=None,
        surface_limits=None,
        epr_lag_s=None,
        ladder=None,
    ):
        self.rate_hz = int(rate_hz)
        self._dt = 1.0 / self.rate_hz
        self._trim = trim
        self._A_nom = np.asarray(design["A_p"], dtype=float)
        self._B_nom = np.asarray(design["B_p"], dtype=float)
        self._A_delta = np.asarray(design["A_delta"], dtype=float)[
            1:, 1:
        ]  # drop the x_r row/column
        if surface_limits is None or epr_lag_s is None:
            default_limits, default_epr_lag = _default_actuators()
            surface_limits = default_limits if surface_limits is None else surface_limits
            epr_lag_s = default_epr_lag if epr_lag_s is None else epr_lag_s
        actuators = actuators or {}
        unknown = set(actuators) - set(SURFACES)
        if unknown:
            raise UnknownSurfaceError(f"no actuator on surface(s) {sorted(unknown)}")
        from cosim.plants.actuators import with_overrides

        self._limits = {s: with_overrides(surface_limits[s], actuators.get(s)) for s in SURFACES}
        self._epr_lag_s = float(epr_lag_s)
        self._epr_range = _epr_range()
        ladder = dict(ladder or {})
        unknown = set(ladder) - set(LINEAR_LADDER_SWITCHES)
        if unknown:
            raise ValueError(
                f"unknown ladder switch(es) {sorted(unknown)}; the linear plant has "
                f"{LINEAR_LADDER_SWITCHES}"
            )
        self._ladder = {name: bool(ladder.get(name, False)) for name in LINEAR_LADDER_SWITCHES}
        self._u0 = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr], dtype=float)
        self._x0 = np.array([0.0, trim.vtas_mps, trim.alpha_rad, trim.theta_rad])
        self._effectiveness = np.ones(2)
        self._damage = 0.0
        self._stuck = [False, False, False]  # elevator, stabilizer, (EPR never)
        self._discretize()
        self._reset()

    # -- life cycle -------------------------------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def trim(self, mass_kg=None, vtas_mps=None, altitude_m=None, fpa_rad=None):
        """Return the trim point the model was built around and reset the state to it.

        The linear model is trimmed by construction; the arguments are accepted for the common plant
        interface and must match the stored trim when given.
        """
        for name, value in (
            ("mass_kg", mass_kg),
            ("vtas_mps", vtas_mps),
            ("altitude_m", altitude_m),
            ("fpa_rad", fpa_rad),
        ):
            if value is not None and not math.isclose(
                value, getattr(self._trim, name), rel_tol=1e-6, abs_tol=1e-9
            ):
                raise ValueError(
                    f"LinearPlant is built around {name}={getattr(self._trim, name)}, "
                    f"cannot trim at {value}"
                )
        self._reset()
        return self._trim

    def _reset(self):
        self._k = 0
        self._x = np.zeros(4)  # deviations [q, V, alpha, theta]
        self._w = np.zeros(8)  # [x, positions, 1] for the one-product step
        self._w[7] = 1.0
        self._pos = self._u0.copy()  # absolute [elevator, stabilizer, epr]
        self._cmd = self._u0.tolist()
        self._lag_in = self._u0.tolist()  # lag filter memory (JSBSim's PreviousLagInput)
        self._lag_out = self._u0.tolist()
        self._rate_out = self._u0.tolist()  # rate limiter memory (unclipped, as JSBSim)
        self._altitude_m = float(self._trim.altitude_m)

    @property
    def time_s(self):
        """Simulated time (s) = step count / rate."""
        return self._k / self.rate_hz

    # -- discretization ---------------------------------------------------------------------------
    def _discretize(self):
        A = self._A_nom + (self._damage / DAMAGE_REFERENCE_FRACTION) * self._A_delta
        B = self._B_nom.copy()
        B[:, :2] *= self._effectiveness
        n = B.shape[0]
        self._Phi, self._Gam = zoh(A, B, self._dt)
        self._PhiGam = np.hstack([self._Phi, self._Gam, (-self._Gam @ self._u0).reshape(n, 1)])
        # Tustin lag coefficients as JSBSim's actuator lag filter; the EPR lag alike.
        lags = [self._limits[s].lag_s for s in SURFACES] + [self._epr_lag_s]
        if self._ladder["no_actuator_lag"]:
            lags = [0.0, 0.0, 0.0]
        ca, cb = np.zeros(3), np.zeros(3)
        for i, lag_s in enumerate(lags):
            if lag_s > 0.0:
                c1 = 1.0 / lag_s
                ca[i] = self._dt * c1 / (2.0 + self._dt * c1)
                cb[i] = (2.0 - self._dt * c1) / (2.0 + self._dt * c1)
        self._lag_ca, self._lag_cb = ca.tolist(), cb.tolist()
        self._has_lag = [lag > 0.0 for lag in lags]
        self._rate_step = [self._limits[s].rate_limit_rad_s * self._dt for s in SURFACES] + [
            math.inf
        ]
        self._pmin = [self._limits[s].min_rad for s in SURFACES] + [self._epr_range[0]]
        self._pmax = [self._limits[s].max_rad for s in SURFACES] + [self._epr_range[1]]
        if self._ladder["no_actuator_limits"]:
            self._rate_step = [math.inf] * 3
            self._pmin, self._pmax = [-math.inf] * 3, [math.inf] * 3

    # -- plant interface --------------------------------------------------------------------------
    def surface_limits(self, surface):
        """SurfaceLimits(min_rad, max_rad, rate_limit_rad_s, lag_s) of ``surface`` (after
        overrides)."""
        if surface not in SURFACES:
            raise UnknownSurfaceError(f"unknown surface {surface!r}; surfaces are {SURFACES}")
        return self._limits[surface]

    def set_inputs(self, u):
        """Absolute commands [elevator_cmd_rad, stabilizer_cmd_rad, epr_cmd]."""
        self._cmd[0], self._cmd[1], self._cmd[2] = float(u[0]), float(u[1]), float(u[2])

    def step(self):
        """Advance one frame: integrate with the current positions, then move the actuators."""
        self._advance(self._pos)
        self._actuate()

    def step_with_positions(self, positions):
        """Lock-step mode: advance one frame driven by given absolute [elevator, stabilizer,
        epr]."""
        self._pos[:] = positions
        self._advance(self._pos)

    def replay(self, positions, changes=()):
        """Lock-step mode over many frames at once, from the present state.

        Equivalent to ``step_with_positions(positions[k])`` for every frame k, with each
        ``(frame, hook, args)`` of ``changes`` (``"set_effectiveness"`` / ``"set_damage"``) applied
        just before that frame's advance, but computed in the modal coordinates of the discrete
        model with one first-order recursion per mode (:func:`_first_order_modes`) instead of a
        matrix product per frame.

        Parameters
        ----------
        positions : ndarray (N, 3)
            Absolute [elevator, stabilizer, epr] held over each frame.
        changes : sequence of (int, str, tuple)
            Aerodynamic fault changes and the frame they take effect at, in order.

        Returns
        -------
        ndarray (N + 1, len(OUTPUT_NAMES))
            Outputs at frames 0 .. N (positions columns: those of the frame's start; the last row
            repeats the last position).
        """
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        n_frames = len(positions)
        states = np.empty((n_frames + 1, 4))
        states[0] = self._x
        pending = sorted(changes, key=lambda c: c[0])
        cuts = sorted({0, n_frames} | {min(max(int(c[0]), 0), n_frames) for c in pending})
        for a, b in zip(cuts[:-1], cuts[1:]):
            while pending and pending[0][0] <= a:
                _, hook, args = pending.pop(0)
                getattr(self, hook)(*args)
            states[a + 1 : b + 1] = self._propagate(states[a], positions[a:b] - self._u0)
        for _, hook, args in pending:  # changes at the last frame: state is final already
            getattr(self, hook)(*args)
        out = np.empty((n_frames + 1, len(OUTPUT_NAMES)))
        out[:, :4] = self._x0 + states
        out[:, 4] = out[:, 3] - out[:, 2]
        climb = out[:, 1] * np.sin(out[:, 4])
        out[0, 5] = self._altitude_m
        out[1:, 5] = self._altitude_m + np.cumsum(0.5 * self._dt * (climb[:-1] + climb[1:]))
        if n_frames:
            out[:-1, 6:9] = positions
            out[-1, 6:9] = positions[-1]
            self._pos[:] = positions[-1]
        self._x = states[-1].copy()
        self._w[:4] = self._x
        self._altitude_m = float(out[-1, 5])
        self._k += n_frames
        return out

    def _propagate(self, x0, inputs):
        """States after each of the frames driven by ``inputs`` (deviations, (m, 3)), from x0."""
        m = len(inputs)
        if m == 0:
            return np.empty((0, 4))
        lam, V = np.linalg.eig(self._Phi)
        if np.linalg.cond(V) > 1e6 or len(set(np.round(lam, 12))) < len(lam):
            xs = np.empty((m, 4))  # defective or ill-conditioned modes: plain recursion
            x = x0
            for i in range(m):
                x = self._Phi @ x + self._Gam @ inputs[i]
                xs[i] = x
            return xs
        Vinv = np.linalg.inv(V)
        modes = _matmul_rows(inputs, (Vinv @ self._Gam).T)  # (m, 4) complex modal inputs ...
        z0 = Vinv @ x0
        for i in range(4):  # ... filtered in place into the modes
            modes[:, i] = _first_order_modes(lam[i], modes[:, i], lam[i] * z0[i])
        return _matmul_rows(modes, V.T).real

    def _advance(self, pos):
        # One product: x' = [Phi, Gam, -Gam u0] @ [x, pos, 1] (the trim offset folded in).
        w = self._w
        w[4:7] = pos
        x_new = self._PhiGam.dot(w)
        q0, dv0, da0, dth0 = w[:4].tolist()
        q1, dv1, da1, dth1 = x_new.tolist()
        w[:4] = x_new
        self._x = x_new
        v_trim, a_trim, th_trim = self._x0[1], self._x0[2], self._x0[3]
        self._altitude_m += (
            0.5
            * self._dt
            * (
                (v_trim + dv0) * math.sin(th_trim + dth0 - a_trim - da0)
                + (v_trim + dv1) * math.sin(th_trim + dth1 - a_trim - da1)
            )
        )
        self._k += 1

    def _actuate(self):
        # The airframe's actuator (aircraft/b747_ftc/flight_control.xml, a JSBSim <actuator>):
        # first-order lag (Tustin, as JSBSim's), then rate limit (its memory unclipped, as
        # FGActuator's), then position clip. Three channels as Python floats: cheaper than numpy
        # calls on 3-vectors, every frame.
        for i in range(3):
            if self._stuck[i]:
                continue  # frozen: memories and position held
            cmd = self._cmd[i]
            out = cmd
            if self._has_lag[i]:
                out = self._lag_ca[i] * (cmd + self._lag_in[i]) + self._lag_cb[i] * self._lag_out[i]
                self._lag_in[i] = cmd
                self._lag_out[i] = out
            prev = self._rate_out[i]
            step = self._rate_step[i]
            if out - prev > step:
                out = prev + step
            elif prev - out > step:
                out = prev - step
            self._rate_out[i] = out
            self._pos[i] = min(max(out, self._pmin[i]), self._pmax[i])

    def outputs(self, out=None):
        """Absolute outputs in OUTPUT_NAMES order (SI, rad)."""
        if out is None:
            out = np.empty(len(OUTPUT_NAMES))
        np.add(self._x0, self._x, out=out[:4])  # q, V, alpha, theta (trim q is 0)
        out[4] = out[3] - out[2]  # gamma = theta - alpha
        out[5] = self._altitude_m
        out[6:9] = self._pos
        return out

    def inertial_speed_mps(self):
        """Inertial along-track speed (m/s): the airspeed (the linear model flies still air)."""
        return float(self._x0[1] + self._x[1])

    def read_outputs(self, out):
        """:meth:`outputs` into ``out``, also returned as a list of floats (as the airframe's)."""
        return self.outputs(out).tolist()

    def restart(self, outputs):
        """Put the model at the state of absolute ``outputs`` (OUTPUT_NAMES order: q, V, alpha,
        theta, fpa, altitude, positions), e.g. the airframe's at some instant: the re-initialized
        prediction.

        The fault state (effectiveness, damage, stuck) and the time are kept; the positions become
        those given (the lock-step mode's, which has no actuator memory to restart).
        """
        values = np.asarray(outputs, dtype=float)
        self._x = values[:4] - self._x0
        self._w[:4] = self._x
        self._altitude_m = float(values[5])
        self._pos[:] = values[6:9]

    def state_deviation(self):
        """Copy of the state deviation [q, V, alpha, theta] from trim."""
        return self._x.copy()

    # -- fault hooks ------------------------------------------------------------------------------
    def set_effectiveness(self, surface, k):
        """Scale the surface's control derivatives (column of B_p) by ``k`` (1.0 nominal)."""
        i = self._index(surface)
        if not 0.0 <= k <= 1.0:
            raise ValueError(f"effectiveness must be in [0, 1], got {k}")
        self._effectiveness[i] = float(k)
        self._discretize()

    def set_damage(self, fraction):
        """Add ``fraction / 0.1`` times the paper's A^delta to A_p (0.0 nominal)."""
        if fraction < 0.0:
            raise ValueError(f"damage fraction must be >= 0, got {fraction}")
        self._damage = float(fraction)
        self._discretize()

    def set_stuck(self, surface, stuck):
        """Freeze the surface at its present position (or release it)."""
        i = self._index(surface)
        self._stuck[i] = bool(stuck)

    def _index(self, surface):
        if surface not in SURFACES:
            raise UnknownSurfaceError(f"unknown surface {surface!r}; surfaces are {SURFACES}")
        return SURFACES.index(surface)

    def airframe_info(self):
        """Description for manifests."""
        return {
            "kind": "linear",
            "model": "seed paper Section 4 A_p, B_p (+ A_delta)",
            "rate_hz": self.rate_hz,
            "discretization": "exact zero-order hold (expm)",
            "actuators": {
                s: {
                    "min_rad": self._limits[s].min_rad,
                    "max_rad": self._limits[s].max_rad,
                    "rate_limit_rad_s": self._limits[s].rate_limit_rad_s,
                    "lag_s": self._limits[s].lag_s,
                }
                for s in SURFACES
            },
            "epr_lag_s": self._epr_lag_s,
            **({"ladder": dict(self._ladder)} if any(self._ladder.values()) else {}),
        }


def _first_order_modes(pole, inputs, initial):
    """``z[k] = pole * z[k-1] + inputs[k]`` with ``pole * z[-1] = initial`` (complex).

    The recursion of ``scipy.signal.lfilter([1], [1, -pole], inputs, zi=[initial])``, operation for
    operation (one complex product and one sum per frame, in that order), so its values are
    lfilter's to the last bit (``tests/test_spectral.py``) without importing ``scipy.signal``
    (1-1.7 s here, more than the flight it would serve). Python complex floats: four modes of a
    few thousand frames cost a few milliseconds.
    """
    out = inputs.tolist()
    carry = complex(initial)
    pole = complex(pole)
    for k, value in enumerate(out):
        value = carry + value
        out[k] = value
        carry = pole * value
    return out
