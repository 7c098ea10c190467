"""Runtime fault-tolerant controller: UIO + integral sliding mode + fixed allocation + autothrottle.

The seed paper's law (``../shared/seeds/000_681d06dfad78e124.txt``), sampled at the controller rate:

* unknown input observer (10)-(11): ``z' = A0 z + L y``, ``x_hat = z + H y``;
* switching function (65): ``sigma = G y - G y(0) + int (F x_hat - L_r r2) dt``;
* law (64): ``v = -F x_hat - G C A x_hat + L_r r2 - rho sigma / (||sigma|| + delta)`` (smoothing of
  Section 4.1), with ``rho`` fixed, adaptive ((47) and (50)) or zero (linear law alone);
* fixed allocation (6): ``u = B2^T v``, mapped to physical elevator/stabilizer deflections about
  trim;
* PI autothrottle on EPR (text after (61)): ``epr = Kp (r1 - V) + Ki x_r``, ``x_r' = r1 - V``.

All design matrices are in the design artifact's coordinates; measurements and commands cross this
module's boundary in physical units (rad, m/s, EPR) as absolute values. The linear dynamics
(observer, sigma integral, x_r) are discretized exactly with a zero-order hold on the measurements
and the reference (:func:`cosim.infra.discretize.zoh`, once, at construction), and every affine map
of a step is folded into one matrix, so a step costs one matrix-vector product plus the scalar
nonlinear term.

The :class:`IsmUioController` holds parameters only and never changes. What a flight changes, its
state and the scratch vectors a step works in, is a :class:`ControllerContext` the loop owns
(:meth:`IsmUioController.new_context`), advanced by the function
:meth:`IsmUioController.stepper` returns (Drake's rule: only the Context is modified).
"""

import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from cosim.config.names import COMMAND_COLUMNS, OBS_NAMES, PAPER_MEASURED
from cosim.controllers.protocol import COMMAND_NAMES  # noqa: F401  (re-exported: the commands, in order)
from cosim.infra.discretize import zoh

#: The signals the law reads (the paper's y = [q, V, theta] and the FPA reference), in step order.
LAW_INPUTS = PAPER_MEASURED + ("fpa_ref_rad",)
#: fixed rho, the adaptive rho of (47) and (50), or the linear law alone (rho = 0).
MODES = ("fixed", "adaptive", "linear")


def _mat(value, name):
    arr = np.atleast_2d(np.asarray(value, dtype=float))
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"design artifact: {name} has non-finite entries")
    return arr


@functools.lru_cache(maxsize=32)
def _discretize(ac_bytes, bc_bytes, nx, xr_index, dt):
    """Exact ZOH discretization of the controller dynamics (:func:`cosim.infra.discretize.zoh`).

    It depends on the design and the rate only, not on the trim or the gains, so a run's flights and
    a campaign worker's runs share it (keyed on the matrices' bytes). Returns read-only
    ``(Phi, Gam, r1_unit)``: ``r1_unit`` is the state's response over one hold interval to a unit
    constant on x_r's derivative (the ZOH input column of that constant).
    """
    Ac = np.frombuffer(ac_bytes).reshape(nx, nx)
    Bc = np.frombuffer(bc_bytes).reshape(nx, -1)
    Phi, Gam = zoh(Ac, Bc, dt)
    unit = np.zeros((nx, 1))
    unit[xr_index, 0] = 1.0
    r1_unit = zoh(Ac, unit, dt)[1][:, 0]
    parts = (Phi.copy(), Gam.copy(), r1_unit.copy())
    for arr in parts:
        arr.setflags(write=False)
    return parts


def _design_matrices(design):
    """The artifact's matrices (validated finite), coordinate maps and autothrottle gains."""
    mats = {
        name: _mat(design[name], name) for name in ("A", "C", "A0", "L", "H", "F", "G", "L_r", "B2")
    }
    coords = design.get("coordinates", {})
    n, p = mats["A"].shape[0], mats["C"].shape[0]
    mats["T_x"] = _mat(coords.get("T_x", np.eye(n)), "coordinates.T_x")
    mats["T_y"] = _mat(coords.get("T_y", np.eye(p)), "coordinates.T_y")
    mats["T_u"] = _mat(coords.get("T_u", np.eye(mats["B2"].shape[1])), "coordinates.T_u")
    mats["Kp"] = float(design["autothrottle"]["Kp"])
    mats["Ki"] = float(design["autothrottle"]["Ki"])
    return mats


def _continuous_dynamics(m):
    """(Ac, Bc) of the controller state xi = [z (n), s (l), x_r] driven (ZOH) by the deviations
    mu = [dq, dV, dtheta, r2], with y_d = T_y [x_r, dq, dV, dtheta]."""
    n, l = m["A"].shape[0], m["F"].shape[0]
    A0, L, H, F, L_r = m["A0"], m["L"], m["H"], m["F"], m["L_r"]
    ty_xr, ty_m = m["T_y"][:, :1], m["T_y"][:, 1:]
    nx = n + l + 1
    Ac = np.zeros((nx, nx))
    Bc = np.zeros((nx, 4))
    Ac[:n, :n] = A0
    Ac[:n, n + l :] = L @ ty_xr
    Bc[:n, :3] = L @ ty_m
    Ac[n : n + l, :n] = F
    Ac[n : n + l, n + l :] = F @ H @ ty_xr
    Bc[n : n + l, :3] = F @ H @ ty_m
    Bc[n : n + l, 3:] = -L_r
    Bc[n + l, 1] = -1.0  # x_r' = r1 - dV (r1 enters as a constant, see _step_map)
    return Ac, Bc


def _step_map(m, trim, Phi, Gam, r1, r1_resp):
    """The folded affine map of one step: ``[x_next, u, sigma, x_hat, v_l] = M [xi, y, r, 1]``
    (the eps row and column are added by the caller). ``r1`` is the airspeed command (deviation,
    m/s) and ``r1_resp`` the state's response to it over one interval.

    The input is w = [xi (nx), y_meas abs (3), fpa_ref abs, 1]; deviations are folded into the
    constant column: mu = S w with dq = q - q_trim, ..., r2 = fpa_ref - fpa_trim.
    """
    n, l = m["A"].shape[0], m["F"].shape[0]
    H, F, G, L_r = m["H"], m["F"], m["G"], m["L_r"]
    ty_xr, ty_m = m["T_y"][:, :1], m["T_y"][:, 1:]
    y3_trim = np.array([0.0, trim.vtas_mps, trim.theta_rad])  # trim is steady: q = 0
    u_trim = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])
    fpa_trim = float(trim.fpa_rad)
    nx = n + l + 1
    nw = nx + 3 + 1 + 1
    S_mu = np.zeros((4, nw))
    S_mu[:3, nx : nx + 3] = np.eye(3)
    S_mu[:3, -1] = -y3_trim
    S_mu[3, nx + 3] = 1.0
    S_mu[3, -1] = -fpa_trim
    S_xi = np.zeros((nx, nw))
    S_xi[:, :nx] = np.eye(nx)
    # y_d = T_y [x_r, dy3] as an affine map of w.
    S_yd = ty_xr @ S_xi[n + l : n + l + 1] + ty_m @ S_mu[:3]
    S_xhat = S_xi[:n] + H @ S_yd
    GCA = G @ m["C"] @ m["A"]
    S_vl = -(F + GCA) @ S_xhat + L_r @ S_mu[3:4]
    S_sigma = G @ S_yd + S_xi[n : n + l]
    S_u = np.zeros((3, nw))
    S_u[:2] = m["T_u"] @ m["B2"].T @ S_vl
    S_u[:2, -1] += u_trim[:2]
    S_u[2] = m["Kp"] * (-S_mu[1]) + m["Ki"] * S_xi[n + l]
    S_u[2, -1] += u_trim[2] + m["Kp"] * r1
    S_next = Phi @ S_xi + Gam @ S_mu
    S_next[:, -1] += r1_resp
    return np.vstack([S_next, S_u, S_sigma, S_xhat, S_vl])


def _initial_map(m, design, trim):
    """(z0_map, x0_obs): [z, s, x_r](0) = z0_map [q, V, theta, x_r0, 1] from the first measurement,
    z(0) = x_hat(0) - H y_d(0), s(0) = -G y_d(0) (so sigma(0) = 0)."""
    n, p, l = m["A"].shape[0], m["C"].shape[0], m["F"].shape[0]
    ty_xr, ty_m = m["T_y"][:, :1], m["T_y"][:, 1:]
    y3_trim = np.array([0.0, trim.vtas_mps, trim.theta_rad])
    x0_obs = np.asarray(design.get("x0_obs", np.zeros(n)), dtype=float).reshape(n)
    z0_map = np.zeros((n + l + 1, 5))  # columns: [q, V, theta] abs, x_r0, 1
    yd_of = np.hstack([ty_m, ty_xr, (-ty_m @ y3_trim).reshape(p, 1)])
    z0_map[:n] = -m["H"] @ yd_of
    z0_map[:n, -1] += x0_obs
    z0_map[n : n + l] = -m["G"] @ yd_of
    z0_map[n + l, 3] = 1.0
    return z0_map, x0_obs


def _adaptive_filter(design, dt, x0_obs):
    """(adaptive parameters, eps_decay, eps_gain, eps0) of the filter (47) and the gain (50)."""
    ad = design["adaptive"]
    adaptive = {
        k: float(ad[k])
        for k in ("p0", "m0", "m1", "delta_a", "lambda_0", "eta", "norm_GC", "norm_GCA")
    }
    if not 0.0 <= adaptive["lambda_0"] < 1.0:
        raise ValueError("design artifact: adaptive.lambda_0 must be in [0, 1)")
    m0, m1 = adaptive["m0"], adaptive["m1"]
    eps_decay = float(np.exp(-m0 * dt))
    eps_gain = float(m1 * (1.0 - eps_decay) / m0)
    # Proposition 2 needs sqrt(e(0)' P0 e(0)) < eps(0); the plant starts at trim, so
    # e(0) = -x0_obs. A 10 % margin keeps the inequality strict.
    P0 = _mat(ad["P0"], "adaptive.P0")
    eps0 = float(ad.get("eps0", 1.1 * np.sqrt(x0_obs @ P0 @ x0_obs) + 1e-6))
    return adaptive, eps_decay, eps_gain, eps0


def _split(design, trim, dt, l):
    """``(a, k, trim_stabilizer_rad)`` of the artifact's frequency-split allocation, or None."""
    split = design.get("allocation_split")
    if split is None:
        return None
    if l != 1:
        raise ValueError("design artifact: the frequency-split allocation needs l = 1")
    a = math.exp(-dt / float(split["tau_s"]))
    return (a, float(split["k_stabilizer_to_elevator"]), float(trim.stabilizer_rad))


def _split_stepper(a, k, trim_s):
    """``(elevator, stabilizer) -> (elevator, stabilizer)`` (absolute, rad) of the frequency split:
    the stabilizer flies the low-passed deviation of its command, the elevator adds ``k`` times the
    rest. The filter starts at the first command (no start transient)."""
    slow = None

    def split_step(u0, u1):
        nonlocal slow
        s = u1 - trim_s
        slow = s if slow is None else a * slow + (1.0 - a) * s
        return u0 + k * (s - slow), trim_s + slow

    return split_step


class ControllerStep(NamedTuple):
    """Commands and diagnostics of one controller step (views into one array; copy to keep)."""

    u: np.ndarray  # absolute commands, COMMAND_NAMES order
    sigma: np.ndarray  # switching function (65), shape (l,)
    x_hat: np.ndarray  # state estimate, design coordinates, shape (n,)
    rho: float  # modulation gain used in this step
    record: np.ndarray  # [u, sigma, x_hat] as one contiguous view, for the recorder


class ControllerContext:
    """What one flight of a :class:`IsmUioController` changes (Drake's Context): made by
    :meth:`IsmUioController.new_context` or :meth:`IsmUioController.flight_context`, advanced by
    the function of :meth:`IsmUioController.stepper` (or :meth:`step`, the Controller protocol's
    way).

    Attributes
    ----------
    w : ndarray
        The step's input vector ``[x, y_meas, fpa_ref, 1]`` (its last entry stays 1).
    state : ndarray
        View of the state in ``w`` (see :attr:`IsmUioController.state_names`).
    result : ndarray
        The result ``[x_next, u, sigma, x_hat, v_l]`` of the last step (see
        :meth:`IsmUioController.unpack`).
    rho : float
        The modulation gain the last step used (``IsmUioController.rho`` unless adaptive).
    x_r0 : float
        The autothrottle integrator at t = 0 (the recorded ``ctrl.x_r`` starts from it).
    """

    __slots__ = ("w", "state", "result", "rho", "x_r0", "sigma", "_step")

    def __init__(self, w, state, result, rho, sigma):
        self.w, self.state, self.result, self.rho, self.sigma = w, state, result, rho, sigma
        self.x_r0 = 0.0
        self._step = None

    def step(self, t_s, inputs):
        """The Controller protocol's step: ``inputs`` = [q, V_tas, theta, fpa_ref] (absolute) ->
        ``[elevator, stabilizer, epr, *sigma]`` (absolute commands, then the switching function)."""
        u = self._step(float(inputs[0]), float(inputs[1]), float(inputs[2]), float(inputs[3]))
        return list(u) + self.sigma.tolist()

    def close(self):
        """Nothing to release."""


@dataclass(frozen=True, eq=False)
class IsmUioController:
    """The sampled ISM/UIO controller as a block: ``step(t_s, x, y, fpa_ref_rad) -> (x_next, out)``.

    Build it with :meth:`from_design`. Parameters only, never changed: one controller may fly any
    number of flights, each in its own :class:`ControllerContext`. Its state ``x`` is a float array
    (see :attr:`state_names`); :meth:`initial_state` gives the state at t = 0 from the first
    measurement.
    """

    rate_hz: int
    mode: str
    rho: float
    delta: float
    n: int  # design state dimension
    l: int  # number of sliding surfaces (virtual controls)
    M: np.ndarray  # folded affine map: [x_next, u, sigma, x_hat, v_l] = M [x, y, r, 1]
    u_nl: np.ndarray  # (3, l): commands per unit of virtual control, T_u B2^T (EPR row 0)
    z0_map: np.ndarray  # (n + l + 1, 5): [z, s, x_r](0) from [q, V, theta, x_r0, 1]
    eps_decay: float  # exp(-m0 dt) of (47)
    eps_gain: float  # m1 (1 - exp(-m0 dt)) / m0
    eps0: float
    adaptive: dict = field(default_factory=dict)
    T_x: np.ndarray = None  # design coordinates of the physical state: x_d = T_x x_phys
    rho_max: float | None = None  # cap of the adaptive rho (rho_authority); None: no cap
    #: The frequency-split allocation (cosim/design/split.py): (pole a, k, trim stabilizer rad),
    #: or None for the paper's fixed allocation.
    split: tuple | None = None

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_design(
        cls,
        design,
        trim,
        rate_hz,
        rho=None,
        delta=None,
        mode="fixed",
        vtas_ref_mps=None,
        rho_max=None,
    ):
        """Sample the design at ``rate_hz`` around the trim point.

        Parameters
        ----------
        design : dict
            Design artifact (``Design.to_dict()`` or ``load_artifact``), matrices in design
            coordinates.
        trim : TrimPoint
            The plant's trim; measurements and commands are deviations from it inside the law.
        rate_hz : int
            Controller sampling rate (Hz); the hold interval is 1 / rate_hz.
        rho, delta : float, optional
            Modulation gain and smoothing of Section 4.1; default: the artifact's ``ism`` values.
        mode : {"fixed", "adaptive", "linear"}
            Fixed rho, the adaptive rho of (47) and (50), or the linear law alone (rho = 0).
        vtas_ref_mps : float, optional
            Airspeed command r1 (absolute); default: trim airspeed.
        rho_max : float, optional
            Adaptive mode: the gain of (50) is clipped to it (the surfaces' authority).
        """
        if mode not in MODES:
            raise ValueError(f"controller mode must be one of {MODES}, got {mode!r}")
        dt = 1.0 / int(rate_hz)
        m = _design_matrices(design)
        n, l = m["A"].shape[0], m["F"].shape[0]
        ism = design.get("ism", {})
        rho = float(ism.get("rho", 2.0) if rho is None else rho)
        delta = float(ism.get("delta", 0.01) if delta is None else delta)
        if mode == "linear":
            rho = 0.0
        if delta <= 0.0:
            raise ValueError("controller delta must be > 0")
        r1 = 0.0 if vtas_ref_mps is None else float(vtas_ref_mps) - trim.vtas_mps

        Ac, Bc = _continuous_dynamics(m)
        nx = n + l + 1
        Phi, Gam, r1_unit = _discretize(Ac.tobytes(), Bc.tobytes(), nx, n + l, dt)
        M = _step_map(m, trim, Phi, Gam, r1, r1_unit * r1)
        # The full controller state is [xi, eps]: give eps a column of w and a row of M (eps' = eps,
        # or its decay for the adaptive filter (47), whose ||x_hat|| input is added in the step).
        M = np.insert(M, nx, 0.0, axis=1)
        eps_row = np.zeros((1, M.shape[1]))
        M = np.vstack([M[:nx], eps_row, M[nx:]])

        u_nl = np.zeros((3, l))
        u_nl[:2] = m["T_u"] @ m["B2"].T
        z0_map, x0_obs = _initial_map(m, design, trim)
        adaptive, eps_decay, eps_gain, eps0 = {}, 1.0, 0.0, 0.0
        if mode == "adaptive":
            adaptive, eps_decay, eps_gain, eps0 = _adaptive_filter(design, dt, x0_obs)
        M[nx, nx] = eps_decay
        return cls(
            rate_hz=int(rate_hz),
            mode=mode,
            rho=rho,
            delta=delta,
            n=n,
            l=l,
            M=M,
            u_nl=u_nl,
            z0_map=z0_map,
            eps_decay=eps_decay,
            eps_gain=eps_gain,
            eps0=eps0,
            adaptive=adaptive,
            T_x=m["T_x"],
            rho_max=None if rho_max is None else float(rho_max),
            split=_split(design, trim, dt, l),
        )

    # -- block interface --------------------------------------------------------------------------
    @property
    def state_names(self):
        """Names of the state vector entries: the observer state z (design coordinates), the sigma
        integral(s), the autothrottle integrator x_r, and the adaptive-gain filter epsilon of
        (47)."""
        return tuple(
            [f"z{i}" for i in range(self.n)]
            + [f"sigma_int{i}" for i in range(self.l)]
            + ["x_r", "eps"]
        )

    @property
    def result_size(self):
        """Entries of the result vector ``[x_next, u, sigma, x_hat, v_l]`` a step fills."""
        return self.M.shape[0]

    def initial_state(self, y_meas):
        """Controller state at t = 0 given the first measurement ``y_meas`` (absolute,
        PAPER_MEASURED)."""
        x = np.empty(self.n + self.l + 2)
        x[:-1] = self.z0_map @ np.array([y_meas[0], y_meas[1], y_meas[2], 0.0, 1.0])
        x[-1] = self.eps0
        return x

    def step(self, t_s, x, y_meas, fpa_ref_rad):
        """One controller step at time ``t_s``: a pure function of its arguments.

        Parameters
        ----------
        t_s : float
            Time (s); the law is time invariant, kept for the block convention.
        x : ndarray
            Controller state (see :attr:`state_names`).
        y_meas : array_like
            Measured q (rad/s), V_tas (m/s), theta (rad), absolute, held over the next interval.
        fpa_ref_rad : float
            Flight-path-angle reference (absolute, rad), held over the next interval.

        Returns
        -------
        x_next : ndarray
            State at ``t_s + 1/rate_hz`` (a fresh array).
        out : ControllerStep
            Commands (absolute, COMMAND_NAMES order) and diagnostics at ``t_s``.

        Notes
        -----
        Runs :meth:`stepper` on a fresh context, so the loop's path and this one are one code.
        """
        context = self.flight_context(state=x)
        self.stepper(context)(
            float(y_meas[0]), float(y_meas[1]), float(y_meas[2]), float(fpa_ref_rad)
        )
        res = context.result
        return res[: self.n + self.l + 2], self.unpack(res, context.rho)

    # -- the Controller protocol
    # ---------------------------------------------------------------------
    input_names = LAW_INPUTS

    @property
    def diagnostic_names(self):
        """The switching function (65): ``sigma``, or ``sigma0``.. with several surfaces."""
        return ("sigma",) if self.l == 1 else tuple(f"sigma{i}" for i in range(self.l))

    def new_context(self, inputs0):
        """A fresh flight from tick 0's inputs ``[q, V_tas, theta, fpa_ref]`` (absolute), stepped by
        its ``step(t_s, inputs)``."""
        context = self.flight_context(inputs0)
        context._step = self.stepper(context)
        return context

    # -- allocation-free stepping (the loop's fast path)
    # -----------------------------------------------
    @property
    def lead(self):
        """Entries of the result before what the loop records: z and the sigma integral of
        x_next."""
        return self.n + self.l

    @property
    def record_groups(self):
        """``(prefix, names, internal)`` laid over ``result[lead:]``: x_next's x_r and eps (the next
        row's ctrl.x_r), the commands, sigma, and the estimate and linear law the table derives
        from."""
        return (
            ("next", ("x_r", "eps"), True),
            ("ctrl", COMMAND_COLUMNS, False),
            ("ctrl", self.diagnostic_names, False),
            ("obs_d", tuple(f"x{i}" for i in range(self.n)), True),
            ("v_l", tuple(f"v{i}" for i in range(self.l)), True),
        )

    @property
    def recorded_attributes(self):
        """Context attributes recorded per tick as ``ctrl.<name>``: the adaptive gain."""
        return ("rho",) if self.mode == "adaptive" else ()

    @property
    def derived_ctrl_names(self):
        """The ``ctrl.*`` columns :meth:`table_columns` derives (placed after the recorded ones)."""
        return ("ctrl.x_r",) if self.mode == "adaptive" else ("ctrl.x_r", "ctrl.rho")

    def flight_context(self, inputs0=None, result=None, *, state=None):
        """A fresh :class:`ControllerContext` for one flight.

        Parameters
        ----------
        inputs0 : array_like, optional
            Tick 0's inputs ``[q, V_tas, theta, ...]`` (absolute): the state is
            :meth:`initial_state` of them.
        result : ndarray, optional
            C-contiguous float64 vector of :attr:`result_size` entries that receives every step's
            result (the loop passes a view of its recording row, so nothing is copied there);
            default: a new array.
        state : array_like, optional
            The state itself (see :attr:`state_names`), instead of ``inputs0``.
        """
        nx = self.n + self.l + 1
        w = np.zeros(self.M.shape[1])
        w[-1] = 1.0
        if result is None:
            result = np.empty(self.result_size)
        elif (
            not isinstance(result, np.ndarray)
            or result.dtype != np.float64
            or result.shape != (self.result_size,)
            or not result.flags.c_contiguous
        ):
            raise ValueError(
                f"result must be a C-contiguous float64 vector of {self.result_size} entries"
            )
        i_s = nx + 4
        context = ControllerContext(w, w[: nx + 1], result, self.rho, result[i_s : i_s + self.l])
        if inputs0 is not None:
            context.state[:] = self.initial_state(inputs0)
        elif state is not None:
            context.state[:] = state
        context.x_r0 = float(context.state[nx - 1])
        return context

    def table_columns(self, context, column, trim):
        """The columns the table derives after a flight: ``ctrl.x_r`` and a fixed ``ctrl.rho``
        (placed with the recorded ``ctrl.*``), and the observer's ``obs.<state>``,
        ``obs.err.<state>`` (physical, absolute / x - x_hat) and ``obs.error_norm`` (||T_x x -
        x_hat|| in design coordinates, the norm of the paper's observer error analysis, Figure 1).

        ``column(name)`` gives a recorded column (internal ones too) over the flight's rows.
        Returns ``(with_ctrl, trailing)``: dicts of name -> array (or constant).
        """
        next_x_r = column("next.x_r")
        rows = len(next_x_r)
        x_r = np.empty(rows)  # x_r at the start of each tick: the state the
        if rows:  # tick before advanced it to
            x_r[0] = context.x_r0
            x_r[1:] = next_x_r[: rows - 1]
        with_ctrl = {"ctrl.x_r": x_r}
        if self.mode != "adaptive":
            with_ctrl["ctrl.rho"] = self.rho
        xhat_d = (
            np.ascontiguousarray(np.column_stack([column(f"obs_d.x{i}") for i in range(self.n)]))
            if rows
            else np.empty((0, self.n))
        )
        T_x = self.T_x
        xhat_phys = np.linalg.solve(T_x, xhat_d.T).T
        x_true = np.column_stack(
            [
                x_r,
                column("plant.q_rad_s"),
                column("plant.vtas_mps") - trim.vtas_mps,
                column("plant.alpha_rad") - trim.alpha_rad,
                column("plant.theta_rad") - trim.theta_rad,
            ]
        )
        trim_abs = np.array([0.0, 0.0, trim.vtas_mps, trim.alpha_rad, trim.theta_rad])
        err_d = x_true @ T_x.T - xhat_d
        trailing = {}
        est, err = xhat_phys + trim_abs, x_true - xhat_phys
        for i, name in enumerate(OBS_NAMES):
            trailing[f"obs.{name}"] = est[:, i]
            trailing[f"obs.err.{name}"] = err[:, i]
        trailing["obs.error_norm"] = np.sqrt(np.sum(err_d**2, axis=1))
        return with_ctrl, trailing

    def stepper(self, context):
        """The step of this controller on ``context``, as one function with everything it reads
        bound once (the loop's path; :meth:`step` runs it too).

        Returns
        -------
        callable
            ``step(q_rad_s, vtas_mps, theta_rad, fpa_ref_rad) -> (elevator, stabilizer, epr)``:
            measurements (absolute) and reference of this step as floats; fills
            ``context.result``, advances ``context.state`` (and ``context.rho``) and returns the
            commands (absolute) as floats.
        """
        n, l = self.n, self.l
        nx = n + l + 1
        w, res = context.w, context.result
        w_state, res_state = w[: nx + 1], res[: nx + 1]
        i_q, i_v, i_th, i_ref = nx + 1, nx + 2, nx + 3, nx + 4
        i_u0, i_u1, i_s = nx + 1, nx + 2, nx + 4
        u_view = res[nx + 1 : nx + 4]
        u_sigma = res[nx + 1 : nx + 5]  # [elevator, stabilizer, epr, sigma] when l = 1
        sigma = res[i_s : i_s + l]
        dot = self.M.dot
        rho_fixed, delta, u_nl = self.rho, self.delta, self.u_nl
        e, st = float(u_nl[0, 0]), float(u_nl[1, 0])  # (EPR takes no sliding term)
        adapt = self._adaptive_gain(context) if self.mode == "adaptive" else None
        scalar = l == 1
        split = self.split
        split_step = None if split is None else _split_stepper(*split)

        def step(q, vtas, theta, fpa_ref):
            w[i_q] = q
            w[i_v] = vtas
            w[i_th] = theta
            w[i_ref] = fpa_ref
            dot(w, res)  # positional out: numpy's fast path
            rho = rho_fixed if adapt is None else adapt()
            # The sliding term of (64), smoothed: -rho sigma / (||sigma|| + delta) through u_nl.
            if scalar:
                # On Python floats (the same IEEE arithmetic as on numpy scalars, cheaper).
                u0, u1, u2, s = u_sigma.tolist()
                if rho != 0.0:
                    k = -rho * s / (abs(s) + delta)
                    u0 = u0 + e * k
                    u1 = u1 + st * k
                    res[i_u0] = u0
                    res[i_u1] = u1
                if split is not None:
                    u0, u1 = split_step(u0, u1)
                    res[i_u0] = u0
                    res[i_u1] = u1
            else:
                if rho != 0.0:
                    s_norm = math.sqrt(float(sigma @ sigma))
                    res[i_u0 : i_u0 + 3] += u_nl @ (sigma * (-rho / (s_norm + delta)))
                u0, u1, u2 = u_view.tolist()
            w_state[:] = res_state
            return u0, u1, u2

        return step

    def _adaptive_gain(self, context):
        """A function computing rho of (50) from this step's ||x_hat||, ||v_l|| and the eps it
        started from, adding the filter (47)'s ||x_hat|| input to eps_next; it stores rho in
        ``context.rho`` and returns it."""
        n, l = self.n, self.l
        nx = n + l + 1
        w, res = context.w, context.result
        x_hat = res[nx + 4 + l : nx + 4 + l + n]
        v_l = res[nx + 4 + l + n :]
        ad = self.adaptive
        delta_a, norm_GC, norm_GCA = ad["delta_a"], ad["norm_GC"], ad["norm_GCA"]
        p0, eta, lambda_0, eps_gain = ad["p0"], ad["eta"], ad["lambda_0"], self.eps_gain
        cap = self.rho_max

        def adapt():
            xh_norm = math.sqrt(float(x_hat @ x_hat))
            rho = (
                delta_a * norm_GC * xh_norm
                + math.sqrt(float(v_l @ v_l))
                + float(w[nx]) * (norm_GCA + delta_a * norm_GC) / p0
                + eta
            ) / (1.0 - lambda_0)
            if cap is not None and rho > cap:
                rho = cap
            res[nx] += eps_gain * xh_norm
            context.rho = rho
            return rho

        return adapt

    @property
    def u_slice(self):
        """Commands (absolute, COMMAND_NAMES order) in the result vector."""
        nx1 = self.n + self.l + 2
        return slice(nx1, nx1 + 3)

    @property
    def record_slice(self):
        """[u, sigma, x_hat] in the result vector (ControllerStep.record)."""
        nx1 = self.n + self.l + 2
        return slice(nx1, nx1 + 3 + self.l + self.n)

    def unpack(self, res, rho):
        """ControllerStep of views into a result vector; ``rho`` is the one its step used."""
        n, l = self.n, self.l
        nx1 = n + l + 2
        return ControllerStep(
            u=res[nx1 : nx1 + 3],
            sigma=res[nx1 + 3 : nx1 + 3 + l],
            x_hat=res[nx1 + 3 + l : nx1 + 3 + l + n],
            rho=rho,
            record=res[nx1 : nx1 + 3 + l + n],
        )
