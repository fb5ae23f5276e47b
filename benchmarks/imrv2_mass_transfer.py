"""Outside check of `imrax.gas.VaporDiffusion` against IMRv2, run in GNU Octave.

IMRv2 (github.com/InertialMicrocavitationRheometry/IMRv2, MATLAB) solves the same bubble
contents (`docs/mass_transfer.md`): air and vapour, heat conduction and vapour diffusion in
the bubble, saturated vapour at a cold wall. This script runs its `f_imr_fd` in Octave on a
laser scene with vapour on and compares R(t) with imrax's, after matching every convention
that can be matched (each printed in the JSON under "conventions"). IMRv2 is never imported
by imrax or its tests; point `--imrv2` at the `src/` folder of your own checkout.

    python benchmarks/imrv2_mass_transfer.py --imrv2 /path/to/IMRv2/src --json out/imrv2.json

It prints JSON: for each grid N, max |R_imrax - R_IMRv2| / R_max over the record, the
first rebound's height in both, and the wall time of each code. imrax runs the wall-flux
pressure rate on the uniform grid (IMRv2's discretisation); its converged default
(air-mass pressure, stretched grid) is reported beside it for reference.
"""

from __future__ import annotations

import argparse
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
from imrax.gas import VaporDiffusion, saturation_vapor_pressure  # noqa: E402

# The scene: the stiff-PA laser record's scale (Estrada et al. 2018), NH gel.
R_MAX, R_EQ, G, MU = 385e-6, 47e-6, 7.5e3, 0.1
MEDIUM = imrax.Medium()  # rho 998.2, c 1484, S 0.056, P0 101325, T 298.15

OCTAVE_SCRIPT = r"""
addpath('{src}');
ts = dlmread('{times}');
[t, R] = f_imr_fd('radial', 2, 'bubtherm', 1, 'medtherm', 0, 'masstrans', 1, 'vapor', 1, ...
    'stress', 1, 'r0', {R_max:.17g}, 'req', {R_eq:.17g}, 'g', {G:.17g}, 'mu', {mu:.17g}, ...
    'rho8', {rho:.17g}, 'c8', {c:.17g}, 'surft', {S:.17g}, 'p8', {P0:.17g}, ...
    'kappa', {kappa:.17g}, 'atv', {atv:.17g}, 'btv', {btv:.17g}, ...
    'nt', {nt:d}, 'method', 15, 'tvector', ts, 'dimout', 1{extra});
dlmwrite('{out}', [t(:), R(:)], 'precision', '%.17g');
"""


def run_imrv2(src, ts, n_points, kappa, workdir, atv, btv, extra="", tag=""):
    """R(t) of IMRv2's `f_imr_fd` at the save times `ts` [s] (Octave, ode15s, its tolerances);
    `extra` adds options to the call (e.g. `", 'medtherm', 1"`), `tag` names its files."""
    times = os.path.join(workdir, "ts.txt")
    out = os.path.join(workdir, f"imrv2_N{n_points}{tag}.txt")
    np.savetxt(times, ts[None, :], delimiter=",", fmt="%.17g")
    script = OCTAVE_SCRIPT.format(
        src=src,
        times=times,
        out=out,
        R_max=R_MAX,
        R_eq=R_EQ,
        G=G,
        mu=MU,
        rho=float(MEDIUM.density),
        c=float(MEDIUM.sound_speed),
        S=float(MEDIUM.surface_tension),
        P0=float(MEDIUM.ambient_pressure),
        kappa=kappa,
        atv=atv,
        btv=btv,
        nt=n_points + 1,  # IMRv2's Nt counts the wall node
        extra=extra,
    )
    path = os.path.join(workdir, f"run_N{n_points}{tag}.m")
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


def imrax_bubble(gas):
    """The laser scene with IMRv2's initial gas: at R_eq the bubble holds P0 + 2S/R_eq in total
    (gas and vapour), its gas part (P0 + 2S/R_eq - p_v) expands isothermally to R_max, plus
    p_v: in imrax's FreeOscillation terms, vapor_pressure = p_v (1 - (R_eq/R_max)^3)."""
    bubble = imrax.scenes.laser_bubble(
        R_MAX, R_EQ, imrax.NeoHookean(G, MU), vapor="diffusion", gas=gas, medium=MEDIUM
    )
    pv = saturation_vapor_pressure(MEDIUM.temperature)
    v = pv * (1 - (R_EQ / R_MAX) ** 3)
    return eqx.tree_at(lambda b: b.initial.vapor_pressure, bubble, jnp.asarray(v))


def run_imrax(gas, ts, t_end):
    bubble = imrax_bubble(gas)
    run = jax.jit(
        lambda b: imrax.simulate(
            b,
            t_end,
            ts=jnp.asarray(ts),
            solver="Rodas5P",
            rtol=1e-9,
            atol=1e-12,
            save_steps=False,
            max_steps=400_000,
        )
    )
    tr = run(bubble)
    jax.block_until_ready(tr.R)
    tic = time.perf_counter()
    tr = run(bubble)
    jax.block_until_ready(tr.R)
    return tr, time.perf_counter() - tic


def first_rebound(t, R):
    """Height [m] and time [s] of the first maximum after the first minimum."""
    i_min = int(np.argmax(np.diff(np.sign(np.diff(R))) > 0)) + 1
    i_max = i_min + int(np.argmax(R[i_min:]))
    return float(R[i_max]), float(t[i_max])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--imrv2", required=True, help="the src/ folder of an IMRv2 checkout")
    ap.add_argument("--points", type=int, nargs="+", default=[25, 50])
    ap.add_argument("--t-end", type=float, default=150e-6)
    ap.add_argument("--n-save", type=int, default=1501)
    ap.add_argument("--kappa", type=float, default=1.4)
    ap.add_argument("--R-max", type=float, default=385e-6, help="initial radius [m]")
    ap.add_argument("--R-eq", type=float, default=47e-6, help="equilibrium radius [m]")
    ap.add_argument(
        "--vapor-conductivity",
        choices=["air", "vapor"],
        default="air",
        help="air (default): the vapour's conductivity set to the air's in both codes, so "
        "that the two codes' ways of carrying the mixture's conduction coincide and the "
        "check isolates the mass transfer; vapor: each species its own (IMRv2's defaults)",
    )
    ap.add_argument("--json", help="write the JSON here as well")
    args = ap.parse_args()
    globals().update(R_MAX=args.R_max, R_EQ=args.R_eq)
    if shutil.which("octave") is None:
        raise SystemExit("GNU Octave is not on PATH (apt-get install octave)")
    src = os.path.abspath(args.imrv2)
    if not os.path.exists(os.path.join(src, "f_imr_fd.m")):
        raise SystemExit(f"--imrv2 {src}: no f_imr_fd.m there (give IMRv2's src/ folder)")
    ts = np.linspace(0.0, args.t_end, args.n_save)
    air = VaporDiffusion()
    k_v = (
        (float(air.conductivity_slope), float(air.conductivity_offset))
        if args.vapor_conductivity == "air"
        else (float(air.vapor_conductivity_slope), float(air.vapor_conductivity_offset))
    )
    out = {
        "scene": {
            "R_max_m": R_MAX,
            "R_eq_m": R_EQ,
            "gel": "neo-Hookean Kelvin-Voigt",
            "G_Pa": G,
            "mu_Pa_s": MU,
            "t_end_s": args.t_end,
            "n_save": args.n_save,
        },
        "conventions": {
            "initial gas": "IMRv2's: P0 + 2S/R_eq - p_v at R_eq, expanded isothermally, plus p_v",
            "kappa": args.kappa,
            "density, sound speed, surface tension, P0, T": "imrax.Medium() passed to IMRv2",
            "saturation pressure": "1.17e11 exp(-5200/T) Pa in both",
            "grid": "IMRv2 Nt = N + 1 uniform nodes; imrax VaporDiffusion(stretching=0)",
            "pressure rate": "wall flux in both (imrax pressure='wall-flux')",
            "wall equation": "Keller-Miksis in pressure (IMRv2 radial=2, imrax 'km'; no pulse)",
            "vapour conductivity": f"{args.vapor_conductivity} (K_v = {k_v[0]:.4g} T + "
            f"{k_v[1]:.4g} W/(m K) in both)",
            "not matched": "conduction of the mixture: imrax carries the air's Kirchhoff "
            "variable and K_m/K_a in the flux (exact), IMRv2 a Kirchhoff variable of the "
            "local mixture (it drops the composition's part of its rate and gradient; the "
            "two coincide when K_v = K_a); IMRv2 normalises K by the mean of K_a and K_v at "
            "T_inf; IMRv2 integrates with ode15s at RelTol 1e-8, imrax Rodas5P at 1e-9",
        },
        "grids": [],
    }
    with tempfile.TemporaryDirectory() as work:
        for n in args.points:
            t_m, R_m, wall_m = run_imrv2(src, ts, n, args.kappa, work, *k_v)
            if len(t_m) != len(ts) or not np.allclose(t_m, ts, rtol=0, atol=1e-12):
                raise RuntimeError("IMRv2 returned other save times than asked")
            gas = VaporDiffusion(
                n_points=n,
                stretching=0.0,
                pressure="wall-flux",
                heat_capacity_ratio=args.kappa,
                vapor_conductivity_slope=k_v[0],
                vapor_conductivity_offset=k_v[1],
            )
            tr, wall_i = run_imrax(gas, ts, args.t_end)
            R_i = np.asarray(tr.R)
            out["grids"].append(
                {
                    "N": n,
                    "max_abs_dR_over_Rmax": float(np.max(np.abs(R_i - R_m)) / R_MAX),
                    "t_of_max_dR_s": float(ts[int(np.argmax(np.abs(R_i - R_m)))]),
                    "first_rebound_m": {
                        "imrax": first_rebound(ts, R_i)[0],
                        "imrv2": first_rebound(ts, R_m)[0],
                    },
                    "R_end_m": {"imrax": float(R_i[-1]), "imrv2": float(R_m[-1])},
                    "imrax_result": tr.summary()["result"],
                    "wall_s": {"imrax_warm": wall_i, "imrv2_octave": wall_m},
                }
            )
            print(json.dumps(out["grids"][-1]), flush=True)
    tr, wall = run_imrax(VaporDiffusion(heat_capacity_ratio=args.kappa), ts, args.t_end)
    R_d = np.asarray(tr.R)
    out["imrax_default"] = {
        "gas": "VaporDiffusion() (air-mass pressure, stretching 3, N 25)",
        "first_rebound_m": first_rebound(ts, R_d)[0],
        "R_end_m": float(R_d[-1]),
        "wall_s": wall,
    }
    write_json(out, args.json)


def write_json(out, path):
    """Print `out` as JSON, and write it to `path` as well (unless `None`)."""
    text = json.dumps(out, indent=2)
    print(text)
    if path:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
