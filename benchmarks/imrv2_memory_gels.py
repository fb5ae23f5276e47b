"""Outside check of the IMR codes' memory gels and wall equations in imrax against IMRv2.

imrax's `StandardLinearSolid` and `OldroydB` are IMRv2's stress models 3 and 5 (`f_stress.m`,
written in S = Z/R^3). This script runs IMRv2's `f_imr_fd` in Octave on the laser scene
(the stiff-PA record's scale, R_max 385 um, R_eq 47 um) with each gel and compares R(t) with
imrax's, after matching every convention that can be matched (printed under
"conventions"). The gas is the polytropic one (IMRv2 `bubtherm = 0`), so that the check
isolates the gel; the wall equation is Keller-Miksis in pressure (IMRv2 `radial = 2`), and
for the cases `nh-km-enthalpy` / `nh-gilmore` IMRv2's Keller-Miksis in enthalpy and Gilmore
(`radial = 3, 4`, Tait liquid with IMRv2's n = 7.15, B = 304.913 MPa) against imrax's
`KellerMiksisEnthalpy` / `Gilmore` in their `convention="imr"` with the same constants.
IMRv2 is never imported by imrax or its tests; point `--imrv2` at the `src/` folder of your
own checkout.

    python benchmarks/imrv2_memory_gels.py --imrv2 /path/to/IMRv2/src --json out/gels.json

It prints JSON: per case, max |R_imrax - R_IMRv2| / R_max over the record and the first
rebound's height in both; for the SLS both of imrax's conventions: `"consistent"` (its
default) and `"imr"`, IMRv2's Keller-Miksis denominator, which holds the whole
4 mu/(rho c) (`JdotA = 4/Re8` for stress 3 and 4) where only the solvent's 4 LAM mu acts at
once in IMRv2's own stress integral: the one term where the two formulations differ.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import imrax  # noqa: E402

MEDIUM = imrax.Medium()  # rho 998.2, c 1484, S 0.056, P0 101325, T 298.15
TAIT_N, TAIT_B = 7.15, 3049.13e5  # IMRv2's defaults (nstate, GAM), passed to both codes
WALLS = {
    2: "km-imr",
    3: imrax.KellerMiksisEnthalpy(tait_exponent=TAIT_N, tait_pressure=TAIT_B, convention="imr"),
    4: imrax.Gilmore(tait_exponent=TAIT_N, tait_pressure=TAIT_B, convention="imr"),
}

OCTAVE_SCRIPT = r"""
addpath('{src}');
ts = dlmread('{times}');
[t, R] = f_imr_fd('radial', {radial:d}, 'gam', {B:.17g}, 'nstate', {n:.17g}, 'bubtherm', 0, 'medtherm', 0, 'masstrans', 0, 'vapor', 0, ...
    'stress', {stress:d}, 'r0', {R_max:.17g}, 'req', {R_eq:.17g}, 'g', {G:.17g}, ...
    'mu', {mu:.17g}, 'lambda1', {lam1:.17g}, 'lambda2', {lam2:.17g}, 'alphax', 0, ...
    'rho8', {rho:.17g}, 'c8', {c:.17g}, 'surft', {S:.17g}, 'p8', {P0:.17g}, ...
    'kappa', {kappa:.17g}, 'method', {method:d}, 'tvector', ts, 'dimout', 1);
dlmwrite('{out}', [t(:), R(:)], 'precision', '%.17g');
"""


def run_imrv2(src, ts, case, workdir):
    """R(t) of IMRv2's `f_imr_fd` at the save times `ts` [s] (Octave; IMRv2's tolerances)."""
    times = os.path.join(workdir, "ts.txt")
    out = os.path.join(workdir, f"imrv2_{case['name']}.txt")
    np.savetxt(times, ts[None, :], delimiter=",", fmt="%.17g")
    script = OCTAVE_SCRIPT.format(
        src=src,
        times=times,
        out=out,
        stress=case["stress"],
        radial=case["radial"],
        B=TAIT_B,
        n=TAIT_N,
        R_max=case["R_max"],
        R_eq=case["R_eq"],
        G=case["G"],
        mu=case["mu"],
        lam1=case["lambda"],
        lam2=case["solvent_fraction"] * case["lambda"],
        rho=float(MEDIUM.density),
        c=float(MEDIUM.sound_speed),
        S=float(MEDIUM.surface_tension),
        P0=float(MEDIUM.ambient_pressure),
        kappa=case["kappa"],
        method=case["method"],
    )
    path = os.path.join(workdir, f"run_{case['name']}.m")
    with open(path, "w") as f:
        f.write(script)
    tic = time.perf_counter()
    proc = subprocess.run(
        ["octave", "--no-gui", "--quiet", path], capture_output=True, text=True, cwd=workdir
    )
    wall = time.perf_counter() - tic
    if proc.returncode != 0:
        raise RuntimeError(f"Octave failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    data = np.loadtxt(out, delimiter=",")
    return data[:, 0], data[:, 1], wall


def imrax_bubble(case, gel):
    """The laser scene with IMRv2's polytropic initial gas: P0 + 2S/R_eq at R_eq, expanded
    adiabatically (exponent 3 kappa) to R_max (IMRv2 `bubtherm = 0`); imrax's FreeOscillation
    expands isothermally, so the difference goes into its `vapor_pressure` (negative)."""
    R_max, R_eq, k = case["R_max"], case["R_eq"], case["kappa"]
    bubble = imrax.scenes.laser_bubble(
        R_max, R_eq, gel, gas=imrax.Polytropic(k), medium=MEDIUM, wall=WALLS[case["radial"]]
    )
    p_eq = float(MEDIUM.ambient_pressure) + 2 * float(MEDIUM.surface_tension) / R_eq
    shift = p_eq * ((R_eq / R_max) ** (3 * k) - (R_eq / R_max) ** 3)
    return eqx.tree_at(lambda b: b.initial.vapor_pressure, bubble, jnp.asarray(shift))


def run_imrax(bubble, ts, t_end):
    run = jax.jit(
        lambda b: imrax.simulate(
            b,
            t_end,
            ts=jnp.asarray(ts),
            solver="Rodas5P",
            rtol=1e-10,
            atol=1e-12,
            save_steps=False,
            max_steps=400_000,
        )
    )
    tr = run(bubble)
    jax.block_until_ready(tr.R)
    return tr


def first_rebound(t, R):
    """Height [m] and time [s] of the first maximum after the first minimum."""
    i_min = int(np.argmax(np.diff(np.sign(np.diff(R))) > 0)) + 1
    i_max = i_min + int(np.argmax(R[i_min:]))
    return float(R[i_max]), float(t[i_max])


def gel_of(case):
    if case["stress"] == 3:
        return imrax.StandardLinearSolid(
            case["G"], case["mu"], case["lambda"], case["solvent_fraction"]
        )
    if case["stress"] == 5:
        return imrax.OldroydB(case["mu"], case["lambda"], case["solvent_fraction"])
    return imrax.NeoHookean(case["G"], case["mu"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--imrv2", required=True, help="the src/ folder of an IMRv2 checkout")
    ap.add_argument(
        "--cases",
        nargs="+",
        default=["nh", "sls", "sls-solvent", "ucm", "oldroyd-b", "nh-km-enthalpy", "nh-gilmore"],
    )
    ap.add_argument("--t-end", type=float, default=150e-6)
    ap.add_argument("--n-save", type=int, default=1501)
    ap.add_argument("--kappa", type=float, default=1.4)
    ap.add_argument(
        "--method",
        type=int,
        default=45,
        help="IMRv2's integrator: 45 (ode45, default: Octave's ode15s (IDA) stops in the "
        "polytropic laser collapse) or 15 (ode15s); both at RelTol = AbsTol = 1e-8",
    )
    ap.add_argument("--R-max", type=float, default=385e-6, help="initial radius [m]")
    ap.add_argument("--R-eq", type=float, default=47e-6, help="equilibrium radius [m]")
    ap.add_argument("--G", type=float, default=7.5e3, help="shear modulus [Pa]")
    ap.add_argument("--mu", type=float, default=0.1, help="total viscosity [Pa s]")
    ap.add_argument("--lam", type=float, default=1e-6, help="relaxation time [s]")
    ap.add_argument("--json", help="write the JSON here as well")
    args = ap.parse_args()
    if shutil.which("octave") is None:
        raise SystemExit("GNU Octave is not on PATH (apt-get install octave)")
    src = os.path.abspath(args.imrv2)
    if not os.path.exists(os.path.join(src, "f_imr_fd.m")):
        raise SystemExit(f"--imrv2 {src}: no f_imr_fd.m there (give IMRv2's src/ folder)")
    ts = np.linspace(0.0, args.t_end, args.n_save)
    base = dict(
        R_max=args.R_max, R_eq=args.R_eq, G=args.G, mu=args.mu, kappa=args.kappa, method=args.method
    )
    kv = {"lambda": 0.0, "solvent_fraction": 0.0}
    cases = {
        "nh": dict(stress=1, radial=2, **base, **kv),
        "sls": dict(stress=3, radial=2, **base, **{"lambda": args.lam, "solvent_fraction": 0.0}),
        "sls-solvent": dict(
            stress=3, radial=2, **base, **{"lambda": args.lam, "solvent_fraction": 0.3}
        ),
        "ucm": dict(stress=5, radial=2, **base, **{"lambda": args.lam, "solvent_fraction": 0.0}),
        "oldroyd-b": dict(
            stress=5, radial=2, **base, **{"lambda": args.lam, "solvent_fraction": 0.3}
        ),
        "nh-km-enthalpy": dict(stress=1, radial=3, **base, **kv),
        "nh-gilmore": dict(stress=1, radial=4, **base, **kv),
    }
    out = {
        "scene": {**base, "t_end_s": args.t_end, "n_save": args.n_save, "lambda_s": args.lam},
        "conventions": {
            "initial gas": "IMRv2's bubtherm = 0: P0 + 2S/R_eq at R_eq expanded adiabatically "
            "(3 kappa) to R_max; polytropic thereafter in both",
            "gel state at t = 0": "zero (IMRv2 collapse = 0; imrax's initial_state)",
            "parameters": "IMRv2 mu = total viscosity, lambda1 = relaxation time, "
            "lambda2 = solvent_fraction * lambda1 (LAM); UCM/Oldroyd-B ignore G (Ca = Inf)",
            "density, sound speed, surface tension, P0": "imrax.Medium() passed to IMRv2",
            "wall equation": "Keller-Miksis in pressure (IMRv2 radial = 2; imrax km-imr; no "
            "pulse, so the conventions coincide); cases nh-km-enthalpy / nh-gilmore: IMRv2 "
            "radial = 3 / 4 against imrax KellerMiksisEnthalpy / Gilmore, convention 'imr', "
            f"Tait n = {TAIT_N}, B = {TAIT_B} Pa in both (IMRv2's 'nstate', 'gam')",
            "solvers": f"IMRv2 method {args.method} at RelTol/AbsTol 1e-8; imrax Rodas5P 1e-10",
            "not matched": "IMRv2's Keller-Miksis denominator for the SLS (stress 3/4) holds "
            "the whole 4 mu/(rho c) (JdotA = 4/Re8) while its stress rate Sdot holds only the "
            "solvent's 4 LAM mu Rdot^2/R^2: imrax's SLS gives the wall the consistent "
            "4 LAM mu (convention 'consistent'); convention='imr' takes IMRv2's",
        },
        "cases": [],
    }
    with tempfile.TemporaryDirectory() as work:
        for name in args.cases:
            case = {**cases[name], "name": name}
            t_m, R_m, wall_m = run_imrv2(src, ts, case, work)
            if len(t_m) != len(ts) or not np.allclose(t_m, ts, rtol=0, atol=1e-12):
                raise RuntimeError("IMRv2 returned other save times than asked")
            gel = gel_of(case)
            variants = {"imrax": gel}
            if case["radial"] == 4:
                variants["imrax, convention='gilmore'"] = "gilmore"
            if case["stress"] == 3:
                variants["imrax, convention='imr'"] = dataclasses.replace(gel, convention="imr")
            row = {"case": name, "imrv2_wall_s": wall_m, "first_rebound_imrv2_m": None}
            row["first_rebound_imrv2_m"] = first_rebound(ts, R_m)[0]
            for label, g in variants.items():
                tic = time.perf_counter()
                if g == "gilmore":  # Gilmore (1952) itself, IMRv2's Tait constants
                    b = imrax_bubble(case, gel)
                    wall = imrax.Gilmore(tait_exponent=TAIT_N, tait_pressure=TAIT_B)
                    b = eqx.tree_at(lambda b: b.wall, b, wall)
                else:
                    b = imrax_bubble(case, g)
                tr = run_imrax(b, ts, args.t_end)
                R_i = np.asarray(tr.R)
                row[label] = {
                    "max_abs_dR_over_Rmax": float(np.max(np.abs(R_i - R_m)) / case["R_max"]),
                    "t_of_max_dR_s": float(ts[int(np.argmax(np.abs(R_i - R_m)))]),
                    "first_rebound_m": first_rebound(ts, R_i)[0],
                    "result": tr.summary()["result"],
                    "wall_s_with_compile": time.perf_counter() - tic,
                }
            out["cases"].append({**case, **row})
            print(json.dumps(out["cases"][-1]), flush=True)
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
