"""``python -m cosim design``: run the offline design, write the artifact, print paper vs computed.

``--law ism_uio`` (default): the paper's ISM/UIO design (JSON artifact). ``--law lqr``: the LQR
servo baseline, written as a ``statespace`` system file (TOML).
"""

import os
import sys
from pathlib import Path

from cosim import PROJECT_ROOT

DEFAULT_OUT = PROJECT_ROOT / "reports" / "design.json"
DEFAULT_LQR_OUT = PROJECT_ROOT / "reports" / "lqr_servo.toml"
LAWS = ("ism_uio", "lqr")


def add_arguments(parser):
    parser.add_argument(
        "--law",
        choices=LAWS,
        default="ism_uio",
        help="ism_uio: the paper's law (JSON design artifact); lqr: the LQR servo baseline with "
        "FPA and "
        "airspeed integral action (a statespace system file, TOML). Default: ism_uio",
    )
    parser.add_argument(
        "--gains",
        choices=("paper", "synthesized", "lqr"),
        default=None,
        help="ism_uio gain set written to the artifact: the paper's printed F and E, or the LMI "
        "synthesis "
        "(default: paper, or synthesized with --allocation-weights); the table always shows both",
    )
    parser.add_argument(
        "--allocation-weights",
        nargs=2,
        type=float,
        default=None,
        metavar=("WE", "WS"),
        help="ism_uio: weighted fixed allocation, u = W^1/2 u~ with W = diag(WE, WS) > 0 on "
        "[elevator, stabilizer]; every figure is designed for the weighted inputs (1 1: the "
        "paper's)",
    )
    parser.add_argument(
        "--gain-bound",
        type=float,
        default=None,
        metavar="B",
        help="ism_uio, synthesized gains: solve the synthesis with ||F||_2 <= B, the spectral norm "
        "of "
        "the state-feedback gain in design coordinates (rad of virtual control per unit of design "
        "state; the unbounded synthesis has 35.8); B > 0",
    )
    parser.add_argument(
        "--gamma-slack",
        type=float,
        default=None,
        metavar="S",
        help="ism_uio, synthesized gains: solve at S x the smallest feasible gamma_2 "
        "(default 1.05)",
    )
    parser.add_argument(
        "--airspeed-gain-bound",
        type=float,
        default=None,
        metavar="B",
        help="ism_uio, synthesized gains: the LMI bound |(F + GCA) H e_V| <= B on the airspeed "
        "feed-through (rad of virtual control per m/s)",
    )
    parser.add_argument(
        "--autothrottle",
        choices=("paper", "matched"),
        default=None,
        help="ism_uio: the speed loop's PI, the paper's Kp 0.6, Ki 0.9 or one designed for "
        "--engine-lag",
    )
    parser.add_argument(
        "--engine-lag",
        type=float,
        default=None,
        metavar="S",
        help="ism_uio: the EPR lag (s) the speed loop is designed and judged on (default 0.5, "
        "the airframe's)",
    )
    parser.add_argument(
        "--allocation",
        choices=("fixed", "split"),
        default=None,
        help="ism_uio: the paper's fixed allocation or the frequency split (stabilizer slow, "
        "elevator fast)",
    )
    parser.add_argument(
        "--split-tau",
        type=float,
        default=None,
        metavar="S",
        help="ism_uio: time constant (s) of the frequency split (default 10)",
    )
    parser.add_argument(
        "--no-cross-checks",
        action="store_true",
        help="ism_uio, synthesized gains: skip the synthesis' cross-checks, which do not change F "
        "(feasibility at the paper's printed bound, the LQR inequalities alone against "
        "control.lqr, SCS's second opinion): ~0.13 s of ~0.56 s here; the artifact records it",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"output file (default: {DEFAULT_OUT} for ism_uio, {DEFAULT_LQR_OUT} for lqr)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace a file at --out that is not a design file cosim design wrote",
    )
    parser.add_argument(
        "--model",
        type=Path,
        default=None,
        help="design-model TOML (default: aircraft/b747_ftc/design_model.toml)",
    )


def main(args):
    from cosim.infra.errors import InputError
    from cosim.infra.outputs import check_output_file

    if args.law == "lqr":
        for option, value in (
            ("--gains", args.gains),
            ("--allocation-weights", args.allocation_weights),
            ("--gain-bound", args.gain_bound),
            ("--gamma-slack", args.gamma_slack),
            ("--airspeed-gain-bound", args.airspeed_gain_bound),
            ("--autothrottle", args.autothrottle),
            ("--engine-lag", args.engine_lag),
            ("--allocation", args.allocation),
            ("--split-tau", args.split_tau),
            ("--no-cross-checks", args.no_cross_checks or None),
        ):
            if value is not None:
                raise InputError(option, "", "applies to --law ism_uio only, not to the LQR servo")
        out = Path(os.path.abspath(args.out if args.out is not None else DEFAULT_LQR_OUT))
        # Before the design is built: a bad --out writes nothing (a folder is called one).
        if out.suffix != ".toml" and not out.is_dir():
            # The statespace kind reads a system file by its suffix (.toml or .npz): TOML written
            # under another name would be refused when a scenario names it.
            raise InputError(
                out,
                "--out",
                "the LQR servo is written as a statespace system file, TOML, which a scenario "
                "reads by its .toml suffix: name a .toml file; nothing written",
            )
        check_output_file(out, kind="lqr", force=args.force)
        return _lqr(args, out)
    out = Path(os.path.abspath(args.out if args.out is not None else DEFAULT_OUT))
    if out.suffix.lower() != ".json" and not out.is_dir():
        # The mirror of the LQR rule: JSON under a .toml name reads as a broken TOML file.
        raise InputError(
            out,
            "--out",
            "the design artifact is written as JSON (a scenario's [controller] artifact): name "
            "a .json file (the LQR servo, TOML, is --law lqr); nothing written",
        )
    check_output_file(out, kind="design", force=args.force)
    return _ism_uio(args, out)


def _lqr(args, out):
    from cosim.design.lqr import design_lqr, system_record, write_system_file

    servo = design_lqr(args.model)
    write_system_file(servo, out)
    prov = system_record(servo)["provenance"]
    print(f"wrote {out} (LQR servo on {prov['designed_on']}; u = -K z, z = {prov['state_names']})")
    for name, row in zip(("elevator", "stabilizer", "epr"), servo.K):
        print(f"  K {name:10s} " + " ".join(f"{k:+.4g}" for k in row))
    print(
        "  closed-loop eigenvalues: "
        + ", ".join(f"{z.real:.4f}{z.imag:+.4f}j" for z in servo.closed_loop_eigenvalues)
    )
    for name, mg in servo.margins.items():
        if mg["crossover_rad_s"] is None:
            print(f"  loop broken at {name}: loop gain below 1 at every frequency (no crossover)")
        else:
            print(
                f"  loop broken at {name}: phase margin {mg['phase_margin_deg']:.1f} deg at "
                f"{mg['crossover_rad_s']:.3g} rad/s, "
                f"delay margin {mg['delay_margin_s']:.3g} s"
            )
    return 0


def _ism_uio(args, out):
    from cosim.design import build_design
    from cosim.design.artifact import save_artifact
    from cosim.design.compare import format_table
    from cosim.design.lmi import SynthesisError
    from cosim.design.options import normalise_design_options
    from cosim.design.weights import (
        PAPER_REFUSAL,
        allocation_split,
        normalise_allocation_weights,
        normalise_gain_bound,
    )
    from cosim.infra.errors import InputError

    weights = normalise_allocation_weights(
        args.allocation_weights, gains=args.gains, source="--allocation-weights"
    )
    bound = normalise_gain_bound(args.gain_bound, gains=args.gains, source="--gain-bound")
    synth_options = {
        "gamma_slack": args.gamma_slack,
        "airspeed_gain_bound": args.airspeed_gain_bound,
    }
    synth_only = any(v is not None for v in synth_options.values())
    chosen_gains = args.gains or (
        "synthesized" if weights is not None or bound is not None or synth_only else "paper"
    )
    common = {
        "autothrottle": args.autothrottle,
        "engine_lag_s": args.engine_lag
        if args.engine_lag is not None or args.autothrottle is None
        else 0.5,  # the airframe's default engine (cosim.plants.actuators.EPR_LAG_S)
        "allocation": args.allocation,
        "split_tau_s": args.split_tau,
    }
    normalise_design_options(chosen_gains, **synth_options, **common, source="cosim design")
    # The lqr set is shown when it is chosen or a design option is given (the paper's own table
    # has the printed and synthesized sets only).
    with_options = synth_only or any(
        v is not None for k, v in common.items() if k != "engine_lag_s"
    )
    sets = ("paper", "synthesized") + (("lqr",) if chosen_gains == "lqr" or with_options else ())
    designs, failures = {}, {}
    for gains in sets:
        if gains == "paper" and weights is not None:
            failures[gains] = f"not built: {PAPER_REFUSAL}"
            continue
        try:
            # The bound and the synthesis options constrain the synthesis only; the paper column
            # shows the printed gains as they are.
            designs[gains] = build_design(
                gains,
                model_path=args.model,
                allocation_weights=weights,
                gain_bound=bound if gains == "synthesized" else None,
                **(synth_options if gains == "synthesized" else {}),
                **common,
                cross_checks=not (args.no_cross_checks and gains == "synthesized"),
            )
        except SynthesisError as exc:
            failures[gains] = f"synthesis failed: {exc}"
    if designs:
        print(format_table({name: d.table for name, d in designs.items()}))
    for name, reason in failures.items():
        print(f"\n{name} gain set: {reason}")
    chosen = designs.get(chosen_gains)
    if chosen is None:
        if weights is not None or bound is not None:  # the user's values cannot be met: bad input
            option = "--gain-bound" if bound is not None else "--allocation-weights"
            raise InputError(
                option,
                "",
                f"the {chosen_gains} gain set cannot be built with these values "
                f"({failures[chosen_gains]}); nothing written",
            )
        print(
            f"design: the {chosen_gains} gain set could not be built; nothing written",
            file=sys.stderr,
        )
        return 1
    save_artifact(chosen, out)
    d = chosen.data
    split = allocation_split(chosen).get("fraction", {})
    shares = ", ".join(f"{name} {value:.3f}" for name, value in split.items())
    print(
        f"\nwrote {out} (gains = {chosen_gains}; allocation weights "
        f"{list(weights) if weights else [1.0, 1.0]}, "
        f"share of u per unit v: {shares}; gamma_a = {d['gamma_a']:.4f}, gamma_2 = "
        f"{d['gamma_2']:.4f}, "
        f"product = {d['small_gain_product']:.4f}; Proposition 1 "
        f"{'holds' if d['proposition_1_holds'] else 'NOT certified'})"
    )
    import numpy as np

    for name, design in designs.items():
        opts = design.data.get("design_options")
        if opts is not None:
            loop = design.data["autothrottle"].get("speed_loop")
            eig = (
                ""
                if loop is None
                else ", speed loop eig "
                + ", ".join(f"{re:+.3f}{im:+.3f}j" for re, im in loop["eigenvalues"])
            )
            print(
                f"  {name}: airspeed feed-through (F + GCA) H e_V = "
                + " ".join(f"{x:+.4g}" for x in opts["airspeed_feedthrough_rad_per_mps"])
                + f" rad/(m/s), gamma_2 = {design.data['gamma_2']:.4g}, gamma_2 gamma_a = "
                f"{design.data['small_gain_product']:.4g}{eig}"
            )
    norm = float(np.linalg.norm(np.asarray(d["F"], dtype=float), 2))
    limit = f" (bound {bound:g})" if chosen_gains == "synthesized" and bound is not None else ""
    print(
        f"  ||F||_2 = {norm:.4f}{limit}; F (design order {', '.join(d['state_names'])}) = "
        + " ".join(f"{f:+.4g}" for f in np.asarray(d["F"], dtype=float).ravel())
    )
    return 0
