"""``python -m cosim trim [--aircraft NAME] [--mass-kg M] [--vtas-mps V] [--altitude-m H] [--json
FILE]``.

Trims the JSBSim airframe (default: the paper's design point) and prints the trim state. Exit status
0 on success, 2 when the trim fails (TrimError) or the input is bad.
"""

from cosim.infra.units import DEG_PER_RAD


def add_arguments(parser):
    parser.add_argument(
        "--aircraft", default="b747_ftc", help="airframe folder under aircraft/ (default b747_ftc)"
    )
    parser.add_argument("--mass-kg", type=float, default=263000.0)
    parser.add_argument("--vtas-mps", type=float, default=92.6)
    parser.add_argument("--altitude-m", type=float, default=600.0)
    parser.add_argument(
        "--json", metavar="FILE", default=None, help="also write the trim point as JSON"
    )


def trim_lines(trim):
    """Human-readable lines for a TrimPoint."""
    return [
        f"mass             {trim.mass_kg:12.1f} kg",
        f"TAS              {trim.vtas_mps:12.4f} m/s",
        f"altitude         {trim.altitude_m:12.3f} m",
        f"alpha            {trim.alpha_rad * DEG_PER_RAD:12.4f} deg",
        f"theta            {trim.theta_rad * DEG_PER_RAD:12.4f} deg",
        f"flight path      {trim.fpa_rad * DEG_PER_RAD:12.4f} deg",
        f"elevator         {trim.elevator_rad * DEG_PER_RAD:12.4f} deg",
        f"stabilizer       {trim.stabilizer_rad * DEG_PER_RAD:12.4f} deg",
        f"EPR              {trim.epr:12.5f}",
        f"thrust/max       {100.0 * trim.thrust_fraction:12.2f} %   (paper: 25.6 %)",
    ]


def main(args):
    from cosim.infra.outputs import write_json_atomic
    from cosim.plants.jsbsim_plant import JSBSimPlant

    with JSBSimPlant(aircraft=args.aircraft) as plant:
        trim = plant.trim(mass_kg=args.mass_kg, vtas_mps=args.vtas_mps, altitude_m=args.altitude_m)
        info = plant.airframe_info()
    print(
        f"trim of aircraft/{args.aircraft} (JSBSim longitudinal trim, pitch trim on the "
        "stabilizer, "
        f"flaps {info['flap_deg']:g}, gear up)"
    )
    for line in trim_lines(trim):
        print("  " + line)
    if args.json:
        write_json_atomic(
            args.json, {"aircraft": args.aircraft, "trim": trim.to_dict(), "airframe": info}
        )
    return 0
