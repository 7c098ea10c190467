"""Finite-difference linearization of the JSBSim airframe at trim, in the seed paper's coordinates.

States x = [q_rad_s, vtas_mps, alpha_rad, theta_rad], inputs u = [elevator_rad, stabilizer_rad, epr]
(surface and EPR *positions*, the paper's B_p inputs; the actuators are not part of A_p, B_p).
Each column is a central difference of the airframe's state derivatives, evaluated exactly by JSBSim
at a perturbed state without integrating (:meth:`JSBSimPlant.state_derivatives`). The whole
linearization is repeated at half the step sizes; the two must agree (a check that the steps are in
the range where truncation and round-off are both negligible).
"""

import tomllib
from dataclasses import dataclass

import numpy as np

from cosim import PROJECT_ROOT
from cosim.infra.errors import DesignModelError

STATE_NAMES = ("q_rad_s", "vtas_mps", "alpha_rad", "theta_rad")
POSITION_NAMES = ("elevator_rad", "stabilizer_rad", "epr")

#: Step sizes: about 1 % of each variable's excursions in a 3 deg flight-path manoeuvre; the
#: derivatives are smooth there (the nearest table breakpoint is 5 deg away in alpha).
STATE_STEPS = np.array([1e-3, 0.05, 1e-3, 1e-3])
INPUT_STEPS = np.array([1e-3, 1e-3, 1e-3])

#: The two step sizes must give the same entries within this (absolute + relative) band. The model's
#: terms are at most quadratic near trim except density-free kinematics (sin, cos), so central
#: differences at both sizes agree to ~1e-7; 1e-5 + 1e-4 |entry| leaves room for round-off.
CONSISTENCY_ATOL = 1e-5
CONSISTENCY_RTOL = 1e-4

#: Issue 3's calibration tolerances.
ENTRY_RTOL = 0.10  # 10 % of the paper's entry ...
ENTRY_ATOL = 0.02  # ... or 0.02 absolute where |paper entry| < SMALL_ENTRY
SMALL_ENTRY = 0.2
WN_RTOL = 0.05  # natural frequencies within 5 %
ZETA_ATOL = 0.03  # damping ratios within 0.03
THRUST_FRACTION_ATOL = 0.03  # 3 points of the paper's 25.6 %


@dataclass(frozen=True)
class Linearization:
    """A, B at trim (paper's coordinates, SI/rad), from two step sizes."""

    A: np.ndarray
    B: np.ndarray
    A_half: np.ndarray
    B_half: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    state_steps: np.ndarray
    input_steps: np.ndarray

    @property
    def step_discrepancy(self):
        """Largest |entry(h) - entry(h/2)| / (ATOL + RTOL |entry|); <= 1 means consistent."""

        def worst(M, M2):
            return float(np.max(np.abs(M - M2) / (CONSISTENCY_ATOL + CONSISTENCY_RTOL * np.abs(M))))

        return max(worst(self.A, self.A_half), worst(self.B, self.B_half))

    @property
    def consistent(self):
        return self.step_discrepancy <= 1.0


def _jacobians(plant, x0, u0, hx, hu):
    A = np.zeros((4, 4))
    B = np.zeros((4, 3))
    for j in range(4):
        dx = np.zeros(4)
        dx[j] = hx[j]
        fp, _ = plant.state_derivatives(x0 + dx, u0)
        fm, _ = plant.state_derivatives(x0 - dx, u0)
        A[:, j] = (fp - fm) / (2.0 * hx[j])
    for j in range(3):
        du = np.zeros(3)
        du[j] = hu[j]
        fp, up = plant.state_derivatives(x0, u0 + du)
        fm, um = plant.state_derivatives(x0, u0 - du)
        if not np.allclose(up - um, 2.0 * du, rtol=1e-9, atol=1e-12):
            raise RuntimeError(
                f"input {POSITION_NAMES[j]}: JSBSim used positions {up}, {um}, not the commanded "
                "ones"
            )
        B[:, j] = (fp - fm) / (2.0 * hu[j])
    return A, B


def linearize_plant(plant, state_steps=STATE_STEPS, input_steps=INPUT_STEPS):
    """Linearize a trimmed :class:`~cosim.plants.jsbsim_plant.JSBSimPlant` at its trim point.

    The plant is left in a perturbed state: re-trim it before flying it.
    """
    trim = plant.trim_point
    if trim is None:
        raise RuntimeError("trim the plant before linearizing it")
    x0 = np.array([0.0, trim.vtas_mps, trim.alpha_rad, trim.theta_rad])
    u0 = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])
    hx = np.asarray(state_steps, dtype=float)
    hu = np.asarray(input_steps, dtype=float)
    A, B = _jacobians(plant, x0, u0, hx, hu)
    A2, B2 = _jacobians(plant, x0, u0, hx / 2.0, hu / 2.0)
    return Linearization(
        A=A, B=B, A_half=A2, B_half=B2, x0=x0, u0=u0, state_steps=hx, input_steps=hu
    )


def modes(A):
    """Short-period and phugoid modes of a longitudinal A: {"short_period"|"phugoid": {"wn_rad_s",
    "zeta"}}.

    The two complex pairs are told apart by frequency (the short period is the faster). A mode that
    has split into two real roots is reported with zeta >= 1 from the product and sum of its roots.
    """
    eig = np.linalg.eigvals(np.asarray(A, dtype=float))
    pairs = []
    used = set()
    order = np.argsort(np.abs(eig))
    # Pair the roots: complex conjugates first; remaining real roots pair by magnitude.
    complex_roots = [i for i in order if eig[i].imag > 1e-12]
    for i in complex_roots:
        pairs.append((eig[i], np.conj(eig[i])))
        used.add(i)
        used.add(int(np.argmin(np.abs(eig - np.conj(eig[i])))))
    real_roots = [eig[i].real for i in order if i not in used]
    for k in range(0, len(real_roots) - 1, 2):
        pairs.append((real_roots[k], real_roots[k + 1]))
    described = []
    for r1, r2 in pairs:
        wn = float(np.sqrt(np.real(r1 * r2)))
        zeta = float(-np.real(r1 + r2) / (2.0 * wn)) if wn > 0 else float("nan")
        described.append({"wn_rad_s": wn, "zeta": zeta, "roots": [complex(r1), complex(r2)]})
    described.sort(key=lambda m: m["wn_rad_s"])
    if len(described) != 2:
        raise ValueError(f"expected two longitudinal modes, found eigenvalues {eig}")
    phugoid, short = described
    for m in (phugoid, short):
        m["roots"] = [[r.real, r.imag] for r in m["roots"]]
    return {"short_period": short, "phugoid": phugoid}


def paper_model(path=None):
    """The paper's A_p, B_p and operating point from the design-model TOML."""
    path = path or PROJECT_ROOT / "aircraft" / "b747_ftc" / "design_model.toml"
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
        A = np.array(data["plant"]["A_p"], dtype=float)
        B = np.array(data["plant"]["B_p"], dtype=float)
        point = dict(data["operating_point"])
    except FileNotFoundError:
        raise DesignModelError(path, "", "file not found") from None
    except (KeyError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise DesignModelError(path, "plant", f"cannot read A_p, B_p: {exc}") from None
    if A.shape != (4, 4) or B.shape != (4, 3):
        raise DesignModelError(
            path, "plant", f"A_p must be 4x4 and B_p 4x3, got {A.shape}, {B.shape}"
        )
    return A, B, point


def entry_ok(value, paper):
    """Issue 3's entry tolerance: 10 % of the paper's entry, or 0.02 absolute where it is below
    0.2."""
    if abs(paper) < SMALL_ENTRY:
        return abs(value - paper) <= ENTRY_ATOL
    return abs(value - paper) <= ENTRY_RTOL * abs(paper)


def compare(lin, trim, paper_A, paper_B, paper_thrust_fraction):
    """Entry-by-entry and mode-by-mode verdicts against the paper's model."""
    entries = []
    for name, M, P, cols in (
        ("A", lin.A, paper_A, STATE_NAMES),
        ("B", lin.B, paper_B, POSITION_NAMES),
    ):
        for i, row in enumerate(STATE_NAMES):
            for j, col in enumerate(cols):
                value, ref = float(M[i, j]), float(P[i, j])
                rule = "abs 0.02" if abs(ref) < SMALL_ENTRY else "rel 10%"
                entries.append(
                    {
                        "matrix": name,
                        "row": row,
                        "col": col,
                        "value": value,
                        "paper": ref,
                        "rule": rule,
                        "ok": entry_ok(value, ref),
                    }
                )
    ours, theirs = modes(lin.A), modes(paper_A)
    mode_rows = []
    for mode in ("short_period", "phugoid"):
        wn, wn_p = ours[mode]["wn_rad_s"], theirs[mode]["wn_rad_s"]
        z, z_p = ours[mode]["zeta"], theirs[mode]["zeta"]
        mode_rows.append(
            {
                "mode": mode,
                "wn_rad_s": wn,
                "paper_wn_rad_s": wn_p,
                "wn_ok": abs(wn - wn_p) <= WN_RTOL * wn_p,
                "zeta": z,
                "paper_zeta": z_p,
                "zeta_ok": abs(z - z_p) <= ZETA_ATOL,
            }
        )
    thrust_ok = abs(trim.thrust_fraction - paper_thrust_fraction) <= THRUST_FRACTION_ATOL
    passed = (
        all(e["ok"] for e in entries)
        and all(m["wn_ok"] and m["zeta_ok"] for m in mode_rows)
        and thrust_ok
    )
    return {
        "entries": entries,
        "modes": mode_rows,
        "thrust_fraction_ok": thrust_ok,
        "step_consistent": lin.consistent,
        "step_discrepancy": lin.step_discrepancy,
        "passed": passed and lin.consistent,
    }
