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
# # 02 · Stress, strain and strain rate in the gel
#
# The bubble's $R(t)$ moves every material point of the gel. `imrax.fields` turns a
# `Trajectory` into the fields of the paper (Mancia et al. 2021): the radial deviatoric
# stress (elastic + viscous, **positive in tension**), the Hencky strain and the strain rate,
# on a fixed $(r, t)$ grid (Eulerian) or along the paths of particles that start at a
# distance $r_0$ from the bubble centre (Lagrangian). It is pure post-processing: nothing is
# re-solved.
#
# This notebook: stress maps with particle paths, the elastic and viscous parts, neo-Hookean
# against strain-stiffening QLKV, the elastic-to-viscous transition distance, and a small
# parameter loop to explore how the stiffening changes the stresses.

# %%
import jax

jax.config.update("jax_enable_x64", True)  # imrax needs float64; it never switches it on itself

import os

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import SymLogNorm

import imrax
import imrax.paper
from imrax import fields

SMALL = os.environ.get("IMRAX_NOTEBOOK_SMALL", "0") == "1"
N_SAVE = 2048 if SMALL else 4096  # saved samples per run (dense at onset and collapse)
N_R = 150 if SMALL else 300  # radial grid of the stress maps
T_END = 40e-6
plt.rcParams.update(
    {"figure.dpi": 90, "axes.grid": True, "grid.alpha": 0.3, "legend.frameon": False}
)
PATHS = np.asarray(fields.PAPER_DISTANCES)  # 8, 10, 20, 50, 100 um
PATH_COLORS = ("k", "tab:purple", "tab:green", "tab:orange", "0.5")

# %% [markdown]
# ## Solving for the fields
#
# Stress maxima are taken over the *saved* samples, and the viscous stress peaks within
# nanoseconds of growth onset and of collapse. So each case is solved twice: once on an even
# grid to find the first collapse, then on `imrax.paper.paper_times`, which puts a quarter
# of the samples in the first 3 µs and a quarter around the collapse. Both grids have the same
# length, so the second solve reuses the compiled solver; so do all the cases below, because
# neo-Hookean is QLKV with $\alpha = 0$ and every parameter is a leaf of the `Bubble`.

# %%
base = imrax.preset("agarose-1.0-qlkv")


def table_i(gel, model):
    """The Table I case (gel, model) as a QLKV bubble (alpha = 0 for neo-Hookean)."""
    G, alpha, mu, R0 = imrax.presets.TABLE_I[(gel, model)]
    return imrax.with_parameters(base, shear_modulus=G, stiffening=alpha, viscosity=mu, R0=R0)


def solve(bubble):
    first = imrax.simulate(bubble, T_END, ts=np.linspace(0.0, T_END, N_SAVE), throw=True)
    _, t_c = first.first_collapse()
    ts = imrax.paper.paper_times(T_END, float(t_c), n=N_SAVE)
    return imrax.simulate(bubble, T_END, ts=ts, throw=True)


GELS = ("agarose-0.3", "agarose-1.0")
runs = {(g, m): solve(table_i(g, m)) for g in GELS for m in ("qlkv", "nh")}
for (g, m), tr in runs.items():
    ph = fields.phase_durations(tr)
    print(
        f"{g} {m:4s}: R_max {float(ph.R_max) * 1e6:6.1f} um at {float(ph.t_max) * 1e6:5.2f} us, "
        f"collapse at {float(ph.t_collapse) * 1e6:5.2f} us"
    )


def window(tr):
    """Plot window: from t = 0 to a little after the first collapse [s]."""
    return 0.0, 1.15 * float(fields.phase_durations(tr).t_collapse)


def gel_label(g):
    return f"{g.split('-')[1]} % agarose"


def mark_phases(ax, tr):
    ph = fields.phase_durations(tr)
    ax.axvline(float(ph.t_max) * 1e6, color="0.4", ls=":", lw=0.8)
    ax.axvline(float(ph.t_collapse) * 1e6, color="0.4", ls="--", lw=0.8)


# %% [markdown]
# ## 1. The stress map and the particle paths
#
# `fields.eulerian(tr, r)` samples the fields on a fixed radial grid; points inside the bubble
# are NaN (grey). `fields.path(tr, r0)` gives the Lagrangian paths
# $r(t) = (r_0^3 + R^3 - R_0^3)^{1/3}$. The colour scale is symmetric-logarithmic: blue is
# compression, red tension, from 1 kPa to 10 MPa.


# %%
def stress_map(ax, tr, title):
    t0, t1 = window(tr)
    t = np.asarray(tr.t)
    keep = t <= t1
    r = np.linspace(0.0, 200e-6, N_R)
    tau = np.ma.masked_invalid(np.asarray(fields.eulerian(tr, r).radial_stress)[keep] / 1e6)
    ax.set_facecolor("0.8")
    m = ax.pcolormesh(
        t[keep] * 1e6,
        r * 1e6,
        tau.T,
        shading="nearest",
        cmap="RdBu_r",
        norm=SymLogNorm(linthresh=1e-3, vmin=-10, vmax=10),
        rasterized=True,
    )
    ax.plot(t[keep] * 1e6, np.asarray(tr.R)[keep] * 1e6, "k", lw=1)
    paths = np.asarray(fields.path(tr, PATHS))[keep]
    for k in range(len(PATHS)):
        ax.plot(t[keep] * 1e6, paths[:, k] * 1e6, "k--", lw=0.6)
    ax.set(xlim=(t0 * 1e6, t1 * 1e6), ylim=(0, 200), xlabel="t (µs)", ylabel="r (µm)", title=title)
    ax.grid(False)
    return m


fig, axs = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
for ax, g in zip(axs, GELS):
    m = stress_map(
        ax, runs[(g, "qlkv")], f"total stress $\\tau_{{rr}}(r, t)$, {gel_label(g)}, QLKV"
    )
fig.colorbar(m, ax=axs, label=r"$\tau_{rr}$ (MPa): < 0 compression, > 0 tension")
plt.show()

# %% [markdown]
# Dashed lines: particles starting at 8, 10, 20, 50 and 100 µm (the three nearest hug the
# wall while the bubble is large). They are pushed outwards as the bubble grows and come back
# as it collapses. Near the wall the gel is in strong
# compression (radial) throughout the growth; the stress changes sign at collapse.
#
# ## 2. Along the paths: elastic and viscous parts, strain and strain rate
#
# `fields.lagrangian(tr, r0)` gives every field along each path. The elastic stress depends
# on the stretch only, so it peaks at $R_{max}$ (dotted line); the viscous stress
# $-4\mu R^2\dot R/r^3$ follows the wall speed: compressive during growth, tensile during
# collapse (dashed line: first collapse).


# %%
def symlog(ax, linthresh):
    """Symmetric-log y axis (linear within +-linthresh), one labelled tick every decade or two."""
    ax.set_yscale("symlog", linthresh=linthresh, linscale=0.5)
    ax.axhline(0, color="0.6", lw=0.6)
    top = max(abs(v) for v in ax.get_ylim())
    k0, k1 = int(np.round(np.log10(linthresh))), int(np.ceil(np.log10(top)))
    dec = [10.0**k for k in range(k1, k0 - 1, -(1 if k1 - k0 <= 4 else 2))]
    ax.set_yticks(sorted([-d for d in dec] + [0.0] + dec))
    ax.yaxis.set_minor_locator(plt.NullLocator())


quantities = (
    ("radial_stress", 1e-6, r"total $\tau_{rr}$ (MPa)", 1e-3),
    ("elastic_stress", 1e-6, r"elastic $\tau^E_{rr}$ (MPa)", 1e-3),
    ("viscous_stress", 1e-6, r"viscous $\tau^V_{rr}$ (MPa)", 1e-3),
    ("radial_strain", 1.0, r"Hencky strain $E_{rr}$", None),
    ("radial_strain_rate", 1.0, r"strain rate $\dot E_{rr}$ (1/s)", 1e3),
)
tr = runs[("agarose-1.0", "qlkv")]
along = fields.lagrangian(tr, PATHS)
t = np.asarray(tr.t) * 1e6
t0, t1 = window(tr)
fig, axs = plt.subplots(2, 3, figsize=(13, 6.5), constrained_layout=True)
for ax, (q, scale, ylabel, lin) in zip(axs.flat, quantities):
    y = np.asarray(getattr(along, q)) * scale
    for k, d in enumerate(PATHS):
        ax.plot(t, y[:, k], color=PATH_COLORS[k], label=f"$r_0$ = {d * 1e6:.0f} µm")
    if lin is not None:
        symlog(ax, lin)
    mark_phases(ax, tr)
    ax.set(xlim=(t0 * 1e6, t1 * 1e6), xlabel="t (µs)", ylabel=ylabel)
axs[0, 0].legend(fontsize=7)
axs[0, 0].set_title("1 % agarose, QLKV, along the paths")
# Last panel: at 10 um, the total split into its two parts.
k = 1
for q, c, lab in (
    ("radial_stress", "k", "total"),
    ("elastic_stress", "tab:blue", "elastic"),
    ("viscous_stress", "tab:red", "viscous"),
):
    axs[1, 2].plot(t, np.asarray(getattr(along, q))[:, k] / 1e6, color=c, label=lab)
symlog(axs[1, 2], 1e-3)
mark_phases(axs[1, 2], tr)
axs[1, 2].set(
    xlim=(t0 * 1e6, t1 * 1e6),
    xlabel="t (µs)",
    ylabel="MPa",
    title=f"$r_0$ = {PATHS[k] * 1e6:.0f} µm: total = elastic + viscous",
)
axs[1, 2].legend(fontsize=8)
plt.show()

assert np.allclose(
    np.asarray(along.radial_stress),
    np.asarray(along.elastic_stress) + np.asarray(along.viscous_stress),
)

# %% [markdown]
# ## 3. Neo-Hookean against strain-stiffening QLKV
#
# Both constitutive models were fitted (Table I) to the same experiments, so they give similar
# $R(t)$; the stresses they imply in the gel are not the same. First the stress history at
# the particle starting at 10 µm (solid: QLKV, dashed: NH), then the largest compression over
# the run against the starting distance, with the transition distances as circles.

# %%
fig, axs = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
for ax, g in zip(axs, GELS):
    for m, ls in (("qlkv", "-"), ("nh", "--")):
        trm = runs[(g, m)]
        f10 = fields.lagrangian(trm, np.asarray([10e-6]))
        ax.plot(
            np.asarray(trm.t) * 1e6,
            np.asarray(f10.radial_stress)[:, 0] / 1e6,
            "k",
            ls=ls,
            label=f"{m.upper()} total",
        )
        ax.plot(
            np.asarray(trm.t) * 1e6,
            np.asarray(f10.elastic_stress)[:, 0] / 1e6,
            "tab:blue",
            ls=ls,
            lw=0.9,
            label=f"{m.upper()} elastic",
        )
    symlog(ax, 1e-3)
    ax.set(
        xlim=(0, window(runs[(g, "qlkv")])[1] * 1e6),
        xlabel="t (µs)",
        ylabel="MPa",
        title=f"{gel_label(g)}: stress at the particle starting at 10 µm",
    )
    ax.legend(fontsize=7, ncol=2)
plt.show()

r0 = np.geomspace(3e-6, 500e-6, 60 if SMALL else 160)
colors = {"agarose-0.3": "tab:blue", "agarose-1.0": "tab:red"}
print("maximum compressive stress at r0 = 10 um (MPa): total, and of elastic / viscous origin")
print(
    f"{'case':22s} {'transition (um)':>16s} {'total':>8s} {'elastic':>8s} {'viscous':>8s} "
    f"{'asymmetry':>10s}"
)
fig, axs = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
for (g, m), trm in runs.items():
    ls = "-" if m == "qlkv" else "--"
    s = np.asarray(fields.max_compressive_stress(trm, r0))
    axs[0].loglog(r0 * 1e6, s / 1e6, color=colors[g], ls=ls, label=f"{gel_label(g)}, {m.upper()}")
    d = float(fields.transition_distance(trm))
    s_d = float(fields.max_compressive_stress(trm, np.asarray([d]))[0])
    axs[0].plot(d * 1e6, s_d / 1e6, "o", mfc="w", mec=colors[g])
    s10 = float(fields.max_compressive_stress(trm, np.asarray([10e-6]))[0])
    e10, v10 = (
        float(x[0]) for x in fields.max_compressive_stress_by_origin(trm, np.asarray([10e-6]))
    )
    print(
        f"{gel_label(g) + ', ' + m.upper():22s} {d * 1e6:16.2f} {s10 / 1e6:8.3f} {e10 / 1e6:8.3f} "
        f"{v10 / 1e6:8.3f} {float(fields.stress_asymmetry(trm, 10e-6)):10.3f}"
    )
axs[0].set(
    xlabel="$r_0$ (µm)",
    ylabel="max compressive stress (MPa)",
    title="maximum compressive stress over the run\n(circles: transition distance)",
)
axs[0].legend(fontsize=8)

# The split behind the transition distance, for the 1 % QLKV case.
trm = runs[("agarose-1.0", "qlkv")]
e, v = fields.max_compressive_stress_by_origin(trm, r0)
d = float(fields.transition_distance(trm))
axs[1].loglog(
    r0 * 1e6,
    np.asarray(fields.max_compressive_stress(trm, r0)) / 1e6,
    "k",
    lw=3,
    alpha=0.3,
    label="total",
)
axs[1].loglog(r0 * 1e6, np.asarray(e) / 1e6, "tab:blue", label="elastic origin (at $R_{max}$)")
axs[1].loglog(r0 * 1e6, np.asarray(v) / 1e6, "tab:red", label="viscous origin (growth onset)")
axs[1].axvline(d * 1e6, color="0.3", ls=":", label=f"transition: {d * 1e6:.1f} µm")
axs[1].set(xlabel="$r_0$ (µm)", ylabel="MPa", title="1 % agarose QLKV: elastic vs viscous origin")
axs[1].legend(fontsize=8)
plt.show()

# %% [markdown]
# Near the bubble the largest compression is elastic (at maximum radius); far away the
# stretch is small and the largest compression is viscous (at growth onset, when the wall is
# fastest). `fields.transition_distance` finds where the two cross: the elbow of the total
# curve.
#
# In the 1 % gel, strain stiffening matters: QLKV's elastic compression at 10 µm is about
# twice NH's (about 6 against 3 MPa) and the elastic zone reaches farther (transition at about 12 against 8.5 µm). In the 0.3 % gel the QLKV fit has a
# much smaller $G$ (0.44 against 9.1 kPa), so at 10 µm its elastic compression is the
# smaller one and the largest compression is viscous for both models. In both gels the QLKV
# stress history departs more from growth/collapse symmetry (the `asymmetry` column, 0 for a
# history that mirrors itself about $R_{max}$).
#
# ## 4. Exploring: how much does the stiffening matter?
#
# Every parameter is a leaf of the `Bubble`, so a loop over parameter values reuses the
# compiled solver (a second or two per case). Here: the 1 % gel with its Table I QLKV $G$
# and $\mu$, and the stiffening $\alpha$ from 0 (neo-Hookean) upwards. Call `explore(...)`
# with your own values (or wrap it in `ipywidgets.interact` for sliders).


# %%
def explore(bubble, values, name, scale=1.0, unit=""):
    rows = []
    for val in values:
        trx = solve(imrax.with_parameters(bubble, **{name: val}))
        ph = fields.phase_durations(trx)
        rows.append(
            (
                val,
                float(ph.R_max),
                float(ph.ratio),
                float(fields.transition_distance(trx)),
                float(fields.max_compressive_stress(trx, np.asarray([10e-6]))[0]),
                float(fields.max_tensile_stress(trx, np.asarray([10e-6]))[0]),
            )
        )
    rows = np.asarray(rows)
    fig, axs = plt.subplots(1, 4, figsize=(13, 3.2), constrained_layout=True)
    x = rows[:, 0] * scale
    for ax, j, ylabel in zip(
        axs,
        (1, 2, 3, 4),
        (
            "$R_{max}$ (µm)",
            "collapse / growth",
            "transition distance (µm)",
            "stress at 10 µm (MPa)",
        ),
    ):
        f = {1: 1e6, 2: 1.0, 3: 1e6, 4: 1e-6}[j]
        ax.plot(x, rows[:, j] * f, "o-", label="compressive" if j == 4 else None)
        if j == 4:
            ax.plot(x, rows[:, 5] * f, "s--", label="tensile")
            ax.legend(fontsize=8)
        ax.set(xlabel=f"{name} {unit}", ylabel=ylabel)
    fig.suptitle(f"1 % agarose, QLKV: sweeping {name}")
    plt.show()
    return rows


alphas = [0.0, 0.028, 0.08] if SMALL else [0.0, 0.01, 0.028, 0.05, 0.08, 0.12]
rows = explore(table_i("agarose-1.0", "qlkv"), alphas, "stiffening")
for a, Rm, ratio, d, sc, st in rows:
    print(
        f"alpha = {a:5.3f}: R_max {Rm * 1e6:6.1f} um, collapse/growth {ratio:5.3f}, "
        f"transition {d * 1e6:6.2f} um, at 10 um: compressive {sc / 1e6:6.3f} MPa, "
        f"tensile {st / 1e6:6.3f} MPa"
    )

# %% [markdown]
# At fixed $G$ and $\mu$, stiffening holds the bubble back (a smaller $R_{max}$, a slightly
# shorter collapse relative to the growth), raises the elastic compression near the bubble at
# maximum radius, and so pushes the elastic-to-viscous transition distance outwards. The same loop over `viscosity` (or `shear_modulus`,
# `amplitude`, `R0`: see `imrax.parameter_names`) is one line:

# %%
mus = [0.08, 0.15, 0.22] if SMALL else [0.05, 0.08, 0.12, 0.15, 0.18, 0.22]
rows_mu = explore(table_i("agarose-1.0", "qlkv"), mus, "viscosity", unit="(Pa s)")

# %% [markdown]
# A higher viscosity slows the growth: $R_{max}$ falls, and with it the stretch and the
# elastic compression near the bubble, so the transition distance moves in. Past about
# $\mu$ = 0.17 Pa s the collapse is no longer violent: the bubble creeps back, its collapse
# takes several times as long as its growth, and the tension at collapse all but vanishes. For many parameter values at once, use `jax.vmap` (notebook 04).
