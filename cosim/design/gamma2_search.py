"""Evidence for the README: how small can ||G~_a||_inf (32) get over F, without the LMI?

    .venv/bin/python -m cosim.design.gamma2_search [--maxiter N]

A local Nelder-Mead search of the true H-infinity norm over the five entries of F (beta fixed at
the synthesized value), from three starts: the synthesized F, the printed F (reading a) and the LQR
gain. Not part of the pipeline (it takes tens of seconds); it tells whether the gap between the
small-gain bound 1/gamma_a and the synthesized gamma_2 is the LMI's conservatism (block-diagonal X)
or is in the data. A local search gives an upper bound on the minimum, not a certificate.
"""

import argparse

import numpy as np
from scipy.optimize import minimize

from cosim.design import build_design
from cosim.design.model import (
    PAPER_F_READING,
    augment,
    design_coordinates,
    load_design_model,
    printed_F_readings,
    to_design,
)
from cosim.design.robustness import gamma_2
from cosim.design.uio import build_observer


def search(maxiter=2000):
    """Return ``[(start_name, gamma_2_found, F_physical)]`` and the two small-gain bounds."""
    design = build_design("synthesized")
    model = load_design_model()
    phys = augment(model)
    coords = design_coordinates(model, phys)
    dp = to_design(phys, coords, model.A_delta, model.l)
    obs = build_observer(dp.A, dp.B, dp.C, design["E"], design["beta"])
    G = design["G"]

    def cost(f):
        value, _ = gamma_2(dp, obs, G, f.reshape(1, -1))
        return value if np.isfinite(value) else 1e6

    starts = {
        "synthesized F": design["F"],
        "printed F (a)": printed_F_readings(model, coords)[PAPER_F_READING],
        "LQR gain": design["lqr"]["K"],
    }
    found = []
    for name, F0 in starts.items():
        res = minimize(
            cost,
            np.asarray(F0, dtype=float).ravel(),
            method="Nelder-Mead",
            options={"maxiter": maxiter, "xatol": 1e-6, "fatol": 1e-6},
        )
        found.append((name, float(res.fun), res.x.reshape(1, -1) @ coords.T_x))
    bounds = (design["gamma_2_bound"], 1.0 / design["gamma_a_A_delta_as_printed"]["value"])
    return found, bounds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maxiter", type=int, default=2000)
    args = parser.parse_args(argv)
    found, bounds = search(args.maxiter)
    for name, value, F in found:
        print(
            f"from {name:14s}: ||G~_a||_inf = {value:.4f} at F (physical) = "
            f"{np.round(F, 4).tolist()}"
        )
    print(
        f"small-gain bounds 1/gamma_a: {bounds[0]:.4f} (A^delta on physical x), {bounds[1]:.4f} "
        "(as printed)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
