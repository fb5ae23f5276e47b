"""The posterior side of `imrax fit --uncertainty posterior`: its options and the sampling
run (the posterior is `imrax.rheometry.posterior`)."""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

from .._progress import Progress
from ._common import check_outputs

if TYPE_CHECKING:
    from ..rheometry.posterior import NUTS, SMC, Posterior


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the posterior options of the `fit` command (`--sampler`, `--chains`, `--draws`,
    `--warmup`, `--draws-out`) and `--progress-every` (the profile's and the posterior's
    progress lines)."""
    parser.add_argument(
        "--sampler",
        default="nuts",
        choices=["nuts", "smc"],
        help="--uncertainty posterior: nuts (chains started at the optimum; default) or "
        "smc (tempered sequential Monte Carlo: --chains independent runs of --draws "
        "particles, spread from a widened Laplace approximation; for a long curved "
        "valley such as QLKV's G-alpha one, where NUTS's chains stay where they start)",
    )
    parser.add_argument(
        "--chains",
        type=int,
        default=4,
        help="--uncertainty posterior: chains, or SMC runs (default 4; NUTS's chains are "
        "split over the CPU's cores, as many as divide the chains)",
    )
    parser.add_argument(
        "--draws",
        type=int,
        default=500,
        help="--uncertainty posterior: draws per chain after warm-up, or particles per "
        "SMC run (default 500)",
    )
    parser.add_argument(
        "--warmup",
        type=int,
        default=300,
        help="--uncertainty posterior: warm-up iterations (default 300)",
    )
    parser.add_argument(
        "--draws-out",
        metavar="NC",
        help="--uncertainty posterior: netCDF file of the draws (ArviZ InferenceData: the "
        "posterior in SI units, the sampler's statistics, the priors, R-hat and ESS; SMC: "
        "each run's tempering schedule), e.g. post.nc; read it with arviz.from_netcdf",
    )
    parser.add_argument(
        "--progress-every",
        type=float,
        default=10.0,
        metavar="SECONDS",
        help="--uncertainty profile or posterior: seconds between progress lines on stderr "
        "(each with the time elapsed and an estimate of the time left; default 10; "
        "--quiet: none)",
    )


def check(args: argparse.Namespace) -> None:
    """The posterior options' values (before any fit starts)."""
    for opt in ("chains", "draws", "warmup"):
        if getattr(args, opt) < 1:
            raise ValueError(f"--{opt} must be a positive integer, got {getattr(args, opt)}")
    if not (math.isfinite(args.progress_every) and args.progress_every >= 0):
        raise ValueError(
            f"--progress-every must be a number of seconds >= 0, got {args.progress_every}"
        )
    if args.draws_out is not None:
        if args.uncertainty != "posterior":
            raise ValueError(
                "--draws-out writes the posterior's draws: add --uncertainty posterior"
            )
        check_outputs(args.force, args.draws_out)
    if args.uncertainty == "posterior":
        from .._extras import require, require_sampler

        require_sampler("--uncertainty posterior")
        if args.draws_out is not None:
            require("--draws-out", "posterior", "h5netcdf")


def progress(args: argparse.Namespace, task: str) -> Progress | None:
    """The progress reporter of a long step (`task`: "profile", "posterior"), or `None`
    with `--quiet`."""
    if args.quiet:
        return None
    return Progress(task, every=args.progress_every)


def sampler(args: argparse.Namespace) -> NUTS | SMC:
    """The sampler object of the options: `SMC(runs=--chains, particles=--draws)` or
    `NUTS(chains=--chains, warmup=--warmup, draws=--draws)`."""
    from ..rheometry.posterior import NUTS, SMC

    if getattr(args, "sampler", "nuts") == "smc":
        return SMC(runs=args.chains, particles=args.draws)
    return NUTS(chains=args.chains, warmup=args.warmup, draws=args.draws)


def posterior(res, args: argparse.Namespace) -> Posterior:
    """The posterior of a fit (NUTS or SMC; printed, and written to `--draws-out`), an
    `imrax.rheometry.posterior.Posterior`."""
    from ..rheometry.posterior import sample

    how = sampler(args)
    if not args.quiet:
        print(f"imrax fit: sampling the posterior ({how.describe()})", file=sys.stderr, flush=True)
    post = sample(res, sampler=how, progress=progress(args, "posterior"))
    print(post.format())
    if args.draws_out is not None:
        post.to_netcdf(args.draws_out, overwrite=True)  # checked before the fit (--force)
        print(f"wrote           {args.draws_out}")
    return post


def with_posterior_intervals(rows: list[dict], post: Posterior) -> list[dict]:
    """Parameter rows with the posterior's equal-tailed interval in `lower` / `upper` (the
    Laplace one kept as `laplace_lower` / `laplace_upper`) and its diagnostics."""
    by_name = {r["name"]: r for r in post.table()}
    out = []
    for row in rows:
        p = by_name.get(row["name"])
        if p is None:
            out.append({**row, "interval": "laplace"})
            continue
        out.append(
            {
                **row,
                "interval": "posterior",
                "lower": p["lower"],
                "upper": p["upper"],
                "median": p["median"],
                "rhat": p["rhat"],
                "ess_bulk": p["ess_bulk"],
                "prior": p["prior"],
                "laplace_lower": row["lower"],
                "laplace_upper": row["upper"],
            }
        )
    return out
