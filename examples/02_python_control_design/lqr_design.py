"""An LQR servo designed with python-control on the paper's linearization (kind "statespace").

The scenario names ``system = "lqr_design:elevator_lqr"``: the harness imports this module (its
folder is on the import path), calls the function once before anything flies, and samples the
continuous system it returns exactly (zero-order hold) at the controller rate.

The design model is read through the project's API, :func:`cosim.design.model.load_design_model`
(``aircraft/b747_ftc/design_model.toml``: the paper's A_p, B_p at 263 t / 92.6 m/s / 600 m, states
``[q_rad_s, vtas_mps, alpha_rad, theta_rad]``, inputs ``[elevator_rad, stabilizer_rad, epr]``,
deviations from trim). Unlike the project's own baseline (``cosim design --law lqr``) this design
leaves the slow stabilizer at trim and flies on the elevator and the engine alone.
"""

import math

import control
import numpy as np

from cosim.design.model import load_design_model

DEG = math.pi / 180.0

#: Controller inputs (signal names, deviations from trim) and outputs (command names), in order.
INPUTS = ["q_rad_s", "vtas_mps", "alpha_rad", "theta_rad", "fpa_error_rad", "vtas_error_mps"]
OUTPUTS = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]

#: Bryson's rule, Q_ii = 1/max_i^2: the largest deviation each state or input should see.
MAX_STATE = [
    3.0 * DEG,
    2.5,
    2.0 * DEG,
    5.0 * DEG,
    1.0 * DEG,
    5.0,
]  # q, V, alpha, theta, two integrals
MAX_INPUT = [5.0 * DEG, 0.1]  # elevator (rad), EPR


def design():
    """The gain and the augmented design plant.

    Returns
    -------
    K : ndarray (2 x 6)
        ``[elevator, epr] = -K [q, V, alpha, theta, int fpa_error, int vtas_error]``.
    A_z, B_z : ndarray
        The plant with the two error integrators, ``xi' = r - C_t x``.
    """
    model = load_design_model()
    A_p, B_p = model.A_p, model.B_p[:, [0, 2]]  # elevator and EPR columns
    fpa_row = model.C_c[:, 1:]  # gamma = theta - alpha on the plant state (C_c reads [x_r, x_p])
    C_t = np.vstack([fpa_row, model.C_1])  # tracked: FPA and airspeed
    n, k = A_p.shape[0], C_t.shape[0]
    A_z = np.block([[A_p, np.zeros((n, k))], [-C_t, np.zeros((k, k))]])
    B_z = np.vstack([B_p, np.zeros((k, B_p.shape[1]))])
    Q = np.diag(1.0 / np.square(MAX_STATE))
    R = np.diag(1.0 / np.square(MAX_INPUT))
    K, _, _ = control.lqr(A_z, B_z, Q, R)
    return np.asarray(K), A_z, B_z


def elevator_lqr():
    """The controller as a python-control system: xi' = [fpa_error, vtas_error], u = -K [x, xi].

    Its inputs and outputs carry the harness's signal and command names for reading; the
    scenario's ``inputs`` and ``outputs`` keys give the same order to the harness. The stabilizer
    row is zero (held at trim).
    """
    K, _, _ = design()
    K_x, K_i = K[:, :4], K[:, 4:]
    A = np.zeros((2, 2))
    B = np.hstack([np.zeros((2, 4)), np.eye(2)])  # integrates the two errors
    C = np.zeros((3, 2))
    D = np.zeros((3, 6))
    C[[0, 2]] = -K_i  # elevator and EPR rows
    D[[0, 2], :4] = -K_x
    return control.ss(A, B, C, D, inputs=INPUTS, outputs=OUTPUTS, name="elevator_lqr")
