"""Study 5: the first-collapse time over the Rayleigh time, `pa_pimr_zhu_2025`: what imrax
predicts against the measured spread.

Data: `pa_pimr_zhu_2025/pIMR_PA_{05,10}_Refined.csv`, one row per experiment: R_max,
the stretch lambda = R_max/R_eq and the first-collapse time t1 (no traces), 52 + 39 PA
experiments. The Rayleigh time is t_R = 0.914681 R_max sqrt(rho/p_inf) with the constants
of the source's own code (`run_pIMR.m`): p_inf = 101325 Pa, rho = 998.2 kg/m^3, surface
tension 0.070 N/m, c = 1484 m/s, vapour pressure 3116.78 Pa (= our
1.17e11 exp(-5200/298.15)).

Model: the laser scene (`imrax.scenes.laser_bubble`) of each experiment (its R_max and
R_eq = R_max/lambda), with the medium above, the constant vapour partial pressure,
Keller-Miksis wall, energy-equation gas (10 points) with vapour mass transfer
(`--vapor diffusion`, the default: air and vapour, saturated vapour at the cold wall) or the
constant vapour partial pressure above (`--vapor constant`, the earlier study's), NH gel; t1 is the first local minimum
of R (`Trajectory.first_collapse`, refined on the solver's steps). All experiments of a
group are solved at once (`jax.vmap`).

1. Baselines: water (G = 0, mu = 1e-3 Pa s), and the Rayleigh-with-vapour ratio
   1/sqrt(1 - p_v/p_inf).
2. Fit, per group, the shared G and mu to the measured t1/t_R (Gauss-Newton on log G and
   log mu, forward-difference Jacobian; standard errors from the residual scatter), and
   compare the residual scatter with the measured spread of t1/t_R.

Run: `python inference/real_pimr_zhu_collapse.py`; writes
`out/real_pimr_zhu_collapse.png/json`.
"""

import argparse
import math
import statistics
import time

import equinox as eqx
import jax

jax.config.update("jax_enable_x64", True)

import _report  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import imrax  # noqa: E402
from imrax.rheometry import load_collapse_table  # noqa: E402
from imrax.scenes import RAYLEIGH_CONSTANT, laser_bubble  # noqa: E402

MEDIUM = imrax.Medium(
    density=998.2,
    sound_speed=1484.0,
    surface_tension=0.070,
    ambient_pressure=101325.0,
    temperature=298.15,
)
PV = 3116.7757
#: the vapour in the bubble: "diffusion" (vapour mass transfer, `imrax.gas.VaporDiffusion`,
#: saturated at the cold wall) or the constant partial pressure PV (`--vapor constant`)
VAPOR: object = "diffusion"


def rayleigh_time(R_max):
    return RAYLEIGH_CONSTANT * R_max * math.sqrt(MEDIUM.density / MEDIUM.ambient_pressure)


@eqx.filter_jit
def _collapse_times(bubbles, t_end):
    def one(b, te):
        tr = imrax.simulate(b, te, n_save=2, max_steps=20_000)
        return tr.first_collapse()[1], tr.ok

    return jax.vmap(one)(bubbles, t_end)


def predicted_ratio(R_max, stretch, G, mu, points):
    """imrax's t1/t_R for each experiment (vectors R_max, stretch) at one (G, mu)."""
    bubbles = [
        laser_bubble(
            float(r),
            float(r / s),
            imrax.NeoHookean(G, mu),
            vapor=VAPOR,
            medium=MEDIUM,
            gas="energy",
            n_points=points,
        )
        for r, s in zip(R_max, stretch)
    ]
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *bubbles)
    tR = np.array([rayleigh_time(float(r)) for r in R_max])
    tc, ok = _collapse_times(stacked, jnp.asarray(1.8 * tR))
    tc, ok = np.asarray(tc), np.asarray(ok)
    out = np.where(ok, tc / tR, np.nan)
    return out


def fit_group(R_max, stretch, tau, points, init=(3e3, 0.05), max_iter=12, h=0.03):
    """Gauss-Newton on z = (log G, log mu) for residuals tau_pred - tau_meas.

    The Jacobian is a forward difference of step `h` in z: each column is one more vmapped
    batch of solves, and the located first-collapse time is smooth in z only on the scale
    of the solver's step selection, which a finite step averages over."""
    z = np.log(np.asarray(init, dtype=float))
    n = tau.size

    def residuals_and_jacobian(z):
        f0 = predicted_ratio(R_max, stretch, *np.exp(z), points)
        J = np.empty((n, 2))
        for j in range(2):
            zz = z.copy()
            zz[j] += h
            J[:, j] = (predicted_ratio(R_max, stretch, *np.exp(zz), points) - f0) / h
        return f0, f0 - tau, J

    hist = []
    for _ in range(max_iter):
        _, r, J = residuals_and_jacobian(z)
        loss = float(r @ r)
        hist.append(loss)
        lam = 1e-3 * np.max(np.diag(J.T @ J))
        dz = np.linalg.solve(J.T @ J + lam * np.eye(2), -J.T @ r)
        dz = np.clip(dz, -1.5, 1.5)
        # backtrack
        for _ in range(6):
            rt = predicted_ratio(R_max, stretch, *np.exp(z + dz), points) - tau
            if np.all(np.isfinite(rt)) and float(rt @ rt) < loss:
                break
            dz /= 3
        z = z + dz
        if np.max(np.abs(dz)) < 1e-3:
            break
    f0, r, J = residuals_and_jacobian(z)
    s2 = float(r @ r) / (n - 2)
    cov = s2 * np.linalg.pinv(J.T @ J)
    return z, cov, r, f0, len(hist), math.sqrt(s2)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument(
        "--vapor",
        choices=["diffusion", "constant"],
        default="diffusion",
        help="vapour mass transfer (default) or the constant vapour pressure of the "
        "source's code (the earlier study's model)",
    )
    args = ap.parse_args(argv)
    global VAPOR
    VAPOR = "diffusion" if args.vapor == "diffusion" else PV
    real = _report.real_dir_or_exit()
    q = statistics.NormalDist().inv_cdf(0.975)
    groups = {}
    for name in ("PA_05", "PA_10"):
        tab = load_collapse_table(real / "pa_pimr_zhu_2025" / f"pIMR_{name}_Refined.csv")
        groups[name] = tab
    out = {}
    print(
        f"Rayleigh with vapour only: t1/t_R = 1/sqrt(1 - p_v/p_inf) = "
        f"{1 / math.sqrt(1 - PV / MEDIUM.ambient_pressure):.4f}"
    )
    for name, tab in groups.items():
        t0 = time.perf_counter()
        R_max, lam, t1 = (tab["Rmax_m"], tab["stretch_Rmax_over_Req"], tab["t1_first_collapse_s"])
        tau = t1 / np.array([rayleigh_time(float(r)) for r in R_max])
        water = predicted_ratio(R_max, lam, 0.0, 1e-3, args.points)
        print(
            f"\n== {name}: {tau.size} experiments, R_max {R_max.min() * 1e6:.0f}-"
            f"{R_max.max() * 1e6:.0f} um, stretch {lam.min():.2f}-{lam.max():.2f}"
        )
        print(
            f"  measured t1/t_R: mean {tau.mean():.4f}, std {tau.std(ddof=1):.4f}, "
            f"range [{tau.min():.4f}, {tau.max():.4f}]"
        )
        print(
            f"  imrax, water (G = 0, mu = 1 mPa s): mean {np.nanmean(water):.4f}, range "
            f"[{np.nanmin(water):.4f}, {np.nanmax(water):.4f}]"
        )
        z, cov, r, pred, iters, s = fit_group(R_max, lam, tau, args.points)
        se = np.sqrt(np.diag(cov))
        G, mu = np.exp(z)
        corr = cov[0, 1] / (se[0] * se[1])
        wall = time.perf_counter() - t0
        print(
            f"  fit of shared G, mu (NH, energy gas, vapour {args.vapor}), {iters} Gauss-Newton "
            f"iterations, {wall:.1f} s:"
        )
        print(f"  {'parameter':<10s} {'value':>10s} {'std.err':>10s}   95 % interval")
        print(
            f"  {'G':<10s} {G / 1e3:>10.4g} {G * se[0] / 1e3:>10.3g}   "
            f"[{np.exp(z[0] - q * se[0]) / 1e3:.4g}, {np.exp(z[0] + q * se[0]) / 1e3:.4g}] kPa"
        )
        print(
            f"  {'mu':<10s} {mu:>10.4g} {mu * se[1]:>10.3g}   "
            f"[{np.exp(z[1] - q * se[1]):.4g}, {np.exp(z[1] + q * se[1]):.4g}] Pa s"
        )
        print(f"  correlation(log G, log mu) = {corr:+.3f}")
        print(
            f"  predicted t1/t_R at the fit: mean {pred.mean():.4f}, std {pred.std(ddof=1):.4f}"
            f" (the part of the spread the model explains through R_max and lambda); "
            f"residual std {s:.4f} vs measured std {tau.std(ddof=1):.4f}"
        )
        out[name] = {
            "tau": tau,
            "pred": pred,
            "water": water,
            "stretch": lam,
            "R_max": R_max,
            "G": G,
            "mu": mu,
            "se_logG": se[0],
            "se_logmu": se[1],
            "corr": corr,
            "resid_std": s,
            "wall_s": wall,
        }
    _plot(out, _report.out_dir() / "real_pimr_zhu_collapse.png")
    _report.save_json(
        "real_pimr_zhu_collapse.json",
        {
            k: {kk: (vv.tolist() if isinstance(vv, np.ndarray) else vv) for kk, vv in v.items()}
            for k, v in out.items()
        },
    )
    return out


def _plot(out, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        2, 2, figsize=(10, 6.5), sharex="col", gridspec_kw={"height_ratios": [3, 1.3]}
    )
    for j, (name, o) in enumerate(out.items()):
        ax, axr = axes[0, j], axes[1, j]
        order = np.argsort(o["stretch"])
        ax.plot(o["stretch"], o["tau"], "o", ms=4, color="k", label="measured")
        ax.plot(
            o["stretch"],
            o["pred"],
            "s",
            ms=3.5,
            mfc="none",
            color="C3",
            label=f"imrax fit (G={o['G'] / 1e3:.2f} kPa, mu={o['mu']:.3f} Pa s)",
        )
        ax.plot(o["stretch"][order], o["water"][order], "-", color="C0", lw=1, label="imrax, water")
        ax.axhline(
            1 / math.sqrt(1 - PV / 101325.0),
            color="0.5",
            ls=":",
            lw=1,
            label="Rayleigh with vapour",
        )
        ax.set_title(f"{name}: t1 / t_R vs stretch", fontsize=9)
        ax.set_ylabel("t1 / t_R")
        ax.legend(fontsize=7)
        axr.axhline(0, color="0.6", lw=0.8)
        axr.plot(o["stretch"], o["pred"] - o["tau"], "o", ms=3)
        axr.set_xlabel("R_max / R_eq")
        axr.set_ylabel("model - data")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
