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
# # 04 · Ensembles: many bubbles at once
#
# Gel properties are uncertain (notebook 03) and the nuclei a pulse finds in a tissue are not
# all alike. `imrax.sweep.run` solves an ensemble of bubbles (one base `Bubble`, a batch of
# parameter values and/or nucleus sizes) with `jax.vmap`: one compiled program, run in
# chunks to bound memory and split over all devices. Members that fail are flagged, never
# raised.
#
# This notebook sweeps the shear modulus $G$ and the stiffening $\alpha$ of the 1 % agarose
# QLKV gel on a grid, then a lognormal distribution of nucleus sizes $R_0$, and looks at the
# spread of the maximum radius and of the compressive stress felt by the gel 10 µm from the
# bubble centre.

# %%
import jax

jax.config.update("jax_enable_x64", True)  # imrax needs float64; it never switches it on itself

import os

import matplotlib.pyplot as plt
import numpy as np

import imrax
import imrax.paper
from imrax import fields

SMALL = os.environ.get("IMRAX_NOTEBOOK_SMALL", "0") == "1"
N_GRID = 5 if SMALL else 12  # the (G, alpha) grid is N_GRID x N_GRID
N_NUCLEI = N_GRID**2  # members of the nucleus-size ensemble
N_SAVE = 800 if SMALL else 2000
T_END = 30e-6
plt.rcParams.update(
    {"figure.dpi": 90, "axes.grid": True, "grid.alpha": 0.3, "legend.frameon": False}
)

# %% [markdown]
# ## The base bubble
#
# The 1 % agarose QLKV case of Table I, with the reduced-order gas model
# (`imrax.ReducedHeatTransfer`: a mean gas temperature with a lumped wall heat flux). Up to
# the first collapse it follows the energy equation's $R(t)$ closely at a fraction of the cost
# (notebook 05), which is what an ensemble needs. All members share the save times: half of
# them spread evenly, a quarter in the first 3 µs, where the viscous stress peaks at growth
# onset (`imrax.paper.paper_times` without a collapse time).

# %%
base = imrax.preset("agarose-1.0-qlkv", gas="reduced")
G0 = float(base.gel.shear_modulus)
A0 = float(base.gel.stiffening)
R00 = float(base.R0)
ts = imrax.paper.paper_times(T_END, np.nan, n=N_SAVE)
print(
    f"base: G = {G0:.0f} Pa, alpha = {A0}, mu = {float(base.gel.viscosity)} Pa s, "
    f"R0 = {R00 * 1e6:.2f} um"
)


def stress_at(out, bubble, r0=10e-6):
    """Largest compressive stress over the run [Pa] at the particle starting at `r0`, for
    every member of a sweep: total, and its elastic and viscous parts (see imrax.fields)."""
    members = imrax.with_parameters(bubble, **{k: v[:, None] for k, v in out.parameters.items()})
    R, Rd, R0 = out.R, out.Rdot, members.R0
    r = fields.current_radius(r0, R, R0)
    parts = {
        "total": fields.radial_stress(members.gel, R0, R, Rd, r),
        "elastic": fields.elastic_stress(members.gel, R0, R, r),
        "viscous": fields.viscous_stress(members.gel, R, Rd, r),
    }
    return {k: np.nanmax(np.maximum(-np.asarray(v), 0.0), axis=1) for k, v in parts.items()}


# %% [markdown]
# ## 1. A grid over $G$ and $\alpha$
#
# `imrax.sweep.grid` builds the Cartesian product. The nucleus size is passed as a (constant)
# parameter too, so that the second sweep below, over $R_0$, has the same parameter names and
# chunk size and reuses this sweep's compiled program.

# %%
Gs = np.geomspace(2e3, 20e3, N_GRID)
alphas = np.linspace(0.0, 0.06, N_GRID)
params = imrax.sweep.grid(shear_modulus=Gs, stiffening=alphas)
params["R0"] = np.full(N_GRID**2, R00)
grid_out = imrax.sweep.run(base, T_END, parameters=params, ts=ts, chunk_size=N_GRID**2)
print(
    f"{len(grid_out)} members in {grid_out.wall_time:.1f} s (including compilation); "
    f"{int(grid_out.ok.sum())} succeeded"
)
assert grid_out.ok.all()
grid_stress = stress_at(grid_out, base)

# %%
shape = (N_GRID, N_GRID)  # [i_G, i_alpha]
fig, axs = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
panels = (
    (grid_out.R_max * 1e6, "$R_{max}$ (µm)", "viridis"),
    (grid_stress["total"] / 1e6, "max compressive stress at 10 µm (MPa)", "magma"),
    (grid_out.t_collapse * 1e6, "first collapse (µs)", "cividis"),
)
for ax, (val, title, cmap) in zip(axs, panels):
    m = ax.pcolormesh(alphas, Gs / 1e3, val.reshape(shape), shading="nearest", cmap=cmap)
    fig.colorbar(m, ax=ax)
    cs = ax.contour(alphas, Gs / 1e3, val.reshape(shape), colors="w", linewidths=0.6)
    ax.clabel(cs, fontsize=7, fmt="%.3g")
    ax.plot(A0, G0 / 1e3, "*", color="r", ms=12)
    ax.set(xlabel=r"stiffening $\alpha$", ylabel="G (kPa)", yscale="log", title=title)
    ax.set_yticks([2, 5, 10, 20], ["2", "5", "10", "20"])
    ax.yaxis.set_minor_formatter(plt.NullFormatter())
    ax.grid(False)
fig.suptitle("1 % agarose, QLKV, over a (G, alpha) grid (red star: Table I)")
plt.show()

# %% [markdown]
# Both the modulus and the stiffening hold the bubble back, and the lines of equal $R_{max}$
# run diagonally: a softer gel that stiffens more grows the same bubble. This is the
# $G$–$\alpha$ trade-off that makes the two hard to fit separately from one record
# (notebook 03). The compressive stress at 10 µm grows with both; in the soft,
# weakly-stiffening corner (black) it is flat, because there the largest compression at
# 10 µm is the viscous one at growth onset, which does not depend on the elasticity.
#
# The radius curves of the whole grid, and the elastic and viscous origins of the stress:

# %%
fig, axs = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
norm = plt.Normalize(alphas.min(), alphas.max())
for i in range(len(grid_out)):
    axs[0].plot(
        grid_out.t * 1e6,
        grid_out.R[i] * 1e6,
        color=plt.cm.plasma(norm(params["stiffening"][i])),
        lw=0.7,
        alpha=0.8,
    )
fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="plasma"), ax=axs[0], label=r"$\alpha$")
axs[0].set(xlabel="t (µs)", ylabel="R (µm)", title=f"R(t) of the {len(grid_out)} grid members")
axs[1].scatter(
    params["shear_modulus"] / 1e3,
    grid_stress["elastic"] / 1e6,
    c=params["stiffening"],
    cmap="plasma",
    norm=norm,
    s=22,
    label="elastic origin (colour: $\\alpha$)",
)
axs[1].scatter(
    params["shear_modulus"] / 1e3,
    grid_stress["viscous"] / 1e6,
    marker="s",
    s=40,
    facecolors="none",
    edgecolors="k",
    label="viscous origin",
)
axs[1].set(
    xscale="log",
    yscale="log",
    xlabel="G (kPa)",
    ylabel="MPa",
    title="max compressive stress at 10 µm, by origin",
)
axs[1].set_xticks([2, 5, 10, 20], ["2", "5", "10", "20"])
axs[1].xaxis.set_minor_formatter(plt.NullFormatter())
axs[1].legend(fontsize=8)
plt.show()

# %% [markdown]
# At 10 µm the largest compression is elastic (at maximum radius) over most of the grid, and
# grows with $G$ and $\alpha$; its viscous counterpart (at growth onset, squares) is nearly the same
# for every member, about 3.5 MPa, and takes over in the softest gels.
#
# ## 2. A distribution of nucleus sizes
#
# The nuclei a histotripsy pulse meets are not all 1.3 µm. Here: a lognormal distribution of
# $R_0$ (median 1 µm, a factor of about 1.5 either way), at the Table I gel properties.

# %%
rng = np.random.default_rng(2021)
R0s = rng.lognormal(np.log(1.0e-6), 0.4, N_NUCLEI)
params_n = {"shear_modulus": np.full(N_NUCLEI, G0), "stiffening": np.full(N_NUCLEI, A0), "R0": R0s}
nuc_out = imrax.sweep.run(base, T_END, parameters=params_n, ts=ts, chunk_size=N_GRID**2)
print(
    f"{len(nuc_out)} members in {nuc_out.wall_time:.2f} s (no recompilation: same names, "
    f"same chunk size); {int(nuc_out.ok.sum())} succeeded"
)
nuc_stress = stress_at(nuc_out, base)
ok = nuc_out.ok

fig, axs = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
axs[0].hist(R0s * 1e6, bins=12, color="0.6")
axs[0].set(xlabel="$R_0$ (µm)", ylabel="nuclei", title="nucleus sizes (lognormal)")
sc = axs[1].scatter(
    R0s[ok] * 1e6, nuc_out.R_max[ok] * 1e6, c=nuc_stress["total"][ok] / 1e6, cmap="magma", s=20
)
fig.colorbar(sc, ax=axs[1], label="stress at 10 µm (MPa)")
axs[1].set(xlabel="$R_0$ (µm)", ylabel="$R_{max}$ (µm)", title="bigger nuclei grow bigger bubbles")
axs[2].hist(nuc_stress["total"][ok] / 1e6, bins=12, color="tab:red", alpha=0.8)
axs[2].set(
    xlabel="max compressive stress at 10 µm (MPa)",
    ylabel="nuclei",
    title="the spread of the stress",
)
plt.show()

for name, v in (
    ("R_max (um)", nuc_out.R_max[ok] * 1e6),
    ("stress at 10 um (MPa)", nuc_stress["total"][ok] / 1e6),
    ("first collapse (us)", nuc_out.t_collapse[ok] * 1e6),
):
    lo, med, hi = np.percentile(v, [5, 50, 95])
    print(f"{name:24s} median {med:7.3f}, 5-95 % range [{lo:7.3f}, {hi:7.3f}] ({hi / lo:.2f}x)")

# %% [markdown]
# A spread of nucleus sizes becomes a spread of bubble sizes and of the stresses the gel
# feels: the larger the nucleus, the larger the bubble the same pulse grows, and the further
# the gel at a given distance is stretched. For the smaller nuclei the largest compression
# at 10 µm is again the viscous one at growth onset (the pile-up at the left of the
# histogram), so the stress distribution is skewed. Ensembles like these propagate the uncertainty of
# fitted properties (the intervals of notebook 03) or of the nucleus population into the
# stress and damage predictions. `imrax.sweep.run` also takes `parameters` and `nuclei`
# together (every parameter set at every nucleus size) and `save_temperature=True` for the
# gas temperatures.
