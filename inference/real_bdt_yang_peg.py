"""Study 4: the PEG-8k/water trials of `bdt_yang`, a viscous liquid: is the fitted G
consistent with zero, and mu consistent across trials?

Records: `bdt_yang/PEG8K_water/trial_NN.csv`, nondimensional R/R_max and
(t - t_peak) sqrt(p_inf/rho)/R_max, converted back with p_inf = 101325 Pa, rho = 998
kg/m^3 and the trial's R_max (`load_bdt_yang_trial`; frames 1 us apart). Window: from the
R_max frame through the third collapse. Model: laser scene, NH gel (a Kelvin-Voigt solid;
G = 0 is the Newtonian liquid), Keller-Miksis, energy-equation gas with 10 points, no
vapour, water-like medium (rho = 998.2). G is fitted on a linear scale (an affine
transform, 1 kPa per unit), so that its interval can reach zero and below; mu, R_eq and
R_max through logs. R_eq starting guess: the median of the record's last 20 % of frames,
capped at R_max/4 (in several trials the bubble grows again late in the record, which says
nothing about R_eq); the grid then scales it by 0.5 .. 2.

Each trial alone, then jointly (shared G and mu, started from the single fits).

Run: `python inference/real_bdt_yang_peg.py [--trials 1,2,...]`; writes
`out/real_bdt_yang_peg_*.png/json`. After a full run, `--free-pressure` adds the joint fit
with the ambient pressure free and `--vapor saturated|frozen` the joint fit with water
vapour in the bubble (sensitivity tests of the G < 0 result, see `docs/real_data.md`) and `--replot` redraws the figure from the saved fits.
"""

import argparse
import time

import equinox as eqx
import jax

jax.config.update("jax_enable_x64", True)

import _report  # noqa: E402
import numpy as np  # noqa: E402

from imrax.rheometry import load_bdt_yang_trial  # noqa: E402
from imrax.rheometry.events import (  # noqa: E402
    free_oscillation_record,
    guess_equilibrium_radius,
)
from imrax.rheometry.laser import fit_laser  # noqa: E402
from imrax.rheometry.transforms import AffineTransform  # noqa: E402

R_EQ_FACTORS = (0.5, 0.7, 1.0, 1.4, 2.0)
GRID = {"shear_modulus": (0.0, 1e3, 3e3), "viscosity": (0.01, 0.03, 0.1, 0.3)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", default="1-20")
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument("--no-joint", action="store_true")
    ap.add_argument(
        "--free-pressure",
        action="store_true",
        help="only the sensitivity fit: joint NH with the ambient pressure shared "
        "and free, started from the single fits saved in out/ by a full run",
    )
    ap.add_argument(
        "--vapor",
        default=None,
        help="only the sensitivity fit: joint NH with water vapour in the bubble, "
        "'saturated' (at 25 C, condensing at once), 'frozen' (not "
        "condensing), a constant vapour pressure in Pa (a hotter bubble "
        "wall) or 'free' (fitted), started like --free-pressure",
    )
    ap.add_argument(
        "--replot",
        action="store_true",
        help="only redraw the single-fit figure from the fits saved in out/",
    )
    args = ap.parse_args(argv)
    if "-" in args.trials:
        a, b = args.trials.split("-")
        trials = list(range(int(a), int(b) + 1))
    else:
        trials = [int(x) for x in args.trials.split(",")]
    real = _report.real_dir_or_exit()
    folder = real / "bdt_yang" / "PEG8K_water"
    recs, guesses = [], []
    for i in trials:
        d = load_bdt_yang_trial(folder, i)
        recs.append(d)
        guesses.append(min(guess_equilibrium_radius(d), float(d.R_max) / 4))
    pad = max(len(free_oscillation_record(d, 3)) for d in recs)
    tr = {"shear_modulus": AffineTransform(0.0, 1e3)}
    if args.free_pressure:
        return _sensitivity(recs, pad, tr, args.points, "free_pressure")
    if args.vapor:
        return _sensitivity(recs, pad, tr, args.points, args.vapor)
    if args.replot:
        _plot_grid(
            [_panel_from_json(d, i, args.points) for d, i in zip(recs, trials)],
            _report.out_dir() / "real_bdt_yang_peg_single.png",
        )
        return None
    singles = []
    t_all = time.perf_counter()
    for d, g in zip(recs, guesses):
        t0 = time.perf_counter()
        res = fit_laser(
            d,
            "nh",
            gas="energy",
            n_points=args.points,
            transforms=tr,
            R_eq_init=g,
            grid=GRID,
            R_eq_factors=R_EQ_FACTORS,
            pad_to=pad,
            n_starts=2,
        )
        singles.append(res)
        _report.print_table(
            f"{d.name} alone (NH, G linear, energy gas)",
            res,
            extra=f"fit wall time {time.perf_counter() - t0:.1f} s; residual "
            f"RMS {res.sigma * float(d.R_max) * 1e6:.2f} um",
        )
        _report.save_json(f"real_bdt_yang_peg_{d.name.split('/')[-1]}.json", res.summary())
    print(f"\nsingle fits: {time.perf_counter() - t_all:.1f} s in all")
    _summary(singles)
    _collapse_check(singles, args.points)
    _plot_grid([_panel(r) for r in singles], _report.out_dir() / "real_bdt_yang_peg_single.png")
    if args.no_joint:
        return singles, None
    ok = [r for r in singles if r.converged]
    init = {
        "shear_modulus": float(np.median([r.sections()["shared"]["shear_modulus"] for r in ok])),
        "viscosity": float(
            np.exp(np.median([np.log(r.sections()["shared"]["viscosity"]) for r in ok]))
        ),
    }
    local = [r.sections()["records"][0] for r in singles]
    t0 = time.perf_counter()
    joint = fit_laser(
        recs,
        "nh",
        gas="energy",
        n_points=args.points,
        transforms=tr,
        init=init,
        local_init=local,
        pad_to=pad,
        max_iterations=80,
    )
    joint = _escape(joint, recs, tr, pad, args.points)
    _report.print_table(
        "PEG-8k jointly (NH, shared G and mu)",
        joint,
        extra=f"joint fit wall time {time.perf_counter() - t0:.1f} s",
    )
    _report.save_json("real_bdt_yang_peg_joint.json", joint.summary())
    return singles, joint


def _escape(joint, recs, tr, pad, points, rounds=2):
    """The joint misfit has a minimum for every trial whose collapses are matched a frame or
    two off: at the joint optimum, move each trial's time offset over -3..+3 us and its
    R_eq by x 0.85, 1, 1.15 (every other parameter held; one batched evaluation of the joint
    residuals per candidate); where a trial's best candidate fits it clearly better (RMS
    below 0.9x its RMS in the joint fit), restart the joint fit with that trial there, and
    keep the restart if its loss is lower."""
    import jax.numpy as jnp

    from imrax.rheometry.engine import record_residuals as _joint_residuals

    offsets = np.linspace(-3e-6, 3e-6, 25)
    factors = (0.85, 1.0, 1.15)
    for _ in range(rounds):
        jm = joint.misfit
        names = jm.full_names()
        z = np.asarray(joint.z)
        cands = []
        for o in offsets:
            for f in factors:
                zc = z.copy()
                for i, (n, k) in enumerate(names):
                    if n == "t_offset":
                        zc[i] = float(jm.transform(n, k).inverse(jnp.asarray(o)))
                    elif n == "R0":
                        zc[i] = z[i] + np.log(f)
                cands.append(zc)
        r = np.asarray(jax.vmap(lambda zz: _joint_residuals(zz, jm))(jnp.asarray(cands)))
        w = np.asarray(jm.stacked.weights) > 0
        rms = np.sqrt(
            np.sum(np.where(np.isfinite(r), r, 1e6) ** 2, axis=2) / np.maximum(w.sum(axis=1), 1)
        )  # (candidates, K)
        now = joint.record_sigma()
        local = joint.records
        moved = []
        for k in range(len(recs)):
            c = int(np.argmin(rms[:, k]))
            if rms[c, k] < 0.9 * now[k]:
                o, f = offsets[c // len(factors)], factors[c % len(factors)]
                local[k] = {**local[k], "R0": local[k]["R0"] * f, "t_offset": float(o)}
                moved.append(f"{recs[k].name.split('/')[-1]} ({now[k]:.4f} -> {rms[c, k]:.4f})")
        if not moved:
            print("  no trial fits clearly better elsewhere at the joint optimum", flush=True)
            break
        t0 = time.perf_counter()
        again = fit_laser(
            recs,
            "nh",
            gas="energy",
            n_points=points,
            transforms=tr,
            init=joint.shared,
            local_init=local,
            pad_to=pad,
            max_iterations=80,
        )
        print(
            f"  restart with {', '.join(moved)} moved: loss {joint.loss:.6g} -> "
            f"{again.loss:.6g} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
        if not again.loss < joint.loss:
            break
        joint = again
    return joint


def _summary(singles):
    G = np.array([r.table()[0]["value"] for r in singles])
    Gl = np.array([r.table()[0]["lower"] for r in singles])
    Gu = np.array([r.table()[0]["upper"] for r in singles])
    mu = np.array([r.table()[1]["value"] for r in singles])
    mus = np.array([r.table()[1]["se"] for r in singles])
    conv = np.array([r.converged for r in singles])
    print("\n  trial            G [kPa] (95 %)                  mu [Pa s] (se)     converged")
    for r, g, lo, hi, m, s, c in zip(singles, G, Gl, Gu, mu, mus, conv):
        zero = "0 inside" if lo <= 0 <= hi else "0 OUTSIDE"
        print(
            f"  {r.misfit.names[0]:<24s} {g / 1e3:7.3f} [{lo / 1e3:7.3f}, {hi / 1e3:7.3f}] "
            f"{zero:<9s} {m:.4f} ({s:.4f})  {c}"
        )
    w = 1 / mus[conv] ** 2
    mbar = float(np.sum(w * mu[conv]) / np.sum(w))
    chi2 = float(np.sum(w * (mu[conv] - mbar) ** 2))
    print(f"  G: {int(np.sum((Gl <= 0) & (Gu >= 0)))}/{G.size} intervals contain 0")
    print(
        f"  mu: weighted mean {mbar:.4f} Pa s, spread (std) {np.std(mu[conv]):.4f}, "
        f"chi2 = {chi2:.1f} for {int(conv.sum()) - 1} dof (consistent if ~ dof)"
    )


def _sensitivity(recs, pad, tr, points, kind):
    """Sensitivity fits of the G < 0 result, each the joint NH fit started from the joint
    fit of a full run (`out/real_bdt_yang_peg_joint.json`), so that it can only improve on it:

    - `"free_pressure"`: the ambient pressure p_inf shared and free (log scale; the
      conversion of the nondimensional records keeps 101325 Pa). Tests whether the slow first
      collapses (t1/t_R ~ 1.1-1.2) are what drives G < 0: if they are uniformly slow, a lower
      p_inf takes over and G moves toward 0.
    - `"saturated"` / `"frozen"`: water vapour at its saturation pressure in the bubble
      (condensing at once, or not at all; `imrax.scenes.laser_bubble`'s `vapor`). A vapour
      pressure opposes the collapse from its start, so it is a candidate for slowing it.
    - a number: a constant vapour pressure [Pa] (condensing at once), as for a bubble
      wall hotter than the liquid far away.
    - `"free"`: that vapour pressure shared and fitted (log scale), started from the
      saturated fit's optimum when `--vapor saturated` has been run."""
    import json

    from imrax.rheometry.engine import fit_joint
    from imrax.rheometry.laser import laser_template
    from imrax.rheometry.problem import make_joint_misfit

    js = json.loads((_report.out_dir() / "real_bdt_yang_peg_joint.json").read_text())
    rows = js["parameters"]
    shared = {r["name"]: r["value"] for r in rows if r["record"] is None}
    names = [d.name for d in recs]
    local = [{r["name"]: r["value"] for r in rows if r["record"] == n} for n in names]
    wins = [free_oscillation_record(d, 3) for d in recs]
    names = ("shear_modulus", "viscosity")
    if kind == "free_pressure":
        tmpl = laser_template("nh", gas="energy", n_points=points)
        names += ("ambient_pressure",)
        init = {**shared, "ambient_pressure": 101325.0}
        title = "PEG-8k jointly, p_inf free (NH, shared G, mu, p_inf)"
        ref = "at p_inf = 101325 Pa"
    elif kind == "free":
        sat = _report.out_dir() / "real_bdt_yang_peg_joint_saturated.json"
        if sat.exists():  # start from the saturated-vapour optimum (run --vapor saturated first)
            rows = json.loads(sat.read_text())["parameters"]
            shared = {r["name"]: r["value"] for r in rows if r["record"] is None}
            local = [
                {r["name"]: r["value"] for r in rows if r["record"] == n}
                for n in [d.name for d in recs]
            ]
        tmpl = laser_template("nh", gas="energy", n_points=points, vapor=True)
        names += ("vapor_pressure",)
        init = {**shared, "vapor_pressure": 3170.0}
        title = "PEG-8k jointly, vapour pressure free (NH, shared G, mu, p_v; condensing)"
        ref = "without vapour"
    else:
        vapor = {"saturated": True, "frozen": "frozen"}.get(kind)
        if vapor is None:
            vapor = float(kind)
            kind = f"pv{vapor:.0f}Pa"
        tmpl = laser_template("nh", gas="energy", n_points=points, vapor=vapor)
        init = shared
        title = f"PEG-8k jointly, water vapour {kind} (NH, shared G, mu)"
        ref = "without vapour"
    jm = make_joint_misfit(wins, tmpl, shared=names, transforms=tr, pad_to=pad)
    t0 = time.perf_counter()
    res = fit_joint(jm, init, local, max_iterations=60)
    _report.print_table(
        title,
        res,
        extra=f"joint fit wall time {time.perf_counter() - t0:.1f} s; "
        f"loss {res.loss:.6g} vs {js['loss']:.6g} {ref}",
    )
    _report.save_json(f"real_bdt_yang_peg_joint_{kind}.json", res.summary())
    return res


def _collapse_check(singles, points):
    """Why G < 0: the first collapse of each trial against the Newtonian (G = 0) model.

    For each trial, the record's first collapse (the frame of the first minimum, +-0.5 us)
    on the simulation clock (record time + fitted t_offset) is compared with the first
    collapse of the laser scene at the single fit's R_max, R_eq and mu but G = 0, and with
    Rayleigh's time with vapour, t_R / sqrt(1 - p_v/p_inf). One batched solve (`jax.vmap`).
    """
    import equinox as eqx
    import jax.numpy as jnp

    import imrax
    from imrax.rheometry import find_collapses
    from imrax.scenes import laser_bubble, rayleigh_collapse_time

    bubbles, t_data, t_R = [], [], []
    for r in singles:
        p = r.sections()
        rec = p["records"][0]
        m = r.misfit.record(0)
        w = np.asarray(m.weights) > 0
        t = np.asarray(m.t)[w]
        R = np.asarray(m.R)[w]
        from imrax.rheometry import from_arrays

        c = find_collapses(from_arrays(t, R))
        t_data.append(float(t[c[0]]) + rec["t_offset"] if c.size else np.nan)
        bubbles.append(
            laser_bubble(
                rec["start_radius"],
                rec["R0"],
                imrax.NeoHookean(0.0, p["shared"]["viscosity"]),
                gas="energy",
                n_points=points,
            )
        )
        t_R.append(float(rayleigh_collapse_time(rec["start_radius"])))
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *bubbles)
    t_R = np.asarray(t_R)

    @eqx.filter_jit
    def first(bs, te):
        return jax.vmap(
            lambda b, e: imrax.simulate(b, e, n_save=2, max_steps=20_000).first_collapse()[1]
        )(bs, te)

    t_model = np.asarray(first(stacked, jnp.asarray(1.8 * t_R)))
    t_data = np.asarray(t_data)
    pv = float(imrax.scenes.saturation_vapor_pressure(298.15))
    print(
        "\n  first collapse: data (frame of the minimum, on the fit's clock) vs the G = 0 "
        "model at the fitted R_max, R_eq, mu"
    )
    print("  trial       t1 data [us]  t1 G=0 [us]  data/t_R  G=0/t_R")
    for r, a, b, tr_ in zip(singles, t_data, t_model, t_R):
        print(
            f"  {r.misfit.names[0].split('/')[-1]:<10s} {a * 1e6:11.2f} {b * 1e6:12.2f} "
            f"{a / tr_:9.3f} {b / tr_:8.3f}"
        )
    d = t_data - t_model
    print(
        f"  data - model(G=0): mean {np.nanmean(d) * 1e6:+.2f} us, std "
        f"{np.nanstd(d) * 1e6:.2f} us (frame interval 1 us); data t1/t_R mean "
        f"{np.nanmean(t_data / t_R):.3f} vs model(G=0) {np.nanmean(t_model / t_R):.3f} and "
        f"Rayleigh with vapour {1 / np.sqrt(1 - pv / 101325.0):.3f}"
    )


def _panel(res):
    """What one panel of the figure shows, from a fit result."""
    m = res.misfit.record(0)
    w = np.asarray(m.weights) > 0
    t, R = np.asarray(m.t)[w], np.asarray(m.R)[w]
    ts, Rs = res.simulated(0)
    p = res.sections()["shared"]
    return {
        "name": res.misfit.names[0].split("/")[-1],
        "t": t,
        "R": R,
        "ts": ts,
        "Rs": Rs,
        "resid": np.asarray(res.residuals[0])[w] * float(m.R_scale),
        "G": p["shear_modulus"],
        "mu": p["viscosity"],
    }


@eqx.filter_jit
def _radius(b, G, tt):
    """R at the times `tt` of scene `b` with shear modulus `G`, traced (so that a fitted
    G < 0 is evaluated as the fit did, not refused by the constructor)."""
    import imrax

    return imrax.simulate(
        imrax.with_parameters(b, shear_modulus=G), tt[-1], ts=tt, max_steps=50_000
    ).R


def _panel_from_json(d, trial, points):
    """The same panel from a saved single fit (`out/real_bdt_yang_peg_trial_NN.json`): the
    fitted scene solved once more on the record's window (for `--replot`)."""
    import json

    import imrax
    from imrax.scenes import laser_bubble

    js = json.loads((_report.out_dir() / f"real_bdt_yang_peg_trial_{trial:02d}.json").read_text())
    p = {r["name"]: r["value"] for r in js["parameters"]}
    w = free_oscillation_record(d, 3)
    t, R = np.asarray(w.t), np.asarray(w.R)
    base = laser_bubble(
        p["start_radius"],
        p["R0"],
        imrax.NeoHookean(0.0, p["viscosity"]),
        gas="energy",
        n_points=points,
    )
    ts = np.linspace(0.0, float(t[-1]), 600)
    Rs = np.asarray(_radius(base, p["shear_modulus"], np.clip(ts + p["t_offset"], 0.0, None)))
    Rf = np.asarray(_radius(base, p["shear_modulus"], np.clip(t + p["t_offset"], 0.0, None)))
    return {
        "name": d.name.split("/")[-1],
        "t": t,
        "R": R,
        "ts": ts,
        "Rs": Rs,
        "resid": Rf - R,
        "G": p["shear_modulus"],
        "mu": p["viscosity"],
    }


def _plot_grid(panels, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    cols = 5
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(
        2 * rows,
        cols,
        figsize=(3.4 * cols, 3.5 * rows),
        gridspec_kw={"height_ratios": [3, 1.2] * rows},
        squeeze=False,
    )
    for i, q in enumerate(panels):
        ax, axr = axes[2 * (i // cols), i % cols], axes[2 * (i // cols) + 1, i % cols]
        ax.plot(q["t"] * 1e6, q["R"] * 1e6, "o", ms=2.5, color="k", label="data")
        ax.plot(q["ts"] * 1e6, q["Rs"] * 1e6, "-", color="C3", lw=1, label="NH fit")
        ax.set_title(f"{q['name']}: G={q['G'] / 1e3:.2f} kPa, mu={q['mu']:.3f} Pa s", fontsize=7)
        axr.axhline(0, color="0.6", lw=0.8)
        axr.plot(q["t"] * 1e6, q["resid"] * 1e6, ".-", ms=2, lw=0.5)
        ax.tick_params(labelsize=6)
        axr.tick_params(labelsize=6)
        axr.set_xlabel("t [us]", fontsize=6, labelpad=1)
        if i % cols == 0:
            ax.set_ylabel("R [um]", fontsize=7)
            axr.set_ylabel("model-data\n[um]", fontsize=6)
        if i == 0:
            ax.legend(fontsize=6)
    for j in range(n, rows * cols):
        axes[2 * (j // cols), j % cols].axis("off")
        axes[2 * (j // cols) + 1, j % cols].axis("off")
    fig.suptitle(
        "bdt_yang PEG-8k/water, each trial alone (NH, energy gas); t from the R_max "
        "frame, window through the 3rd collapse",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    main()
