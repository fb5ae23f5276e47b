"""The `imrax` command-line program.

Every user error becomes a one-line message on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys


class UserError(Exception):
    """An error in what the user asked for: printed as one line, exit status 2."""


def parse_assignments(items, option: str, example: str) -> dict:
    """`NAME=VALUE` options (`--set`, `--init`) as `{name: float}`; a malformed item is a
    `UserError` naming the option and the item."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise UserError(f"{option} expects NAME=VALUE, got {item!r} (e.g. {option} "
                            f"{example})")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise UserError(f"{option} {k}: {v!r} is not a number") from None
    return out


def _parse_set(items):
    return parse_assignments(items, "--set", "shear_modulus=100e3")


def _check_out(path, force):
    if path and os.path.exists(path) and not force:
        raise UserError(f"{path} exists; pass --force to overwrite it")


def _cmd_simulate(args):
    import numpy as np

    import imrax

    _check_out(args.out, args.force)
    overrides = _parse_set(args.set)
    bubble = imrax.preset(args.preset, gas=args.gas, n_points=args.points, wall=args.wall,
                          **overrides)
    tr = imrax.simulate(bubble, args.t_end, n_save=args.n_save, rtol=args.rtol, atol=args.atol,
                        max_steps=args.max_steps, solver=args.solver)
    s = tr.summary()
    if args.out:
        data = np.column_stack([np.asarray(tr.t), np.asarray(tr.R), np.asarray(tr.Rdot),
                                np.asarray(tr.p_b)])
        np.savetxt(args.out, data, delimiter=",", header="t_s,R_m,Rdot_m_s,p_b_Pa",
                   comments="", fmt="%.10e")
    print(f"preset          {args.preset} (gas={args.gas}, wall={args.wall})")
    print(f"result          {s['result']}")
    print(f"R_max           {s['R_max_m'] * 1e6:.4f} um")
    print(f"t(R_max)        {s['t_Rmax_s'] * 1e6:.4f} us")
    print(f"first collapse  {s['t_collapse_s'] * 1e6:.4f} us (R = {s['R_collapse_m'] * 1e9:.2f} nm)")
    print(f"steps           {s['num_steps']}")
    if args.out:
        print(f"wrote           {args.out}")
    return 0 if s["result"] == "successful" else 1


def build_parser():
    p = argparse.ArgumentParser(
        prog="imrax",
        description="imrax: bubble dynamics in soft gels (histotripsy, laser cavitation) and "
        "inertial microcavitation rheometry, in JAX.",
        epilog="Run 'imrax COMMAND --help' for the options of a command.",
    )
    p.add_argument("--no-cache", action="store_true",
                   help="do not read or write the program cache (also: IMRAX_NO_CACHE=1; "
                   "location: IMRAX_CACHE_DIR, default the user cache directory)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    from ._table1 import PRESETS

    s = sub.add_parser(
        "simulate",
        help="simulate a bubble and write R(t) to CSV",
        description="Simulate a histotripsy bubble in one of the paper's gels (Mancia et al. "
        "2021, Table I) and print R_max, its time and the first-collapse time.",
        epilog="example: imrax simulate --preset agarose-0.3-qlkv --t-end 40e-6 --out run.csv "
        "--set shear_modulus=500 --set amplitude=-30e6",
    )
    s.add_argument("--preset", default="agarose-0.3-qlkv", choices=PRESETS,
                   help="gel and model of Table I (default: %(default)s)")
    s.add_argument("--t-end", type=float, default=40e-6, help="end time in s (default 40e-6)")
    s.add_argument("--gas", default="energy",
                   choices=["energy", "reduced", "polytropic", "isothermal"],
                   help="gas model (default: energy equation)")
    s.add_argument("--points", type=int, default=25,
                   help="grid points of the energy equation (default 25)")
    s.add_argument("--wall", default="km", choices=["km", "km-imr", "rp"],
                   help="wall equation: Keller-Miksis (advanced time), Keller-Miksis (IMR "
                   "convention) or Rayleigh-Plesset (default km)")
    s.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance (default 1e-6)")
    s.add_argument("--atol", type=float, default=1e-8, help="absolute tolerance (default 1e-8)")
    s.add_argument("--solver", default="Kvaerno5", help="diffrax solver name (default Kvaerno5)")
    s.add_argument("--max-steps", type=int, default=100_000, help="step budget")
    s.add_argument("--n-save", type=int, default=2001, help="number of output times")
    s.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override a parameter in SI units, e.g. --set shear_modulus=100e3 "
                   "(repeatable; an unknown name lists the valid ones)")
    s.add_argument("--out", help="CSV to write (t_s,R_m,Rdot_m_s,p_b_Pa)")
    s.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    s.set_defaults(func=_cmd_simulate)

    r = sub.add_parser("reproduce", help="regenerate the paper's figures",
                       description="Regenerate every figure of Mancia et al. (2021) and "
                       "the transition-distance table from the package alone.")
    r.add_argument("--out", required=True, metavar="DIR",
                   help="folder for the PNG figures, transition_distances.csv and "
                   "summary.json")
    r.add_argument("--quick", action="store_true",
                   help="coarser figures (same simulations), for previews")
    r.add_argument("--force", action="store_true", help="overwrite existing outputs")
    r.set_defaults(func=_lazy("imrax.reproduce", "run"))

    from . import _cli_fit as _fit  # argparse only: the inversion stack loads in run

    f = sub.add_parser("fit", help="fit gel properties to a measured R(t) record or a "
                       "pressure series",
                       description="Fit G, alpha, mu and R0 to a radius-vs-time CSV "
                       "(header t_s,R_m); or fit a histotripsy pressure series jointly (a "
                       "manifest CSV with the header file,amplitude_Pa, or several records "
                       "with --amplitudes): the gel's parameters shared, each record's R0 "
                       "and time offset its own.",
                       epilog="examples: imrax fit data/agarose-0.3-qlkv.csv --out fit.json; "
                       "imrax fit data/series/agarose-1.0-qlkv/manifest.csv --model qlkv "
                       "--out fit.json --plot fit.png; imrax fit a.csv b.csv --amplitudes "
                       "-20e6,-30e6")
    _fit.add_arguments(f)
    f.set_defaults(func=_fit.run)

    from . import _cli_design as _design

    d = sub.add_parser("design", help="what a planned series of records can identify",
                       description="Cramer-Rao standard errors of the gel's properties for a "
                       "planned histotripsy series (pulse amplitudes, records per amplitude, "
                       "frame rate, noise), before any data exist.",
                       epilog="example: imrax design --preset agarose-1.0-qlkv "
                       "--amplitudes=-20e6,-24e6,-30e6 --frame-rate 4e6 --noise 0.015")
    _design.add_arguments(d)
    d.set_defaults(func=_design.run)
    return p


def _lazy(module: str, name: str):
    """A command function imported when the command runs (not when the parser is built)."""

    def run(args):
        import importlib

        return getattr(importlib.import_module(module), name)(args)

    return run


def _setup(no_cache: bool) -> None:
    """Environment of every command, set before jax and equinox are imported: equinox's
    runtime checks as NaN (imrax reports failures through typed results; host callbacks
    cannot be exported), float64, and the program cache unless switched off."""
    os.environ.setdefault("EQX_ON_ERROR", "nan")
    import jax

    # float64 is the caller's choice; the CLI is a caller, and makes it once for every command.
    jax.config.update("jax_enable_x64", True)
    from . import _cache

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
        os.environ["XLA_FLAGS"] = (flags + " --xla_cpu_multi_thread_eigen=false "
                                   "intra_op_parallelism_threads=1").strip()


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
    _setup(getattr(args, "no_cache", False))
    try:
        return args.func(args)
    except (UserError, ValueError, FileNotFoundError, RuntimeError, KeyError) as e:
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
