"""The linear baseline: an LQR servo with integral action on the flight-path-angle and airspeed
errors.

Designed on the paper's linearization, the design model of :mod:`cosim.design.model`
(``aircraft/b747_ftc/design_model.toml``: ``x_p = [q_rad_s, vtas_mps, alpha_rad, theta_rad]``, ``u =
[elevator_rad, stabilizer_rad, epr]``, deviations from trim, SI and radians), without the paper's PI
autothrottle: the LQR commands EPR itself. The tracked outputs are the design model's own: the
flight-path angle ``C_c`` (``theta - alpha``) and the autothrottle's speed row ``C_1`` (``vtas``).

Augmented plant, ``z = [x_p, xi]`` with ``xi' = [fpa_error_rad, vtas_error_mps]`` (reference minus
output)::

    z' = [[A_p, 0], [-C_t, 0]] z + [[B_p], [0]] u + [[0], [I]] r,     C_t = [C_fpa; C_V]

and ``u = -K z = -K_x x_p - K_i xi`` with ``K = lqr(A_z, B_z, Q, R)``. As a controller for the
harness's ``kind = "statespace"`` with ``signals = "deviation"`` (continuous time, ZOH at the
controller rate)::

    xi' = [0] xi + [0, I] w,     u = -K_i xi + [-K_x, 0] w,
    w = [q_rad_s, vtas_mps, alpha_rad, theta_rad, fpa_error_rad, vtas_error_mps]

The weights are Bryson's rule on the maximum deviations of :data:`MAX_DEVIATION`, each with its
reason in :data:`MAX_DEVIATION_REASON`; they were fixed before the design was flown (docs/design.md,
"LQR baseline").
"""

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from cosim import PROJECT_ROOT
from cosim.design.model import DEFAULT_MODEL_PATH, load_design_model
from cosim.infra.errors import DesignModelError

DEG = math.pi / 180.0

#: Controller inputs (harness signal names, deviations from trim), in order.
INPUTS = ("q_rad_s", "vtas_mps", "alpha_rad", "theta_rad", "fpa_error_rad", "vtas_error_mps")
#: Controller outputs (harness command names, deviations from trim), in order.
OUTPUTS = ("elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd")
#: The design model's plant inputs each command drives, and the plant states each input signal is.
PLANT_INPUTS = ("elevator_rad", "stabilizer_rad", "epr")
PLANT_STATES = ("q_rad_s", "vtas_mps", "alpha_rad", "theta_rad")
#: Names of the controller's integral states (``xi``).
STATES = ("int_fpa_error_rad_s", "int_vtas_error_m")

#: Bryson's rule: ``Q_ii = 1 / max_i**2``, ``R_jj = 1 / max_j**2`` (deviations from trim, SI/rad).
MAX_DEVIATION = {
    "q_rad_s": 3.0 * DEG,
    "vtas_mps": 2.5,
    "alpha_rad": 2.0 * DEG,
    "theta_rad": 5.0 * DEG,
    "int_fpa_error_rad_s": 1.0 * DEG,
    "int_vtas_error_m": 5.0,
    "elevator_rad": 5.0 * DEG,
    "stabilizer_rad": 0.5 * DEG,
    "epr": 0.1,
}
MAX_DEVIATION_REASON = {
    "q_rad_s": "3 deg/s: a transport's pitch rate in normal manoeuvres is a few deg/s; a 1 deg FPA "
    "change needs less",
    "vtas_mps": "2.5 m/s (~5 kt): the usual speed-hold tolerance",
    "alpha_rad": (
        "2 deg: trim alpha is 5 deg; stays clear of the stall and inside the linearization"
    ),
    "theta_rad": "5 deg: attitude must follow the FPA command, so it is penalised loosely",
    "int_fpa_error_rad_s": "1 deg s: a 0.2 deg FPA error is integrated away in about 5 s",
    "int_vtas_error_m": "5 m: a 1 m/s speed error is integrated away in about 5 s",
    "elevator_rad": "5 deg: a quarter of the travel to the -20 deg stop, leaving authority for "
    "faults and gusts",
    "stabilizer_rad": "0.5 deg: the B747 trim jackscrew is slow (the airframe flies 1 deg/s "
    "against the elevator's "
    "37 deg/s); R_stab/R_elev = (5/0.5)^2 = 100 makes the LQR move the stabilizer about 0.022 x "
    "the "
    "elevator (the ratio of their pitch effectiveness, 2.18, over 100), i.e. below 1 deg/s while "
    "the elevator moves at its 37 deg/s limit",
    "epr": "0.1: about 16 % of rated thrust around the 25.6 % trim; keeps the engine demand "
    "moderate (the design "
    "model has no engine lag)",
}


@dataclass(frozen=True)
class LQRServo:
    """A designed LQR servo: gains, controller realization and the checks on the design model.

    Attributes
    ----------
    K : ndarray (3 x 6)
        ``u = -K z``, ``z = [q, V, alpha, theta, int fpa_error, int vtas_error]`` (deviations).
    A, B, C, D : ndarray
        The controller (continuous time): ``xi' = A xi + B w``, ``u = C xi + D w`` (:data:`INPUTS`,
        :data:`OUTPUTS`).
    Q, R : ndarray
        The LQR weights (diagonal, Bryson's rule).
    A_z, B_z, B_r, C_t : ndarray
        The augmented design plant and its reference input and tracked outputs [fpa, vtas].
    closed_loop_eigenvalues : ndarray (complex)
        Of ``A_z - B_z K``, sorted by real part.
    margins : dict
        Per command, the loop broken at that plant input with the others closed.
    source : str
        The design-model file.
    """

    K: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    A_z: np.ndarray
    B_z: np.ndarray
    B_r: np.ndarray
    C_t: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    margins: dict
    source: str


def _tracked_outputs(model):
    """``C_t = [C_fpa; C_V]`` on the plant state: the design model's FPA row ``C_c`` (its augmented
    state is ``[x_r, x_p]``) and the autothrottle's speed row ``C_1``."""
    if tuple(model.plant_state_names) != PLANT_STATES:
        raise DesignModelError(
            model.source,
            "plant.state_names",
            f"the LQR servo reads the states {list(PLANT_STATES)}, "
            f"got {list(model.plant_state_names)}",
        )
    if tuple(model.plant_input_names) != PLANT_INPUTS:
        raise DesignModelError(
            model.source,
            "plant.input_names",
            f"the LQR servo commands {list(PLANT_INPUTS)}, got {list(model.plant_input_names)}",
        )
    if model.C_c.shape[0] != 1 or model.C_c[0, 0] != 0.0:
        raise DesignModelError(
            model.source, "augmented.C_c", "must be one row (the FPA) not reading x_r"
        )
    return np.vstack([model.C_c[:, 1:], model.C_1])


def _lqr(A, B, Q, R):
    """Continuous-time LQR: ``K = R^-1 Bᵀ P`` with ``P`` the stabilizing solution of the CARE."""
    P = sla.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def _margins(A_z, B_z, K):
    """Per plant input ``j``: the loop broken at ``u_j`` with the other inputs closed, ``L_j(s) =
    K_j (sI - A_z + B_z' K')^-1 B_zj`` (negative feedback). Phase margin (deg) at the gain
    crossover, the delay margin it allows (s), and the gain increase and reduction (dB) that reach
    -180 deg, from a dense frequency sweep (1e-4 to 1e3 rad/s); ``inf`` where there is no crossing.
    A sweep, not a certificate: its resolution is 1/20000 of the decade range."""
    omegas = np.logspace(-4, 3, 20001)
    n = A_z.shape[0]
    out = {}
    for j, name in enumerate(OUTPUTS):
        others = [i for i in range(K.shape[0]) if i != j]
        A_j = A_z - B_z[:, others] @ K[others]
        resp = np.linalg.solve(
            1j * omegas[:, None, None] * np.eye(n)[None] - A_j[None],
            np.broadcast_to(B_z[:, j : j + 1], (omegas.size, n, 1)),
        )
        L = (K[j] @ resp)[:, 0]
        mag, phase = np.abs(L), np.unwrap(np.angle(L))
        pm, wc = math.inf, None
        cross = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
        for k in cross:
            ph = math.degrees(phase[k]) % 360.0 - 180.0  # distance of arg L from -180 deg
            if abs(ph) < abs(pm):
                pm, wc = ph, float(omegas[k])
        up, down = math.inf, math.inf  # gain increase / reduction to instability
        for k in np.nonzero(np.diff(np.sign(np.sin(phase))))[0]:
            if np.cos(phase[k]) < 0:  # arg L = -180 deg (mod 360)
                db = -20.0 * math.log10(mag[k])
                if db > 0:
                    up = min(up, db)
                else:
                    down = min(down, -db)
        out[name] = {
            "phase_margin_deg": pm,
            "crossover_rad_s": wc,
            "delay_margin_s": math.radians(pm) / wc if wc else math.inf,
            "gain_margin_up_db": up,
            "gain_margin_down_db": down,
        }
    return out


def design_lqr(model_path=None):
    """Design the LQR servo on the design model.

    Parameters
    ----------
    model_path : path-like, optional
        Design-model TOML; defaults to ``aircraft/b747_ftc/design_model.toml``.

    Returns
    -------
    LQRServo

    Raises
    ------
    DesignModelError
        Malformed design-model data, or states/inputs other than the servo reads and commands.
    """
    path = Path(model_path) if model_path is not None else DEFAULT_MODEL_PATH
    model = load_design_model(path)
    C_t = _tracked_outputs(model)
    n, m, k = model.A_p.shape[0], model.B_p.shape[1], C_t.shape[0]
    A_z = np.block([[model.A_p, np.zeros((n, k))], [-C_t, np.zeros((k, k))]])
    B_z = np.vstack([model.B_p, np.zeros((k, m))])
    B_r = np.vstack([np.zeros((n, k)), np.eye(k)])
    Q = np.diag([1.0 / MAX_DEVIATION[name] ** 2 for name in PLANT_STATES + STATES])
    R = np.diag([1.0 / MAX_DEVIATION[name] ** 2 for name in PLANT_INPUTS])
    K = _lqr(A_z, B_z, Q, R)
    K_x, K_i = K[:, :n], K[:, n:]
    A = np.zeros((k, k))
    B = np.hstack([np.zeros((k, n)), np.eye(k)])
    C = -K_i
    D = np.hstack([-K_x, np.zeros((m, k))])
    eig = np.linalg.eigvals(A_z - B_z @ K)
    eig = np.array(sorted(eig, key=lambda z: (z.real, z.imag)))
    if not np.all(eig.real < 0):
        raise DesignModelError(
            model.source, "plant", "the LQR servo does not stabilize the design model"
        )
    return LQRServo(
        K=K,
        A=A,
        B=B,
        C=C,
        D=D,
        Q=Q,
        R=R,
        A_z=A_z,
        B_z=B_z,
        B_r=B_r,
        C_t=C_t,
        closed_loop_eigenvalues=eig,
        margins=_margins(A_z, B_z, K),
        source=str(path),
    )


def _relative(path):
    path = Path(path).resolve()
    try:
        return str(path.relative_to(PROJECT_ROOT))
    except ValueError:
        return str(path)


def system_record(servo, revision=None):
    """The statespace system file's content as a dict (TOML-ready: floats, strings, lists, tables).

    Keys: ``inputs``, ``outputs``, ``time = "continuous"``, ``A``, ``B``, ``C``, ``D`` (row-major
    nested lists), and ``provenance``: the design model and its SHA-256, the method, Bryson's maxima
    and their reasons, ``Q``/``R`` diagonals, ``K``, the closed-loop eigenvalues and margins on the
    design model, and the git revision (``revision``; default: the checkout's).
    """
    from cosim.infra.provenance import git_revision, hash_file

    eig = servo.closed_loop_eigenvalues
    slowest = eig[np.argmax(eig.real)]
    fastest = eig[np.argmax(np.abs(eig))]
    wn = np.abs(eig)
    zeta = np.where(wn > 0, -eig.real / np.where(wn > 0, wn, 1.0), 1.0)
    return {
        "inputs": list(INPUTS),
        "outputs": list(OUTPUTS),
        "time": "continuous",
        "A": servo.A.tolist(),
        "B": servo.B.tolist(),
        "C": servo.C.tolist(),
        "D": servo.D.tolist(),
        "provenance": {
            "what": "LQR servo with integral action on the FPA and airspeed errors (the linear "
            "baseline); "
            'inputs and outputs are deviations from trim (signals = "deviation")',
            "designed_on": _relative(servo.source),
            "design_model_sha256": hash_file(servo.source),
            "plant": "A_p, B_p of the design model: x = [q_rad_s, vtas_mps, alpha_rad, theta_rad], "
            "u = [elevator_rad, stabilizer_rad, epr]; tracked: fpa = C_c x (theta - alpha), vtas "
            "= C_1 x",
            "method": "K = lqr(A_z, B_z, Q, R) on z = [x, int fpa_error dt, int vtas_error dt] "
            "(scipy.linalg.solve_continuous_are); u = -K_x x - K_i xi, xi' = [fpa_error, "
            "vtas_error]",
            "weights": "Bryson's rule: Q_ii = 1/max_i^2, R_jj = 1/max_j^2, maxima fixed before the "
            "design was flown",
            "state_names": list(PLANT_STATES + STATES),
            "Q_diag": np.diag(servo.Q).tolist(),
            "R_diag": np.diag(servo.R).tolist(),
            "K": servo.K.tolist(),
            "closed_loop_eigenvalues": [[float(z.real), float(z.imag)] for z in eig],
            "slowest_eigenvalue": [float(slowest.real), float(slowest.imag)],
            "fastest_eigenvalue_rad_s": float(np.abs(fastest)),
            "smallest_damping_ratio": float(zeta.min()),
            "git_revision": git_revision() if revision is None else revision,
            "max_deviation": dict(MAX_DEVIATION),
            "max_deviation_reason": dict(MAX_DEVIATION_REASON),
            "margins": {
                name: {k: v for k, v in mg.items() if v is not None}
                for name, mg in servo.margins.items()
            },
        },
    }


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.floating, np.integer)):
        x = float(value)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)  # shortest round-trip form; TOML accepts it (1e-05, -0.0)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON escapes are TOML escapes
    if isinstance(value, (list, tuple)):
        if value and all(isinstance(v, (list, tuple)) for v in value):
            return "[\n" + "".join(f"  {_toml_value(v)},\n" for v in value) + "]"
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {type(value).__name__}")


def dumps_toml(record, _prefix=""):
    """A dict of scalars, strings, (nested) lists and dicts as TOML text; dicts become tables."""
    lines, tables = [], []
    for key, value in record.items():
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for key, value in tables:
        name = f"{_prefix}{key}"
        out += f"\n[{name}]\n" + dumps_toml(value, _prefix=name + ".")
    return out


def write_system_file(servo, path, revision=None):
    """Write the servo as a statespace system file (TOML, atomically: a temporary renamed into
    place)."""
    from cosim.infra.outputs import write_text_atomic

    header = (
        "# LQR servo with FPA and airspeed integral action, the linear baseline (kind = "
        '"statespace",\n'
        '# signals = "deviation"). Written by `python -m cosim design --law lqr`; do not edit by '
        "hand.\n"
    )
    write_text_atomic(path, header + dumps_toml(system_record(servo, revision)))
