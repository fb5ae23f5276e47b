"""Outside check of `imrax.gas.LiquidHeat` (heat in the surrounding material) against IMRv2.

IMRv2 (github.com/InertialMicrocavitationRheometry/IMRv2) solves the liquid's temperature
with `medtherm = 1` (`f_imr_fd.m`): conduction and advection on the mapped grid
r/R = 1 + Lt (1 - xi)/(1 + xi), the wall temperature from the balance of the gas's and the
liquid's heat fluxes and the latent heat (`docs/liquid_heat.md`). This script runs IMRv2 in
GNU Octave on the laser scene of `benchmarks/imrv2_mass_transfer.py` (vapour mass transfer,
neo-Hookean gel) with and without the liquid's heat, and imrax's
`VaporDiffusion(stretching=0, pressure="wall-flux", liquid=LiquidHeat(...))` (IMRv2's
discretisation) beside it, after the conventions of that script (printed under
"conventions"). IMRv2 is never imported by imrax or its tests.

    python benchmarks/imrv2_liquid_heat.py --imrv2 /path/to/IMRv2/src --json out/heat.json

It prints JSON: max |R_imrax - R_IMRv2| / R_max with the liquid's heat (IMRv2 as it is, and
with its viscous heating of the liquid switched off, `'br', 0`, which imrax does not model),
the same for the cold-wall control, and each code's own warm-minus-cold difference.
`--imrv2-variant` runs IMRv2 from a patched copy in a temporary folder to measure one term
of the remaining difference (`no-wall-T-factor`: its vapour term of dp/dt without the
factor 1/T_w, `docs/liquid_heat.md`).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import imrv2_mass_transfer as mt  # noqa: E402  (its scene, IMRv2 driver and imrax runner)

from imrax.gas import LiquidHeat, VaporDiffusion  # noqa: E402

VARIANTS = {
    # IMRv2's vapour term of dp/dt divides by the wall temperature; the term's derivation
    # (docs/mass_transfer.md, the air's velocity at the wall) has no such factor.
    "no-wall-T-factor": (
        "dkv(end)/(T(end)*R*Rmix(end)*(1-kv(end)))",
        "dkv(end)/(R*Rmix(end)*(1-kv(end)))",
    ),
}


def patched_copy(src, variant, workdir):
    """IMRv2's src/ copied into `workdir` with one replacement in f_imr_fd.m."""
    old, new = VARIANTS[variant]
    dst = os.path.join(workdir, f"imrv2_{variant}")
    shutil.copytree(src, dst)
    path = os.path.join(dst, "f_imr_fd.m")
    with open(path) as f:
        text = f.read()
    if text.count(old) != 1:
        raise SystemExit(f"--imrv2-variant {variant}: f_imr_fd.m does not hold {old!r} once")
    with open(path, "w") as f:
        f.write(text.replace(old, new))
    return dst


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--imrv2", required=True, help="the src/ folder of an IMRv2 checkout")
    ap.add_argument("--points", type=int, default=25, help="gas grid N (IMRv2 Nt = N + 1)")
    ap.add_argument(
        "--liquid-points", type=int, default=24, help="liquid grid M (IMRv2 Mt = M + 1)"
    )
    ap.add_argument("--t-end", type=float, default=150e-6)
    ap.add_argument("--n-save", type=int, default=1501)
    ap.add_argument("--kappa", type=float, default=1.4)
    ap.add_argument("--R-max", type=float, default=385e-6, help="initial radius [m]")
    ap.add_argument("--R-eq", type=float, default=47e-6, help="equilibrium radius [m]")
    ap.add_argument("--imrv2-variant", choices=sorted(VARIANTS), action="append", default=[])
    ap.add_argument("--json", help="write the JSON here as well")
    args = ap.parse_args()
    mt.R_MAX, mt.R_EQ = args.R_max, args.R_eq
    if shutil.which("octave") is None:
        raise SystemExit("GNU Octave is not on PATH (apt-get install octave)")
    src = os.path.abspath(args.imrv2)
    if not os.path.exists(os.path.join(src, "f_imr_fd.m")):
        raise SystemExit(f"--imrv2 {src}: no f_imr_fd.m there (give IMRv2's src/ folder)")
    ts = np.linspace(0.0, args.t_end, args.n_save)
    N, M = args.points, args.liquid_points
    liquid = LiquidHeat(n_points=M)
    air = VaporDiffusion()
    k_a = (float(air.conductivity_slope), float(air.conductivity_offset))
    warm_opts = (
        f", 'medtherm', 1, 'mt', {M + 1:d}, 'lt', {float(liquid.length):.17g}, "
        f"'km', {float(liquid.conductivity):.17g}, 'lheat', {float(liquid.latent_heat):.17g}"
    )
    out = {
        "scene": {
            "R_max_m": args.R_max,
            "R_eq_m": args.R_eq,
            "gel": "neo-Hookean Kelvin-Voigt",
            "G_Pa": mt.G,
            "mu_Pa_s": mt.MU,
            "t_end_s": args.t_end,
            "n_save": args.n_save,
            "N": N,
            "M": M,
        },
        "conventions": {
            "as benchmarks/imrv2_mass_transfer.py": "initial gas, kappa, medium, saturation "
            "pressure, wall-flux pressure rate on the uniform gas grid, Keller-Miksis in "
            "pressure, the vapour's conductivity set to the air's",
            "liquid grid": f"IMRv2 Mt = M + 1 = {M + 1} nodes, Lt = {liquid.length}; imrax "
            f"LiquidHeat(n_points={M}, length={liquid.length}) (the same nodes)",
            "liquid properties": "K_l 0.55 W/(m K), c_l 4181 J/(kg K) (IMRv2's Km, Cp), the "
            "medium's density in D_l = K_l/(rho c_l) in both; latent heat 2264.76 kJ/kg",
            "not matched": "IMRv2 heats the liquid by the gel's stress power (its Br terms: "
            "viscous dissipation and the elastic stress power); imrax does not (run "
            "'imrv2_no_heating' switches them off with 'br', 0). IMRv2's vapour term of "
            "dp/dt carries a factor 1/T_w (see --imrv2-variant no-wall-T-factor)",
        },
    }
    k_v = k_a
    with tempfile.TemporaryDirectory() as work:
        runs = {
            "imrv2_cold": (src, ""),
            "imrv2_warm": (src, warm_opts),
            "imrv2_no_heating": (src, warm_opts + ", 'br', 0"),
        }
        for v in args.imrv2_variant:
            runs[f"imrv2_no_heating_{v}"] = (patched_copy(src, v, work), warm_opts + ", 'br', 0")
        R = {}
        walls = {}
        for name, (folder, extra) in runs.items():
            try:
                t_m, R_m, wall = mt.run_imrv2(folder, ts, N, args.kappa, work, *k_v, extra, name)
            except RuntimeError as err:
                if folder == src:
                    raise
                out.setdefault("failed", {})[name] = str(err).splitlines()[-3:]
                continue
            if len(t_m) != len(ts) or not np.allclose(t_m, ts, rtol=0, atol=1e-12):
                raise RuntimeError(f"IMRv2 ({name}) returned other save times than asked")
            R[name], walls[name] = R_m, wall
            print(json.dumps({name: {"octave_s": wall}}), flush=True)
        for name, liq in (("imrax_cold", None), ("imrax_warm", liquid)):
            gas = VaporDiffusion(
                n_points=N,
                stretching=0.0,
                pressure="wall-flux",
                heat_capacity_ratio=args.kappa,
                vapor_conductivity_slope=k_v[0],
                vapor_conductivity_offset=k_v[1],
                liquid=liq,
            )
            tr, wall = mt.run_imrax(gas, ts, args.t_end)
            R[name], walls[name] = np.asarray(tr.R), wall
            out.setdefault("imrax_result", {})[name] = tr.summary()["result"]
            print(json.dumps({name: {"warm_solve_s": wall}}), flush=True)

    def gap(a, b):
        return float(np.max(np.abs(R[a] - R[b])) / args.R_max)

    out["max_abs_dR_over_Rmax"] = {
        "imrax_warm vs imrv2_no_heating": gap("imrax_warm", "imrv2_no_heating"),
        "imrax_warm vs imrv2_warm": gap("imrax_warm", "imrv2_warm"),
        "imrax_cold vs imrv2_cold (control)": gap("imrax_cold", "imrv2_cold"),
        "imrv2_warm vs imrv2_cold": gap("imrv2_warm", "imrv2_cold"),
        "imrv2_no_heating vs imrv2_warm": gap("imrv2_no_heating", "imrv2_warm"),
        "imrax_warm vs imrax_cold": gap("imrax_warm", "imrax_cold"),
    }
    for v in args.imrv2_variant:
        key = f"imrv2_no_heating_{v}"
        if key in R:
            out["max_abs_dR_over_Rmax"][f"imrax_warm vs {key}"] = gap("imrax_warm", key)
    out["first_rebound_m"] = {k: mt.first_rebound(ts, r)[0] for k, r in R.items()}
    out["R_end_m"] = {k: float(r[-1]) for k, r in R.items()}
    out["wall_s"] = walls
    mt.write_json(out, args.json)


if __name__ == "__main__":
    main()
