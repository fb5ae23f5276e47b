"""`imrax simulate`: one bubble, R(t) to CSV and its extrema on the terminal."""

from __future__ import annotations

from .._components import GASES, WALLS
from .._table1 import LASER_PRESETS, PRESETS
from ._common import UserError, check_outputs, parse_set


def add_parser(sub):
    s = sub.add_parser(
        "simulate",
        help="simulate a bubble and write R(t) to CSV",
        description="Simulate a histotripsy bubble in one of the paper's gels (Mancia et al. "
        "2021, Table I), or a laser-nucleated bubble released at rest at R_max (--scene "
        "laser), and print R_max, its time and the first-collapse time.",
        epilog="examples: imrax simulate --preset agarose-0.3-qlkv --t-end 40e-6 --out run.csv "
        "--set shear_modulus=500 --set amplitude=-30e6; imrax simulate --scene laser "
        "--set R_max=385e-6 --set R_eq=47e-6 --set shear_modulus=8e3",
    )
    s.add_argument(
        "--scene",
        default="histotripsy",
        choices=("histotripsy", "laser"),
        help="histotripsy (a nucleus at rest driven by the pulse; default) or laser (a "
        "bubble at rest at R_max in a gel whose stress-free radius is R_eq, no pulse)",
    )
    s.add_argument(
        "--preset",
        default=None,
        choices=(*PRESETS, *LASER_PRESETS),
        help="the scene's gel and values: a Table I case (default agarose-0.3-qlkv) or, with "
        "--scene laser, a laser scene (default laser-pa)",
    )
    s.add_argument(
        "--vapor",
        default="none",
        choices=("none", "saturated", "frozen", "diffusion"),
        help="--scene laser: water vapour in the bubble: none (default), saturated (held at "
        "its saturation pressure: instant condensation), frozen (compressed with the gas) or "
        "diffusion (evaporation and condensation limited by diffusion through the air, the IMR "
        "codes' model; replaces --gas, uses --points)",
    )
    s.add_argument(
        "--t-end",
        type=float,
        default=None,
        help="end time in s (default 40e-6; --scene laser: 300e-6)",
    )
    s.add_argument(
        "--gas", default="energy", choices=GASES, help="gas model (default: energy equation)"
    )
    s.add_argument(
        "--points", type=int, default=25, help="grid points of the energy equation (default 25)"
    )
    s.add_argument(
        "--wall",
        default="km",
        choices=WALLS,
        help="wall equation: Keller-Miksis (advanced time), Keller-Miksis (IMR "
        "convention) or Rayleigh-Plesset (default km)",
    )
    s.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance (default 1e-6)")
    s.add_argument("--atol", type=float, default=1e-8, help="absolute tolerance (default 1e-8)")
    s.add_argument("--solver", default="Kvaerno5", help="diffrax solver name (default Kvaerno5)")
    s.add_argument("--max-steps", type=int, default=100_000, help="step budget")
    s.add_argument("--n-save", type=int, default=2001, help="number of output times")
    s.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="override a parameter in SI units, e.g. --set shear_modulus=100e3 "
        "(repeatable; an unknown name lists the valid ones; --scene laser also takes R_max "
        "and R_eq)",
    )
    s.add_argument("--out", help="CSV to write (t_s,R_m,Rdot_m_s,p_b_Pa)")
    s.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    s.set_defaults(func=run)


def run(args):
    import numpy as np

    from .._solve import simulate
    from ..presets import preset

    check_outputs(args.force, args.out)
    overrides = parse_set(args.set)
    laser = args.scene == "laser"
    if args.preset is None:
        args.preset = "laser-pa" if laser else "agarose-0.3-qlkv"
    if laser != (args.preset in LASER_PRESETS):
        other = "histotripsy" if laser else "laser"
        raise UserError(
            f"--preset {args.preset} is a {other} scene; with --scene {args.scene} use one of "
            f"{', '.join(LASER_PRESETS if laser else PRESETS)}"
        )
    if args.vapor != "none" and not laser:
        raise UserError("--vapor is for --scene laser (the histotripsy scene has no vapour)")
    t_end = args.t_end if args.t_end is not None else (300e-6 if laser else 40e-6)
    if laser:
        from ..scenes import preset as laser_preset

        names = {"R_max": "start_radius", "R_eq": "R0"}  # the laser scene's own words
        overrides = {str(names.get(k, k)): v for k, v in overrides.items()}
        vapor = {"none": False, "saturated": True, "frozen": "frozen", "diffusion": "diffusion"}[
            args.vapor
        ]
        if vapor == "diffusion" and args.gas != "energy":
            raise UserError("--vapor diffusion brings its own gas model: leave --gas out")
        bubble = laser_preset(
            args.preset,
            gas=args.gas,
            n_points=args.points,
            wall=args.wall,
            vapor=vapor,
            **overrides,
        )
    else:
        bubble = preset(
            args.preset, gas=args.gas, n_points=args.points, wall=args.wall, **overrides
        )
    tr = simulate(
        bubble,
        t_end,
        n_save=args.n_save,
        rtol=args.rtol,
        atol=args.atol,
        max_steps=args.max_steps,
        solver=args.solver,
    )
    s = tr.summary()
    if args.out:
        data = np.column_stack(
            [np.asarray(tr.t), np.asarray(tr.R), np.asarray(tr.Rdot), np.asarray(tr.p_b)]
        )
        np.savetxt(
            args.out,
            data,
            delimiter=",",
            header="t_s,R_m,Rdot_m_s,p_b_Pa",
            comments="",
            fmt="%.10e",
        )
    extra = f", vapor={args.vapor}" if laser else ""
    gas_name = "vapor-diffusion" if args.vapor == "diffusion" else args.gas
    print(f"preset          {args.preset} (gas={gas_name}, wall={args.wall}{extra})")
    print(f"result          {s['result']}")
    print(f"R_max           {s['R_max_m'] * 1e6:.4f} um")
    print(f"t(R_max)        {s['t_Rmax_s'] * 1e6:.4f} us")
    Rc = s["R_collapse_m"]
    Rc_text = f"{Rc * 1e6:.3f} um" if Rc >= 1e-6 else f"{Rc * 1e9:.2f} nm"
    print(f"first collapse  {s['t_collapse_s'] * 1e6:.4f} us (R = {Rc_text})")
    print(f"steps           {s['num_steps']}")
    if args.out:
        print(f"wrote           {args.out}")
    return 0 if s["result"] == "successful" else 1
