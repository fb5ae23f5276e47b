# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 · Fitting a radius record: inertial microcavitation rheometry
#
# A high-speed camera films the bubble; the gel's properties are whatever makes the model's
# $R(t)$ match the frames. `imrax.rheometry` sets up the misfit between a record and a model
# (with the unknown time offset between the camera's clock and the pulse as one more
# parameter), minimises it with Levenberg–Marquardt on forward-mode Jacobians through the
# stiff solver, and turns the Jacobian at the optimum into confidence intervals and
# parameter correlations.
#
# The record here is synthetic, so the truth is known: `data/agarose-1.0-qlkv.csv` is the
# 1 % agarose QLKV case of Table I as a 5 Mfps camera would see it (256 frames, 1 % noise,
# an unknown clock offset, frames where the bubble is too small to see left empty). We fit
# it with the strain-stiffening QLKV model and with neo-Hookean, and compare.

# %%
import jax

jax.config.update("jax_enable_x64", True)  # imrax needs float64; it never switches it on itself

import json
import os
import pathlib

import matplotlib.pyplot as plt
import numpy as np

from imrax import rheometry as rh

SMALL = os.environ.get("IMRAX_NOTEBOOK_SMALL", "0") == "1"
# The records were made with the energy-equation gas. Up to the first collapse the radius
# hardly depends on the gas model (notebook 01), so the small run fits with the cheap
# polytropic gas and an explicit solver (about ten times faster); the full run uses the
# energy equation, after a polytropic pre-fit.
FIT_OPTIONS = (
    dict(gas="polytropic", solver="Tsit5") if SMALL else dict(gas="energy", prefit_gas="polytropic")
)
plt.rcParams.update(
    {"figure.dpi": 90, "axes.grid": True, "grid.alpha": 0.3, "legend.frameon": False}
)


def find_data_dir():
    for d in (pathlib.Path.cwd(), *pathlib.Path.cwd().parents):
        if (d / "data" / "truth.json").exists():
            return d / "data"
    raise FileNotFoundError("run this notebook from inside the imrax repository (data/)")


DATA = find_data_dir()
NAME = "agarose-1.0-qlkv"
record = rh.load_csv(DATA / f"{NAME}.csv")
truth = json.loads((DATA / "truth.json").read_text())["records"][NAME]
print(record)
print({k: truth[k] for k in ("shear_modulus", "stiffening", "viscosity", "R0", "t_offset")})

# %%
t, R = np.asarray(record.t), np.asarray(record.R)
fig, ax = plt.subplots(figsize=(7, 3.4), constrained_layout=True)
ax.plot(t * 1e6, R * 1e6, "k.", ms=4)
ax.set(
    xlabel="t on the camera's clock (µs)",
    ylabel="R (µm)",
    ylim=(0, None),
    title=f"the record: {NAME}, {len(record)} frames with a visible bubble "
    f"(of {truth['frames']}, at 5 Mfps)",
)
plt.show()

# %% [markdown]
# ## The fits
#
# `rh.fit(record, model)` is the one-call entry point: it builds the misfit (by default the
# frames up to and including the first collapse), aligns the offset so that the simulated and
# measured maximum radii coincide, and runs Levenberg–Marquardt from a generic start
# ($G$ = 2 kPa, $\alpha$ = 0.02, $\mu$ = 0.1 Pa s, $R_0$ = 0.5 µm). Every fitted positive
# parameter is searched in log space. The first fit of each model compiles the solver and its
# Jacobian; a second record of the same length would reuse them.

# %%
fits = {}
for model in ("qlkv", "nh"):
    fits[model] = rh.fit(record, model, **FIT_OPTIONS)
    f = fits[model]
    print(
        f"{model}: {f.message}; {f.n_steps} iterations, {f.wall_time:.1f} s "
        f"({f.compile_time:.1f} s compiling), converged = {f.converged}, "
        f"residual sd = {f.sigma * 100:.2f} % of R_max"
    )
    assert f.converged

fig = rh.plot_fit(
    fits["qlkv"],
    others={"nh": fits["nh"]},
    title=f"{NAME}: QLKV and neo-Hookean fits (grey band: ±2 sd of the QLKV residuals)",
)
plt.show()

# %% [markdown]
# Both models follow the frames to within the noise (1 % of $R_{max}$): the residuals look
# like white noise, with no systematic trend. The record alone barely tells them apart
# (see the model comparison below).
#
# ## Intervals and correlations
#
# `fit.uncertainty()` is the Gauss–Newton (Laplace) approximation at the optimum:
# $C = \hat\sigma^2 (J^TJ)^{-1}$, with Student-$t$ intervals mapped through each parameter's
# transform (so an interval of a positive parameter stays positive).

# %%
unc = {m: f.uncertainty(0.95) for m, f in fits.items()}
for m, u in unc.items():
    print(f"--- {m.upper()} ---")
    print(u.format())
    print()

# %% [markdown]
# For QLKV, $G$ and $\alpha$ separately are **not** identified: their intervals span
# decades, and their correlation is close to −1. At the large stretches of an inertial
# cavitation bubble the elastic stress is dominated by the stiffening term, which scales as
# $G\alpha$, so any pair with the same product (and a matching $R_0$) fits as well.
# `Uncertainty.best_elastic_combination()` finds the best-determined combination of
# $G$, $\alpha$ and $R_0$; it is known to well under a percent. The viscosity and the nucleus
# size also trade off (they both set the collapse), which `best_viscous_combination()`
# captures.

# %%
true_params = {k: truth[k] for k in ("shear_modulus", "stiffening", "viscosity", "R0", "t_offset")}
fig, axs = plt.subplots(
    1, 3, figsize=(13, 3.9), constrained_layout=True, gridspec_kw={"width_ratios": [1.3, 1, 1]}
)
u = unc["qlkv"]
rows = u.table()
names = [r["name"] for r in rows if r["name"] != "t_offset"]
ypos = np.arange(len(names))[::-1]


def interval_row(ax, r, x, y_, color, fmt):
    """One estimate over its true value `x`: the 95 % interval, the value, and a label."""
    v, lo, hi = r["value"] / x, r["lower"] / x, r["upper"] / x
    ax.plot([lo, hi], [y_, y_], "-", color=color, lw=3, alpha=0.6)
    ax.plot(v, y_, "o", color=color)
    ax.annotate(
        f"{v:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]",
        (v, y_),
        xytext=(0, 6),
        textcoords="offset points",
        ha="center",
        fontsize=7,
    )


for y_, n in zip(ypos, names):
    r = next(r for r in rows if r["name"] == n)
    interval_row(axs[0], r, true_params[n], y_, "tab:blue", ".3g")
for c, y_ in ((u.best_elastic_combination(), -1), (u.best_viscous_combination(), -2)):
    x = np.prod([true_params[k] ** e for k, e in c["exponents"].items()])
    interval_row(axs[0], c, x, y_, "tab:green", ".4f")
axs[0].axvline(1.0, color="k", lw=0.8)
axs[0].set_xscale("log")
axs[0].set_ylim(-2.6, len(names) - 0.4)
axs[0].set_yticks(
    list(ypos) + [-1, -2],
    [r["label"] for r in rows if r["name"] != "t_offset"]
    + [u.best_elastic_combination()["label"], u.best_viscous_combination()["label"]],
    fontsize=8,
)
axs[0].set(
    xlabel="estimate / truth (95 % interval)", title="QLKV fit: intervals relative to the truth"
)

for ax, m in zip(axs[1:], ("qlkv", "nh")):
    um = unc[m]
    lab = [rh_label for rh_label in (r["label"] for r in um.table())]
    im = ax.imshow(um.corr, vmin=-1, vmax=1, cmap="RdBu_r")
    ax.set_xticks(range(len(lab)), lab, rotation=45, fontsize=8)
    ax.set_yticks(range(len(lab)), lab, fontsize=8)
    for i in range(len(lab)):
        for j in range(len(lab)):
            ax.text(
                j,
                i,
                f"{um.corr[i, j]:.2f}",
                ha="center",
                va="center",
                fontsize=7,
                color="w" if abs(um.corr[i, j]) > 0.7 else "k",
            )
    ax.set_title(f"{m.upper()}: parameter correlations")
    ax.grid(False)
fig.colorbar(im, ax=axs[1:], shrink=0.8)
plt.show()

for n in true_params:
    k = u.index(n)
    print(
        f"{n:14s} truth {true_params[n]:11.4g}   fit {u.estimate[k]:11.4g}   "
        f"95 % interval [{u.lower[k]:10.4g}, {u.upper[k]:10.4g}]   contains truth: "
        f"{u.contains(n, true_params[n])}"
    )
assert all(u.contains(n, v) for n, v in true_params.items())
for c in (u.best_elastic_combination(), u.best_viscous_combination()):
    x = np.prod([true_params[k] ** e for k, e in c["exponents"].items()])
    print(
        f"{c['label']:26s} estimate / truth = {c['value'] / x:.4f}, 95 % interval "
        f"[{c['lower'] / x:.4f}, {c['upper'] / x:.4f}], i.e. {np.log(c['value'] / x) / c['rel_se']:+.1f} "
        "standard errors from the truth"
    )

# How far is the truth from the optimum, jointly? The misfit at the true parameters:
m = fits["qlkv"].misfit
r_true = rh.evaluate(m, m.space.to_unconstrained(true_params))["residuals"]
w = np.asarray(m.weights) > 0
excess = (np.sum(r_true[w] ** 2) - 2 * fits["qlkv"].loss) / u.sigma**2
print(
    f"chi^2(truth) - chi^2(optimum) = {excess:.2f} (in units of the residual variance); "
    f"the joint 95 % region of {len(u.names)} parameters is < 11.07"
)

# %% [markdown]
# Every true parameter lies in its interval, and the intervals are honest about what the
# record cannot tell: wide for $G$ and $\alpha$ alone, tight for the viscosity and the clock
# offset. The two combinations (green) are known to about a percent. The elastic one is a
# *linearisation* at the optimum: the valley of equally good $(G, \alpha)$ pairs is curved, and
# the truth sits far along it ($G$ and $\alpha$ are each off by tens of percent), where the
# log-linear combination no longer follows the valley exactly; so it can land several standard
# errors from the truth even though the truth is well inside the joint 95 % region of all
# five parameters (last line). Gauss–Newton intervals are local; for a curved valley like
# this one, profile the misfit along it or sample it.
#
# ## Neo-Hookean or QLKV?
#
# `rh.compare_models` scores fits of different models to the same frames with the Akaike and
# Bayesian information criteria (lower is better; a difference above about 10 is decisive)
# and summarises the residuals (lag-1 autocorrelation near 0 for white noise, near 1 when the
# model misses a systematic feature).

# %%

cmp = rh.compare_models(fits)
print(rh.format_comparison(cmp))
d_aic = cmp["delta_aic"]["nh"] - cmp["delta_aic"]["qlkv"]
print(
    f"AIC(NH) - AIC(QLKV) = {d_aic:+.1f}: "
    + ("decisive" if abs(d_aic) > 10 else "not decisive (|difference| < 10)")
)

fig, axs = plt.subplots(1, 2, figsize=(11, 3.4), constrained_layout=True)
(tq, Rq), (_, Rn) = rh.model_curve(fits["qlkv"]), rh.model_curve(fits["nh"])
sd = truth["noise_sigma_m"] * 1e6
axs[0].plot(tq * 1e6, (Rq - Rn) * 1e6, "k")
axs[0].axhspan(-sd, sd, color="0.9", zorder=0, label="noise ±1 sd")
axs[0].set(
    xlabel="t (µs, camera clock)",
    ylabel="$R_{QLKV} - R_{NH}$ (µm)",
    ylim=(-4 * sd, 4 * sd),
    title="the two fitted models differ by less than the noise",
)
axs[0].legend(fontsize=8)
for m, c in (("qlkv", "tab:blue"), ("nh", "tab:orange")):
    f = fits[m]
    w = np.asarray(f.misfit.weights) > 0
    res_um = np.asarray(f.residuals)[w] * float(f.misfit.R_scale) * 1e6
    axs[1].hist(
        res_um,
        bins=15,
        histtype="step",
        color=c,
        lw=1.5,
        label=f"{m.upper()}: rms {np.sqrt(np.mean(res_um**2)):.2f} µm",
    )
axs[1].set(xlabel="residual (µm)", ylabel="frames", title="residual distributions")
axs[1].legend(fontsize=8)
plt.show()

print(
    "fitted shear moduli: QLKV G = {:.3g} Pa (alpha = {:.3g}), NH G = {:.3g} Pa".format(
        fits["qlkv"].params["shear_modulus"],
        fits["qlkv"].params["stiffening"],
        fits["nh"].params["shear_modulus"],
    )
)

# %% [markdown]
# With 1 % noise and only the frames up to the first collapse, both models explain this
# record: the fitted curves differ by about the noise or less, except in the last frames
# before collapse. The information criteria weigh the slightly smaller residuals of QLKV
# against its extra parameter; a difference below about 10 does not settle the question.
# This is the situation of the paper's Table I: both models fit the same experiment, with
# very different moduli (the neo-Hookean $G$ has to stand for the stiffened modulus at large
# stretch). Telling them apart needs more information than one histotripsy growth and
# collapse: several records at different pulse amplitudes, the rebounds of a
# laser-nucleated bubble, or an independent small-strain modulus. The stresses the two
# fitted models imply in the gel do differ (notebook 02).
