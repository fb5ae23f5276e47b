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
# # 01 · The forward model: one bubble, one pulse
#
# A bubble of radius $R_0 \approx 1\,\mu$m sits in an agarose gel. A single negative
# histotripsy cycle (−24 MPa, 1 µs) pulls it open to about a hundred times its size; it
# then collapses violently. `imrax.simulate` integrates the Keller–Miksis wall
# equation, the gel's stress integral and a gas model with a stiff implicit solver
# (Kvaerno5), and returns an `imrax.Trajectory`.
#
# This notebook:
#
# 1. simulates the four Table I cases of Mancia et al. (2021): two gels, two constitutive
#    models (neo-Hookean and strain-stiffening QLKV);
# 2. compares the gas models (energy equation, adiabatic polytropic, isothermal) and the wall
#    equations (Keller–Miksis in two conventions, Rayleigh–Plesset);
# 3. shows the pulse, $R(t)$, the bubble pressure $p_b(t)$ and the gas temperature field.
#
# Set `IMRAX_NOTEBOOK_SMALL=1` to run it with fewer saved samples (the test suite does).

# %%
import jax

jax.config.update("jax_enable_x64", True)  # imrax needs float64; it never switches it on itself

import os
import time

import matplotlib.pyplot as plt
import numpy as np

import imrax

SMALL = os.environ.get("IMRAX_NOTEBOOK_SMALL", "0") == "1"
N_SAVE = 801 if SMALL else 2001  # saved samples per run
T_END = 40e-6  # simulated time [s]
TS = np.linspace(
    0.0, T_END, N_SAVE
)  # save times; any other grid of this length reuses the compiled solver
plt.rcParams.update(
    {"figure.dpi": 90, "axes.grid": True, "grid.alpha": 0.3, "legend.frameon": False}
)
print("imrax", imrax.__version__, "| small mode" if SMALL else "| full size")

# %% [markdown]
# ## 1. The four Table I cases
#
# `imrax.preset("agarose-1.0-qlkv")` builds the paper's scene for one case. Every physical
# parameter is a differentiable leaf of the `Bubble`, so `imrax.with_parameters` can move one
# case to another **without recompiling**: the neo-Hookean law is the QLKV law with
# stiffening $\alpha = 0$, so all four cases below share one compiled solver (asking for the
# `"...-nh"` presets instead gives the same curves but a `NeoHookean` gel, i.e. a second
# compilation).

# %%
base = imrax.preset("agarose-0.3-qlkv")  # energy-equation gas, Keller-Miksis wall
print(sorted(imrax.parameter_names(base)))

cases = {}
for (gel, model), (G, alpha, mu, R0) in imrax.presets.TABLE_I.items():
    cases[f"{gel}-{model}"] = imrax.with_parameters(
        base, shear_modulus=G, stiffening=alpha, viscosity=mu, R0=R0
    )

runs = {}
for name, bubble in cases.items():
    t0 = time.perf_counter()
    tr = imrax.simulate(bubble, T_END, ts=TS)
    tr.R.block_until_ready()
    runs[name] = tr
    s = tr.summary()
    print(
        f"{name:18s} R_max = {s['R_max_m'] * 1e6:6.1f} um at {s['t_Rmax_s'] * 1e6:5.2f} us, "
        f"first collapse at {s['t_collapse_s'] * 1e6:5.2f} us "
        f"(R_min = {s['R_collapse_m'] * 1e9:4.1f} nm), {s['num_steps']} steps, "
        f"{time.perf_counter() - t0:5.1f} s  [{s['result']}]"
    )

assert all(bool(tr.ok) for tr in runs.values())

# %% [markdown]
# The first call compiles (tens of seconds); the next three reuse the compiled solver and take
# about a second each. The bubble in the stiffer 1 % gel grows less (about 117 µm against
# 150 µm) and collapses sooner. The two models of each gel give nearly the same $R(t)$:
# Table I fitted both to the same experiment.
#
# Below: the pulse, the radius on linear and logarithmic axes, and the bubble pressure, which
# drops by six to eight orders of magnitude at maximum radius. (At collapse the radius falls
# to 10–100 nm, three to four decades below $R_{max}$, between two saved samples: section 2
# resolves it.)

# %%
colors = {"agarose-0.3": "tab:blue", "agarose-1.0": "tab:red"}
styles = {"qlkv": "-", "nh": "--"}


def label(name):
    gel, model = name.rsplit("-", 1)
    return f"{gel.split('-')[1]} % agarose, {'QLKV' if model == 'qlkv' else 'neo-Hookean'}"


fig, axs = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
tp = np.linspace(-0.2e-6, 1.4e-6, 400)
p_f = np.asarray(base.forcing.pressure(tp))
axs[0, 0].plot(tp * 1e6, p_f / 1e6, "k")
axs[0, 0].set(xlabel="t (µs)", ylabel="$p_f$ (MPa)", title="the histotripsy pulse $p_f(t)$")
for name, tr in runs.items():
    gel, model = name.rsplit("-", 1)
    t, R = np.asarray(tr.t) * 1e6, np.asarray(tr.R) * 1e6
    kw = dict(color=colors[gel], ls=styles[model], label=label(name))
    axs[0, 1].plot(t, R, **kw)
    axs[1, 0].semilogy(t, R, **kw)
    axs[1, 1].semilogy(t, np.asarray(tr.p_b) / base.medium.ambient_pressure, **kw)
axs[0, 1].set(xlabel="t (µs)", ylabel="R (µm)", title="bubble radius R(t)")
axs[0, 1].legend()
axs[1, 0].set(xlabel="t (µs)", ylabel="R (µm)", title="R(t), log scale")
axs[1, 1].set(xlabel="t (µs)", ylabel="$p_b / P_0$", title="bubble pressure $p_b(t)$")
plt.show()

# %% [markdown]
# The paper's Figure 1 shifts each curve so that $R_{max}$ is at $t = 0$ and also scales time
# by the Rayleigh collapse time $t_{Rc} = 0.915\,R_{max}\sqrt{\rho/P_0}$. In the stiffer gel
# the collapse lasts longer relative to the growth.

# %%
from imrax import fields

fig, axs = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
print(f"{'case':18s} growth (us) collapse (us) collapse/growth")
for name, tr in runs.items():
    gel, model = name.rsplit("-", 1)
    ph = fields.phase_durations(tr)
    t = np.asarray(tr.t) - float(ph.t_max)
    kw = dict(color=colors[gel], ls=styles[model], label=label(name))
    axs[0].plot(t * 1e6, np.asarray(tr.R) * 1e6, **kw)
    axs[1].plot(t / float(ph.rayleigh_time), np.asarray(tr.R) / float(ph.R_max), **kw)
    print(
        f"{name:18s} {float(ph.growth) * 1e6:11.2f} {float(ph.collapse) * 1e6:13.2f} "
        f"{float(ph.ratio):15.3f}"
    )
axs[0].set(
    xlim=(-14, 26),
    xlabel=r"$t - t_{R_{max}}$ (µs)",
    ylabel="R (µm)",
    title="shifted so that $R_{max}$ is at t = 0",
)
axs[1].set(
    xlim=(-1.2, 2.0),
    ylim=(0, 1.05),
    xlabel=r"$(t - t_{R_{max}})/t_{Rc}$",
    ylabel="$R/R_{max}$",
    title="scaled by $R_{max}$ and the Rayleigh time",
)
axs[0].legend(fontsize=8, loc="upper right")
plt.show()

# %% [markdown]
# ## 2. Gas models
#
# The energy equation resolves the temperature field inside the bubble (heat flows between
# the gas and the gel, which stays at $T_\infty$, so the gas is nearly isothermal while the
# bubble is large, and hot only at collapse). The polytropic (adiabatic, $k = 1.4$) and isothermal ($k = 1$) laws are cheaper:
# no temperature unknowns. Changing the gas model changes the state's shape, so each one
# compiles once.

# %%
name = "agarose-0.3-qlkv"
gas_runs = {"energy equation": runs[name]}
for gas in ("polytropic", "isothermal"):
    bubble = imrax.preset(name, gas=gas)
    t0 = time.perf_counter()
    gas_runs[gas] = imrax.simulate(bubble, T_END, ts=TS, throw=True)
    print(f"{gas:12s} solved (incl. compile) in {time.perf_counter() - t0:5.1f} s")


def steps(tr):
    """(t, R, Rdot) at every accepted solver step (NaN padding dropped)."""
    t, R, Rd = (np.asarray(x) for x in tr.steps)
    ok = np.isfinite(t)
    return t[ok], R[ok], Rd[ok]


P0 = float(base.medium.ambient_pressure)
fig, axs = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
for (label_, tr), c in zip(gas_runs.items(), ("k", "tab:orange", "tab:green")):
    t = np.asarray(tr.t) * 1e6
    axs[0].plot(t, np.asarray(tr.R) * 1e6, color=c, label=label_)
    ts_, Rs, _ = steps(tr)
    _, t_c = tr.first_collapse()
    axs[1].semilogy((ts_ - float(t_c)) * 1e9, Rs * 1e6, color=c, marker=".", ms=2)
    axs[2].semilogy(t, np.asarray(tr.p_b) / P0, color=c)
    s = tr.summary()
    print(
        f"{label_:16s} R_max {s['R_max_m'] * 1e6:6.2f} um, collapse at "
        f"{s['t_collapse_s'] * 1e6:6.3f} us, R_min {s['R_collapse_m'] * 1e9:5.2f} nm, "
        f"p_b at R_max {float(tr.p_b[np.nanargmax(np.asarray(tr.R))]) / P0:.1e} P0"
    )
axs[0].set(xlabel="t (µs)", ylabel="R (µm)", title=f"{label(name)}: three gas models")
axs[0].legend()
axs[1].set(
    xlim=(-60, 60),
    ylim=(3e-3, 30),
    xlabel="$t - t_{collapse}$ (ns)",
    ylabel="R (µm)",
    title="the first collapse, on the solver's steps",
)
axs[2].set(xlabel="t (µs)", ylabel="$p_b/P_0$", title="bubble pressure")
plt.show()

# %% [markdown]
# The growth hardly depends on the gas: the bubble is nearly empty at $R_{max}$. What differs
# is the gas pressure there and the collapse. Heat conducts from the gel into the gas during
# the slow growth, so the energy-equation gas stays at the gel's temperature and follows the
# isothermal pressure; an adiabatic gas would have cooled and lost three more decades of
# pressure. At collapse the energy-equation gas heats up (section 4) and stops the wall at the
# largest minimum radius of the three. After the first collapse the viscous gel damps the
# bubble almost at once: there is no visible rebound.
#
# A fourth model sits between these: `gas="reduced"` (`imrax.ReducedHeatTransfer`), one mean
# gas temperature with a lumped wall heat flux; notebook 05 measures its cost and accuracy.
#
# `Trajectory.steps` holds $(t, R, \dot R)$ at every accepted solver step: the collapse lasts
# nanoseconds, far less than the tens of ns between saved samples, and the adaptive solver takes
# hundreds of steps through it.
#
# ## 3. Wall equations
#
# `wall="km"` is Keller–Miksis with the far field at the advanced time $t + R/c$ (the paper's
# form); `"km-imr"` is the IMR codes' convention (forcing at $t$, minus $(R/c)\,\dot p_f$);
# `"rp"` is Rayleigh–Plesset, the incompressible limit $c \to \infty$ with no acoustic
# radiation. To keep the comparison cheap it uses the polytropic gas.

# %%
wall_runs = {"km": gas_runs["polytropic"]}
for wall in ("km-imr", "rp"):
    wall_runs[wall] = imrax.simulate(
        imrax.preset(name, gas="polytropic", wall=wall), T_END, ts=TS
    )  # throw=False: a failure comes back as a result

wall_labels = {
    "km": "Keller–Miksis (advanced time)",
    "km-imr": "Keller–Miksis (IMR form)",
    "rp": "Rayleigh–Plesset",
}
c_sound = float(base.medium.sound_speed)
fig, axs = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
for (w, tr), c, ls in zip(wall_runs.items(), ("k", "tab:purple", "tab:cyan"), ("-", "--", "-")):
    axs[0].plot(
        np.asarray(tr.t) * 1e6, np.asarray(tr.R) * 1e6, color=c, ls=ls, label=wall_labels[w]
    )
    ts_, Rs, Rds = steps(tr)
    _, t_max = tr.max_radius()
    coll = (ts_ > float(t_max)) & (Rds < 0)
    coll &= np.cumsum(~coll & (ts_ > float(t_max))) == 0  # the first collapse only
    axs[1].loglog(Rs[coll] * 1e6, -Rds[coll], color=c, ls=ls)
    s = tr.summary()
    print(
        f"{w:7s} R_max {s['R_max_m'] * 1e6:7.3f} um at {s['t_Rmax_s'] * 1e6:6.3f} us, "
        f"reached t = {float(tr.t_final) * 1e6:5.2f} us: {tr.message[:90]}"
    )
axs[1].axhline(c_sound, color="0.5", ls=":", label="sound speed c")
axs[0].set(xlabel="t (µs)", ylabel="R (µm)", title="three wall equations (polytropic gas)")
axs[0].legend(fontsize=8)
axs[1].invert_xaxis()
axs[1].set(
    xlabel="R (µm), decreasing during the collapse",
    ylabel="collapse speed $-\\dot R$ (m/s)",
    title="the first collapse: wall speed against radius",
)
axs[1].legend(fontsize=8)
plt.show()

rmax = {w: tr.summary()["R_max_m"] for w, tr in wall_runs.items()}
print(
    f"R_max: the two KM conventions differ by {abs(rmax['km'] / rmax['km-imr'] - 1):.1e} "
    f"(they agree to O(1/c)); Rayleigh-Plesset by {abs(rmax['rp'] / rmax['km'] - 1):.1e}"
)

# %% [markdown]
# The two Keller–Miksis forms agree closely. Rayleigh–Plesset radiates no sound, so nothing
# limits its collapse: the wall speed keeps growing as the radius falls (the Rayleigh
# $\dot R \propto R^{-3/2}$ of an empty cavity, until the gas stops it), far past the speed of
# sound, where the incompressible model no longer means anything. `simulate` therefore stops a
# Rayleigh–Plesset run when the wall passes the sound speed (`RayleighPlesset(max_mach=1.0)`,
# the default) with `RESULTS.supersonic_wall` instead of returning a meaningless trace: the
# samples before `t_final` are valid, the rest are NaN. (`simulate(..., throw=True)` raises
# instead; `RayleighPlesset(max_mach=None)` lifts the guard for analytic checks.)
#
# ## 4. The gas temperature field
#
# With the energy equation the trajectory carries the gas temperature on the nodes
# $y = r/R \in [0, 1]$ (`Trajectory.T`, `Trajectory.y`; the wall node stays at
# $T_\infty$). The interesting parts are short: the gas cools during the first microsecond of
# explosive growth and heats within nanoseconds at collapse. So this run saves densely there:
# `imrax.paper.paper_times` puts a quarter of the samples at growth onset and a quarter
# around the collapse (same number of samples as before, so no recompilation).

# %%
from matplotlib.colors import LogNorm

import imrax.paper


def dense_run(name, half_width):
    """Re-solve a case saving densely at growth onset and within `half_width` of collapse."""
    _, t_c = runs[name].first_collapse()
    ts = imrax.paper.paper_times(
        T_END, float(t_c), n=N_SAVE, onset=(0.0, 2e-6), collapse_half_width=half_width
    )
    tr = imrax.simulate(cases[name], T_END, ts=ts, throw=True)
    return tr, float(tr.first_collapse()[1])


fig, axs = plt.subplots(1, 3, figsize=(13.5, 3.9), constrained_layout=True)
# Growth onset, 1 % gel (the larger nucleus cools more).
tr, _ = dense_run("agarose-1.0-qlkv", 0.3e-6)
t, T, y = np.asarray(tr.t), np.asarray(tr.T), np.asarray(tr.y)
on = t <= 2e-6
m = axs[0].pcolormesh(t[on] * 1e6, y, T[on].T, shading="gouraud", cmap="viridis")
fig.colorbar(m, ax=axs[0], label="T (K)")
axs[0].set(xlabel="t (µs)", ylabel="y = r/R", title="growth onset, 1 % agarose: cooling")
print(f"1 % gel, growth onset: the centre cools to {np.nanmin(T[on]):.0f} K")

# First collapse, 0.3 % gel (the larger compression heats more).
W = 5e-9
tr, t_c = dense_run("agarose-0.3-qlkv", W)
t, R, T = np.asarray(tr.t), np.asarray(tr.R), np.asarray(tr.T)
near = np.abs(t - t_c) <= W
m = axs[1].pcolormesh(
    (t[near] - t_c) * 1e9,
    y,
    T[near].T,
    shading="gouraud",
    cmap="inferno",
    norm=LogNorm(vmin=float(base.medium.temperature), vmax=np.nanmax(T)),
)
fig.colorbar(m, ax=axs[1], label="T (K)")
axs[1].set(
    xlabel="$t - t_{collapse}$ (ns)",
    ylabel="y = r/R",
    title="first collapse, 0.3 % agarose: heating",
)
for a in axs[:2]:
    a.grid(False)
ax = axs[2]
ax.semilogy((t[near] - t_c) * 1e9, T[near, 0], "k", label="T at the centre (K)")
ax.semilogy((t[near] - t_c) * 1e9, R[near] * 1e9, "tab:blue", label="R (nm)")
ax.axhline(float(base.medium.temperature), color="0.5", ls=":", label="$T_\\infty$")
ax.set(
    xlabel="$t - t_{collapse}$ (ns)",
    ylabel="T (K)  and  R (nm)",
    title="centre temperature and radius",
)
ax.legend(fontsize=8)
plt.show()

k = int(np.nanargmax(T.max(axis=1)))
print(
    f"0.3 % gel, first collapse: hottest saved sample {np.nanmax(T):.3g} K at "
    f"t - t_collapse = {(t[k] - t_c) * 1e9:+.3f} ns (R = {R[k] * 1e9:.1f} nm; "
    f"R_min = {float(tr.first_collapse()[0]) * 1e9:.1f} nm)"
)

# %% [markdown]
# During growth onset the gas expands too fast for heat to flow in and cools, most in the
# centre (the wall node is held at $T_\infty$); it then re-equilibrates with the gel and
# stays at $T_\infty$ while the bubble is large. At collapse it is compressed by four decades
# in radius within nanoseconds and its centre heats to thousands of kelvin (the ideal-gas
# model with $K = AT + B$ is not physical that hot; it is the paper's model).
# The thermal boundary layer at the cold wall is thin, so the temperature profile is flat in
# the centre and steep near $y = 1$.
#
# **Next:** notebook 02 turns $R(t)$ into the stress, strain and strain-rate fields in the gel.
