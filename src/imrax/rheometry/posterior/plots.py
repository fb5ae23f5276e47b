"""The corner plot of a posterior's draws."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..._extras import require_matplotlib
from .priors import _LABELS, _UNITS, _base_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure


class _Draws(Protocol):
    """What the plot reads of a [`imrax.rheometry.posterior.Posterior`][] (which imports
    this module for its `plot_corner` method)."""

    @property
    def names(self) -> tuple: ...
    @property
    def draws(self) -> dict: ...
    @property
    def laplace(self) -> dict: ...
    @property
    def level(self) -> float: ...
    @property
    def n_chains(self) -> int: ...
    @property
    def n_draws(self) -> int: ...
    def interval(self, name: str, level: float | None = None) -> tuple[float, float]: ...
    def _name(self, name: str) -> str: ...


__all__ = ["plot_corner"]


#: Display units of the corner plot: SI unit -> (factor, label).
_DISPLAY: Mapping[str, tuple[float, str]] = MappingProxyType({"m": (1e6, "um"), "s": (1e6, "us")})


def plot_corner(
    posterior: _Draws,
    path: str | os.PathLike | None = None,
    *,
    names: Sequence[str] | None = None,
    truth: Mapping[str, float] | None = None,
    bins: int = 30,
    max_points: int = 4000,
) -> Figure:
    """A corner plot of the draws: histograms on the diagonal (median and equal-tailed
    interval dashed, the Laplace interval dotted, where it falls inside the draws' range),
    the draws of every pair below it; log axes for positive parameters spanning more than
    a factor of 3; radii in um, times in us.

    **Arguments:**

    - `posterior`: a [`imrax.rheometry.posterior.Posterior`][].
    - `path`: image file to write (e.g. `corner.png`); default none.
    - `names`: the parameters to show (default all).
    - `truth`: `{name: value}` (SI) to mark in green (e.g. a synthetic record's truth).
    - `bins`: histogram bins; `max_points`: scatter points at most (thinned evenly).

    **Returns:** the matplotlib `Figure` (its lines are at the displayed values: the SI
    values times the display factor).
    """
    require_matplotlib("the corner plot")
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    names = list(posterior.names if names is None else [posterior._name(n) for n in names])
    k = len(names)
    if k == 0:
        raise ValueError("`names` must name at least one parameter.")
    unit = {n: _UNITS.get(_base_name(n), "") for n in names}
    scale = {n: _DISPLAY.get(unit[n], (1.0, unit[n]))[0] for n in names}
    shown = {n: _DISPLAY.get(unit[n], (1.0, unit[n]))[1] for n in names}
    flat = {n: scale[n] * np.ravel(posterior.draws[n]) for n in names}
    logax = {n: bool(np.all(flat[n] > 0) and np.max(flat[n]) > 3 * np.min(flat[n])) for n in names}

    def limits(n):
        lo, hi = float(np.min(flat[n])), float(np.max(flat[n]))
        if logax[n]:
            f = (hi / lo) ** 0.05
            return lo / f, hi * f
        pad = 0.05 * (hi - lo) if hi > lo else max(abs(lo) * 1e-3, 1e-300)
        return lo - pad, hi + pad

    lim = {n: limits(n) for n in names}
    step = max(1, flat[names[0]].size // int(max_points))
    fig = Figure(figsize=(2.2 * k + 0.6, 2.2 * k + 0.6), layout="constrained")
    axes = fig.subplots(k, k, squeeze=False)
    truth = {} if truth is None else {posterior._name(a): v for a, v in truth.items()}

    def label(n):
        base = _base_name(n)
        return (
            _LABELS.get(base, base)
            + n[len(n.split("[")[0]) :]
            + (f" [{shown[n]}]" if shown[n] not in ("", "-") else "")
        )

    for i, ni in enumerate(names):
        for j, nj in enumerate(names):
            ax = axes[i, j]
            if j > i:
                ax.set_axis_off()
                continue
            if i == j:
                x = flat[ni]
                lo_, hi_ = lim[ni]
                edges = (
                    np.geomspace(x.min(), x.max(), bins + 1)
                    if logax[ni]
                    else np.linspace(x.min(), x.max(), bins + 1)
                )
                if x.max() > x.min():
                    ax.hist(x, bins=edges, color="0.35", histtype="stepfilled", alpha=0.6)
                lo, hi = posterior.interval(ni)
                for v in (lo, float(np.median(posterior.draws[ni])), hi):
                    ax.axvline(scale[ni] * v, color="C0", ls="--", lw=1)
                lap = posterior.laplace.get(ni)
                if lap is not None:
                    for v in lap[1:]:
                        if np.isfinite(v):
                            ax.axvline(scale[ni] * v, color="C3", ls=":", lw=1.2)
                if ni in truth:
                    ax.axvline(scale[ni] * truth[ni], color="C2", lw=1.2)
                ax.set_yticks([])
            else:
                ax.scatter(
                    flat[nj][::step], flat[ni][::step], s=2, color="0.2", alpha=0.3, rasterized=True
                )
                if nj in truth and ni in truth:
                    ax.plot(scale[nj] * truth[nj], scale[ni] * truth[ni], "s", color="C2", ms=4)
                if logax[ni]:
                    ax.set_yscale("log")
                ax.set_ylim(*lim[ni])
            if logax[nj]:
                ax.set_xscale("log")
            ax.set_xlim(*lim[nj])
            for axis, n in ((ax.xaxis, nj), (ax.yaxis, ni)):
                if logax[n]:
                    axis.set_minor_formatter(NullFormatter())
            ax.tick_params(labelsize=7)
            if i == k - 1:
                ax.set_xlabel(label(nj))
                ax.tick_params(axis="x", labelrotation=45)
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(label(ni))
            elif i != j:
                ax.set_yticklabels([])
    fig.suptitle(
        f"posterior: {posterior.n_chains} chains x {posterior.n_draws} draws; "
        f"dashed: median and {100 * posterior.level:g} % interval, dotted: Laplace"
    )
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
