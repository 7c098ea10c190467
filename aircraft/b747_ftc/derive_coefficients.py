"""Derive b747_ftc's calibrated aerodynamic and thrust coefficients from the paper's A_p, B_p.

Run: ``.venv/bin/python aircraft/b747_ftc/derive_coefficients.py``. No jsbsim: a replica of the
longitudinal equations JSBSim integrates (body axes, flat Earth, constant gravity) with the model
structure of aerodynamics.xml and thrust.xml. The 13 derivative coefficients are solved so that the
replica's Jacobian at trim equals 13 entries of the paper's A_p, B_p; three trim-level constants
(CL0, CD0, Cm0 at flaps 20) are chosen so the aeroplane trims level at the chosen alpha (5 deg) and
stabilizer (-2 deg) with 25.6 % of the rated thrust. The printed values are the ones written into
aerodynamics.xml and thrust.xml; ``python -m cosim linearize`` then checks them on JSBSim itself.
"""

import tomllib
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

HERE = Path(__file__).resolve().parent

# Design point and airframe figures (see metrics.xml, mass_balance.xml, cosim/plants/actuators.py).
MASS_KG, VTAS_MPS, ALTITUDE_M = 263000.0, 92.6, 600.0
G_MPS2 = 9.8045  # JSBSim WGS84 effective gravity at 45 deg N, 600 m
S_M2 = 5500.0 * 0.3048**2  # NASA CR-2144
CBAR_M = 27.31 * 0.3048
IYY_KGM2 = 3.31e7 * 1.3558179483314  # bundled B747.xml
RATED_THRUST_N = 4 * 54750.0 * 4.4482216152605
CL_MIN_DRAG = 0.20  # polar centre: clean zero-alpha CL of the bundled B747
ALPHA_TRIM_RAD = np.radians(5.0)  # chosen trim attitude at flaps 20
STAB_TRIM_RAD = np.radians(-2.0)  # chosen trimmed stabilizer
THRUST_FRACTION = 0.256  # the paper's figure

# ISA at 600 m.
T_K = 288.15 - 0.0065 * ALTITUDE_M
P_PA = 101325.0 * (T_K / 288.15) ** 5.25588
RHO = P_PA / (287.053 * T_K)
A_MPS = np.sqrt(1.4 * 287.053 * T_K)
DELTA = P_PA / 101325.0
MACH_REF = VTAS_MPS / A_MPS

NAMES = ["CLa", "CLq", "CLde", "CLds", "k", "CDds", "Cma", "Cmq", "Cmde", "Cmds", "CmM", "K", "d"]
# (matrix, row, col) of the paper entry each coefficient mainly sets; rows/cols [q, V, alpha, theta]
# and [elevator, stabilizer, epr].
TARGETS = [
    ("A", 2, 2),
    ("A", 2, 0),
    ("B", 2, 0),
    ("B", 2, 1),
    ("A", 1, 2),
    ("B", 1, 1),
    ("A", 0, 2),
    ("A", 0, 0),
    ("B", 0, 0),
    ("B", 0, 1),
    ("A", 0, 1),
    ("B", 1, 2),
    ("B", 0, 2),
]


def derivatives(x, u, c):
    """[qdot, Vdot, alphadot, thetadot] for x = [q, V, alpha, theta], u = [de, ds, epr]."""
    q, v, alpha, theta = x
    de, ds, epr = u
    qbar = 0.5 * RHO * v * v
    cl_wb = c["CL0"] + c["CLa"] * alpha
    cl = cl_wb + c["CLq"] * q * CBAR_M / (2 * v) + c["CLde"] * de + c["CLds"] * ds
    cd = c["CD0"] + c["k"] * (cl_wb - CL_MIN_DRAG) ** 2 + c["CDds"] * ds
    cm = (
        c["Cm0"]
        + c["Cma"] * alpha
        + c["Cmq"] * q * CBAR_M / (2 * v)
        + c["Cmde"] * de
        + c["Cmds"] * ds
        + c["CmM"] * (v / A_MPS - MACH_REF)
    )
    thrust = c["K"] * DELTA * (epr - 1.0)
    lift, drag = qbar * S_M2 * cl, qbar * S_M2 * cd
    fx = -drag * np.cos(alpha) + lift * np.sin(alpha) + thrust
    fz = -drag * np.sin(alpha) - lift * np.cos(alpha)
    ub, wb = v * np.cos(alpha), v * np.sin(alpha)
    udot = fx / MASS_KG - G_MPS2 * np.sin(theta) - q * wb
    wdot = fz / MASS_KG + G_MPS2 * np.cos(theta) + q * ub
    qdot = (qbar * S_M2 * CBAR_M * cm + thrust * c["d"]) / IYY_KGM2
    return np.array([qdot, (ub * udot + wb * wdot) / v, (ub * wdot - wb * udot) / v**2, q])


def trim_levels(c):
    """Set CL0, CD0, Cm0 so the chosen alpha, stabilizer and thrust balance; return (x0, u0)."""
    qbar = 0.5 * RHO * VTAS_MPS**2
    thrust = THRUST_FRACTION * DELTA * RATED_THRUST_N
    cl = (MASS_KG * G_MPS2 - thrust * np.sin(ALPHA_TRIM_RAD)) / (qbar * S_M2)
    c["CL0"] = cl - c["CLa"] * ALPHA_TRIM_RAD - c["CLds"] * STAB_TRIM_RAD
    cl_wb = c["CL0"] + c["CLa"] * ALPHA_TRIM_RAD
    cd = thrust * np.cos(ALPHA_TRIM_RAD) / (qbar * S_M2)
    c["CD0"] = cd - c["k"] * (cl_wb - CL_MIN_DRAG) ** 2 - c["CDds"] * STAB_TRIM_RAD
    c["Cm0"] = (
        -thrust * c["d"] / (qbar * S_M2 * CBAR_M)
        - c["Cma"] * ALPHA_TRIM_RAD
        - c["Cmds"] * STAB_TRIM_RAD
    )
    epr = 1.0 + thrust / (c["K"] * DELTA)
    return (
        np.array([0.0, VTAS_MPS, ALPHA_TRIM_RAD, ALPHA_TRIM_RAD]),
        np.array([0.0, STAB_TRIM_RAD, epr]),
    )


def jacobians(c, x0, u0):
    hx, hu = np.array([1e-4, 1e-3, 1e-4, 1e-4]), np.full(3, 1e-4)
    A = np.column_stack(
        [
            (derivatives(x0 + e, u0, c) - derivatives(x0 - e, u0, c)) / (2 * h)
            for e, h in zip(np.diag(hx), hx)
        ]
    )
    B = np.column_stack(
        [
            (derivatives(x0, u0 + e, c) - derivatives(x0, u0 - e, c)) / (2 * h)
            for e, h in zip(np.diag(hu), hu)
        ]
    )
    return A, B


def solve(paper_A, paper_B):
    def residual(values):
        c = dict(zip(NAMES, values))
        A, B = jacobians(c, *trim_levels(c))
        return [
            ((A if m == "A" else B)[i, j] - (paper_A if m == "A" else paper_B)[i, j])
            / max(abs((paper_A if m == "A" else paper_B)[i, j]), 1e-3)
            for m, i, j in TARGETS
        ]

    start = [5.3, -20.0, 0.34, 0.79, 0.09, 0.018, -1.0, -20.0, -1.2, -2.6, 0.3, 1.6e6, 1.8]
    fit = least_squares(residual, start, x_scale=np.abs(start))
    c = dict(zip(NAMES, fit.x))
    x0, u0 = trim_levels(c)
    return c, x0, u0, float(np.max(np.abs(fit.fun)))


def main():
    with open(HERE / "design_model.toml", "rb") as fh:
        plant = tomllib.load(fh)["plant"]
    paper_A, paper_B = np.array(plant["A_p"]), np.array(plant["B_p"])
    c, x0, u0, worst = solve(paper_A, paper_B)
    print(
        f"design point: rho {RHO:.5f} kg/m^3, a {A_MPS:.3f} m/s, Mach {MACH_REF:.5f}, p/p0 "
        f"{DELTA:.5f}"
    )
    for name in NAMES + ["CL0", "CD0", "Cm0"]:
        print(f"  {name:5s} {c[name]: .6g}")
    print(
        f"  thrust arm below CG {c['d'] / 0.0254:.2f} in; K {c['K'] / 4.4482216152605:.1f} lbf "
        "per EPR; "
        f"trim EPR {u0[2]:.5f}; worst relative residual {worst:.1e}"
    )
    A, B = jacobians(c, x0, u0)
    np.set_printoptions(precision=5, suppress=True)
    print("replica A:\n", A, "\nreplica B:\n", B)


if __name__ == "__main__":
    main()
