"""``python -m cosim linearize [--aircraft NAME] [--json FILE] [--strict]``.

Trims the JSBSim airframe at the paper's design point, linearizes it by central finite differences
(two step sizes) and prints A, B next to the paper's A_p, B_p entry by entry with issue 3's
tolerance verdict, then the short-period and phugoid modes. Exit status 0 (1 with --strict when a
tolerance or the step-size check fails; 2 on bad input or a failed trim).
"""

from cosim.infra.units import DEG_PER_RAD


def add_arguments(parser):
    parser.add_argument(
        "--aircraft", default="b747_ftc", help="airframe folder under aircraft/ (default b747_ftc)"
    )
    parser.add_argument(
        "--json", metavar="FILE", default=None, help="write A, B, the paper's and the trim as JSON"
    )
    parser.add_argument(
        "--strict", action="store_true", help="exit 1 when any tolerance is not met"
    )


def report_lines(lin, verdict, trim, aircraft):
    """The side-by-side table as text lines."""
    lines = [
        f"linearization of aircraft/{aircraft} at trim: {trim.mass_kg:.0f} kg, "
        f"{trim.vtas_mps:.2f} m/s TAS, "
        f"{trim.altitude_m:.1f} m, alpha {trim.alpha_rad * DEG_PER_RAD:.3f} deg, "
        f"stabilizer {trim.stabilizer_rad * DEG_PER_RAD:.3f} deg, elevator "
        f"{trim.elevator_rad * DEG_PER_RAD:.3f} deg, "
        f"EPR {trim.epr:.4f}, thrust {100 * trim.thrust_fraction:.2f} % of max (paper 25.6 %: "
        f"{'ok' if verdict['thrust_fraction_ok'] else 'OUT'})",
        "states [q_rad_s, vtas_mps, alpha_rad, theta_rad], inputs [elevator_rad, stabilizer_rad, "
        "epr]",
        f"{'entry':34s} {'JSBSim':>10s} {'paper':>10s} {'diff':>10s}  rule      verdict",
    ]
    for e in verdict["entries"]:
        name = f"{e['matrix']}[d {e['row']}/d {e['col']}]"
        lines.append(
            f"{name:34s} {e['value']:10.4f} {e['paper']:10.4f} {e['value'] - e['paper']:10.4f}  "
            f"{e['rule']:8s}  {'ok' if e['ok'] else 'OUT'}"
        )
    lines.append(
        f"{'mode':14s} {'wn JSBSim':>10s} {'wn paper':>10s} {'zeta JSBSim':>12s} "
        f"{'zeta paper':>11s}  verdict"
    )
    for m in verdict["modes"]:
        ok = "ok" if m["wn_ok"] and m["zeta_ok"] else "OUT"
        lines.append(
            f"{m['mode']:14s} {m['wn_rad_s']:10.4f} {m['paper_wn_rad_s']:10.4f} {m['zeta']:12.4f} "
            f"{m['paper_zeta']:11.4f}  {ok} (wn "
            f"{100 * (m['wn_rad_s'] / m['paper_wn_rad_s'] - 1):+.1f} %, "
            f"zeta {m['zeta'] - m['paper_zeta']:+.4f})"
        )
    lines.append(
        f"step-size check (h vs h/2): worst discrepancy {verdict['step_discrepancy']:.3g} of the "
        "allowed "
        f"band: {'consistent' if verdict['step_consistent'] else 'INCONSISTENT'}"
    )
    n_out = sum(not e["ok"] for e in verdict["entries"])
    failed = f"{n_out} entries out of tolerance or a mode/thrust/step check failed"
    lines.append(f"verdict: {'all tolerances met' if verdict['passed'] else failed}")
    return lines


def main(args):
    from cosim.analysis.linearize import (
        POSITION_NAMES,
        STATE_NAMES,
        compare,
        linearize_plant,
        paper_model,
    )
    from cosim.infra.outputs import check_output_file, write_json_atomic
    from cosim.plants.jsbsim_plant import JSBSimPlant

    if args.json:
        check_output_file(args.json, option="--json")  # before the trim: a bad path writes nothing
    paper_A, paper_B, point = paper_model()
    with JSBSimPlant(aircraft=args.aircraft) as plant:
        trim = plant.trim(
            mass_kg=point["mass_kg"],
            vtas_mps=point["vtas_mps"],
            altitude_m=point["altitude_m"],
            fpa_rad=point.get("fpa_rad", 0.0),
        )
        lin = linearize_plant(plant)
        info = plant.airframe_info()
    verdict = compare(lin, trim, paper_A, paper_B, point["thrust_fraction"])
    for line in report_lines(lin, verdict, trim, args.aircraft):
        print(line)
    if args.json:
        write_json_atomic(
            args.json,
            {
                "aircraft": args.aircraft,
                "A": lin.A.tolist(),
                "B": lin.B.tolist(),
                "A_half_step": lin.A_half.tolist(),
                "B_half_step": lin.B_half.tolist(),
                "state_steps": lin.state_steps.tolist(),
                "input_steps": lin.input_steps.tolist(),
                "state_names": list(STATE_NAMES),
                "input_names": list(POSITION_NAMES),
                "paper_A": paper_A.tolist(),
                "paper_B": paper_B.tolist(),
                "trim": trim.to_dict(),
                "verdict": verdict,
                "airframe": info,
            },
        )
    return 1 if args.strict and not verdict["passed"] else 0
