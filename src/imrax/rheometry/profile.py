r"""Profile-likelihood intervals: honest where the misfit is not a parabola.

The Laplace interval ([`imrax.rheometry.laplace`][]) reads the curvature of the misfit at
its optimum. Along a curved valley (QLKV's $G$-$\alpha$) or near a bound it is too narrow
on one side and too wide on the other. The profile interval reads the misfit itself: for a
quantity $\psi = c^\top z$ (a parameter, or a log-linear combination such as
$G\alpha^{0.87}\mu^{0.43}$, in the fit's unconstrained coordinates $z$) it fixes $\psi$ at
each point of a grid and re-fits every other direction,

$$D(\psi) = \frac{\min_{c^\top z = \psi} \lVert r(z)\rVert^2 - \lVert r(\hat z)\rVert^2}
{\hat\sigma^2}, \qquad \hat\sigma^2 = \frac{\lVert r(\hat z)\rVert^2}{N - p},$$

and the $100\,\ell$ % interval is where $D(\psi) \le t^2_{N-p}$, with $t_{N-p}$ the
Student-$t$ quantile at $(1 + \ell)/2$ (for a misfit linear in $z$, $D$ is exactly
$((\psi - \hat\psi)/s_\psi)^2$ and the interval is the Laplace one; the threshold is the
$F_{1,N-p}$ quantile, which is the $\chi^2_1$ one, 3.84, for many frames). The re-fits
are the inversion engine's Levenberg-Marquardt on the subspace $c^\top z = \psi$
([`imrax.rheometry.engine.Subspace`][]), the grid points of a pass in one vmapped program
on an accelerator (one at a time on a CPU, where a vmapped batch costs its slowest
point's steps for every point), each started at the quadratic model's conditional
optimum. The crossing of the threshold is
interpolated in the signed root $\operatorname{sign}(\psi - \hat\psi)\sqrt{D}$, which is
linear in $\psi$ for a parabola.

The interval is the hull of the confidence set $\{\psi: D(\psi) \le t^2\}$: a second
basin of the misfit (QLKV's $\alpha \to 0$, neo-Hookean, branch, which fits a record at
large stretch about as well) widens it, where the Laplace interval, read at one optimum,
cannot. The grid spans $\pm$`span` Laplace standard errors of $\psi$; a side whose
confidence set reaches the grid's end is extended (`extend` times, doubling), never beyond
`max_z` from the optimum in $z$ (a factor $e^{\pm 6.9} \approx 10^{\pm 3}$ for a log
parameter): a side the set still reaches there is reported as not bounded by the data
(`lower_bounded` / `upper_bounded` false), the honest answer for a parameter the record
does not identify. A crossing between two grid points far apart in $D$ is resolved by
more points between them. Every re-fit is then re-run from its neighbour's solution nearer
the optimum (continuation), keeping the lower misfit, until a round changes nothing (a point
whose start did not change is not run again): from
the quadratic model's start alone a re-fit along a curved valley can stop in a worse local
optimum, which makes the profile rugged and the interval too narrow.

```python
from imrax.rheometry.profile import profile
prof = profile(fit, "mu")                   # one parameter
prof = profile(fit, "elastic")              # the best-identified G-alpha-R0 combination
prof = profile(fit, {"G": 1, "alpha": 0.87})
print(prof.lower, prof.upper); prof.plot("profile.png")
```
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._extras import require_matplotlib
from .._progress import ProfileProgress, Progress
from ..gel import AbstractGel, QuadraticKelvinVoigt
from . import engine
from .engine import LevenbergMarquardt, Subspace
from .problem import Misfit
from .transforms import LABELS, UNITS, LogTransform, canonical_name

if TYPE_CHECKING:
    from .result import FitResult

__all__ = [
    "ElasticPressure",
    "Profile",
    "profile",
    "profile_all",
    "valley_points",
    "valley_profile",
    "valley_starts",
]


class ElasticPressure(eqx.Module):
    r"""The gel's elastic pressure at a radius $R$: $p_E(R) = -J_E(R_0/R)$ [Pa], the
    elastic term of the wall equation there (QLKV, or neo-Hookean: $\alpha = 0$; an
    $\alpha$ not fitted is the model template's); at the maximum radius, the quantity of
    [`imrax.rheometry.Uncertainty.elastic_pressure_at_max`][]. Give it as `what` to
    [`imrax.rheometry.profile.profile`][], or evaluate it on a posterior's draws with
    `value` ([`imrax.rheometry.posterior.sample`][] reports it at the record's maximum
    radius).

    Where a record identifies neither $G$ nor $\alpha$ (QLKV on the 5 Mfps, 1 % design:
    Cramer-Rao 184 % and 215 %), the misfit's valley is a curve on which $G$ changes by a
    factor 100 and $\alpha$ by 4000, and no power law $G\alpha^aR_0^b$ stays constant
    along it: one fitted at a point of the valley is largest there and falls either side.
    The elastic pressure at the maximum radius is what stays constant: on one draw of
    that design its posterior is 2.6 % wide either side ($\ln$-width 0.10) where
    $G\alpha^{0.78}R_0^{-0.86}$'s is a factor 13 (docs/rheometry.md). $\ln p_E$ is
    $\ln G$ plus a function of $\alpha$ and $R_0$, so its profile re-fits on a curved set
    ([`imrax.rheometry.engine.Subspace`][] `curve`).

    **Arguments:** `radius` [m], the radius at which it is taken; default (`None`)
    the record's largest radius. Fix it (for example to a design's $R_{max}$) to compare
    the same quantity across records.
    """

    radius: float | None = None

    def __check_init__(self):
        if self.radius is not None and not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"`radius` must be a positive radius in m, got {self.radius!r}.")

    def value(
        self, params: dict, radius: float | None = None, gel: AbstractGel | None = None
    ) -> jax.Array:
        """$p_E$ [Pa] of physical parameters `params` (`shear_modulus`, `R0` and the gel's
        other elastic parameters; arrays broadcast, e.g. a posterior's draws), from the
        gel's own $J_E$ (`gel.elastic_integral`): `gel` is the fit's gel (its values of
        parameters `params` lacks are used), default the quadratic law (QLKV; neo-Hookean
        where `stiffening` is not given)."""
        R = self.radius if radius is None else radius
        if R is None:
            raise ValueError("`radius`: give the radius at which p_E is taken [m].")
        g = _with_values(_QLKV_FORM if gel is None else gel, params)
        return -g.elastic_integral(jnp.asarray(R), jnp.asarray(params["R0"]))

    def resolve(self, fit: FitResult) -> float:
        """The radius for `fit`: `radius`, or the record's largest radius."""
        if self.radius is not None:
            return float(self.radius)
        if not isinstance(fit.misfit, Misfit):
            raise ValueError(
                "ElasticPressure(radius=None) takes the radius from a fit of one record; give "
                "`radius` for a fit of several."
            )
        return float(fit.misfit.R_scale)

    def label(self, radius: float) -> str:
        return f"p_E(R={radius * 1e6:.4g} um)"

    def laplace(self, fit: FitResult, level: float = 0.95) -> tuple[float, float]:
        r"""The Laplace interval of $p_E$ [Pa]: $\ln p_E$ linearised at the optimum (its
        gradient in $z$ against the fit's covariance), at `level`."""
        unc = fit.uncertainty(level)
        _, c, psi, _ = _pressure_curve(fit, self, np.asarray(fit.z, dtype=np.float64))
        se = float(np.sqrt(max(c @ unc.cov_z @ c, 0.0)))
        q = float(unc.quantile)
        with np.errstate(over="ignore"):
            return float(np.exp(psi - q * se)), float(np.exp(psi + q * se))


#: $J_E$ of the quadratic law at $G = 1$, $\alpha = 0$ (values set per call).
_QLKV_FORM = QuadraticKelvinVoigt(1.0, 0.0, 0.0)


def _with_values(gel, values: dict):
    """`gel` with the values of `values` it has a parameter for (traceable; no checks)."""
    names = [n for n in type(gel).fitted or () if n in values]
    if not names:
        return gel
    return eqx.tree_at(
        lambda g: [getattr(g, n) for n in names], gel, [jnp.asarray(values[n]) for n in names]
    )


class _PressureCurve(eqx.Module):
    r"""$z_k$ ($\ln G$) reset so that $\ln p_E = z_k + g(z)$ keeps its value at the
    origin: $g = \ln(-J_E/G)$ from the gel's own $J_E$ (`gel.elastic_integral`, linear in
    $G$), a function of the gel's other fitted parameters and $\ln R_0$."""

    k: int = eqx.field(static=True)
    i_r: int = eqx.field(static=True)
    others: tuple[tuple[str, int], ...] = eqx.field(static=True)
    transforms: tuple
    gel: AbstractGel  # the fit's gel (its held values)
    radius: jnp.ndarray
    g0: jnp.ndarray

    def g(self, z):
        values = {"shear_modulus": 1.0}
        for (name, i), tr in zip(self.others, self.transforms):
            values[name] = tr.forward(z[..., i])
        gel = _with_values(self.gel, values)
        h = -gel.elastic_integral(self.radius, jnp.exp(z[..., self.i_r]))
        return jnp.log(jnp.maximum(h, 1e-300))

    def __call__(self, z, origin):
        return z.at[self.k].set(origin[self.k] + self.g0 - self.g(z))


def _not_through_logs(fit) -> list[str]:
    """The parameters p_E needs (G and R0) not fitted through a log."""
    names = list(fit.names)
    log = {n for n, tr in zip(names, fit.space.transforms) if isinstance(tr, LogTransform)}
    return [n for n in ("shear_modulus", "R0") if n not in log]


def _gel(fit):
    """The gel of `fit`'s model template, or `None` (a fit without one)."""
    return getattr(getattr(fit.misfit, "bubble", None), "gel", None)


def _fixed_params(fit) -> dict | None:
    """The gel's declared parameters that `fit` does not fit, at the model template's
    values (`{"stiffening": alpha}` for QLKV with alpha held), `{}` when it fits them all;
    `None` for a gel without a fitted shear modulus (no elastic pressure) or a fit without a
    template."""
    gel = _gel(fit)
    fitted = getattr(type(gel), "fitted", None) or ()
    if gel is None or "shear_modulus" not in fitted:
        return None
    return {n: float(getattr(gel, n)) for n in fitted if n not in fit.names}


def _has_elastic_pressure(fit) -> bool:
    """Whether `fit` (one record of a gel with a shear modulus, G and R0 through logs) has
    an [`imrax.rheometry.profile.ElasticPressure`][] at its record's largest radius."""
    return (
        isinstance(fit.misfit, Misfit)
        and _fixed_params(fit) is not None
        and not _not_through_logs(fit)
    )


def _pressure_curve(fit, what: ElasticPressure, z_hat):
    """`(curve, gradient of ln p_E at z_hat, psi_hat, label)` for a fit of one record."""
    names = list(fit.names)
    if _fixed_params(fit) is None:
        raise ValueError(
            "`what`=ElasticPressure is defined for a fit of a gel with a shear modulus "
            "(one whose `parameters` declare `shear_modulus`)."
        )
    missing = _not_through_logs(fit)
    if missing:
        raise ValueError(
            f"`what`=ElasticPressure needs {missing[0]!r} fitted through a log (a fit of one "
            f"record with G and R0 free); fitted: {names}."
        )
    radius = what.resolve(fit)
    gel = _gel(fit)
    assert gel is not None  # `_fixed_params` found it
    own = [n for n in type(gel).fitted or () if n in names and n != "shear_modulus"]
    curve = _PressureCurve(
        k=names.index("shear_modulus"),
        i_r=names.index("R0"),
        others=tuple((n, names.index(n)) for n in own),
        transforms=tuple(fit.space.transforms[names.index(n)] for n in own),
        gel=gel,
        radius=jnp.asarray(radius),
        g0=jnp.asarray(0.0),
    )
    zj = jnp.asarray(z_hat)
    g0 = curve.g(zj)
    curve = eqx.tree_at(lambda c: c.g0, curve, g0)
    grad = np.asarray(jax.grad(lambda z: z[curve.k] + curve.g(z))(zj), dtype=np.float64)
    return curve, grad, float(z_hat[curve.k] + g0), what.label(radius)


class Profile(eqx.Module):
    """A profile likelihood and its interval (host-side; SI units).

    **Fields:**

    - `label`: what was profiled (`"mu"`, or `"G alpha^0.870"`); `exponents`: `{name: e}`
      of the quantity $\\psi = \\sum_k e_k z_k$ ($z$: the fit's unconstrained coordinates;
      a log-linear combination for log parameters).
    - `log`: whether $\\psi$ is a logarithm (the physical value is $e^\\psi$); otherwise it
      is the parameter through its own transform.
    - `psi`: the grid in $z$; `values`: the grid in physical units.
    - `deviance`: $D(\\psi)$ at each grid point; `ok`: whether that re-fit converged.
    - `threshold`: $t^2_{N-p}$ at `level`.
    - `estimate`: the value at the optimum; `lower`, `upper`: the interval (physical
      units); `lower_bounded`, `upper_bounded`: whether the data bound that side within
      the explored range (when not, the bound given is the end of the range).
    - `laplace`: `(lower, upper)`, the Laplace interval of the same quantity.
    - `z`: the re-fitted full parameter vector at each grid point, `(n, p)`.
    - `better_optimum`: a grid point whose misfit fell below the fit's (the fit had not
      converged; the profile is measured from the lower value).
    - `wall_time`: seconds.
    """

    label: str
    exponents: dict
    log: bool
    psi: np.ndarray
    values: np.ndarray
    deviance: np.ndarray
    ok: np.ndarray
    threshold: float
    level: float
    estimate: float
    lower: float
    upper: float
    lower_bounded: bool
    upper_bounded: bool
    laplace: tuple
    z: np.ndarray
    better_optimum: bool
    wall_time: float

    def as_dict(self) -> dict:
        """JSON-ready: the interval, whether each side is bounded, the Laplace interval."""
        return {
            "label": self.label,
            "exponents": dict(self.exponents),
            "method": "profile",
            "level": self.level,
            "estimate": self.estimate,
            "lower": self.lower,
            "upper": self.upper,
            "lower_bounded": self.lower_bounded,
            "upper_bounded": self.upper_bounded,
            "laplace_lower": self.laplace[0],
            "laplace_upper": self.laplace[1],
            "grid_points": int(self.psi.size),
            "failed_points": int(np.sum(~self.ok)),
            "wall_time_s": self.wall_time,
        }

    def contains(self, value: float) -> bool:
        return bool(self.lower <= value <= self.upper)

    def plot(self, path: str | os.PathLike | None = None, ax: Any = None) -> Any:
        """The signed root of the deviance against the value, the threshold and both
        intervals; written to `path` if given. Returns the matplotlib figure."""
        matplotlib = require_matplotlib("a profile plot")

        if ax is None and path is not None:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig = None
        if ax is None:
            fig, ax = plt.subplots(figsize=(5.2, 3.6), constrained_layout=True)
        x = self.values
        ok = self.ok
        ax.plot(x[ok], self.deviance[ok], "o-", color="C0", ms=3, label="profile $D$")
        if np.any(~ok):
            ax.plot(x[~ok], self.deviance[~ok], "x", color="C3", label="re-fit not converged")
        ax.axhline(
            self.threshold,
            color="0.4",
            lw=0.8,
            ls="--",
            label=f"threshold ({100 * self.level:g} %)",
        )
        ax.axvspan(self.lower, self.upper, color="C0", alpha=0.12, label="profile interval")
        for v in self.laplace:
            ax.axvline(v, color="C1", lw=1, ls=":")
        ax.plot([], [], color="C1", ls=":", label="Laplace interval")
        ax.axvline(self.estimate, color="k", lw=0.8)
        # the explored range (a Laplace bound far outside it is named, not drawn); a log
        # axis where it spans more than a decade
        lo, hi = float(np.min(x)), float(np.max(x))
        if self.log and hi / lo > 10:
            ax.set_xscale("log")
            pad = (hi / lo) ** 0.04
            ax.set_xlim(lo / pad, hi * pad)
        else:
            from matplotlib.ticker import MaxNLocator

            pad = 0.04 * (hi - lo)
            ax.set_xlim(lo - pad, hi + pad)
            ax.xaxis.set_major_locator(MaxNLocator(5))
        if self.laplace[0] < lo or self.laplace[1] > hi:
            ax.text(
                0.02,
                0.97,
                f"Laplace: [{self.laplace[0]:.3g}, {self.laplace[1]:.3g}]",
                transform=ax.transAxes,
                fontsize=7,
                va="top",
                color="C1",
            )
        unit = UNITS.get(self.label, "Pa" if self.label.startswith("p_E(") else "")
        ax.set_xlabel(LABELS.get(self.label, self.label) + (f" [{unit}]" if unit else ""))
        ax.set_ylabel(r"$D = \Delta\|r\|^2/\hat\sigma^2$")
        top = max(
            3 * self.threshold,
            float(np.nanmin([np.nanmax(np.where(ok, self.deviance, np.nan)), 4 * self.threshold])),
        )
        ax.set_ylim(0, top)
        ax.legend(fontsize=7, loc="upper right")
        if fig is not None and path is not None:
            fig.savefig(path, dpi=130)
        return fig if fig is not None else ax.figure


def _problem(fit):
    return engine.as_problem(fit.misfit) if isinstance(fit.misfit, Misfit) else fit.misfit


def _direction(fit, what, unc) -> tuple[np.ndarray, str, dict[str, float], bool]:
    """`(c, label, exponents, log)`: the profiled quantity as a vector in z."""
    names = fit.names
    space = fit.space
    log = {n for n, tr in zip(names, space.transforms) if isinstance(tr, LogTransform)}
    if isinstance(what, str) and what in ("elastic", "viscous"):
        comb = (
            unc.best_elastic_combination() if what == "elastic" else unc.best_viscous_combination()
        )
        if comb is None:
            raise ValueError(
                f"`what`={what!r}: this fit has no "
                f"{'shear modulus' if what == 'elastic' else 'viscosity'}."
            )
        return _direction(fit, comb["exponents"], unc)[:1] + (
            comb["label"],
            comb["exponents"],
            True,
        )
    if isinstance(what, str):
        name = canonical_name(what)
        if name not in names:
            raise ValueError(f"`what`={what!r} was not fitted; fitted: {names}.")
        c = np.zeros(len(names))
        c[names.index(name)] = 1.0
        return c, name, {name: 1.0}, name in log
    if isinstance(what, dict) and what:
        c = np.zeros(len(names))
        exps: dict[str, float] = {}
        for n, e in what.items():
            name = canonical_name(n)
            if name not in names:
                raise ValueError(f"`what`: {n!r} was not fitted; fitted: {names}.")
            if name not in log:
                raise ValueError(
                    f"`what`: {n!r} is not log-transformed; a combination is "
                    "log-linear (a product of powers of positive parameters)."
                )
            c[names.index(name)] = float(e)
            exps[name] = float(e)
        if len(exps) == 1 and abs(next(iter(exps.values())) - 1.0) < 1e-15:
            return _direction(fit, next(iter(exps)), unc)
        label = " ".join(
            LABELS.get(n, n) + ("" if abs(e - 1) < 1e-12 else f"^{e:.3f}") for n, e in exps.items()
        )
        return c, label, exps, True
    raise ValueError(
        "`what` must be a fitted parameter's name, 'elastic', 'viscous' or a "
        f"dict {{name: exponent}}; got {what!r}."
    )


def _to_physical(fit, c, psi, log):
    if log:
        with np.errstate(over="ignore"):
            return np.exp(psi)
    k = int(np.flatnonzero(c)[0])
    tr = fit.space.transforms[k]
    return np.asarray(tr.forward(jnp.asarray(psi)))


def _bracket(s, dev, thr, side):
    """`(inside, outside)` indices on one side of the optimum: the outermost grid point
    whose deviance is below `thr` (the confidence set is {D <= thr}, which a second basin
    of the misfit can widen), and the next point outward (None: the set reaches the end
    of the grid on that side)."""
    on = np.flatnonzero(np.sign(s) == side)
    on = on[np.argsort(np.abs(s[on]))]
    below = [j for j in on if dev[j] < thr]
    inside = below[-1] if below else int(np.argmin(np.abs(s)))
    outer = [j for j in on if abs(s[j]) > abs(s[inside])]
    return inside, (outer[0] if outer else None)


def _crossing(s, root, inside, outside, q):
    """Where the signed root crosses +-q between two grid points (linear interpolation)."""
    a, b = abs(root[inside]), abs(root[outside])
    if b == a:
        return s[outside]
    f = np.clip((q - a) / (b - a), 0.0, 1.0)
    return s[inside] + f * (s[outside] - s[inside])


def profile(
    fit: FitResult,
    what: str | dict | ElasticPressure,
    *,
    level: float = 0.95,
    n: int = 13,
    span: float | None = None,
    extend: int = 2,
    max_z: float = 6.9,
    max_iterations: int = 30,
    batch: int | None = None,
    starts: Any = None,
    progress: ProfileProgress | None = None,
) -> Profile:
    r"""The profile likelihood of one parameter or combination of a fit, and its interval.

    **Arguments:**

    - `fit`: a [`imrax.rheometry.FitResult`][] (one record or several).
    - `what`: a fitted parameter (`"mu"`, `"G"`, `"R0[trial_01]"`), `"elastic"` (the
      best-identified combination of $G$ with $\alpha$ and $R_0$), `"viscous"` ($\mu R_0^e$),
      `{name: exponent}` (a product of powers of log-transformed parameters), or an
      [`imrax.rheometry.profile.ElasticPressure`][] (the elastic pressure at a radius: what
      a record identifies where $G$ and $\alpha$ are not).
    - `level`: the interval's coverage.
    - `n`: grid points of the first pass (odd: one at the optimum).
    - `span`: the first pass covers $\pm$`span` Laplace standard errors (default
      $1.6\,t_{N-p}$, so that a parabola crosses the threshold inside it).
    - `extend`: passes that widen a side not yet bounded (each doubles that side's span).
    - `max_z`: the largest excursion from the optimum in $z$ (6.9: a factor 1000 for a log
      parameter).
    - `max_iterations`: Levenberg-Marquardt iterations per grid point.
    - `batch`: grid points re-fitted in one vmapped program. Default: every point of a
      pass (`n - 1`) on an accelerator, and 1 on a CPU: there a vmapped batch runs each
      of its points for as many solver steps and iterations as its slowest point needs
      (one point where the bubble oscillates fast made a batch of 12 cost 30 s); one
      point at a time made the five profiles of a draw of the coverage study
      (`inference/interval_coverage.py`) 2.0-2.3x cheaper, the elastic combination's
      2.3-5.5x.
    - `starts`: more starts for every re-fit of the first pass, `(k, p)` full parameter
      vectors in z (each moved onto the point's constraint), the lowest misfit kept: on a
      long flat valley (QLKV's $G$-$\alpha$ where the record identifies neither) a re-fit
      from the optimum stays on the optimum's stretch of it, and a constrained optimum
      elsewhere along it is missed, which narrows the interval
      ([`imrax.rheometry.profile.valley_starts`][] picks them from other profiles); an
      empty array is none.
    - `progress`: told of every re-fitted grid point (`profile_all` passes its own).

    **Returns:** a [`imrax.rheometry.profile.Profile`][].
    """
    import time

    if not 0 < level < 1:
        raise ValueError(f"`level` must lie in (0, 1), got {level!r}.")
    if int(n) < 3:
        raise ValueError(f"`n` must be at least 3 grid points, got {n!r}.")
    if not max_z > 0:
        raise ValueError(f"`max_z` must be positive, got {max_z!r}.")
    t0 = time.perf_counter()
    unc = fit.uncertainty(level)
    z_hat = np.asarray(fit.z, dtype=np.float64)
    curve = None
    if isinstance(what, ElasticPressure):
        # ln p_E = ln G + g(alpha, R0): the constraint is curved; the grid moves ln G and
        # `curve` keeps every re-fit on ln p_E = psi (c below: its gradient at the optimum)
        curve, c, psi_hat, label = _pressure_curve(fit, what, z_hat)
        exps, log = {}, True
        move = np.zeros_like(c)
        move[curve.k] = 1.0
    else:
        c, label, exps, log = _direction(fit, what, unc)
        psi_hat = float(c @ z_hat)
        move = c
    q = float(unc.quantile)
    thr = q * q
    if span is None:
        span = 1.6 * q
    se = float(np.sqrt(max(c @ unc.cov_z @ c, 0.0)))
    cc = float(move @ move)
    # the free directions: an orthonormal basis of the move's complement
    _, _, Vt = np.linalg.svd(move[None, :])
    B = Vt[1:].T  # (p, p - 1)
    # the quadratic model (Gauss-Newton) of the misfit at the optimum, for the starts
    J = np.asarray(fit.jacobian, dtype=np.float64)
    H = J.T @ J
    Hw = B.T @ H @ B
    rss0 = float(2 * fit.loss)
    s2 = rss0 / max(fit.dof, 1)
    step_cap = max_z / max(np.sqrt(cc), 1e-300)  # |delta psi| that moves z by max_z
    if not np.isfinite(se) or se <= 0:
        se = step_cap / span
    problem = _problem(fit)
    # each re-fit stops when the Gauss-Newton step left is below 0.05 standard errors in
    # every direction the data identify (it changes D by ~0.05^2); directions they do not
    # identify (a standard error above 1 in z) change D by less, and are not waited for
    solver = LevenbergMarquardt(rtol=1e-8, atol=1e-8, decrement_tol=0.05, identified_se=1.0)

    if batch is None:
        batch = 1 if jax.default_backend() == "cpu" else int(n) - 1
    if not isinstance(batch, (int, np.integer)) or batch < 1:
        raise ValueError(f"`batch` must be a positive integer, got {batch!r}.")
    batch = int(batch)  # every pass runs in batches of this size: one compiled program
    # the quadratic model's conditional optimum moves only the directions of c's complement
    # that the data identify (standard error below 1 in z): along an unidentified one it
    # would start the re-fit far out, where the solve can fail
    lam, V = np.linalg.eigh(Hw)
    keep = lam > s2
    Hinv = (V * np.where(keep, 1.0 / np.where(keep, lam, 1.0), 0.0)) @ V.T

    def origin(offsets):
        return z_hat[None, :] + offsets[:, None] * (move / cc)[None, :]

    def full(offsets, ws):
        """The re-fitted full parameter vectors (on the curve, if any)."""
        z = origin(offsets) + ws @ B.T
        if curve is None:
            return z
        return np.asarray(jax.vmap(curve)(jnp.asarray(z), jnp.asarray(origin(offsets))))

    def predicted(offsets):
        d = origin(offsets) - z_hat[None, :]
        return -(Hinv @ (B.T @ H @ d.T)).T

    def run(offsets, w0):
        """Re-fit at psi_hat + offsets from `w0`: the misfit, full z and free coordinates
        per point, and whether each re-fit converged."""
        m = offsets.size
        pad = -m % batch
        offsets = np.concatenate([offsets, np.full(pad, offsets[-1])])
        w0 = np.concatenate([w0, np.repeat(w0[-1:], pad, axis=0)])
        origins = origin(offsets)
        rss, ws, ok = [], [], []
        for i in range(0, offsets.size, batch):
            sub = Subspace(
                problem=problem,
                origin=jnp.asarray(origins[i : i + batch]),
                basis=jnp.asarray(B),
                curve=curve,
            )
            sol = engine.solve(
                sub, jnp.asarray(w0[i : i + batch]), solver=solver, max_iterations=max_iterations
            )
            r = np.asarray(sol.residuals, dtype=np.float64).reshape(batch, -1)
            rss.append(np.sum(r**2, axis=1))
            ws.append(np.asarray(sol.z))
            ok.append(np.asarray(sol.ok))
            if progress is not None:
                progress.point(max(0, min(batch, m - i)))
        rss = np.concatenate(rss)[:m]
        rss = np.where(np.isfinite(rss), rss, np.inf)
        return rss, np.concatenate(ws)[:m], np.concatenate(ok)[:m]

    def repair(offsets, rss, ws, ok, last, rounds=4):
        """Continuation: re-run every re-fit from its neighbour nearer the optimum (the
        optimum itself for the innermost), keeping what lowers its misfit, until a round
        changes nothing. A re-fit from the quadratic model's start can converge to a
        worse local optimum of a curved valley (a rugged profile); the neighbour's
        solution, a small step away on the same constraint path, is the better start.
        `last` holds the start each point was last run from: a re-fit is deterministic,
        so a point whose start has not changed since is not run again."""
        for _ in range(rounds):
            starts = []
            for j in range(offsets.size):
                side = np.sign(offsets[j])
                inner = np.flatnonzero(
                    (np.sign(offsets) == side)
                    & np.isfinite(rss)
                    & (np.abs(offsets) < abs(offsets[j]))
                )
                starts.append(
                    ws[inner[np.argmax(np.abs(offsets[inner]))]]
                    if inner.size
                    else np.zeros(B.shape[1])
                )
            starts = np.asarray(starts)
            idx = np.flatnonzero((offsets != 0) & ~np.all(starts == last, axis=1))
            if idx.size == 0:
                break
            r2, w2, ok2 = run(offsets[idx], starts[idx])
            last[idx] = starts[idx]
            better = r2 < rss[idx] - 0.01 * s2  # lowers D by more than 0.01
            rss[idx] = np.where(better, r2, rss[idx])
            ws[idx] = np.where(better[:, None], w2, ws[idx])
            ok[idx] = np.where(better, ok2, ok[idx])
            if not np.any(better):
                break
        return rss, ws, ok, last

    extra = np.zeros((0, z_hat.size)) if starts is None else np.asarray(starts, dtype=float)
    if extra.size == 0:  # none (`valley_starts` of nothing)
        extra = np.zeros((0, z_hat.size))
    if extra.ndim != 2 or extra.shape[1] != z_hat.size or not np.all(np.isfinite(extra)):
        raise ValueError(
            f"`starts` must be a finite (k, {z_hat.size}) array of parameter vectors in z, "
            f"got shape {extra.shape}."
        )

    def measure(offsets):
        w0 = predicted(offsets)
        rss, ws, ok = run(offsets, w0)
        for z_s in extra:  # the start moved onto each point's constraint
            w_s = np.repeat((B.T @ (z_s - z_hat))[None, :], offsets.size, axis=0)
            r2, w2, ok2 = run(offsets, w_s)
            better = r2 < rss
            rss = np.where(better, r2, rss)
            ws = np.where(better[:, None], w2, ws)
            ok = np.where(better, ok2, ok)
        return repair(offsets, rss, ws, ok, w0.copy())

    lim = min(span * se, step_cap)
    offsets = np.linspace(-lim, lim, int(n) | 1)
    offsets = offsets[np.abs(offsets) > 1e-15 * max(lim, 1.0)]
    rss, ws, ok, last = measure(offsets)
    offsets = np.concatenate([offsets, [0.0]])  # the optimum itself
    rss = np.concatenate([rss, [rss0]])
    ws = np.concatenate([ws, np.zeros((1, B.shape[1]))])
    ok = np.concatenate([ok, [True]])
    last = np.concatenate([last, np.zeros((1, B.shape[1]))])

    def add(more):
        nonlocal offsets, rss, ws, ok, last
        offsets = np.concatenate([offsets, more])
        rss = np.concatenate([rss, np.full(more.size, np.inf)])
        ws = np.concatenate([ws, predicted(more)])
        ok = np.concatenate([ok, np.zeros(more.size, bool)])
        last = np.concatenate([last, np.full((more.size, B.shape[1]), np.nan)])
        # the new points start from the converged neighbours inward (continuation)
        rss, ws, ok, last = repair(offsets, rss, ws, ok, last)

    def deviance():
        return np.maximum((rss - np.min(rss)) / s2, 0.0)

    k = max(int(n) // 2, 3)
    reach = {-1: lim, 1: lim}
    for _ in range(int(extend)):  # widen a side whose confidence set reaches its end
        new = []
        for side in (-1, 1):
            _, outside = _bracket(offsets, deviance(), thr, side)
            if outside is None and reach[side] < step_cap:
                far = min(2 * reach[side], step_cap)
                new.append(side * np.linspace(reach[side], far, k + 1)[1:])
                reach[side] = far
        if not new:
            break
        add(np.concatenate(new))
    for _ in range(2):  # resolve a crossing between two points far apart in D
        new = []
        dev = deviance()
        for side in (-1, 1):
            inside, outside = _bracket(offsets, dev, thr, side)
            if outside is not None and np.sqrt(dev[outside]) - np.sqrt(dev[inside]) > 1.0:
                new.append(np.linspace(offsets[inside], offsets[outside], k + 2)[1:-1])
        if not new:
            break
        add(np.concatenate(new))
    order = np.argsort(offsets)
    offsets, rss, ws, ok = offsets[order], rss[order], ws[order], ok[order]
    zs = full(offsets, ws)
    best = float(np.min(rss))
    better = best < rss0 * (1 - 1e-9)
    dev = deviance()
    root = np.sign(offsets) * np.sqrt(dev)
    ends = {}
    for side in (-1, 1):
        inside, outside = _bracket(offsets, dev, thr, side)
        ends[side] = (
            offsets[inside] if outside is None else _crossing(offsets, root, inside, outside, q),
            outside is not None,
        )
    (lo_s, lower_bounded), (hi_s, upper_bounded) = ends[-1], ends[1]
    psi = psi_hat + offsets
    vals = _to_physical(fit, c, psi, log)
    lo, hi = _to_physical(fit, c, np.array([psi_hat + lo_s, psi_hat + hi_s]), log)
    lap = _to_physical(fit, c, np.array([psi_hat - q * se, psi_hat + q * se]), log)
    est = float(_to_physical(fit, c, np.array([psi_hat]), log)[0])
    return Profile(
        label=label,
        exponents=exps,
        log=bool(log),
        psi=psi,
        values=vals,
        deviance=dev,
        ok=ok,
        threshold=thr,
        level=float(level),
        estimate=est,
        lower=float(min(lo, hi)),
        upper=float(max(lo, hi)),
        lower_bounded=bool(lower_bounded),
        upper_bounded=bool(upper_bounded),
        laplace=(float(min(lap)), float(max(lap))),
        z=zs,
        better_optimum=bool(better),
        wall_time=time.perf_counter() - t0,
    )


def valley_starts(profiles: Any, k: int = 5) -> np.ndarray:
    """Up to `k` parameter vectors (z, `(k, p)`) inside the confidence set of `profiles`
    (an iterable of [`imrax.rheometry.profile.Profile`][]), spread along it: for the
    `starts` of another profile. Of the re-fitted points whose deviance is below the
    threshold, the lowest-misfit one and points evenly spaced along the spread of the
    profiled quantities (the ends of a valley included)."""
    zs, dev = [], []
    for p in profiles:
        inside = np.flatnonzero(p.deviance < p.threshold)
        zs.append(p.z[inside])
        dev.append(p.deviance[inside])
    if not zs or sum(len(z) for z in zs) == 0:
        return np.zeros((0, 0))
    z = np.concatenate(zs)
    d = np.concatenate(dev)
    # order along the first principal direction of the points (the valley's length)
    zc = z - z.mean(axis=0)
    _, _, Vt = np.linalg.svd(zc, full_matrices=False)
    order = np.argsort(zc @ Vt[0])
    pick = {int(np.argmin(d))}
    for j in np.linspace(0, order.size - 1, max(int(k) - 1, 1)).round().astype(int):
        pick.add(int(order[j]))
    return z[sorted(pick)][: int(k)]


def valley_profile(fit: FitResult, *, max_z: float = 13.8) -> Profile:
    """The profile of a fit's least identified parameter (the largest Laplace standard
    error in z) along its valley: `profile(fit, name, max_z=max_z, extend=3)`."""
    unc = fit.uncertainty()
    names = tuple(fit.space.names)
    worst = max(names, key=lambda n: float(unc.se_z[unc.index(n)]))
    return profile(fit, worst, max_z=max_z, extend=3)


def valley_points(
    fit: FitResult,
    *,
    max_z: float = 13.8,
    max_deviance: float = 30.0,
    valley: Profile | None = None,
) -> np.ndarray:
    """Points along the valley of a fit's least identified parameter (`(k, p)` in z): the
    re-fitted points of its profile ([`imrax.rheometry.profile.valley_profile`][], or
    `valley` if already computed) whose re-fit converged with a deviance below
    `max_deviance`. For the reference of the SMC posterior
    ([`imrax.rheometry.posterior.sample`][] `sampler=SMC(...)`), which must cover the
    valley's length, not only the optimum's stretch of it. The default follows the
    valley to a factor $e^{13.8} = 10^6$ either side and keeps points up to 15 log-units
    of likelihood below the optimum (a prior can favour them that much)."""
    pv = valley_profile(fit, max_z=max_z) if valley is None else valley
    return pv.z[pv.ok & (pv.deviance < max_deviance)]


def profile_all(
    fit: FitResult,
    *,
    names: Sequence[str] | None = None,
    level: float = 0.95,
    combinations: Sequence[str] = ("elastic", "elastic_pressure"),
    share_starts: bool = True,
    progress: Progress | None = None,
    **kwargs: Any,
) -> dict:
    r"""Profiles of the fitted parameters `names` (default: every one of a single record,
    the shared ones of several) and of the named combinations that apply to the fit
    (`"elastic"`, `"viscous"`, `"elastic_pressure"`: the
    [`imrax.rheometry.profile.ElasticPressure`][] at the record's largest radius, for one
    record): `{label: Profile}`. Keyword arguments go to
    [`imrax.rheometry.profile.profile`][].

    With `share_starts`, the parameters are profiled from the least identified (largest
    Laplace standard error in z) to the best, and every profile after the first also starts
    its re-fits from points of the earlier ones' confidence sets
    ([`imrax.rheometry.profile.valley_starts`][]): the profile of an unidentified $G$
    traces the $G$-$\alpha$ valley, and from its points the profile of $\mu$ finds the
    constrained optima along all of it, not only near the fit's optimum. `progress`: told
    of each profile and grid point, with the time left (`imrax._progress.ProfileProgress`)."""
    if names is None:
        names = fit.names if fit.n_records == 1 else tuple(fit.shared)
    unc = fit.uncertainty(level)
    order = list(names)
    if share_starts:
        order.sort(key=lambda n: -float(unc.se_z[unc.index(n)]))
    pp = None if progress is None else ProfileProgress(progress, len(order) + len(combinations))
    done = {}
    for name in order:
        starts = valley_starts(done.values()) if share_starts else None
        if pp is not None:
            pp.begin(LABELS.get(name, name))
        done[name] = profile(fit, name, level=level, starts=starts, progress=pp, **kwargs)
    out = {name: done[name] for name in names}
    for comb in combinations:
        if comb == "elastic" and unc.best_elastic_combination() is None:
            continue
        if comb == "viscous" and unc.best_viscous_combination() is None:
            continue
        if comb == "elastic_pressure":
            if not _has_elastic_pressure(fit):
                continue
            comb = ElasticPressure()
        starts = valley_starts(done.values()) if share_starts else None
        if pp is not None:
            pp.begin(comb if isinstance(comb, str) else "elastic pressure")
        prof = profile(fit, comb, level=level, starts=starts, progress=pp, **kwargs)
        out[prof.label] = prof
    if pp is not None:
        pp.end()
    return out


def plot_profiles(
    profiles: dict, path: str | os.PathLike | None = None, title: str | None = None
) -> Any:
    """Every profile of [`imrax.rheometry.profile.profile_all`][] in one figure (a panel
    each); written to `path` if given. Returns the figure."""
    matplotlib = require_matplotlib("a profile plot")

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(profiles)
    cols = min(k, 3)
    rows = -(-k // cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.6 * cols, 3.4 * rows), constrained_layout=True, squeeze=False
    )
    for ax, prof in zip(axes.ravel(), profiles.values()):
        prof.plot(ax=ax)
        if not (prof.lower_bounded and prof.upper_bounded):
            ax.set_title(
                "not bounded by the data on the "
                + ("low" if not prof.lower_bounded else "")
                + (" and " if not (prof.lower_bounded or prof.upper_bounded) else "")
                + ("high" if not prof.upper_bounded else "")
                + " side",
                fontsize=8,
            )
    for ax in axes.ravel()[k:]:
        ax.set_visible(False)
    for ax in axes.ravel()[1:k]:
        leg = ax.get_legend()
        if leg is not None:
            leg.remove()
    if title:
        fig.suptitle(title, fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def with_profile_intervals(rows: list, profiles: dict) -> list:
    """Parameter rows (`Uncertainty.table()` / `FitResult.table()` shape) with the profile
    interval in `lower` / `upper`, the Laplace one kept as `laplace_lower` /
    `laplace_upper`, each row saying which it holds (`interval`)."""
    out = []
    for row in rows:
        prof = profiles.get(row["name"])
        if prof is None or row.get("record") is not None:
            out.append({**row, "interval": "laplace"})
            continue
        out.append(
            {
                **row,
                "interval": "profile",
                "lower": prof.lower,
                "upper": prof.upper,
                "lower_bounded": prof.lower_bounded,
                "upper_bounded": prof.upper_bounded,
                "laplace_lower": row["lower"],
                "laplace_upper": row["upper"],
            }
        )
    return out


def format_profiles(profiles: dict) -> str:
    """A plain-text table: each profiled quantity, its estimate, the profile interval
    (">" / "<" where the data do not bound a side within the explored range) and the
    Laplace interval."""
    level = next(iter(profiles.values())).level if profiles else 0.95
    lines = [
        f"profile-likelihood {100 * level:g} % intervals (the others re-fitted at each point)",
        f"  {'quantity':<28} {'value':>11}   {'profile interval':<27} {'Laplace interval':<27}",
    ]
    for label, p in profiles.items():
        lo = f"{'<' if not p.lower_bounded else ''}{p.lower:.4g}"
        hi = f"{'>' if not p.upper_bounded else ''}{p.upper:.4g}"
        name = LABELS.get(label, label)
        lines.append(
            f"  {name:<28} {p.estimate:11.5g}   [{lo:>11}, {hi:>11}]  "
            f"[{p.laplace[0]:11.4g}, {p.laplace[1]:11.4g}]"
            + ("" if p.ok.all() else f"  ({int(np.sum(~p.ok))} re-fits not converged)")
        )
    return "\n".join(lines)
