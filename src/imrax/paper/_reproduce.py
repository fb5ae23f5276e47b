r"""Regenerate the figures and tables of Mancia et al. (2021) from the package.

The four Table I cases (0.3 % and 1 % agarose, neo-Hookean and QLKV) are solved with the
energy-equation gas and the Keller-Miksis wall, then post-processed with [`imrax.fields`][]:

1. the pulse, and $R(t)$ of both gels shifted so that $R_{max}$ is at $t = 0$ (also scaled);
2. total radial stress maps $(r, t)$ with the Lagrangian paths, and the stress along them (QLKV);
3. the elastic and 4. the viscous part along the paths (QLKV);
5. the Hencky radial strain and 6. the radial strain rate along the paths (QLKV);
7. the total stress of Figure 2 computed with neo-Hookean;
8. the maximum compressive stress against the starting distance, both gels and models, with an
   inset enlarging the elastic-to-viscous transition.

It also writes `transition_distances.csv` (`gel,model,distance_um`) and `summary.json`.

```python
import imrax.paper
imrax.paper.main("figs")          # or, from a shell: imrax reproduce --out figs
```

The numbers (`simulate_case`, `case_summary`, `paper_times`) need only the core install; the
figures need matplotlib (`pip install 'imrax[plot]'`).
"""

from __future__ import annotations

import csv
import functools
import json
import os
import time

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .. import fields as F
from .._extras import require_matplotlib
from .._solve import simulate
from ..presets import preset

#: The four Table I cases, in the order (gel, model).
CASES = (
    ("agarose-0.3", "qlkv"),
    ("agarose-0.3", "nh"),
    ("agarose-1.0", "qlkv"),
    ("agarose-1.0", "nh"),
)
GEL_LABEL = {"agarose-0.3": "0.3 % agarose", "agarose-1.0": "1 % agarose"}
MODEL_LABEL = {"qlkv": "QLKV", "nh": "neo-Hookean"}
GEL_COLOR = {"agarose-0.3": "#1f5fa8", "agarose-1.0": "#c0392b"}
PATH_COLORS = ("#000000", "#6a3d9a", "#1b7837", "#d95f02", "#7f7f7f")

#: Simulated time [s], number of saved samples, and the dense windows (see `paper_times`).
T_END = 40e-6
N_SAVE = 4096

FIGURES = (
    "fig1_pulse_and_radius.png",
    "fig2_total_stress_qlkv.png",
    "fig3_elastic_stress_qlkv.png",
    "fig4_viscous_stress_qlkv.png",
    "fig5_strain_qlkv.png",
    "fig6_strain_rate_qlkv.png",
    "fig7_total_stress_nh.png",
    "fig8_max_compressive_stress.png",
)
TABLES = ("transition_distances.csv", "summary.json")


# ---------------------------------------------------------------------------------------
# Simulations
# ---------------------------------------------------------------------------------------
def paper_times(
    t_end, t_collapse, *, n: int = N_SAVE, onset=(0.0, 3e-6), collapse_half_width=0.3e-6
):
    r"""Save times [s] for field post-processing: `n` sorted times on `[0, t_end]`.

    Half of them are evenly spaced; a quarter resolve growth onset (the `onset` window, where
    the viscous compressive peak is) and a quarter the first collapse
    ($t_{collapse} \pm$ `collapse_half_width`, where the wall speed, hence the viscous stress
    near the bubble, peaks within tens of nanoseconds). When `t_collapse` is not finite the
    collapse quarter is spread evenly too.
    """
    n_c = n // 4
    n_o = n // 4
    n_u = n - n_c - n_o
    parts = [np.linspace(0.0, t_end, n_u), np.linspace(onset[0], min(onset[1], t_end), n_o + 1)[1:]]
    if np.isfinite(t_collapse):
        a = max(0.0, t_collapse - collapse_half_width)
        b = min(t_end, t_collapse + collapse_half_width)
        parts.append(np.linspace(a, b, n_c))
    else:
        parts.append(np.linspace(0.0, t_end, n_c + 2)[1:-1])
    return np.sort(np.concatenate(parts))


@functools.lru_cache(maxsize=16)
def simulate_case(
    gel: str,
    model: str,
    *,
    t_end: float = T_END,
    n: int = N_SAVE,
    gas: str = "energy",
    n_points: int = 25,
):
    """Simulate one Table I case (`gel` in `"agarose-0.3"`, `"agarose-1.0"`; `model` in
    `"qlkv"`, `"nh"`) and return its [`imrax.Trajectory`][] on `paper_times`.

    Two solves: a uniform-sample pass locates the first collapse, then the saved times are
    refined around growth onset and collapse. Results are cached per process (tests and
    `main` share them). Needs float64 to be switched on. Raises `RuntimeError` if the solve
    fails.
    """
    bubble = preset(f"{gel}-{model}", gas=gas, n_points=n_points)
    first = simulate(bubble, t_end, ts=np.linspace(0.0, t_end, n), throw=True)
    _, t_c = first.first_collapse()
    ts = paper_times(t_end, float(t_c), n=n)
    return simulate(bubble, t_end, ts=ts, throw=True)


# ---------------------------------------------------------------------------------------
# Numbers
# ---------------------------------------------------------------------------------------
def _numbers(tr, r0):
    ph = F.phase_durations(tr)
    x = jnp.reshape(r0, (1,))
    e, v = F.max_compressive_stress_by_origin(tr, x)
    return {
        "R0_m": tr.bubble.R0,
        "R_max_m": ph.R_max,
        "t_Rmax_s": ph.t_max,
        "t_collapse_s": ph.t_collapse,
        "t_onset_s": ph.t_onset,
        "growth_duration_s": ph.growth,
        "collapse_duration_s": ph.collapse,
        "collapse_to_growth_ratio": ph.ratio,
        "rayleigh_collapse_time_s": ph.rayleigh_time,
        "growth_duration_scaled": ph.growth_scaled,
        "collapse_duration_scaled": ph.collapse_scaled,
        "R_max_over_R0": ph.R_max / tr.bubble.R0,
        "probe_distance_m": r0,
        "max_compressive_stress_Pa": F.max_compressive_stress(tr, x)[0],
        "max_tensile_stress_Pa": F.max_tensile_stress(tr, x)[0],
        "t_max_compressive_stress_s": F.time_of_max_compressive_stress(tr, x)[0],
        "t_max_tensile_stress_s": F.time_of_max_tensile_stress(tr, x)[0],
        "max_compressive_elastic_stress_Pa": e[0],
        "max_compressive_viscous_stress_Pa": v[0],
        "stress_asymmetry": F.stress_asymmetry(tr, r0),
        "transition_distance_m": F.transition_distance(tr),
    }


#: Jitted post-processing for the driver (the library functions themselves are not jitted).
_numbers_jit = eqx.filter_jit(_numbers)
_lagrangian = eqx.filter_jit(F.lagrangian)
_eulerian = eqx.filter_jit(F.eulerian)
_path = eqx.filter_jit(F.path)
_max_compressive = eqx.filter_jit(F.max_compressive_stress)
_phases = eqx.filter_jit(F.phase_durations)


def case_summary(tr, *, r0=10e-6) -> dict:
    """Host-side summary of one trajectory (SI units): radius and phase times, growth and
    collapse durations (also scaled by the Rayleigh collapse time), the elastic-to-viscous
    transition distance, and the maximum compressive and tensile stresses (with their
    elastic/viscous split, times and growth/collapse asymmetry) at the particle starting at
    `r0` [m]. See [`imrax.fields`][] for the definitions."""
    out = _numbers_jit(tr, jnp.asarray(r0, dtype=float))
    return {k: float(v) for k, v in out.items()}


# ---------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------
def _figure(w, h):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


_RC = {
    "font.size": 9,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9,
    "legend.fontsize": 7.5,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": False,
    "lines.linewidth": 1.2,
}


def _save(fig, path, dpi):
    """Write an RGB (no alpha), optimised PNG: about a third smaller than matplotlib's RGBA."""
    from PIL import Image

    fig.set_dpi(dpi)
    fig.canvas.draw()
    img = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])
    img.save(path, format="png", optimize=True)


def _t_window(tr):
    ph = _phases(tr)
    return 0.0, min(float(ph.t_collapse) + 0.15 * float(ph.t_collapse), float(tr.t[-1]))


def _mark_phases(ax, tr, scale=1e6):
    ph = _phases(tr)
    for tt, ls in ((float(ph.t_max), ":"), (float(ph.t_collapse), "--")):
        ax.axvline(tt * scale, color="0.45", lw=0.8, ls=ls, zorder=0)


def _signed_decade(v, _pos=None):
    """Tick label for a symmetric-log axis: 0, +-0.1 .. +-100 plainly, else +-10^k."""
    if v == 0:
        return "0"
    sign = "−" if v < 0 else ""
    a = abs(v)
    if 1e-2 <= a <= 1e2:
        return f"{sign}{a:g}"
    return f"${sign}10^{{{int(round(np.log10(a)))}}}$"


def _symlog_axis(ax, linthresh, y):
    """Symmetric-log y axis: linear within +-linthresh, decades outside, ticks at 0 and at
    every (or every other) decade, limits from the data `y`."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    ymax = float(np.nanmax(np.abs(y)))
    top = 10 ** np.ceil(np.log10(max(ymax, linthresh)) + 0.05)
    ax.set_yscale("symlog", linthresh=linthresh, linscale=0.5)
    lo_neg = float(np.nanmin(y)) < -linthresh
    hi_pos = float(np.nanmax(y)) > linthresh
    ax.set_ylim(-top if lo_neg else -linthresh, top if hi_pos else linthresh)
    k0, k1 = int(round(np.log10(linthresh))), int(round(np.log10(top)))
    step = 1 if k1 - k0 <= 5 else 2
    dec = [10.0**k for k in range(k1, k0 - 1, -step)]
    ticks = sorted([-d for d in dec] + [0.0] + dec)
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_major_formatter(FuncFormatter(_signed_decade))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)


def _path_panel(ax, tr, quantity, *, scale, ylabel, title, symlog=None, legend=False):
    r0 = np.asarray(F.PAPER_DISTANCES)
    fl = _lagrangian(tr, r0)
    y = np.asarray(getattr(fl, quantity)) * scale
    t = np.asarray(tr.t) * 1e6
    t0, t1 = _t_window(tr)
    for k, d in enumerate(r0):
        ax.plot(t, y[:, k], color=PATH_COLORS[k], label=f"$r_0$ = {d * 1e6:.0f} µm")
    _mark_phases(ax, tr)
    ax.set_xlim(t0 * 1e6, t1 * 1e6)
    if symlog is not None:
        _symlog_axis(ax, symlog, y[(t >= t0 * 1e6) & (t <= t1 * 1e6)])
    else:
        ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
    ax.set_xlabel("time $t$ (µs)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if legend:
        ax.legend(loc="best", frameon=False, ncol=1)


def _path_legend(fig, ax):
    """One legend for the path colours, below the panels."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="outside lower center",
        ncol=len(labels),
        frameon=False,
        title="Lagrangian particles starting at $r_0$ (dotted: time of $R_{max}$; "
        "dashed: first collapse)",
        title_fontsize=7.5,
    )


def _fig1(trs, path, dpi):
    fig = _figure(10.5, 3.6)
    axs = fig.subplots(1, 3)
    forcing = trs[("agarose-0.3", "qlkv")].bubble.forcing
    tt = np.linspace(-0.2e-6, 1.4e-6, 801)
    pf = np.asarray(forcing.pressure(tt))
    axs[0].plot(tt * 1e6, pf / 1e6, color="k")
    axs[0].axhline(0, color="0.6", lw=0.6)
    axs[0].set_xlabel("time $t$ (µs)")
    axs[0].set_ylabel("acoustic pressure $p_f$ (MPa)")
    axs[0].set_title("(a) single-cycle histotripsy pulse")
    for gel, model in CASES:
        tr = trs[(gel, model)]
        ph = _phases(tr)
        t = np.asarray(tr.t) - float(ph.t_max)
        R = np.asarray(tr.R)
        ls = "-" if model == "qlkv" else "--"
        lab = f"{GEL_LABEL[gel]}, {MODEL_LABEL[model]}"
        axs[1].plot(t * 1e6, R * 1e6, ls, color=GEL_COLOR[gel], label=lab)
        axs[2].plot(t / float(ph.rayleigh_time), R / float(ph.R_max), ls, color=GEL_COLOR[gel])
    axs[1].set_xlabel(r"$t - t_{R_{max}}$ (µs)")
    axs[1].set_ylabel("bubble radius $R$ (µm)")
    axs[1].set_title("(b) radius, shifted so that $R_{max}$ is at $t = 0$")
    axs[1].set_xlim(-14, 26)
    axs[1].set_ylim(0, None)
    axs[2].set_xlabel(r"$(t - t_{R_{max}})\,/\,t_{Rc}$")
    axs[2].set_ylabel(r"$R / R_{max}$")
    axs[2].set_title(r"(c) scaled, $t_{Rc} = 0.915\,R_{max}\sqrt{\rho/P_0}$")
    axs[2].set_xlim(-1.1, 1.9)
    axs[2].set_ylim(0, 1.05)
    for x in (-1.0, 1.0):
        axs[2].axvline(x, color="0.6", lw=0.6, ls=":")
    axs[2].text(1.02, 0.9, "Rayleigh\ncollapse\ntime", fontsize=6.5, color="0.4", va="top")
    handles, labels = axs[1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, frameon=False)
    _save(fig, path, dpi)


def _label_paths(ax, x, ys, labels, span):
    """Label curves at their right end, merging labels closer than 4 % of `span`."""
    order = np.argsort(ys)
    groups = []
    for i in order:
        if groups and ys[i] - ys[groups[-1][-1]] < 0.04 * span:
            groups[-1].append(i)
        else:
            groups.append([i])
    for g in groups:
        txt = ", ".join(labels[i] for i in sorted(g))
        ax.text(
            x,
            max(ys[i] for i in g) + 0.005 * span,
            txt,
            fontsize=6.5,
            ha="right",
            va="bottom",
            color="k",
        )


def _stress_map(ax, tr, n_r, title):
    from matplotlib.colors import SymLogNorm

    t0, t1 = _t_window(tr)
    t = np.asarray(tr.t)
    # About 3 time columns per output pixel column is plenty for the map: keep the samples
    # nearest to an even grid (the dense onset/collapse windows are thinned, not lost).
    grid = np.linspace(t0, t1, 4 * n_r)
    keep = np.zeros(t.shape, bool)
    keep[np.unique(np.clip(np.searchsorted(t, grid), 0, t.size - 1))] = True
    keep &= t <= t1
    r = np.linspace(0.0, 200e-6, n_r)
    fe = _eulerian(tr, r)
    tau = np.ma.masked_invalid(np.asarray(fe.radial_stress)[keep] / 1e6)
    norm = SymLogNorm(linthresh=1e-3, linscale=0.5, vmin=-10.0, vmax=10.0, base=10)
    ax.set_facecolor("0.8")
    m = ax.pcolormesh(
        t[keep] * 1e6, r * 1e6, tau.T, norm=norm, cmap="RdBu_r", shading="nearest", rasterized=True
    )
    ax.plot(t[keep] * 1e6, np.asarray(tr.R)[keep] * 1e6, color="k", lw=1.0)
    paths = np.asarray(_path(tr, np.asarray(F.PAPER_DISTANCES)))[keep]
    for k in range(len(F.PAPER_DISTANCES)):
        ax.plot(t[keep] * 1e6, paths[:, k] * 1e6, color="k", lw=0.7, ls="--")
    _label_paths(
        ax, t1 * 1e6 * 0.995, paths[-1] * 1e6, [f"{d * 1e6:.0f}" for d in F.PAPER_DISTANCES], 200.0
    )
    ax.set_xlim(t0 * 1e6, t1 * 1e6)
    ax.set_ylim(0, 200)
    ax.set_xlabel("time $t$ (µs)")
    ax.set_ylabel("radial position $r$ (µm)")
    ax.set_title(title)
    return m


def _fig_total(trs, model, path, dpi, n_r):
    fig = _figure(9.6, 7.0)
    axs = fig.subplots(2, 2)
    mappable = None
    for j, gel in enumerate(("agarose-0.3", "agarose-1.0")):
        tr = trs[(gel, model)]
        lab = f"{GEL_LABEL[gel]}, {MODEL_LABEL[model]}"
        mappable = _stress_map(
            axs[0, j], tr, n_r, f"({'ab'[j]}) total stress $\\tau_{{rr}}(r, t)$: {lab}"
        )
        _path_panel(
            axs[1, j],
            tr,
            "radial_stress",
            scale=1e-6,
            ylabel=r"$\tau_{rr}$ along the paths (MPa)",
            title=f"({'cd'[j]}) total stress along the paths: {lab}",
            symlog=1e-3,
        )
    assert mappable is not None  # set by the loop's two panels
    cb = fig.colorbar(mappable, ax=axs[0, :], shrink=0.95, pad=0.01)
    from matplotlib.ticker import FuncFormatter

    dec = [10.0**k for k in range(1, -4, -1)]
    cb.set_ticks(sorted([-d for d in dec] + [0.0] + dec))
    cb.ax.yaxis.set_major_formatter(FuncFormatter(_signed_decade))
    cb.set_label(r"$\tau_{rr}$ (MPa); > 0 tension, < 0 compression")
    axs[0, 0].text(
        0.01,
        0.98,
        "dashed: particle paths, labelled by $r_0$ (µm)\n"
        "solid: bubble wall $R(t)$; grey: inside the bubble",
        transform=axs[0, 0].transAxes,
        fontsize=6.5,
        va="top",
        ha="left",
        bbox=dict(fc="white", ec="none", alpha=0.75, pad=1.5),
    )
    _path_legend(fig, axs[1, 0])
    _save(fig, path, dpi)


def _fig_paths(trs, quantity, path, dpi, *, scale, ylabel, name, symlog):
    fig = _figure(10.0, 3.9)
    axs = fig.subplots(1, 2)
    for j, gel in enumerate(("agarose-0.3", "agarose-1.0")):
        tr = trs[(gel, "qlkv")]
        _path_panel(
            axs[j],
            tr,
            quantity,
            scale=scale,
            ylabel=ylabel,
            title=f"({'ab'[j]}) {name}: {GEL_LABEL[gel]}, QLKV",
            symlog=symlog,
        )
    _path_legend(fig, axs[0])
    _save(fig, path, dpi)


def _fig8(trs, distances, path, dpi, n_r0):
    fig = _figure(6.8, 5.2)
    ax = fig.subplots()
    r0 = np.geomspace(3e-6, 500e-6, n_r0)
    lo, hi = 4e-6, 30e-6
    r0i = np.geomspace(lo, hi, max(n_r0 // 2, 40))
    curves = {c: np.asarray(_max_compressive(trs[c], r0)) / 1e6 for c in CASES}
    zoom = {c: np.asarray(_max_compressive(trs[c], r0i)) / 1e6 for c in CASES}
    ymin = min(v[-1] for v in curves.values())
    ymax = max(v[0] for v in curves.values())
    ax.set_xlim(r0[0] * 1e6, r0[-1] * 1e6)
    ax.set_ylim(ymin / 30, ymax * 3)
    ins = ax.inset_axes((0.08, 0.1, 0.42, 0.42))
    for gel, model in CASES:
        tr = trs[(gel, model)]
        ls = "-" if model == "qlkv" else "--"
        lab = f"{GEL_LABEL[gel]}, {MODEL_LABEL[model]}"
        ax.loglog(r0 * 1e6, curves[(gel, model)], ls, color=GEL_COLOR[gel], label=lab)
        ins.loglog(r0i * 1e6, zoom[(gel, model)], ls, color=GEL_COLOR[gel])
        d = distances[(gel, model)]
        if np.isfinite(d):
            sd = float(_max_compressive(tr, np.asarray([d]))[0]) / 1e6
            mk = "o" if model == "qlkv" else "s"
            for a in (ax, ins):
                a.plot(d * 1e6, sd, mk, mfc="white", mec=GEL_COLOR[gel], ms=5, mew=1.2, zorder=5)
    ax.set_xlabel(r"starting distance from the bubble centre $r_0$ (µm)")
    ax.set_ylabel("maximum compressive stress over the run (MPa)")
    ax.set_title(
        "Maximum compressive stress vs starting distance\n"
        "(markers: elastic-to-viscous transition distances)"
    )
    ax.legend(frameon=False, loc="upper right")
    rows = ["transition distance $r_0^*$:"] + [
        f"{GEL_LABEL[g]}, {MODEL_LABEL[m]}: {distances[(g, m)] * 1e6:.1f} µm" for g, m in CASES
    ]
    ax.text(0.97, 0.74, "\n".join(rows), transform=ax.transAxes, ha="right", va="top", fontsize=7.5)
    ax.grid(True, which="major", lw=0.4, color="0.88")
    ins.set_xlim(lo * 1e6, hi * 1e6)
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    ins.xaxis.set_major_locator(FixedLocator([4, 6, 8, 10, 15, 20, 30]))
    ins.xaxis.set_major_formatter(FuncFormatter(lambda v, _p: f"{v:g}"))
    ins.xaxis.set_minor_formatter(NullFormatter())
    ins.yaxis.set_major_formatter(FuncFormatter(lambda v, _p: f"{v:g}"))
    ins.set_xlabel("$r_0$ (µm)", fontsize=6.5, labelpad=1)
    ins.set_ylabel("MPa", fontsize=6.5, labelpad=1)
    ins.set_ylim(
        min(v.min() for v in zoom.values()) * 0.8, max(v.max() for v in zoom.values()) * 1.25
    )
    ins.set_title("transition region", fontsize=7)
    ins.tick_params(labelsize=6.5, which="both")
    ins.grid(True, which="both", lw=0.3, color="0.9")
    ax.indicate_inset_zoom(ins, edgecolor="0.5")
    _save(fig, path, dpi)


# ---------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------
def outputs(out_dir) -> list[str]:
    """The paths `main` writes in `out_dir`."""
    return [os.path.join(out_dir, f) for f in FIGURES + TABLES]


def main(out_dir, *, quick: bool = False, force: bool = False, verbose: bool = True) -> dict:
    """Regenerate every figure of the paper and the two tables in `out_dir`.

    **Arguments:**

    - `out_dir`: output folder (created if needed).
    - `quick`: coarser maps, fewer distances and lower resolution PNGs (same simulations):
      for tests and previews.
    - `force`: overwrite existing outputs; otherwise an existing output raises
      `FileExistsError` before anything is computed.
    - `verbose`: print progress and the numbers.

    Needs float64 (`jax.config.update("jax_enable_x64", True)`, which the CLI does).
    **Returns:** the summary dict also written to `summary.json`.
    """
    matplotlib = require_matplotlib("imrax.paper.main (imrax reproduce)")
    paths = outputs(out_dir)
    existing = [p for p in paths if os.path.exists(p)]
    if existing and not force:
        raise FileExistsError(
            f"{len(existing)} output(s) already exist in {out_dir} (e.g. {existing[0]}); "
            "pass force=True (--force) to overwrite them."
        )
    os.makedirs(out_dir, exist_ok=True)
    log = print if verbose else (lambda *a, **k: None)
    start = time.perf_counter()

    trs = {}
    for gel, model in CASES:
        t0 = time.perf_counter()
        trs[(gel, model)] = simulate_case(gel, model)
        log(f"simulated {gel}-{model:5s} in {time.perf_counter() - t0:5.1f} s")

    summary = {f"{g}-{m}": case_summary(trs[(g, m)]) for g, m in CASES}
    distances = {(g, m): summary[f"{g}-{m}"]["transition_distance_m"] for g, m in CASES}

    with open(os.path.join(out_dir, "transition_distances.csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["gel", "model", "distance_um"])
        for gel, model in CASES:
            w.writerow([gel, model, f"{distances[(gel, model)] * 1e6:.4f}"])
    meta = {
        "description": "imrax reproduction of Mancia et al. (2021), Table I cases, energy-"
        "equation gas, Keller-Miksis wall. SI units; stresses are radial deviatoric, "
        "compressive/tensile maxima are positive magnitudes over the saved samples.",
        "t_end_s": T_END,
        "n_save": N_SAVE,
    }
    with open(os.path.join(out_dir, "summary.json"), "w") as fh:
        json.dump({"meta": meta, "cases": summary}, fh, indent=2)

    dpi = 90 if quick else 150
    n_r = 120 if quick else 400
    n_r0 = 40 if quick else 160
    d = os.path.join
    # (no change to the caller's matplotlib settings)
    with matplotlib.rc_context(_RC):  # pyright: ignore[reportArgumentType] - matplotlib's stubs want Literal rc keys
        _fig1(trs, d(out_dir, FIGURES[0]), dpi)
        _fig_total(trs, "qlkv", d(out_dir, FIGURES[1]), dpi, n_r)
        _fig_paths(
            trs,
            "elastic_stress",
            d(out_dir, FIGURES[2]),
            dpi,
            scale=1e-6,
            ylabel=r"elastic stress $\tau^E_{rr}$ (MPa)",
            name="elastic stress",
            symlog=1e-3,
        )
        _fig_paths(
            trs,
            "viscous_stress",
            d(out_dir, FIGURES[3]),
            dpi,
            scale=1e-6,
            ylabel=r"viscous stress $\tau^V_{rr}$ (MPa)",
            name="viscous stress",
            symlog=1e-3,
        )
        _fig_paths(
            trs,
            "radial_strain",
            d(out_dir, FIGURES[4]),
            dpi,
            scale=1.0,
            ylabel=r"Hencky radial strain $E_{rr}$ (–)",
            name="radial strain",
            symlog=None,
        )
        _fig_paths(
            trs,
            "radial_strain_rate",
            d(out_dir, FIGURES[5]),
            dpi,
            scale=1.0,
            ylabel=r"radial strain rate $\dot E_{rr}$ (1/s)",
            name="radial strain rate",
            symlog=1e3,
        )
        _fig_total(trs, "nh", d(out_dir, FIGURES[6]), dpi, n_r)
        _fig8(trs, distances, d(out_dir, FIGURES[7]), dpi, n_r0)

    log("")
    log("transition distances (elastic -> viscous):")
    for gel, model in CASES:
        log(f"  {gel:12s} {model:5s} {distances[(gel, model)] * 1e6:8.3f} um")
    log("")
    for name, s in summary.items():
        log(
            f"{name}: R_max {s['R_max_m'] * 1e6:.2f} um at {s['t_Rmax_s'] * 1e6:.3f} us, "
            f"collapse {s['t_collapse_s'] * 1e6:.3f} us, growth {s['growth_duration_s'] * 1e6:.3f}"
            f" us, collapse {s['collapse_duration_s'] * 1e6:.3f} us (ratio "
            f"{s['collapse_to_growth_ratio']:.4f}; scaled {s['growth_duration_scaled']:.4f} / "
            f"{s['collapse_duration_scaled']:.4f}); at 10 um: compressive "
            f"{s['max_compressive_stress_Pa'] / 1e6:.4f} MPa, tensile "
            f"{s['max_tensile_stress_Pa'] / 1e6:.4f} MPa"
        )
    log(f"\nwrote {len(paths)} files to {out_dir} in {time.perf_counter() - start:.1f} s")
    return summary
