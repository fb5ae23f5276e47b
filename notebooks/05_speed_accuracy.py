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
# # 05 · Speed against accuracy, measured on this machine
#
# Every solve trades time for accuracy through three choices: the **gas model** (the energy
# equation with $N$ grid points; the reduced-order `ReducedHeatTransfer` model, one mean
# temperature with a lumped wall heat flux; or the polytropic law with no temperature
# unknowns), the **solver** (the L-stable implicit Kvaerno methods by default, the
# linearly implicit Rosenbrock method `"Rodas5P"`, an explicit method where the scene is not
# stiff) and the **tolerance**. This notebook measures the
# trade on the machine it runs on: the first-call (compile) time, the warm time of a solve,
# and the error against a tight reference, on the 0.3 % agarose QLKV case (0–40 µs).
#
# The numbers depend on the machine and on its load; the small run (`IMRAX_NOTEBOOK_SMALL=1`,
# the test suite's) measures a handful of settings, the full run a grid of them. The
# repository's benchmark suite (`benchmarks/`) measures the same trade at length, against
# other solvers.

# %%
import jax

jax.config.update("jax_enable_x64", True)  # imrax needs float64; it never switches it on itself

import os
import platform
import time

import matplotlib.pyplot as plt
import numpy as np

import imrax

SMALL = os.environ.get("IMRAX_NOTEBOOK_SMALL", "0") == "1"
NAME = "agarose-0.3-qlkv"
T_END = 40e-6
TS = np.linspace(0.0, T_END, 1001)  # common save grid of every run
REPEATS = 2 if SMALL else 5  # warm timings: the best of REPEATS solves
plt.rcParams.update(
    {"figure.dpi": 90, "axes.grid": True, "grid.alpha": 0.3, "legend.frameon": False}
)
print(
    f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores visible, "
    f"jax {jax.__version__} on {jax.devices()[0].platform}"
)

# %% [markdown]
# ## The reference
#
# The energy equation with 25 points at a tolerance far tighter than any setting below. Its
# own error is much smaller than the errors measured against it (the full run checks this by
# comparing it with a solve at a 10× looser tolerance).

# %%
REF_RTOL, REF_ATOL = 1e-10, 1e-12


def solve(gas="energy", n_points=25, solver="Kvaerno5", rtol=1e-6, atol=None, **params):
    bubble = imrax.preset(NAME, gas=gas, n_points=n_points, **params)
    atol = rtol * 1e-2 if atol is None else atol
    return imrax.simulate(
        bubble, T_END, ts=TS, solver=solver, rtol=rtol, atol=atol, max_steps=200_000
    )


t0 = time.perf_counter()
ref = solve(rtol=REF_RTOL, atol=REF_ATOL)
ref.raise_if_failed()
print(
    f"reference: {time.perf_counter() - t0:.1f} s including compilation, "
    f"{int(ref.stats['num_steps'])} steps"
)
R_max_ref, _ = (float(x) for x in ref.max_radius())
t_c_ref = float(ref.first_collapse()[1])
growth_and_collapse = TS <= 0.97 * t_c_ref  # where R(t) is compared, before the collapse spike


def errors(tr):
    """Errors of a run against the reference: R(t) (max over the first cycle, relative to
    R_max), R_max (relative) and the first-collapse time (relative)."""
    if not bool(tr.ok):
        return dict(R=np.nan, R_max=np.nan, t_collapse=np.nan)
    dR = np.abs(np.asarray(tr.R) - np.asarray(ref.R))[growth_and_collapse]
    return dict(
        R=float(np.max(dR)) / R_max_ref,
        R_max=abs(float(tr.max_radius()[0]) / R_max_ref - 1),
        t_collapse=abs(float(tr.first_collapse()[1]) / t_c_ref - 1),
    )


if not SMALL:  # one more compilation: skipped in the small run
    check = errors(solve(rtol=10 * REF_RTOL, atol=10 * REF_ATOL))
    print("reference vs a 10x looser solve:", {k: f"{v:.1e}" for k, v in check.items()})

# %% [markdown]
# ## The settings measured
#
# Each setting is compiled once (its first call), then solved `REPEATS` times with other
# values of the shear modulus, which reuse the compiled code; the warm time is the best of
# those. Changing the gas model, $N$, the solver or the tolerance compiles anew.

# %%
HAVE_RODAS = hasattr(imrax, "Rodas5P")  # the Rosenbrock solver, in recent versions
if SMALL:
    settings = [
        dict(gas="energy", n_points=25, solver="Kvaerno5", rtol=1e-6),  # the default
        dict(gas="polytropic", solver="Tsit5", rtol=1e-6),  # explicit: compiles fastest
        dict(gas="reduced", solver="Kvaerno5", rtol=1e-6),
        dict(gas="energy", n_points=25, solver="Rodas5P", rtol=1e-6)
        if HAVE_RODAS
        else dict(gas="energy", n_points=25, solver="Kvaerno5", rtol=1e-4),
    ]
else:
    settings = (
        [
            dict(gas="energy", n_points=25, solver=s, rtol=r)
            for s in ("Kvaerno3", "Kvaerno4", "Kvaerno5")
            for r in (1e-4, 1e-6, 1e-8)
        ]
        + [
            dict(gas="energy", n_points=n, solver="Kvaerno5", rtol=r)
            for n in (8, 16)
            for r in (1e-4, 1e-6)
        ]
        + [
            dict(gas="polytropic", solver=s, rtol=r)
            for s in ("Kvaerno5", "Tsit5")
            for r in (1e-4, 1e-6, 1e-8)
        ]
        + [dict(gas="reduced", solver="Kvaerno5", rtol=r) for r in (1e-4, 1e-6, 1e-8)]
        + (
            [dict(gas="energy", n_points=25, solver="Rodas5P", rtol=r) for r in (1e-4, 1e-6, 1e-8)]
            + [dict(gas="reduced", solver="Rodas5P", rtol=r) for r in (1e-4, 1e-6)]
            if HAVE_RODAS
            else []
        )
    )

G0 = float(imrax.preset(NAME).gel.shear_modulus)


def label(s):
    gas = f"energy N={s['n_points']}" if s["gas"] == "energy" else s["gas"]
    return f"{gas}, {s['solver']}, rtol={s['rtol']:.0e}"


results = []
for s in settings:
    jax.clear_caches()  # a cold first call: tolerances are traced, so the reference's compile
    t0 = time.perf_counter()  # would otherwise serve the default setting
    tr = solve(**s)
    tr.R.block_until_ready()
    first = time.perf_counter() - t0
    err = errors(tr)
    warm = np.inf
    for k in range(REPEATS):
        t0 = time.perf_counter()
        solve(**s, shear_modulus=G0 * (1 + 1e-3 * (k + 1))).R.block_until_ready()
        warm = min(warm, time.perf_counter() - t0)
    results.append(
        dict(
            setting=s,
            label=label(s),
            first=first,
            warm=warm,
            steps=int(tr.stats["num_steps"]),
            ok=bool(tr.ok),
            **err,
        )
    )
    r = results[-1]
    print(
        f"{r['label']:36s} first {first:5.1f} s, warm {warm * 1e3:7.1f} ms, "
        f"{r['steps']:6d} steps, error R(t) {r['R']:.1e}, R_max {r['R_max']:.1e}, "
        f"t_collapse {r['t_collapse']:.1e}"
    )

# %% [markdown]
# ## The work–precision diagram
#
# Error of $R(t)$ over the first cycle (left) and of the first-collapse time (right) against
# the warm solve time. Down and to the left is better.


# %%
def series(s):
    gas = f"energy N={s['n_points']}" if s["gas"] == "energy" else s["gas"]
    return f"{gas}, {s['solver']}"


groups = {}
for r in results:
    if r["ok"]:
        groups.setdefault(series(r["setting"]), []).append(r)
markers = {"Kvaerno3": "v", "Kvaerno4": "s", "Kvaerno5": "o", "Tsit5": "^", "Rodas5P": "D"}
fig, axs = plt.subplots(1, 2, figsize=(12, 4.6), constrained_layout=True)
for ax, key, name in zip(
    axs,
    ("R", "t_collapse"),
    ("max |R - R_ref| / R_max over the first cycle", "relative error of the first-collapse time"),
):
    for lab, rs in groups.items():
        rs = sorted(rs, key=lambda r: r["setting"]["rtol"])
        x = [r["warm"] * 1e3 for r in rs]
        y = [max(r[key], 1e-13) for r in rs]
        ax.loglog(x, y, "-", marker=markers.get(rs[0]["setting"]["solver"], "o"), ms=6, label=lab)
        for xi, yi, r in zip(x, y, rs):
            ax.annotate(
                f"{r['setting']['rtol']:.0e}",
                (xi, yi),
                xytext=(4, 3),
                textcoords="offset points",
                fontsize=6.5,
                color="0.3",
            )
    ax.margins(0.15)
    ax.set(xlabel="warm solve time (ms)", ylabel=name)
axs[0].legend(fontsize=7, loc="best")
axs[0].set_title("work–precision: R(t) (labels: rtol)")
axs[1].set_title("work–precision: first-collapse time")
plt.show()

# %% [markdown]
# ## First call against warm solves
#
# The first call of each setting traces and compiles the solver; every later call with new
# parameter values (same shapes, same static settings) runs the compiled code. In a fit or a
# sweep the first call is paid once.

# %%
fig, ax = plt.subplots(figsize=(8, 0.35 * len(results) + 1.2), constrained_layout=True)
y = np.arange(len(results))[::-1]
ax.barh(y + 0.2, [r["first"] for r in results], height=0.4, color="0.6", label="first call (s)")
ax.barh(y - 0.2, [r["warm"] for r in results], height=0.4, color="tab:red", label="warm solve (s)")
ax.set_yticks(y, [r["label"] for r in results], fontsize=7)
ax.set_xscale("log")
ax.set(xlabel="seconds (log scale)", title="compile once, then solve fast")
ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
plt.show()

default = next(
    r
    for r in results
    if r["setting"] == dict(gas="energy", n_points=25, solver="Kvaerno5", rtol=1e-6)
)
print(f"default setting: warm {default['warm'] * 1e3:.0f} ms, error of R(t) {default['R']:.1e}")
for r in sorted(results, key=lambda r: r["warm"]):
    if r["ok"]:
        print(
            f"  {r['label']:36s} {r['warm'] / default['warm']:5.2f}x the default's time, "
            f"R(t) error {r['R']:.1e}, t_collapse error {r['t_collapse']:.1e}"
        )

# %% [markdown]
# What to take from it (the numbers above are this machine's, under its current load; the
# comparisons of tolerances, grids and Kvaerno solvers are from a full run, on 2 shared
# cores):
#
# - **Model error sets a floor.** At the same tolerance the polytropic law is 3–10× cheaper
#   than the energy equation, and up to the first collapse it is off by about 1 % of
#   $R_{max}$ in $R(t)$ and 0.1 % in $R_{max}$ and the collapse time, whatever the tolerance:
#   tightening `rtol` only costs time. Enough for a first look or a pre-fit, not for
#   temperatures or for what follows the collapse.
# - **A reduced-order gas.** `gas="reduced"` (`imrax.ReducedHeatTransfer`: one mean
#   temperature and a lumped wall heat flux) costs about as little as the polytropic law, yet
#   in this scene it follows the energy equation's $R(t)$ to about 1e-6 of $R_{max}$ up to
#   the first collapse. It gives a mean gas temperature, not the profile.
# - **The solver.** The Rosenbrock method `"Rodas5P"` (linearly implicit: one linear solve
#   per stage, no Newton iterations) needs far fewer steps than Kvaerno5 and is many times
#   faster at the same `rtol`, with an error still far below a camera's noise. Among the
#   Kvaerno methods, the third-order one needs about twice the steps of Kvaerno5 at tight
#   tolerances and Kvaerno4 is competitive with Kvaerno5. The explicit Tsit5 works for the
#   (non-stiff) polytropic gas: many more, cheaper steps, and about the same time.
# - **The tolerance.** With the energy equation and Kvaerno5, `rtol=1e-4` instead of the
#   default `1e-6` takes a sixth to a third of the time, and its error of a few 1e-5 of
#   $R_{max}$ is far below a camera's noise (about 1 % of $R_{max}$).
# - **The temperature grid.** $N = 8$ instead of 25 cuts the time by up to 3× and changes
#   $R(t)$ by about 1e-5 of $R_{max}$; temperatures at collapse need the finer grid.
