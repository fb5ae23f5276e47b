"""The posterior side of `imrax fit --uncertainty posterior`: its options and the sampling
run (the posterior is `imrax.rheometry.posterior`)."""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the posterior options of the `fit` command (`--sampler`, `--chains`, `--draws`,
    `--warmup`)."""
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


def check(args: argparse.Namespace) -> None:
    """The posterior options' values (before any fit starts)."""
    for opt in ("chains", "draws", "warmup"):
        if getattr(args, opt) < 1:
            raise ValueError(f"--{opt} must be a positive integer, got {getattr(args, opt)}")
    if args.uncertainty == "posterior":
        from .._extras import require_sampler

        require_sampler("--uncertainty posterior")


def posterior(res, args: argparse.Namespace):
    """The posterior of a fit (NUTS or SMC; printed), an
    `imrax.rheometry.posterior.Posterior`."""
    from ..rheometry.posterior import sample

    smc = getattr(args, "sampler", "nuts") == "smc"
    if not args.quiet:
        how = (
            f"tempered SMC, {args.chains} runs x {args.draws} particles"
            if smc
            else f"{args.chains} chains x {args.warmup} warm-up + {args.draws} draws"
        )
        print(f"imrax fit: sampling the posterior ({how})", file=sys.stderr, flush=True)
    post = sample(
        res,
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        sampler="smc" if smc else "nuts",
    )
    print(post.format())
    return post


def with_posterior_intervals(rows: list[dict], post) -> list[dict]:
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
