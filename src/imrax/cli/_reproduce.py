"""`imrax reproduce`: the figures and tables of Mancia et al. (2021) ([`imrax.paper`][])."""

from __future__ import annotations

import sys


def add_parser(sub):
    r = sub.add_parser(
        "reproduce",
        help="regenerate the paper's figures",
        description="Regenerate every figure of Mancia et al. (2021) and "
        "the transition-distance table from the package alone.",
    )
    r.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="folder for the PNG figures, transition_distances.csv and summary.json",
    )
    r.add_argument(
        "--quick", action="store_true", help="coarser figures (same simulations), for previews"
    )
    r.add_argument("--force", action="store_true", help="overwrite existing outputs")
    r.set_defaults(func=run)


def run(args) -> int:
    """Run `main` from parsed arguments (the `imrax reproduce` command, which switches
    float64 on); returns the exit status (2 if outputs exist)."""
    from ..paper import main

    try:
        main(args.out, quick=args.quick, force=args.force)
    except FileExistsError as e:
        print(f"imrax reproduce: error: {e}", file=sys.stderr)
        return 2
    return 0
