"""The `imrax fit` command: its options (defined here, outside `imrax.rheometry`, so that
building the CLI parser does not import the inversion stack) and the choice of the command
that runs: one histotripsy record (`_fit_single`), a histotripsy pressure series
(`_fit_series`: a manifest with the header `file,amplitude_Pa`, or several records with
`--amplitudes`) or a laser record (`_fit_laser`, `--scene laser`). What they share (the one
record-loading entry point, the JSON writer, the interval sections) is `_fit_shared`; the
posterior options are `_fit_posterior`. Existing output files are only overwritten with
`--force` (`_common.check_outputs`, checked before the fit starts).
"""

from __future__ import annotations

import argparse

from .._components import GASES, GELS
from . import _fit_posterior, _inputs
from ._common import check_outputs


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the `fit` subcommand's arguments to an `argparse` parser."""
    parser.add_argument(
        "data",
        nargs="+",
        metavar="DATA",
        help="CSV record with header t_s,R_m (SI units unless "
        "--time-unit / --radius-unit say otherwise); or a series manifest "
        "(header file,amplitude_Pa: each record's CSV, relative to the "
        "manifest, and its pulse amplitude in Pa; further columns are kept); "
        "or several records with --amplitudes; or a MATLAB record or ensemble of the "
        "IMR codes (.mat, v5 or v7.3: the mat extra; docs/formats.md); or a lab ensemble "
        "file (no header, traces in us and um separated by -1000 rows; docs/real_data.md); "
        "a folder or a quoted glob pattern stands for its records",
    )
    parser.add_argument(
        "--amplitudes",
        metavar="P1,P2,...",
        help="series of several record files: their pulse amplitudes in Pa, "
        "comma-separated, in the files' order, e.g. --amplitudes "
        "-20e6,-24e6,-30e6",
    )
    parser.add_argument(
        "--model",
        default="qlkv",
        choices=[*GELS, "both"],
        help="gel model: qlkv (quadratic-law Kelvin-Voigt), nh (neo-Hookean), "
        "zener / nh-zener (standard linear solid: a Maxwell arm of relaxation "
        "time lambda beside the spring), newtonian, or both (fits qlkv and nh "
        "and compares them by AIC/BIC; one record only; default %(default)s)",
    )
    parser.add_argument(
        "--scene",
        default=None,
        choices=["histotripsy", "laser"],
        help="histotripsy (a nucleus driven by the pulse; the default for CSV records) or "
        "laser (a laser-nucleated bubble oscillating freely from its maximum radius: the "
        "fit of docs/real_data.md, window from the peak through --collapses collapses; the "
        "default for the IMR codes' MATLAB records)",
    )
    parser.add_argument(
        "--protocol",
        default="imrax",
        choices=["imrax", "imr"],
        help="--scene laser: imrax (default: the peak's time and radius from the frames "
        "around it, R_eq fitted) or imr (the IMR codes' way: t = 0 and R_max at the "
        "frame of largest radius, R_eq held at the tail's median radius, their initial "
        "gas); both with vapour mass transfer unless --vapor says otherwise "
        "(docs/real_data.md)",
    )
    parser.add_argument(
        "--vapor",
        default="diffusion",
        choices=["diffusion", "saturated", "frozen", "none"],
        help="--scene laser: water vapour in the bubble: diffusion (evaporation and "
        "condensation at the rate diffusion allows, docs/mass_transfer.md; default), "
        "saturated (instant), frozen (none) or none (no vapour)",
    )
    parser.add_argument(
        "--R-eq",
        dest="R_eq",
        default=None,
        choices=["fit", "tail"],
        help="--scene laser: R_eq fitted (the imrax protocol's default) or held at the "
        "record's tail radius, the median of the last 20 %% of the frames (the imr "
        "protocol's)",
    )
    parser.add_argument(
        "--collapses",
        type=int,
        default=3,
        help="--scene laser: collapses in the window (default 3)",
    )
    parser.add_argument(
        "--method",
        default=None,
        choices=["lm", "optax"],
        help="Levenberg-Marquardt (forward-mode Jacobians) or optax L-BFGS "
        "(reverse-mode gradients) (default lm; a series: lm)",
    )
    parser.add_argument(
        "--gas",
        default="energy",
        choices=GASES,
        help="gas model of the fit (default: energy equation; reduced: "
        "Preston's reduced-order heat transfer, 2.5-2.8x faster, R(t) within "
        "4e-4 of R_max of the energy equation, docs/performance.md)",
    )
    parser.add_argument(
        "--points",
        type=int,
        default=None,
        help="grid points of the gas (energy equation or vapour diffusion; default 25, "
        "--scene laser 12)",
    )
    parser.add_argument(
        "--window",
        default=None,
        help="frames fitted: first_collapse (default), max_radius, "
        "second_collapse, all, or an end time in s on the record's clock "
        "(a series fits every frame of every record)",
    )
    parser.add_argument(
        "--init",
        action="append",
        metavar="NAME=VALUE",
        help="initial value in SI units, e.g. --init G=1e3 --init R0=0.3e-6 "
        "(names: G, alpha, mu, R0, t_offset; repeatable; in a series R0 and "
        "t_offset start every record there instead of at the start scan's "
        "values)",
    )
    parser.add_argument(
        "--multistart",
        type=int,
        default=1,
        help="number of starts (vmapped; default 1; one record only)",
    )
    parser.add_argument(
        "--max-iterations",
        type=int,
        default=None,
        help="iteration budget of the optimiser (default 40; a series: 60); "
        "the forward solves' step budget is not changed",
    )
    parser.add_argument(
        "--pad-to",
        type=int,
        default=None,
        metavar="N",
        help="a series: frames each record is padded to (default the "
        "longest record rounded up to a multiple of 64)",
    )
    parser.add_argument(
        "--rtol",
        type=float,
        default=1e-5,
        help="relative tolerance of the forward solves (default 1e-5)",
    )
    parser.add_argument("--time-column", default="t_s", help="time column (default t_s)")
    parser.add_argument("--radius-column", default="R_m", help="radius column (default R_m)")
    parser.add_argument("--time-unit", default="s", help="unit of the time column: s, ms, us")
    parser.add_argument("--radius-unit", default="m", help="unit of the radius column: m, mm, um")
    _inputs.add_arguments(parser)  # the MATLAB formats' options, --trust-units
    parser.add_argument(
        "--uncertainty",
        default="laplace",
        choices=["laplace", "profile", "posterior"],
        help="how the intervals are computed: laplace (the curvature at the "
        "optimum; instant), profile (the others re-fitted along a grid of "
        "each parameter and of the best-identified elastic combination: "
        "honest along curved valleys and for unidentified parameters; "
        "minutes) or posterior (NUTS or, with --sampler smc, tempered SMC, with "
        "physical priors, R-hat and ESS reported; minutes to tens of minutes). "
        "Default laplace",
    )
    parser.add_argument(
        "--uncertainty-plot",
        metavar="PNG",
        help="with --uncertainty profile or posterior: image file of the "
        "profiles, or the corner plot",
    )
    _fit_posterior.add_arguments(parser)
    parser.add_argument("--out", help="JSON file to write the results to")
    parser.add_argument("--plot", help="image file (e.g. fit.png): data, fit and residuals")
    parser.add_argument("--force", action="store_true", help="overwrite --out / --plot")
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress lines on stderr (start scan, compilation, iterations)",
    )


def run(args: argparse.Namespace) -> int:
    """Run the `fit` subcommand; returns the exit status (0 when the fit converged)."""
    if args.uncertainty_plot and args.uncertainty == "laplace":
        raise ValueError(
            "--uncertainty-plot draws the profiles or the posterior: add "
            "--uncertainty profile or --uncertainty posterior"
        )
    _fit_posterior.check(args)
    check_outputs(args.force, args.out, args.plot, args.uncertainty_plot)
    if args.plot or args.uncertainty_plot:  # before the fit, not after it
        from .._extras import require_matplotlib

        require_matplotlib("--plot" if args.plot else "--uncertainty-plot")
    _inputs.prepare(args)  # folders, glob patterns, the scene a MATLAB record implies
    from ._fit_shared import parse_init

    _inputs.check_init(parse_init(args.init), args)
    if args.scene == "laser":
        from . import _fit_laser

        return _fit_laser.run(args)
    if args.points is None:
        args.points = 25
    from ..rheometry.lab_ensembles import is_lab_ensemble
    from ..rheometry.series import is_manifest

    files = list(args.data)
    if (
        len(files) > 1
        or args.amplitudes is not None
        or is_manifest(files[0])
        or is_lab_ensemble(files[0])
    ):
        from . import _fit_series

        return _fit_series.run(args, files)
    args.data = files[0]
    if args.method is None:
        args.method = "lm"
    if args.window is None:
        args.window = "first_collapse"
    from . import _fit_single

    return _fit_single.run(args)
