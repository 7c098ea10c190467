"""A linear prediction of the surface commands in Dryden turbulence: the design model, the paper's
linear law (rho = 0: the sliding term adds nothing linear), its autothrottle and a first-order
engine, driven by MIL-F-8785C Dryden gusts, read off as rms commands.

The plant's states are inertial, ``x = [q, V_i, alpha_i, theta]`` (deviations); the aerodynamic
forces see the air-relative speed and angle, ``V_a = V_i - u_g`` and
``alpha_a = alpha_i - w_g / V``, so the gusts enter as
``x' = A_p x + B_p u - A_p[:, V] u_g - A_p[:, alpha] w_g / V`` (the whole of ``A_p``'s ``V`` and
``alpha`` columns is taken as aerodynamic: a first-order reading that ignores
the small kinematic share). The airspeed the controller reads is the air data ``V_a`` or the
complementary filter's ``V_i - u_g / (tau s + 1)`` (cosim/sim/loop.py ``_airspeed_filter``); ``q``
and ``theta`` are inertial. No actuator dynamics, no limits: the rms is of the commands.

Dryden filters for unit-intensity white noise (``E[n(t) n(t + s)] = delta(s)``), so that the output
variance is ``sigma**2`` (MIL-F-8785C spectra, ``T = L / V``)::

    u_g:  sigma_u sqrt(2 T) / (T s + 1)
    w_g:  sigma_w sqrt(T) (sqrt(3) T s + 1) / (T s + 1)**2
"""

import math

import control
import numpy as np


def dryden_u(sigma_mps, length_m, speed_mps):
    """The longitudinal gust's shaping filter (m/s per unit-intensity white noise)."""
    T = length_m / speed_mps
    return control.tf([sigma_mps * math.sqrt(2.0 * T)], [T, 1.0])


def dryden_w(sigma_mps, length_m, speed_mps):
    """The vertical gust's shaping filter (m/s per unit-intensity white noise)."""
    T = length_m / speed_mps
    k = sigma_mps * math.sqrt(T)
    return control.tf([k * math.sqrt(3.0) * T, k], [T * T, 2.0 * T, 1.0])


def rms(sys):
    """Output rms of a stable system driven by unit-intensity white noise on each input (the
    square root of the H2 norm's square per output), one value per output."""
    ss = control.ss(sys)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (ss.A, ss.B, ss.C, ss.D))
    if np.any(D != 0.0):
        raise ValueError("a direct feed-through has infinite rms under white noise")
    if np.max(np.linalg.eigvals(A).real) >= 0.0:
        return np.full(C.shape[0], math.inf)
    import scipy.linalg as sla

    X = sla.solve_continuous_lyapunov(A, -B @ B.T)
    return np.sqrt(np.clip(np.diag(C @ X @ C.T), 0.0, None))


def closed_loop_with_gusts(design, engine_lag_s=None, airspeed_tau_s=None):
    """The closed loop from the gusts ``[u_g, w_g]`` (m/s) to the commands ``[elevator, stabilizer,
    epr]`` (rad, rad, EPR), as a python-control state-space system.

    Parameters
    ----------
    design : dict
        An artifact (matrices in design coordinates, ``A_p``, ``B_p``, ``autothrottle``).
    engine_lag_s : float, optional
        First-order EPR lag (s); None: the engine follows its command at once.
    airspeed_tau_s : float, optional
        The complementary filter's time constant (s); None: the controller reads the air data.
    """
    d = design
    A_p, B_p = np.asarray(d["A_p"], float), np.asarray(d["B_p"], float)
    n_p = A_p.shape[0]
    names = list(d["plant_state_names"])
    iv, ia = names.index("vtas_mps"), names.index("alpha_rad")
    V0 = float(d["operating_point"]["vtas_mps"])
    T_x, T_y, T_u = (np.asarray(d["coordinates"][k], float) for k in ("T_x", "T_y", "T_u"))
    A0, L, H, F, G = (np.asarray(d[k], float) for k in ("A0", "L", "H", "F", "G"))
    C, A = np.asarray(d["C"], float), np.asarray(d["A"], float)
    B2 = np.atleast_2d(np.asarray(d["B2"], float))
    Kp, Ki = float(d["autothrottle"]["Kp"]), float(d["autothrottle"]["Ki"])
    n = A0.shape[0]
    GCA = G @ C @ A
    K_u = T_u @ B2.T @ (-(F + GCA))  # surface commands (physical) per unit of x_hat (design)

    # State: [x_p (n_p), z (n), x_r, (epr), (cf)]; inputs [u_g, w_g]; y_meas = [q, V_meas, theta].
    # x_hat = z + H T_y [x_r, q, V_meas, theta]; v = -(F + GCA) x_hat (rho = 0, reference 0).
    i_z, i_xr = n_p, n_p + n
    nx = n_p + n + 1
    i_e = nx if engine_lag_s is not None else None
    nx += 1 if engine_lag_s is not None else 0
    i_cf = nx if airspeed_tau_s is not None else None
    nx += 1 if airspeed_tau_s is not None else 0
    Acl = np.zeros((nx, nx))
    Bcl = np.zeros((nx, 2))
    # The measured y (physical, [q, V_meas, theta]) as rows over the state and the gusts.
    Cy = np.zeros((3, nx))
    Dy = np.zeros((3, 2))
    Cy[0, names.index("q_rad_s")] = 1.0
    Cy[2, names.index("theta_rad")] = 1.0
    Cy[1, iv] = 1.0
    if airspeed_tau_s is None:
        Dy[1, 0] = -1.0  # air data: V_i - u_g
    else:
        Cy[1, i_cf] = 1.0  # V_i + c, c' = (-u_g - c) / tau
        Acl[i_cf, i_cf] = -1.0 / airspeed_tau_s
        Bcl[i_cf, 0] = -1.0 / airspeed_tau_s
    # y_d = T_y [x_r, y]
    Cyd = T_y @ np.vstack([np.eye(1, nx, i_xr), Cy])
    Dyd = T_y @ np.vstack([np.zeros((1, 2)), Dy])
    # x_hat = z + H y_d
    Cxh = np.zeros((n, nx))
    Cxh[:, i_z : i_z + n] = np.eye(n)
    Cxh += H @ Cyd
    Dxh = H @ Dyd
    # commands
    Cu = np.zeros((3, nx))
    Du = np.zeros((3, 2))
    Cu[:2] = K_u @ Cxh
    Du[:2] = K_u @ Dxh
    Cu[2] = -Kp * Cy[1]
    Cu[2, i_xr] += Ki
    Du[2] = -Kp * Dy[1]
    # plant: x_p' = A_p x_p + B_p [elev, stab, epr_actual] + gusts
    Acl[:n_p, :n_p] += A_p
    Bs = B_p[:, :2]
    Be = B_p[:, 2:3]
    Acl[:n_p] += Bs @ Cu[:2]
    Bcl[:n_p] += Bs @ Du[:2]
    if i_e is None:
        Acl[:n_p] += Be @ Cu[2:3]
        Bcl[:n_p] += Be @ Du[2:3]
    else:
        Acl[:n_p, i_e] += Be[:, 0]
        Acl[i_e] += Cu[2] / engine_lag_s
        Acl[i_e, i_e] -= 1.0 / engine_lag_s
        Bcl[i_e] += Du[2] / engine_lag_s
    Bcl[:n_p, 0] -= A_p[:, iv]
    Bcl[:n_p, 1] -= A_p[:, ia] / V0
    # observer: z' = A0 z + L y_d
    Acl[i_z : i_z + n, i_z : i_z + n] += A0
    Acl[i_z : i_z + n] += L @ Cyd
    Bcl[i_z : i_z + n] += L @ Dyd
    # autothrottle integrator: x_r' = -V_meas (r1 = 0)
    Acl[i_xr] -= Cy[1]
    Bcl[i_xr] -= Dy[1]
    del T_x  # the plant is physical throughout; the law's maps carry the coordinates
    return control.ss(Acl, Bcl, Cu, Du)


def command_rms_in_turbulence(
    design, sigma_mps, length_m, engine_lag_s=None, airspeed_tau_s=None, gusts=("u", "w")
):
    """The rms commands (deg, deg, EPR) in Dryden turbulence of intensity ``sigma_mps`` (both
    components) and scale length ``length_m`` at the design airspeed, the gust components named
    in ``gusts`` independent.

    Returns
    -------
    dict
        ``elevator_deg``, ``stabilizer_deg``, ``epr`` rms; ``inf`` if the loop is unstable. A
        command with a direct feed-through of the gust is still finite: the Dryden filters are
        strictly proper.
    """
    V0 = float(design["operating_point"]["vtas_mps"])
    loop = closed_loop_with_gusts(design, engine_lag_s, airspeed_tau_s)
    shaping = {"u": dryden_u(sigma_mps, length_m, V0), "w": dryden_w(sigma_mps, length_m, V0)}
    total = np.zeros(3)
    for j, name in enumerate(("u", "w")):
        if name not in gusts:
            continue
        path = control.ss(loop[:, j]) * control.ss(shaping[name])
        total += rms(path) ** 2
    out = np.sqrt(total)
    return {
        "elevator_deg": float(np.degrees(out[0])),
        "stabilizer_deg": float(np.degrees(out[1])),
        "epr": float(out[2]),
    }
