"""Runtime fault-tolerant controller: UIO + integral sliding mode + fixed allocation + autothrottle.

The seed paper's law (``../shared/seeds/000_681d06dfad78e124.txt``), sampled at the controller rate:

* unknown input observer (10)-(11): ``z' = A0 z + L y``, ``x_hat = z + H y``;
* switching function (65): ``sigma = G y - G y(0) + int (F x_hat - L_r r2) dt``;
* law (64): ``v = -F x_hat - G C A x_hat + L_r r2 - rho sigma / (||sigma|| + delta)`` (smoothing of
  Section 4.1), with ``rho`` fixed, adaptive ((47) and (50)) or zero (linear law alone);
* fixed allocation (6): ``u = B2^T v``, mapped to physical elevator/stabilizer deflections about trim;
* PI autothrottle on EPR (text after (61)): ``epr = Kp (r1 - V) + Ki x_r``, ``x_r' = r1 - V``.

All design matrices are in the design artifact's coordinates; measurements and commands cross this
module's boundary in physical units (rad, m/s, EPR) as absolute values. The linear dynamics (observer,
sigma integral, x_r) are discretized exactly with a zero-order hold on the measurements and the
reference (``scipy.linalg.expm`` of the augmented matrix, once, at construction), and every affine map
of a step is folded into one matrix, so a step costs one matrix-vector product plus the scalar
nonlinear term.
"""

import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.linalg

from cosim.config.names import MEAS_NAMES

#: Commands the controller returns, absolute, in the plants' INPUT_NAMES order.
COMMAND_NAMES = ("elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd")
#: fixed rho, the adaptive rho of (47) and (50), or the linear law alone (rho = 0).
MODES = ("fixed", "adaptive", "linear")


def _mat(value, name):
    arr = np.atleast_2d(np.asarray(value, dtype=float))
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"design artifact: {name} has non-finite entries")
    return arr


@functools.lru_cache(maxsize=32)
def _zoh(ac_bytes, bc_bytes, nx, xr_index, dt):
    """Exact ZOH discretization of the controller dynamics (the two matrix exponentials).

    It depends on the design and the rate only, not on the trim or the gains, so a run's flights and
    a campaign worker's runs share it (keyed on the matrices' bytes). Returns read-only
    ``(Phi, Gam, r1_unit)``: ``r1_unit`` is the state's response over one hold interval to a unit
    constant on x_r's derivative.
    """
    Ac = np.frombuffer(ac_bytes).reshape(nx, nx)
    Bc = np.frombuffer(bc_bytes).reshape(nx, -1)
    nu = Bc.shape[1]
    aug = np.zeros((nx + nu, nx + nu))
    aug[:nx, :nx], aug[:nx, nx:] = Ac, Bc
    ed = scipy.linalg.expm(aug * dt)
    r1_aug = np.zeros((nx + 1, nx + 1))
    r1_aug[:nx, :nx] = Ac
    r1_aug[xr_index, nx] = 1.0
    r1_unit = scipy.linalg.expm(r1_aug * dt)[:nx, nx]
    parts = (ed[:nx, :nx].copy(), ed[:nx, nx:].copy(), r1_unit.copy())
    for arr in parts:
        arr.setflags(write=False)
    return parts


class ControllerStep(NamedTuple):
    """Commands and diagnostics of one controller step (views into one array; copy to keep)."""

    u: np.ndarray          # absolute commands, COMMAND_NAMES order
    sigma: np.ndarray      # switching function (65), shape (l,)
    x_hat: np.ndarray      # state estimate, design coordinates, shape (n,)
    rho: float             # modulation gain used in this step
    record: np.ndarray     # [u, sigma, x_hat] as one contiguous view, for the recorder


@dataclass(frozen=True, eq=False)
class Controller:
    """The sampled ISM/UIO controller as a block: ``step(t_s, x, y, fpa_ref_rad) -> (x_next, out)``.

    Build it with :meth:`from_design`. Its state ``x`` is a float array (see :attr:`state_names`);
    :meth:`initial_state` gives the state at t = 0 from the first measurement.
    """

    rate_hz: int
    mode: str
    rho: float
    delta: float
    n: int                       # design state dimension
    l: int                       # number of sliding surfaces (virtual controls)
    M: np.ndarray                # folded affine map: [x_next, u, sigma, x_hat, v_l] = M [x, y, r, 1]
    u_nl: np.ndarray             # (3, l): commands per unit of virtual control, T_u B2^T (EPR row 0)
    z0_map: np.ndarray           # (n + l + 1, 5): [z, s, x_r](0) from [q, V, theta, x_r0, 1]
    eps_decay: float             # exp(-m0 dt) of (47)
    eps_gain: float              # m1 (1 - exp(-m0 dt)) / m0
    eps0: float
    adaptive: dict = field(default_factory=dict)
    T_x: np.ndarray = None       # design coordinates of the physical state: x_d = T_x x_phys
    _w: np.ndarray = None        # scratch input vector [x, y_meas, fpa_ref, 1] (its last entry stays 1)
    _res: np.ndarray = None      # scratch result vector M w (see stepper)
    _rho: list = None            # [rho of the last step]
    _y_view: np.ndarray = None   # the measurements' entries of w, a view made once
    _u_nl0: tuple = None         # (elevator, stabilizer) of u_nl[:, 0], for the common l = 1 case

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_design(cls, design, trim, rate_hz, rho=None, delta=None, mode="fixed", vtas_ref_mps=None):
        """Sample the design at ``rate_hz`` around the trim point.

        Parameters
        ----------
        design : dict
            Design artifact (``Design.to_dict()`` or ``load_artifact``), matrices in design coordinates.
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
        """
        if mode not in MODES:
            raise ValueError(f"controller mode must be one of {MODES}, got {mode!r}")
        dt = 1.0 / int(rate_hz)
        A, C = _mat(design["A"], "A"), _mat(design["C"], "C")
        A0, L, H = _mat(design["A0"], "A0"), _mat(design["L"], "L"), _mat(design["H"], "H")
        F, G = _mat(design["F"], "F"), _mat(design["G"], "G")
        L_r, B2 = _mat(design["L_r"], "L_r"), _mat(design["B2"], "B2")
        coords = design.get("coordinates", {})
        n, p, l = A.shape[0], C.shape[0], F.shape[0]
        T_x = _mat(coords.get("T_x", np.eye(n)), "coordinates.T_x")
        T_y = _mat(coords.get("T_y", np.eye(p)), "coordinates.T_y")
        T_u = _mat(coords.get("T_u", np.eye(B2.shape[1])), "coordinates.T_u")
        Kp = float(design["autothrottle"]["Kp"])
        Ki = float(design["autothrottle"]["Ki"])
        ism = design.get("ism", {})
        rho = float(ism.get("rho", 2.0) if rho is None else rho)
        delta = float(ism.get("delta", 0.01) if delta is None else delta)
        if mode == "linear":
            rho = 0.0
        if delta <= 0.0:
            raise ValueError("controller delta must be > 0")

        # Trim values of the measured signals and the commands.
        y3_trim = np.array([0.0, trim.vtas_mps, trim.theta_rad])     # trim is steady: q = 0
        u_trim = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])
        fpa_trim = float(trim.fpa_rad)
        r1 = 0.0 if vtas_ref_mps is None else float(vtas_ref_mps) - trim.vtas_mps

        # Continuous controller dynamics, state xi = [z (n), s (l), x_r], ZOH input
        # mu = [dq, dV, dtheta, r2] (deviations):  y_d = T_y [x_r, dq, dV, dtheta].
        ty_xr, ty_m = T_y[:, :1], T_y[:, 1:]
        nx = n + l + 1
        Ac = np.zeros((nx, nx))
        Bc = np.zeros((nx, 4))
        Ac[:n, :n] = A0
        Ac[:n, n + l:] = L @ ty_xr
        Bc[:n, :3] = L @ ty_m
        Ac[n:n + l, :n] = F
        Ac[n:n + l, n + l:] = F @ H @ ty_xr
        Bc[n:n + l, :3] = F @ H @ ty_m
        Bc[n:n + l, 3:] = -L_r
        Bc[n + l, 1] = -1.0                     # x_r' = r1 - dV (r1 enters as a constant below)
        Phi, Gam, r1_unit = _zoh(Ac.tobytes(), Bc.tobytes(), nx, n + l, dt)
        r1_resp = r1_unit * r1

        # Affine input w = [xi (nx), y_meas abs (3), fpa_ref abs, 1]; deviations folded into the
        # constant column: mu = S w with dq = q - q_trim, ..., r2 = fpa_ref - fpa_trim.
        nw = nx + 3 + 1 + 1
        S_mu = np.zeros((4, nw))
        S_mu[:3, nx:nx + 3] = np.eye(3)
        S_mu[:3, -1] = -y3_trim
        S_mu[3, nx + 3] = 1.0
        S_mu[3, -1] = -fpa_trim
        S_xi = np.zeros((nx, nw))
        S_xi[:, :nx] = np.eye(nx)
        # y_d = T_y [x_r, dy3] as an affine map of w.
        S_yd = ty_xr @ S_xi[n + l:n + l + 1] + ty_m @ S_mu[:3]
        S_xhat = S_xi[:n] + H @ S_yd
        GCA = G @ C @ A
        S_vl = -(F + GCA) @ S_xhat + L_r @ S_mu[3:4]
        S_sigma = G @ S_yd + S_xi[n:n + l]
        S_u = np.zeros((3, nw))
        S_u[:2] = T_u @ B2.T @ S_vl
        S_u[:2, -1] += u_trim[:2]
        S_u[2] = Kp * (-S_mu[1]) + Ki * S_xi[n + l]
        S_u[2, -1] += u_trim[2] + Kp * r1
        S_next = Phi @ S_xi + Gam @ S_mu
        S_next[:, -1] += r1_resp
        M = np.vstack([S_next, S_u, S_sigma, S_xhat, S_vl])
        # The full controller state is [xi, eps]: give eps a column of w and a row of M (eps' = eps,
        # or its decay for the adaptive filter (47), whose ||x_hat|| input is added in step()).
        M = np.insert(M, nx, 0.0, axis=1)
        eps_row = np.zeros((1, M.shape[1]))
        M = np.vstack([M[:nx], eps_row, M[nx:]])

        u_nl = np.zeros((3, l))
        u_nl[:2] = T_u @ B2.T

        # Initial state from the first measurement: z(0) = x_hat(0) - H y_d(0), s(0) = -G y_d(0).
        x0_obs = np.asarray(design.get("x0_obs", np.zeros(n)), dtype=float).reshape(n)
        z0_map = np.zeros((nx, 5))                  # columns: [q, V, theta] abs, x_r0, 1
        yd_of = np.hstack([ty_m, ty_xr, (-ty_m @ y3_trim).reshape(p, 1)])
        z0_map[:n] = -H @ yd_of
        z0_map[:n, -1] += x0_obs
        z0_map[n:n + l] = -G @ yd_of
        z0_map[n + l, 3] = 1.0

        adaptive = {}
        eps_decay, eps_gain, eps0 = 1.0, 0.0, 0.0
        if mode == "adaptive":
            ad = design["adaptive"]
            adaptive = {k: float(ad[k]) for k in ("p0", "m0", "m1", "delta_a", "lambda_0", "eta",
                                                   "norm_GC", "norm_GCA")}
            if not 0.0 <= adaptive["lambda_0"] < 1.0:
                raise ValueError("design artifact: adaptive.lambda_0 must be in [0, 1)")
            m0, m1 = adaptive["m0"], adaptive["m1"]
            eps_decay = float(np.exp(-m0 * dt))
            eps_gain = float(m1 * (1.0 - eps_decay) / m0)
            # Proposition 2 needs sqrt(e(0)' P0 e(0)) < eps(0); the plant starts at trim, so
            # e(0) = -x0_obs. A 10 % margin keeps the inequality strict.
            P0 = _mat(ad["P0"], "adaptive.P0")
            eps0 = float(ad.get("eps0", 1.1 * np.sqrt(x0_obs @ P0 @ x0_obs) + 1e-6))
        M[nx, nx] = eps_decay
        w = np.zeros(M.shape[1])
        w[-1] = 1.0
        res = np.empty(M.shape[0])
        return cls(rate_hz=int(rate_hz), mode=mode, rho=rho, delta=delta, n=n, l=l, M=M, u_nl=u_nl,
                   z0_map=z0_map, eps_decay=eps_decay, eps_gain=eps_gain, eps0=eps0, adaptive=adaptive,
                   T_x=T_x, _w=w, _res=res, _rho=[rho], _y_view=w[nx + 1:nx + 4],
                   _u_nl0=(float(u_nl[0, 0]), float(u_nl[1, 0])))

    # -- block interface --------------------------------------------------------------------------
    @property
    def state_names(self):
        """Names of the state vector entries: the observer state z (design coordinates), the sigma
        integral(s), the autothrottle integrator x_r, and the adaptive-gain filter epsilon of (47)."""
        return tuple([f"z{i}" for i in range(self.n)] + [f"sigma_int{i}" for i in range(self.l)]
                     + ["x_r", "eps"])

    def initial_state(self, y_meas):
        """Controller state at t = 0 given the first measurement ``y_meas`` (absolute, MEAS_NAMES)."""
        x = np.empty(self.n + self.l + 2)
        x[:-1] = self.z0_map @ np.array([y_meas[0], y_meas[1], y_meas[2], 0.0, 1.0])
        x[-1] = self.eps0
        return x

    def step(self, t_s, x, y_meas, fpa_ref_rad):
        """One controller step at time ``t_s``.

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
            State at ``t_s + 1/rate_hz``.
        out : ControllerStep
            Commands (absolute, COMMAND_NAMES order) and diagnostics at ``t_s``.

        Notes
        -----
        A pure function of its arguments, returning fresh arrays; it shares the scratch vectors
        with :meth:`stepper`, whose held state it overwrites.
        """
        nx = self.n + self.l + 1
        self._w[:nx + 1] = x
        res = self._evaluate(y_meas, fpa_ref_rad).copy()     # the caller may keep the views below
        return res[:nx + 1], self.unpack(res)

    # -- allocation-free stepping (the loop) --------------------------------------------------------
    def load_state(self, x):
        """Make ``x`` (see :attr:`state_names`) the state a :meth:`stepper` starts from."""
        self._w[:self.n + self.l + 2] = x

    @property
    def state(self):
        """View of the state a :meth:`stepper` advances (read-only by convention)."""
        return self._w[:self.n + self.l + 2]

    @property
    def result(self):
        """The scratch result vector a :meth:`stepper` fills by default, on every call."""
        return self._res

    def stepper(self, result=None):
        """Allocation-free stepping on the state held in the controller (:meth:`load_state`), as one
        function with everything it reads bound once (the loop's path).

        Parameters
        ----------
        result : ndarray, optional
            C-contiguous float64 vector of ``len(self.result)`` entries that receives the result
            ``[x_next, u, sigma, x_hat, v_l]`` of every step (the loop passes a view of its recording
            row, so nothing is copied there); default :attr:`result`.

        Returns
        -------
        callable
            ``step(q_rad_s, vtas_mps, theta_rad, fpa_ref_rad) -> (elevator, stabilizer, epr)``:
            measurements (absolute) and reference of this step as floats; advances the state held
            in the controller (:meth:`load_state`) and returns the commands (absolute) as floats.
            The arithmetic of :meth:`step`, operation for operation, so the results are equal to
            the last bit; one flight at a time per controller.
        """
        res = self._res if result is None else result
        if (not isinstance(res, np.ndarray) or res.dtype != np.float64 or res.shape != self._res.shape
                or not res.flags.c_contiguous):
            raise ValueError(f"result must be a C-contiguous float64 vector of {len(self._res)} entries")
        n, l = self.n, self.l
        nx = n + l + 1
        w = self._w
        w_state, res_state = w[:nx + 1], res[:nx + 1]
        i_q, i_v, i_th, i_ref = nx + 1, nx + 2, nx + 3, nx + 4
        i_u0, i_u1 = nx + 1, nx + 2
        u_view = res[nx + 1:nx + 4]
        evaluate = self._evaluate

        if self.mode == "adaptive" or l != 1:
            def step(q, vtas, theta, fpa_ref):
                evaluate((q, vtas, theta), fpa_ref, res)
                w_state[:] = res_state
                return tuple(u_view.tolist())
            return step

        dot = self.M.dot
        u_sigma = res[nx + 1:nx + 5]                 # [elevator, stabilizer, epr, sigma]
        rho, delta = self.rho, self.delta
        e, st = self._u_nl0

        def step(q, vtas, theta, fpa_ref):
            w[i_q] = q
            w[i_v] = vtas
            w[i_th] = theta
            w[i_ref] = fpa_ref
            dot(w, res)
            u0, u1, u2, s = u_sigma.tolist()
            if rho != 0.0:
                k = -rho * s / (abs(s) + delta)
                u0 = u0 + e * k
                u1 = u1 + st * k
                res[i_u0] = u0
                res[i_u1] = u1
            w_state[:] = res_state
            return u0, u1, u2

        return step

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

    def unpack(self, res):
        """ControllerStep of views into a result vector; ``rho`` is the one its step used."""
        n, l = self.n, self.l
        nx1 = n + l + 2
        return ControllerStep(u=res[nx1:nx1 + 3], sigma=res[nx1 + 3:nx1 + 3 + l],
                              x_hat=res[nx1 + 3 + l:nx1 + 3 + l + n], rho=self.last_rho,
                              record=res[nx1:nx1 + 3 + l + n])

    @property
    def last_rho(self):
        """The modulation gain used by the last step (``rho`` unless adaptive)."""
        return self._rho[0]

    def _evaluate(self, y_meas, fpa_ref_rad, res=None):
        """M w and the nonlinear terms into ``res`` (default the scratch result), from the state
        already in w."""
        n, l = self.n, self.l
        nx = n + l + 1
        w = self._w
        if res is None:
            res = self._res
        self._y_view[:] = y_meas
        w[nx + 4] = fpa_ref_rad
        self.M.dot(w, res)                # into the scratch result (positional out: the fast path)
        if self.mode == "adaptive":
            # rho of (50) from this step's ||x_hat||, ||v_l|| and the eps it started from (w).
            ad = self.adaptive
            x_hat = res[nx + 4 + l:nx + 4 + l + n]
            v_l = res[nx + 4 + l + n:]
            xh_norm = math.sqrt(float(x_hat @ x_hat))
            rho = (ad["delta_a"] * ad["norm_GC"] * xh_norm + math.sqrt(float(v_l @ v_l))
                   + float(w[nx]) * (ad["norm_GCA"] + ad["delta_a"] * ad["norm_GC"]) / ad["p0"]
                   + ad["eta"]) / (1.0 - ad["lambda_0"])
            res[nx] += self.eps_gain * xh_norm
            self._rho[0] = rho
        else:
            rho = self.rho
        if rho != 0.0:
            if l == 1:
                # On Python floats (the same IEEE arithmetic as on numpy scalars, cheaper).
                s = res.item(nx + 4)
                k = -rho * s / (abs(s) + self.delta)
                e, st = self._u_nl0                # (EPR takes no sliding term)
                res[nx + 1] = res.item(nx + 1) + e * k
                res[nx + 2] = res.item(nx + 2) + st * k
            else:
                sigma = res[nx + 4:nx + 4 + l]
                s_norm = math.sqrt(float(sigma @ sigma))
                res[nx + 1:nx + 4] += self.u_nl @ (sigma * (-rho / (s_norm + self.delta)))
        return res
