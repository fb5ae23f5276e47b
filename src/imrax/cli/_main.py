"""The parser and the entry point of the `imrax` command (`imrax.cli.main`)."""

from __future__ import annotations

import argparse
import os
import sys

from . import _design, _fit, _reproduce, _simulate  # argparse only: jax loads when a command runs
from ._common import UserError


def build_parser():
    p = argparse.ArgumentParser(
        prog="imrax",
        description="imrax: bubble dynamics in soft gels (histotripsy, laser cavitation) and "
        "inertial microcavitation rheometry, in JAX.",
        epilog="Run 'imrax COMMAND --help' for the options of a command.",
    )
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="do not read or write the program cache (also: IMRAX_NO_CACHE=1; "
        "location: IMRAX_CACHE_DIR, default the user cache directory)",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    _simulate.add_parser(sub)
    _reproduce.add_parser(sub)
    f = sub.add_parser(
        "fit",
        help="fit gel properties to a measured R(t) record or a pressure series",
        description="Fit G, alpha, mu and R0 to a radius-vs-time CSV "
        "(header t_s,R_m); or fit a histotripsy pressure series jointly (a "
        "manifest CSV with the header file,amplitude_Pa, or several records "
        "with --amplitudes): the gel's parameters shared, each record's R0 "
        "and time offset its own.",
        epilog="examples: imrax fit data/agarose-0.3-qlkv.csv --out fit.json; "
        "imrax fit data/series/agarose-1.0-qlkv/manifest.csv --model qlkv "
        "--out fit.json --plot fit.png; imrax fit a.csv b.csv --amplitudes "
        "-20e6,-30e6",
    )
    _fit.add_arguments(f)
    f.set_defaults(func=_fit.run)

    d = sub.add_parser(
        "design",
        help="what a planned series of records can identify",
        description="Cramer-Rao standard errors of the gel's properties for a "
        "planned histotripsy series (pulse amplitudes, records per amplitude, "
        "frame rate, noise), before any data exist.",
        epilog="example: imrax design --preset agarose-1.0-qlkv "
        "--amplitudes=-20e6,-24e6,-30e6 --frame-rate 4e6 --noise 0.015",
    )
    _design.add_arguments(d)
    d.set_defaults(func=_design.run)
    return p


def _setup(no_cache: bool) -> None:
    """Environment of every command, set before jax and equinox are imported: equinox's
    runtime checks as NaN (imrax reports failures through typed results; host callbacks
    cannot be exported), float64, and the program cache unless switched off."""
    os.environ.setdefault("EQX_ON_ERROR", "nan")
    import jax

    # float64 is the caller's choice; the CLI is a caller, and makes it once for every command.
    jax.config.update("jax_enable_x64", True)
    from .. import _cache

    if no_cache or _cache.disabled_by_environment():
        _cache.disable()
    else:
        _cache.enable()


def _single_threaded_xla() -> None:
    """One XLA thread, unless the user set XLA's threading: a command runs one solve (or a
    fit's one solve at a time), a chain of small operations that runs faster on a CPU without
    XLA's intra-op thread pool (docs/performance.md). Set XLA_FLAGS to override."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in flags and "intra_op_parallelism" not in flags:
        os.environ["XLA_FLAGS"] = (
            flags + " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        ).strip()


def _host_devices_for_chains(chains) -> None:
    """For `--uncertainty posterior`: one host device per core, as many as divide the
    chains (each device runs its share of the chains on its own core:
    `imrax.rheometry.posterior.nuts`), unless XLA_FLAGS sets the count. Only a process
    whose XLA has not started yet takes it (the command's does)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" in flags or not isinstance(chains, int):
        return
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    n = max(d for d in range(1, max(min(cores or 1, chains), 1) + 1) if chains % d == 0)
    if n > 1:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={n}".strip()


#: jaxlib releases whose XLA is known to accept `--xla_cpu_use_fusion_emitters` (XLA aborts
#: the process on a flag it does not know, so it is only set where it was checked).
_FUSION_EMITTER_FLAG_JAXLIB = ("0.10.",)


def _quick_compile_xla() -> None:
    """For `imrax simulate`, a one-shot solve: XLA's older CPU emitters, which compile the
    solver loop in about 40 % less time (the cost of a first run); the solve itself was not
    slower (docs/cold_start.md). Fits keep XLA's default (their solves ran 21 % slower with
    these). Skipped where XLA_FLAGS sets the emitters already or jaxlib is not a release
    where the flag was checked."""
    from importlib.metadata import PackageNotFoundError, version

    flags = os.environ.get("XLA_FLAGS", "")
    if "fusion_emitters" in flags:
        return
    try:
        jaxlib = version("jaxlib")
    except PackageNotFoundError:  # pragma: no cover
        return
    if jaxlib.startswith(_FUSION_EMITTER_FLAG_JAXLIB):
        # first: XLA stops reading flags at the threading setting's bare token
        os.environ["XLA_FLAGS"] = ("--xla_cpu_use_fusion_emitters=false " + flags).strip()


#: Options whose value is a list of numbers that may start with a minus sign.
_NUMBER_LISTS = ("--amplitudes",)


def _negative_lists(argv: list) -> list:
    """`--amplitudes -20e6,-30e6` as `--amplitudes=-20e6,-30e6` (argparse would read the
    negative list as an option and say only "expected one argument")."""
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if tok in _NUMBER_LISTS and nxt is not None and nxt[:1] == "-" and nxt[1:2].isdigit():
            out.append(f"{tok}={nxt}")
            i += 2
        else:
            out.append(tok)
            i += 1
    return out


def main(argv=None):
    # Before anything imports equinox (it reads EQX_ON_ERROR once, at import) or jax.
    os.environ.setdefault("EQX_ON_ERROR", "nan")
    _single_threaded_xla()
    parser = build_parser()
    args = parser.parse_args(_negative_lists(sys.argv[1:] if argv is None else list(argv)))
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    before = os.environ.get("XLA_FLAGS")
    if args.command == "simulate":
        _quick_compile_xla()
    if args.command == "fit" and getattr(args, "uncertainty", None) == "posterior":
        _host_devices_for_chains(getattr(args, "chains", 1))
    _setup(getattr(args, "no_cache", False))
    try:
        return args.func(args)
    except (
        UserError,
        ValueError,
        FileNotFoundError,
        RuntimeError,
        ImportError,
    ) as e:  # ImportError: an optional extra (matplotlib) is missing
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"imrax {args.command}: error: {msg}", file=sys.stderr)
        return 2
    finally:
        # XLA read its flags when the command first ran a program: a caller's later
        # subprocesses (main() called in-process) get the environment it had
        if before is None:
            os.environ.pop("XLA_FLAGS", None)
        else:
            os.environ["XLA_FLAGS"] = before


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
