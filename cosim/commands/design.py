"""``python -m cosim design``: run the offline design, write the artifact, print paper vs computed."""

import sys
from pathlib import Path

from cosim import PROJECT_ROOT

DEFAULT_OUT = PROJECT_ROOT / "reports" / "design.json"


def add_arguments(parser):
    parser.add_argument("--gains", choices=("paper", "synthesized"), default="paper",
                        help="gain set written to the artifact: the paper's printed F and E, or the LMI synthesis "
                             "(default: paper); the table always shows both")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"artifact JSON (default: {DEFAULT_OUT})")
    parser.add_argument("--model", type=Path, default=None,
                        help="design-model TOML (default: aircraft/b747_ftc/design_model.toml)")


def main(args):
    from cosim.design import build_design
    from cosim.design.artifact import save_artifact
    from cosim.design.compare import format_table
    from cosim.design.lmi import SynthesisError
    from cosim.infra.outputs import check_output_file

    check_output_file(args.out)      # before the design is built: bad --out writes nothing
    designs, failures = {}, {}
    for gains in ("paper", "synthesized"):
        try:
            designs[gains] = build_design(gains, model_path=args.model)
        except SynthesisError as exc:
            failures[gains] = str(exc)
    print(format_table({name: d.table for name, d in designs.items()}))
    for name, reason in failures.items():
        print(f"\n{name} gain set: synthesis failed: {reason}")
    chosen = designs.get(args.gains)
    if chosen is None:
        print(f"design: the {args.gains} gain set could not be built; nothing written", file=sys.stderr)
        return 1
    save_artifact(chosen, args.out)
    d = chosen.data
    print(f"\nwrote {args.out} (gains = {args.gains}; gamma_a = {d['gamma_a']:.4f}, gamma_2 = {d['gamma_2']:.4f}, "
          f"product = {d['small_gain_product']:.4f}; Proposition 1 {'holds' if d['proposition_1_holds'] else 'NOT certified'})")
    return 0
