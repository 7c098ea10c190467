"""``python -m cosim export-fmu [--gains paper|synthesized] [--scenario FILE] --out FILE.fmu``.

Packages the paper's controller, its design baked in, as an FMI 2.0 co-simulation FMU
(:mod:`cosim.runs.fmu_export`). Exit status 0 when written, 2 on bad input (nothing written).
"""


def add_arguments(parser):
    parser.add_argument(
        "--gains",
        choices=("paper", "synthesized"),
        default=None,
        help="gain set baked in (default: the scenario's; paper without --scenario)",
    )
    parser.add_argument(
        "--scenario",
        metavar="FILE",
        default=None,
        help="scenario (TOML) whose [initial] trim, [timing] controller_rate_hz and [controller] "
        "rho, delta, adaptive_rho, gains or artifact are baked in; default: the paper's design "
        "point (263 t, 92.6 m/s, 600 m, level) with the default [controller] (paper gains, "
        "rho = 2, delta = 0.25, fixed rho: the defaults of scenarios/README.md) at 120 Hz",
    )
    parser.add_argument(
        "--out",
        metavar="FILE.fmu",
        required=True,
        help="the FMU file (*.fmu), written atomically; an FMU this command wrote is replaced, any "
        "other file, a symbolic link, a folder or a read-only file is refused",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace a file at --out that is not an FMU this command wrote (a link: the link)",
    )


def main(args):
    from cosim.runs.fmu_export import export_fmu

    done = export_fmu(args.out, gains=args.gains, scenario_path=args.scenario, force=args.force)
    p = done.provenance
    c, t = p["controller"], p["trim"]
    rho = "adaptive rho" if c["mode"] == "adaptive" else f"{c['mode']} rho = {c['rho']:g}"
    print(
        f"wrote {done.path} ({done.size_bytes / 1024:.0f} KiB, {done.seconds:.2f} s): FMI 2.0 "
        "co-simulation, "
        f"model {p['model_description']['version']}"
    )
    print(
        f"  ISM/UIO, {p['design']['gains']} gains, {rho}, delta = {c['delta']:g}, {c['rate_hz']} "
        "Hz "
        f"(doStep by {c['step_size_s']!r} s only)"
    )
    print(
        f"  trim: {t['mass_kg']:g} kg, {t['vtas_mps']:.4f} m/s, {t['altitude_m']:.2f} m, "
        f"theta {t['theta_rad']:.6f} rad, stabilizer {t['stabilizer_rad']:.6f} rad, EPR "
        f"{t['epr']:.5f}"
    )
    print(
        f"  design sha256 {p['design']['hash']} ({p['design']['source']}); scenario "
        f"{p['scenario']['source']}"
    )
    print(
        "  inputs "
        + ", ".join(p["interface"]["inputs"])
        + "; outputs "
        + ", ".join(p["interface"]["outputs"])
        + " (absolute, SI/rad: map them name = name)"
    )
    return 0
