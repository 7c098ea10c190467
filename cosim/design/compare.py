"""The paper's printed figures against the computed ones: rows for the artifact and a text table."""

import numpy as np

from cosim.design.model import PAPER_F_READING, printed_F_readings

#: Half a unit in the fourth decimal: the paper prints its figures to four decimals.
PRINT_TOL = 5e-5


def _fmt(value):
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    arr = np.asarray(value)
    if np.iscomplexobj(arr):
        arr = arr.real if np.allclose(arr.imag, 0) else arr
    if arr.ndim == 0:
        return f"{float(arr):.4f}"
    flat = arr.ravel()
    if np.iscomplexobj(flat):
        return "[" + ", ".join(f"{z.real:.4f}{z.imag:+.4f}j" for z in flat) + "]"
    body = " ".join(f"{x:.4f}" for x in flat)
    return (
        f"[{body}]"
        if arr.ndim == 1 or arr.shape[0] == 1
        else f"{arr.shape[0]}x{arr.shape[1]} [{body}]"
    )


def _row(key, figure, paper, computed, tol, match, note=""):
    return {
        "key": key,
        "figure": figure,
        "paper": _fmt(paper),
        "computed": _fmt(computed),
        "tolerance": "-" if tol is None else f"{tol:.1e}",
        "match": None if match is None else bool(match),
        "note": note,
    }


def _close(a, b, tol):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= tol))


def _zeros_complex(pairs):
    return np.array([complex(re, im) for re, im in pairs])


def comparison_rows(model, coords, dp, data, synthesis):
    """Rows ``{key, figure, paper, computed, tolerance, match, note}`` for one design: the structure
    of the design (Sections 3.1-3.2), the feedback gain F, gamma_a, and the small-gain bound."""
    pr = model.printed
    return (
        _structure_rows(model, coords, dp, data)
        + _gain_rows(model, coords, dp, data, synthesis)
        + _gamma_a_rows(pr, data)
        + _small_gain_rows(pr, data, synthesis)
    )


def _structure_rows(model, coords, dp, data):
    """B2 B2^T, G (16), E C B, the observer's and the invariant zeros, assumption A2."""
    pr = model.printed
    rows = []
    m = dp.B.shape[1]
    G = data["G"]
    w_sqrt = np.diag(coords.T_u)
    if "allocation_weights" in data:
        rows.append(
            _row(
                "allocation",
                "allocation weights W on [elevator, stabilizer], u = W^1/2 u~",
                "W = I",
                np.asarray(data["allocation_weights"]),
                None,
                None,
                "every printed figure is for W = I; a NO below may come from the weighting alone",
            )
        )
    rows.append(
        _row(
            "B2B2T",
            "B2 B2^T = I (l = 1 channel: q, scaled)",
            np.eye(dp.l),
            dp.B2 @ dp.B2.T,
            1e-12,
            _close(dp.B2 @ dp.B2.T, np.eye(dp.l), 1e-12),
            "q is moved last and scaled by 1/||B_q||",
        )
    )
    if "G" in pr:
        rows.append(
            _row(
                "G",
                "G (16) on y = [x_r, q, V, theta]",
                pr["G"],
                G @ coords.T_y,
                PRINT_TOL,
                _close(G @ coords.T_y, np.atleast_2d(pr["G"]), PRINT_TOL),
                "G = 1/||B_q|| on the q output",
            )
        )
    E_pr = (
        model.E @ np.linalg.inv(coords.T_y) / w_sqrt[:, None]
    )  # for the design inputs u~ (W = I: as printed)
    CB = dp.C @ dp.B
    # Both E and B_p carry four printed decimals: |d(ECB)_ij| <= 5e-5 (sum_k |CB_kj| + sum_k
    # |E_ik|).
    tol_ecb = float(PRINT_TOL * (np.abs(CB).sum(axis=0).max() + np.abs(E_pr).sum(axis=1).max()))
    ecb = E_pr @ CB
    rows.append(
        _row(
            "ECB",
            "E C B = I with the printed E",
            np.eye(m),
            ecb,
            tol_ecb,
            _close(ecb, np.eye(m), tol_ecb),
            "unscaled B and y; tolerance from four-decimal rounding of E and B_p",
        )
    )
    if "observer_zeros" in pr:
        want = np.sort(np.array(pr["observer_zeros"], dtype=float))
        got = _zeros_complex(data["observer_zeros"])
        ok = (
            got.size == want.size
            and np.allclose(got.imag, 0, atol=1e-9)
            and _close(np.sort(got.real), want, 1e-3)
        )
        inv_z = _zeros_complex(data["invariant_zeros"])
        rows.append(
            _row(
                "observer_zeros",
                "zeros of (A_h, B, E C)",
                want,
                np.sort(got.real) if np.allclose(got.imag, 0) else got,
                1e-3,
                ok,
                "the invariant zero of (A, B, C) at "
                f"{inv_z.real.min():.4f} is an unobservable mode of (C, A_h), so it is a zero of "
                "(A_h, B, E C) "
                "for every E"
                if not ok
                else "",
            )
        )
    if "invariant_zeros_count" in pr:
        inv_z = _zeros_complex(data["invariant_zeros"])
        ok = inv_z.size == pr["invariant_zeros_count"] and bool(np.all(inv_z.real < 0))
        rows.append(
            _row(
                "invariant_zeros",
                "invariant zeros of (A, B, C)",
                f"{pr['invariant_zeros_count']} stable",
                f"{inv_z.size}: " + _fmt(inv_z.real),
                None,
                ok,
            )
        )
    rows.append(
        _row(
            "A2",
            "rank(CB) = rank(B) = m",
            f"{m}",
            f"{data['assumptions']['details']['A2_rank_CB']}",
            None,
            data["assumptions"]["details"]["A2_rank_CB"] == m,
        )
    )
    return rows


def _gain_rows(model, coords, dp, data, synthesis):
    """The printed F's readings, the LQR cross-check and the synthesized F against the printed
    one."""
    pr = model.printed
    rows = []
    G = data["G"]
    if "F" in pr:
        F_pr = np.atleast_2d(pr["F"])
        GCA = G @ dp.C @ dp.A
        for name, Fd in printed_F_readings(model, coords).items():
            worst = float(np.max(np.linalg.eigvals(dp.A - dp.B_v @ Fd - dp.B_v @ GCA).real))
            used = " (used for the paper set)" if name == PAPER_F_READING else ""
            sign = "-" if "-F" in name else "+"
            rows.append(
                _row(
                    f"F_reading_{name[0]}{sign}",
                    f"printed F reading {name[0]}, v = {sign}F x: max Re eig(A-B_vF-B_vGCA)",
                    "< 0",
                    worst,
                    None,
                    worst < 0,
                    used.strip(" ()"),
                )
            )
        K = data["lqr"]["K"]  # lmi.lqr_cross_check(dp, Q, R), computed by the pipeline
        K_phys = K @ coords.T_x
        rows.append(
            _row(
                "F_lqr",
                "F: LQR on (A, B_v, Q, R), physical x, vs printed F",
                F_pr,
                K_phys,
                PRINT_TOL,
                _close(K_phys, F_pr, PRINT_TOL),
                "Q = diag(0.02, 0.5, 0.2, 0.1, 10) on [x_r, q, V, alpha, theta]",
            )
        )
        if data["gains"] == "synthesized":
            F_phys = data["F"] @ coords.T_x
            rows.append(
                _row(
                    "F",
                    "F: LMI (37),(41)-(43), physical x, vs printed F",
                    F_pr,
                    F_phys,
                    PRINT_TOL,
                    _close(F_phys, F_pr, PRINT_TOL),
                    "(37) solved at gamma_2 = "
                    f"{synthesis['solved_at_gamma_2']:.4f}, not at the printed bound",
                )
            )
    return rows


def _gamma_a_rows(pr, data):
    """gamma_a (25), (31) with A^delta on the physical and on the design coordinates."""
    rows = []
    if "gamma_a" in pr:
        ga = data["gamma_a"]
        ga_p = data["gamma_a_A_delta_as_printed"]["value"]
        rows.append(
            _row(
                "gamma_a",
                "gamma_a (25),(31); A^delta on physical x",
                pr["gamma_a"],
                ga,
                PRINT_TOL,
                abs(ga - pr["gamma_a"]) <= PRINT_TOL,
                f"max ||Phi|| = {data['gamma_a_search']['max_norm_Phi']:.4f}, ||A^delta_design|| = "
                f"{data['gamma_a_search']['norm_A_delta']:.4f} dominates",
            )
        )
        rows.append(
            _row(
                "gamma_a_as_printed",
                "gamma_a (25),(31); A^delta on design x",
                pr["gamma_a"],
                ga_p,
                PRINT_TOL,
                abs(ga_p - pr["gamma_a"]) <= PRINT_TOL,
                f"= max ||Phi|| at w = {data['gamma_a_A_delta_as_printed']['w_max_Phi']} (a "
                "surface failed)",
            )
        )
    return rows


def _small_gain_rows(pr, data, synthesis):
    """The bound 1/gamma_a (34), the LMI (37) at it, and Proposition 1."""
    rows = []
    if "gamma_2_bound" in pr:
        g_pr = pr["gamma_2_bound"]
        # the bound 1/gamma_a inherits gamma_a's rounding: d(1/g) = dg / g^2
        tol_b = PRINT_TOL / pr.get("gamma_a", g_pr**-1) ** 2
        for key, ga_val, label in (
            ("gamma_2_bound", data["gamma_a"], "A^delta on physical x"),
            (
                "gamma_2_bound_as_printed",
                data["gamma_a_A_delta_as_printed"]["value"],
                "A^delta on design x",
            ),
        ):
            rows.append(
                _row(
                    key,
                    f"gamma_2 bound 1/gamma_a (34); {label}",
                    g_pr,
                    1.0 / ga_val,
                    tol_b,
                    abs(1.0 / ga_val - g_pr) <= tol_b,
                )
            )
        if synthesis is not None:
            rows += _lmi_rows(synthesis, g_pr)
        g2 = data["gamma_2"]
        rows.append(
            _row(
                "proposition_1",
                "gamma_2 = ||G~_a||_inf (32) < 1/gamma_a (Prop. 1)",
                f"< {g_pr}",
                g2,
                None,
                data["proposition_1_holds"],
                f"product gamma_2 gamma_a = {data['small_gain_product']:.4f}: "
                "Proposition 1 (34) "
                + ("holds" if data["proposition_1_holds"] else "NOT certified"),
            )
        )
    return rows


def _lmi_rows(synthesis, g_pr):
    """Feasibility of the LMI (37), (41)-(43) at the computed and the printed bound, and the
    smallest
    gamma_2 (against the printed bound ``g_pr``)."""
    rows = []
    second = synthesis["scs_second_opinion"]
    for key, g, status, which in (
        (
            "lmi_37_at_bound",
            synthesis["gamma_2_bound"],
            synthesis["status_at_bound"],
            "computed_bound",
        ),
        (
            "lmi_37_at_printed_bound",
            synthesis["gamma_2_printed_bound"],
            synthesis["status_at_printed_bound"],
            "printed_bound",
        ),
    ):
        if g is None:
            continue
        shown = status + (f" (SCS: {second[which]})" if which in second else "")
        if which not in second and second and status != "optimal":
            other = next(iter(second))
            shown += (
                f" (SCS {second[other]} at the larger bound)"
                if second[other] == "infeasible"
                else ""
            )
        rows.append(
            _row(
                key,
                f"LMI (37),(41)-(43) feasible at gamma_2 = {g:.4f}",
                "feasible",
                shown,
                None,
                status == "optimal",
                "CLARABEL status of the feasibility problem",
            )
        )
    gmin = synthesis["smallest_feasible_gamma_2"]
    if gmin is not None:
        rows.append(
            _row(
                "lmi_37_smallest_gamma",
                "smallest gamma_2 with (37),(41)-(43) feasible",
                f"< {g_pr}",
                gmin,
                None,
                gmin < g_pr,
                f"{synthesis['smallest_gamma_method']}; F, beta solved at "
                f"{synthesis['gamma_slack']:g} x this = {synthesis['solved_at_gamma_2']:.4f}",
            )
        )
    return rows


def format_table(tables):
    """Side-by-side text table. ``tables`` maps a gain-set name to its rows (same keys align)."""
    names = list(tables)
    keys = []
    by_set = {name: {r["key"]: r for r in rows} for name, rows in tables.items()}
    for rows in tables.values():
        for r in rows:
            if r["key"] not in keys:
                keys.append(r["key"])
    header = ["figure", "paper"]
    for name in names:
        header += [f"computed ({name})", "match"]
    header += ["tol"]
    lines = []
    for key in keys:
        first = next(by_set[n][key] for n in names if key in by_set[n])
        cells = [first["figure"], first["paper"]]
        for name in names:
            r = by_set[name].get(key)
            if r is None:
                cells += ["(not computed)", ""]
            else:
                cells += [r["computed"], {True: "yes", False: "NO", None: "-"}[r["match"]]]
        cells.append(first["tolerance"])
        lines.append(cells)
    width = [min(60, max(len(str(c[i])) for c in lines + [header])) for i in range(len(header))]

    def fmt_line(cells):
        return " | ".join(str(c)[:60].ljust(w) for c, w in zip(cells, width))

    out = [fmt_line(header), "-+-".join("-" * w for w in width)]
    out += [fmt_line(c) for c in lines]
    notes = []
    for name in names:
        for r in tables[name]:
            if r["note"] and r["match"] is False:
                notes.append(f"  NOT reproduced [{name}] {r['figure']}: {r['note']}")
    if notes:
        out += ["", "What did not reproduce:"] + sorted(set(notes), key=notes.index)
    first_rows = next(iter(tables.values()), [])
    hurwitz = [
        r["key"][len("F_reading_") :]
        for r in first_rows
        if r["key"].startswith("F_reading_") and r["match"]
    ]
    if any(r["key"].startswith("F_reading_") for r in first_rows):
        out += [
            "",
            "Printed F readings giving a Hurwitz A - B_v F - B_v G C A: "
            + (", ".join(hurwitz) or "none")
            + " (a: physical order, q in rad/s; b: physical order, q scaled; c: design order; -/+: "
            "v = -F x / +F x).",
        ]
    return "\n".join(out)


def option_rows(data):
    """Rows of the design options (issue 20) an artifact carries: the airspeed feed-through, the
    speed loop on its engine, the gamma_2 slack and the frequency split's gamma_a. The paper prints
    none of these: its column says what the paper's own choice gives where that is computed."""
    opts = data["design_options"]
    rows = [
        _row(
            "airspeed_feedthrough",
            "airspeed feed-through (F + GCA) H e_V, rad of v per m/s",
            None,
            np.asarray(opts["airspeed_feedthrough_rad_per_mps"], dtype=float),
            None,
            None,
            "the law commands minus this per m/s of measured airspeed (the gusts' path)",
        )
    ]
    loop = data["autothrottle"].get("speed_loop")
    if loop is not None:
        worst = max(re for re, _ in loop["eigenvalues"])
        paper = max(re for re, _ in loop["paper_gains"]["eigenvalues"])
        rows.append(
            _row(
                "speed_loop",
                f"speed loop max Re eig, engine lag {loop['engine_lag_s']:g} s "
                f"(Kp {loop['Kp']:.4g}, Ki {loop['Ki']:.4g})",
                paper,
                worst,
                None,
                worst < 0.0,
                f"{loop['choice']} autothrottle; the paper's Kp 0.6, Ki 0.9 give {paper:+.3f} 1/s",
            )
        )
    synthesis = (data.get("solver") or {}).get("synthesis")
    if synthesis:
        rows.append(
            _row(
                "gamma_slack",
                "synthesis solved at gamma_slack x smallest feasible gamma_2",
                None,
                synthesis["gamma_slack"],
                None,
                None,
                f"gamma_2 solved at {synthesis['solved_at_gamma_2']:.4f}",
            )
        )
    split = data.get("allocation_split")
    if split is not None:
        rows.append(
            _row(
                "gamma_a_split",
                f"gamma_a of the frequency split (tau {split['tau_s']:g} s), slow / fast part",
                data["gamma_a"],
                [split["gamma_a_slow"], split["gamma_a_fast"]],
                None,
                None,
                "fast part: the elevator alone (a W without the elevator is excluded)",
            )
        )
    return rows
