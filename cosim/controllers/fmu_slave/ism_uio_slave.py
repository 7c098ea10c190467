"""The paper's ISM/UIO controller as an FMI 2.0 co-simulation slave (pythonfmu), its design baked
in.

Shipped inside the FMU that ``python -m cosim export-fmu`` writes; it imports numpy and pythonfmu
only (never cosim), and reads everything it computes with from its resources folder:

* ``ism_uio_design.npz``: the controller's folded matrices and scalars, float64 exactly as the
  exporter's ``cosim.controllers.ism_uio.IsmUioController`` holds them (``M``, ``u_nl``, ``z0_map``,
  ``rho``, ``delta``, ``eps0``, ``eps_gain``, the adaptive gains of (47) and (50), the rate);
* ``ism_uio_provenance.json``: what the design is and where it came from (design hash, gains, trim,
  rate, cosim version, git revision), also shown in modelDescription.xml.

Variables (absolute values, SI units and rad, named like the harness's signals and commands):
inputs ``q_rad_s``, ``vtas_mps``, ``theta_rad`` (measurements) and ``fpa_ref_rad`` (the FPA
reference); outputs ``elevator_cmd_rad``, ``stabilizer_cmd_rad``, ``epr_cmd`` and the diagnostic
``sigma`` (the switching function (65); ``sigma0`` ... for several sliding surfaces).

Timing: a sampled law at the fixed rate it was designed at. The importer sets the inputs at t,
calls ``doStep(t, 1/rate_hz)`` and reads the outputs: the commands at t, to be held over
[t, t + 1/rate_hz); the step advances the controller state to t + 1/rate_hz. The first ``doStep``
sets the initial state from its inputs (the harness's ``initial_state`` of tick 0's measurement),
so what is set during initialization matters only as far as it is still set at that first step.
Before the first ``doStep`` the outputs hold the trim commands and ``sigma = 0`` (nothing computed
yet). A ``doStep`` of another size computes nothing, logs why (category ``logStatusError``) and
returns ``fmi2Discard`` with the last successful time at t: pythonfmu maps a failed ``do_step`` to
``fmi2Discard`` and any Python exception to ``fmi2Fatal``, and has no path to ``fmi2Error``.

The step repeats ``Controller.stepper``'s arithmetic operation for operation (one ``M.dot(w, out)``,
then the scalar sliding term on Python floats in the same order), so for identical inputs the
commands are bit-identical to the native controller's.
"""

import json
import math
from pathlib import Path

import numpy as np
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

#: Resources the exporter writes beside this file.
DESIGN_FILE = "ism_uio_design.npz"
PROVENANCE_FILE = "ism_uio_provenance.json"
#: Arrays and scalars of DESIGN_FILE.
ARRAY_KEYS = ("M", "u_nl", "z0_map")
SCALAR_KEYS = (
    "rate_hz",
    "n",
    "l",
    "rho",
    "delta",
    "eps0",
    "eps_gain",
    "adaptive_on",
    "delta_a",
    "norm_GC",
    "norm_GCA",
    "p0",
    "eta",
    "lambda_0",
    "q_trim_rad_s",
    "vtas_trim_mps",
    "theta_trim_rad",
    "fpa_trim_rad",
    "elevator_trim_rad",
    "stabilizer_trim_rad",
    "epr_trim",
)
#: Inputs in the order of the step's arguments, and the commands in the order of the result.
INPUTS = (
    ("q_rad_s", "measured pitch rate (rad/s)"),
    ("vtas_mps", "measured true airspeed (m/s)"),
    ("theta_rad", "measured pitch attitude (rad)"),
    ("fpa_ref_rad", "flight-path-angle reference (rad)"),
)
COMMANDS = (
    ("elevator_cmd_rad", "elevator command, absolute (rad), held over the next period"),
    ("stabilizer_cmd_rad", "stabilizer command, absolute (rad), held over the next period"),
    ("epr_cmd", "engine pressure ratio command, absolute, held over the next period"),
)
#: A doStep is of the baked period when within this fraction of it (t_{k+1} - t_k of an importer
#: counting k / rate_hz differs from 1 / rate_hz by rounding only, ~1e-13 relative).
STEP_RTOL = 1e-9


class IsmUio(Fmi2Slave):
    """The sampled ISM/UIO law of the seed paper at its baked design, trim and rate."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        res = Path(self.resources)
        with np.load(res / DESIGN_FILE, allow_pickle=False) as data:
            arrays = {k: np.ascontiguousarray(data[k], dtype=np.float64) for k in ARRAY_KEYS}
            scalars = {k: data[k].item() for k in SCALAR_KEYS}
        info = json.loads((res / PROVENANCE_FILE).read_text(encoding="utf-8"))
        model = info["model_description"]
        self.description = model["description"]
        self.author = model["author"]
        self.version = model["version"]
        self._generation_tool = model["generation_tool"]

        self._M, self._u_nl, self._z0_map = arrays["M"], arrays["u_nl"], arrays["z0_map"]
        self._n, self._l = int(scalars["n"]), int(scalars["l"])
        self._rate_hz = int(scalars["rate_hz"])
        self._dt = 1.0 / self._rate_hz
        self._rho, self._delta = float(scalars["rho"]), float(scalars["delta"])
        self._eps0, self._eps_gain = float(scalars["eps0"]), float(scalars["eps_gain"])
        self._adaptive = bool(scalars["adaptive_on"])
        self._ad = {
            k: float(scalars[k])
            for k in ("delta_a", "norm_GC", "norm_GCA", "p0", "eta", "lambda_0")
        }
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=self._dt)
        self._step = None  # bound at the first doStep, from its inputs

        # Inputs start at the trim the design was made about; outputs at the trim commands.
        self.q_rad_s = float(scalars["q_trim_rad_s"])
        self.vtas_mps = float(scalars["vtas_trim_mps"])
        self.theta_rad = float(scalars["theta_trim_rad"])
        self.fpa_ref_rad = float(scalars["fpa_trim_rad"])
        self.elevator_cmd_rad = float(scalars["elevator_trim_rad"])
        self.stabilizer_cmd_rad = float(scalars["stabilizer_trim_rad"])
        self.epr_cmd = float(scalars["epr_trim"])
        self._sigma_names = (
            ("sigma",) if self._l == 1 else tuple(f"sigma{i}" for i in range(self._l))
        )
        for name in self._sigma_names:
            setattr(self, name, 0.0)
        for name, text in INPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.input, description=text))
        for name, text in COMMANDS:
            self.register_variable(
                Real(
                    name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.discrete,
                    description=text,
                )
            )
        for i, name in enumerate(self._sigma_names):
            self.register_variable(
                Real(
                    name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.discrete,
                    description=f"switching function (65), surface {i}, at the step's start",
                )
            )

    def to_xml(self, model_options=None):
        """The model description, its generationTool naming cosim (pythonfmu names itself)."""
        root = super().to_xml(model_options or {})
        root.set("generationTool", self._generation_tool)
        return root

    # -- the law -----------------------------------------------------------------------------------
    def _initial_context(self, q, vtas, theta):
        """Controller.initial_state + Controller.new_context: [z, s, x_r, eps](0) from the first
        measurement, in the step's input vector w = [state, y, fpa_ref, 1]."""
        n, l = self._n, self._l
        w = np.zeros(self._M.shape[1])
        w[-1] = 1.0
        x = np.empty(n + l + 2)
        x[:-1] = self._z0_map @ np.array([q, vtas, theta, 0.0, 1.0])
        x[-1] = self._eps0
        w[: n + l + 2] = x
        return w, np.empty(self._M.shape[0])

    def _stepper(self, w, res):
        """Controller.stepper (and Controller._adaptive_gain) on (w, res), operation for
        operation."""
        n, l = self._n, self._l
        nx = n + l + 1
        w_state, res_state = w[: nx + 1], res[: nx + 1]
        i_q, i_v, i_th, i_ref = nx + 1, nx + 2, nx + 3, nx + 4
        i_u0, i_u1, i_s = nx + 1, nx + 2, nx + 4
        u_view = res[nx + 1 : nx + 4]
        u_sigma = res[nx + 1 : nx + 5]
        sigma = res[i_s : i_s + l]
        dot = self._M.dot
        rho_fixed, delta, u_nl = self._rho, self._delta, self._u_nl
        e, st = float(u_nl[0, 0]), float(u_nl[1, 0])
        scalar = l == 1
        adapt = None
        if self._adaptive:
            x_hat = res[nx + 4 + l : nx + 4 + l + n]
            v_l = res[nx + 4 + l + n :]
            ad = self._ad
            delta_a, norm_GC, norm_GCA = ad["delta_a"], ad["norm_GC"], ad["norm_GCA"]
            p0, eta, lambda_0, eps_gain = ad["p0"], ad["eta"], ad["lambda_0"], self._eps_gain

            def adapt():
                xh_norm = math.sqrt(float(x_hat @ x_hat))
                rho = (
                    delta_a * norm_GC * xh_norm
                    + math.sqrt(float(v_l @ v_l))
                    + float(w[nx]) * (norm_GCA + delta_a * norm_GC) / p0
                    + eta
                ) / (1.0 - lambda_0)
                res[nx] += eps_gain * xh_norm
                return rho

        def step(q, vtas, theta, fpa_ref):
            w[i_q] = q
            w[i_v] = vtas
            w[i_th] = theta
            w[i_ref] = fpa_ref
            dot(w, res)
            rho = rho_fixed if adapt is None else adapt()
            if scalar:
                u0, u1, u2, s = u_sigma.tolist()
                if rho != 0.0:
                    k = -rho * s / (abs(s) + delta)
                    u0 = u0 + e * k
                    u1 = u1 + st * k
                    res[i_u0] = u0
                    res[i_u1] = u1
                sig = (s,)
            else:
                if rho != 0.0:
                    s_norm = math.sqrt(float(sigma @ sigma))
                    res[i_u0 : i_u0 + 3] += u_nl @ (sigma * (-rho / (s_norm + delta)))
                u0, u1, u2 = u_view.tolist()
                sig = tuple(sigma.tolist())
            w_state[:] = res_state
            return u0, u1, u2, sig

        return step

    # -- FMI
    # -----------------------------------------------------------------------------------------
    def do_step(self, current_time, step_size):
        if not abs(step_size - self._dt) <= STEP_RTOL * self._dt:
            self.log(
                f"doStep at t = {current_time!r} s with step size {step_size!r} s: this FMU is a "
                f"controller sampled at {self._rate_hz} Hz and steps by 1/{self._rate_hz} s = "
                f"{self._dt!r} s only; nothing computed",
                Fmi2Status.error,
            )
            return False
        if self._step is None:
            self._step = self._stepper(
                *self._initial_context(self.q_rad_s, self.vtas_mps, self.theta_rad)
            )
        u0, u1, u2, sig = self._step(
            float(self.q_rad_s),
            float(self.vtas_mps),
            float(self.theta_rad),
            float(self.fpa_ref_rad),
        )
        self.elevator_cmd_rad = u0
        self.stabilizer_cmd_rad = u1
        self.epr_cmd = u2
        for name, value in zip(self._sigma_names, sig):
            setattr(self, name, value)
        return True
