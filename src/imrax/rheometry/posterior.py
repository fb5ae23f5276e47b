r"""Posterior sampling of a fit: honest intervals where the likelihood is not a parabola.

The Laplace intervals of [`imrax.rheometry.laplace`][] read the curvature of the misfit at
its optimum. Where the misfit is curved in parameter space (QLKV's $G$-$\alpha$ valley, a
nucleus radius that trades off with viscosity) or a direction is not identified at all,
that parabola is wrong, and only the posterior

$$p(z \mid R) \propto L(z)\, \pi(x(z))\, \Bigl|\frac{dx}{dz}\Bigr|$$

says what the data and the physically admissible range allow together. This module draws
from it with the No-U-Turn sampler (NUTS, blackjax) on the *same* residual function the
fits minimise ([`imrax.rheometry.engine.problem_residuals`][]), in the fit's unconstrained
coordinates $z$ (log for $G$, $\mu$, $R_0$, $\alpha$; affine for the time offset):

- **Priors** are declared per parameter in physical units
  ([`imrax.rheometry.posterior.LogUniform`][], [`imrax.rheometry.posterior.Uniform`][],
  [`imrax.rheometry.posterior.Normal`][], [`imrax.rheometry.posterior.LogNormal`][],
  [`imrax.rheometry.posterior.Flat`][]), with physical defaults
  ([`imrax.rheometry.posterior.default_priors`][]); the Jacobian $\ln|dx/dz|$ of each
  transform is added.
- **Noise.** The residuals are in units of the record's noise or $R_\max$ and the noise
  level $\sigma$ is not known in advance, so by default it is a nuisance with Jeffreys'
  prior $p(\sigma) \propto 1/\sigma$, integrated out analytically:

  $$\int_0^\infty \sigma^{-N} e^{-S/2\sigma^2}\,\frac{d\sigma}{\sigma} \propto S^{-N/2},
  \qquad \ln L(z) = -\tfrac N2 \ln S(z),\quad S = \textstyle\sum_i r_i^2,$$

  ($N$ frames with a positive weight). For a linear model this gives Student-$t$ marginals
  with $N - p$ degrees of freedom, the same family as the Laplace intervals. A known
  $\sigma$ (`sigma=`) gives $\ln L = -S/2\sigma^2$ instead.
- **Cost.** One value and gradient of the log density is one forward-mode solve carrying
  $p$ tangents (the fits' Jacobian, transposed by reverse mode): measured 7 ms (polytropic
  gas, Tsit5, 82 frames) to 55-100 ms (reduced gas, QLKV, 126 frames) on a 2-core CPU
  (`docs/posterior.md`). The sampler is
  built to need few of them: the metric is the Laplace covariance regularised by the
  priors' widths (so that the whitened problem is $O(1)$ in every direction, also an
  unidentified one), re-estimated once from the pooled warm-up draws; the tree depth is
  capped; the step size is adapted by dual averaging in a short warm-up; the chains start
  from Laplace draws near the optimum, all inside one compiled program (`jax.lax.scan`),
  the chains `jax.vmap`ped on a GPU and one after another (`jax.lax.map`) on a CPU, where
  a batched solve of 4 chains cost as much as 3 single ones and the batched trees run as
  long as the longest chain's (measured: 3x slower).
- **Bounds.** A bounded prior would put a hard wall in $z$, where trajectories diverge and
  the adapted step size collapses; the sampler therefore works in coordinates $u$ that
  map each bounded $z$ interval smoothly onto $\mathbb{R}$ (a softened clamp whose scale
  is the coordinate's Laplace standard deviation: the identity away from the bounds, an
  exponential tail near one); draws are reported in $z$ and physical units.
- **Failed solves.** A non-finite log density or gradient becomes $-\infty$ with a zero
  gradient: NUTS treats it as a divergence and never accepts the point. A solve that
  stops early leaves the fits' penalty residuals, a very low (finite) density.

[`imrax.rheometry.posterior.sample`][] returns a [`imrax.rheometry.posterior.Posterior`][]:
draws in physical units, sampler statistics, R-hat and effective sample sizes (ArviZ),
an ArviZ `InferenceData`, a JSON-ready summary and a corner plot.
"""

from __future__ import annotations

import abc
import json
import math
import re
import time
import warnings
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._extras import require_matplotlib, require_sampler
from .engine import as_problem, problem_residuals
from .losses import Misfit
from .transforms import LABELS, UNITS, ParameterSpace, canonical_name

__all__ = [
    "AbstractPrior",
    "Flat",
    "LogNormal",
    "LogPosterior",
    "LogUniform",
    "Normal",
    "Particles",
    "Posterior",
    "Uniform",
    "default_priors",
    "nuts",
    "plot_corner",
    "resolve_priors",
    "sample",
    "sample_least_squares",
    "smc",
]

_LABELS = {**LABELS, "start_radius": "R_max"}
_UNITS = {**UNITS, "start_radius": "m"}


def _ndtri(q):
    """Host-side standard normal quantile (jax's, so that no scipy is needed)."""
    return float(jax.scipy.special.ndtri(jnp.asarray(float(q), dtype=jnp.float64)))


def _real(value, name: str, prior: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` of a {prior} prior must be a number, got {value!r}.") from None
    if not math.isfinite(v):
        raise ValueError(f"`{name}` of a {prior} prior must be finite, got {value!r}.")
    return v


# --------------------------------------------------------------------------------------
# Priors


class AbstractPrior(eqx.Module):
    r"""A prior density $\pi(x)$ of one parameter, in its physical units.

    Concrete priors implement `log_prob` (traceable; $-\infty$ outside the support;
    normalised when proper), `support` and `quantile` (host side).
    """

    @abc.abstractmethod
    def log_prob(self, x):
        r"""$\ln \pi(x)$ at the physical value `x` (traceable)."""

    @abc.abstractmethod
    def support(self) -> tuple[float, float]:
        """`(lo, hi)`: the closed interval outside which the density is 0."""

    @abc.abstractmethod
    def quantile(self, q: float) -> float:
        """The `q` quantile ($0 < q < 1$) of a proper prior (host side)."""

    @abc.abstractmethod
    def to_dict(self) -> dict:
        """A JSON-ready description, e.g. `{"type": "LogUniform", "lo": 1.0, "hi": 1e6}`."""

    @property
    def proper(self) -> bool:
        """Whether the density integrates to 1."""
        return True

    def __str__(self) -> str:
        d = self.to_dict()
        args = ", ".join(f"{k}={v:g}" for k, v in d.items() if k != "type")
        return f"{d['type']}({args})"


class Flat(AbstractPrior):
    r"""The improper flat prior $\pi(x) \propto 1$ in the physical parameter.

    Flat in $x$, not in the fit's $z$: for a log-transformed parameter the density in
    $z = \ln x$ is $\propto e^z$. The posterior is proper only where the data bound the
    parameter; use it for a parameter the record identifies (e.g. $\mu$ of a growth and
    collapse record), never for an unidentified one.
    """

    def log_prob(self, x):
        return jnp.zeros_like(jnp.asarray(x, dtype=float))

    def support(self):
        return (-math.inf, math.inf)

    def quantile(self, q):
        raise ValueError("a Flat prior is improper: it has no quantiles.")

    def to_dict(self):
        return {"type": "Flat"}

    @property
    def proper(self):
        return False


class Uniform(AbstractPrior):
    r"""Uniform on $[\,$`lo`$,\,$`hi`$\,]$: $\pi(x) = 1/(hi - lo)$.

    **Arguments:**

    - `lo`, `hi`: finite bounds, `lo < hi`, in the parameter's units.
    """

    lo: float = eqx.field(static=True)
    hi: float = eqx.field(static=True)

    def __init__(self, lo, hi):
        lo = _real(lo, "lo", "Uniform")
        hi = _real(hi, "hi", "Uniform")
        if not hi > lo:
            raise ValueError(f"`hi` = {hi!r} must exceed `lo` = {lo!r} (Uniform prior).")
        self.lo, self.hi = lo, hi

    def log_prob(self, x):
        x = jnp.asarray(x, dtype=float)
        inside = (x >= self.lo) & (x <= self.hi)
        return jnp.where(inside, -math.log(self.hi - self.lo), -jnp.inf)

    def support(self):
        return (self.lo, self.hi)

    def quantile(self, q):
        return self.lo + float(q) * (self.hi - self.lo)

    def to_dict(self):
        return {"type": "Uniform", "lo": self.lo, "hi": self.hi}


class LogUniform(AbstractPrior):
    r"""Log-uniform (Jeffreys-like, scale-free) on $[\,$`lo`$,\,$`hi`$\,]$:
    $\pi(x) = 1/(x \ln(hi/lo))$, i.e. $\ln x$ uniform. The natural prior of a positive
    scale (a modulus, a viscosity, a radius) known only to within orders of magnitude.

    **Arguments:**

    - `lo`, `hi`: bounds, `0 < lo < hi`, in the parameter's units.
    """

    lo: float = eqx.field(static=True)
    hi: float = eqx.field(static=True)

    def __init__(self, lo, hi):
        lo = _real(lo, "lo", "LogUniform")
        hi = _real(hi, "hi", "LogUniform")
        if not lo > 0:
            raise ValueError(f"`lo` = {lo!r} must be positive (LogUniform prior).")
        if not hi > lo:
            raise ValueError(f"`hi` = {hi!r} must exceed `lo` = {lo!r} (LogUniform prior).")
        self.lo, self.hi = lo, hi

    def log_prob(self, x):
        x = jnp.asarray(x, dtype=float)
        inside = (x >= self.lo) & (x <= self.hi)
        xs = jnp.where(inside, x, self.lo)
        return jnp.where(inside, -jnp.log(xs) - math.log(math.log(self.hi / self.lo)), -jnp.inf)

    def support(self):
        return (self.lo, self.hi)

    def quantile(self, q):
        return self.lo * (self.hi / self.lo) ** float(q)

    def to_dict(self):
        return {"type": "LogUniform", "lo": self.lo, "hi": self.hi}


class Normal(AbstractPrior):
    r"""Normal with mean `mean` and standard deviation `sd` (e.g. an independent
    measurement of the parameter). On a log-transformed parameter it is truncated to
    $x > 0$ (not renormalised: a constant).

    **Arguments:**

    - `mean`: the mean, in the parameter's units.
    - `sd`: the standard deviation, positive.
    """

    mean: float = eqx.field(static=True)
    sd: float = eqx.field(static=True)

    def __init__(self, mean, sd):
        self.mean = _real(mean, "mean", "Normal")
        sd = _real(sd, "sd", "Normal")
        if not sd > 0:
            raise ValueError(f"`sd` = {sd!r} must be positive (Normal prior).")
        self.sd = sd

    def log_prob(self, x):
        u = (jnp.asarray(x, dtype=float) - self.mean) / self.sd
        return -0.5 * u**2 - math.log(self.sd * math.sqrt(2 * math.pi))

    def support(self):
        return (-math.inf, math.inf)

    def quantile(self, q):
        return self.mean + self.sd * _ndtri(q)

    def to_dict(self):
        return {"type": "Normal", "mean": self.mean, "sd": self.sd}


class LogNormal(AbstractPrior):
    r"""Log-normal: $\ln x$ normal with mean $\ln$ `median` and standard deviation
    `sigma` (a relative uncertainty: `sigma = 0.1` is about 10 %).

    **Arguments:**

    - `median`: the median, positive, in the parameter's units.
    - `sigma`: the standard deviation of $\ln x$, positive.
    """

    median: float = eqx.field(static=True)
    sigma: float = eqx.field(static=True)

    def __init__(self, median, sigma):
        median = _real(median, "median", "LogNormal")
        if not median > 0:
            raise ValueError(f"`median` = {median!r} must be positive (LogNormal prior).")
        sigma = _real(sigma, "sigma", "LogNormal")
        if not sigma > 0:
            raise ValueError(f"`sigma` = {sigma!r} must be positive (LogNormal prior).")
        self.median, self.sigma = median, sigma

    def log_prob(self, x):
        x = jnp.asarray(x, dtype=float)
        pos = x > 0
        lx = jnp.log(jnp.where(pos, x, 1.0))
        u = (lx - math.log(self.median)) / self.sigma
        val = -0.5 * u**2 - lx - math.log(self.sigma * math.sqrt(2 * math.pi))
        return jnp.where(pos, val, -jnp.inf)

    def support(self):
        return (0.0, math.inf)

    def quantile(self, q):
        return self.median * math.exp(self.sigma * _ndtri(q))

    def to_dict(self):
        return {"type": "LogNormal", "median": self.median, "sigma": self.sigma}


#: The default priors (physical units), by flat parameter name. See `default_priors`.
DEFAULT_PRIORS = {
    # soft solids, from a very soft hydrogel (~1 Pa) to a stiff elastomer (~1 MPa)
    "shear_modulus": LogUniform(1.0, 1e6),
    # QLKV stiffening: Table I has 0.015-0.028 and published gel fits 0.01-0.5; at
    # alpha = 1 the quadratic term equals the neo-Hookean one at unit strain already
    "stiffening": Uniform(0.0, 1.0),
    # from below water (0.9 mPa s) to a very viscous gel
    "viscosity": LogUniform(1e-4, 10.0),
    # a cavitation nucleus: a few nm (the smallest stable gas pocket) to a few um
    "R0": LogUniform(2e-9, 5e-6),
    # laser-nucleated bubble: R_max between 1 um and 1 cm
    "start_radius": LogUniform(1e-6, 1e-2),
    # the time offset: +-1 ms, far longer than any record's first cycle (tens of us),
    # so the data alone set it
    "t_offset": Uniform(-1e-3, 1e-3),
}

#: For a laser scene (a fit with `start_radius`), `R0` is the equilibrium radius of the
#: laser bubble, $R_\max/R_{eq}$ of 3-20: 0.1 um to 1 mm.
LASER_R0_PRIOR = LogUniform(1e-7, 1e-3)

_SUFFIX = re.compile(r"^(?P<base>[^\[\]]+)(\[(?P<record>[^\[\]]*)\])?$")


def _base_name(name: str) -> str:
    """`"R0[trial_01]"` -> `"R0"`; aliases and labels resolved (`"G"` -> `"shear_modulus"`)."""
    m = _SUFFIX.match(name)
    base = m.group("base") if m else name
    if base == "R_max":
        base = "start_radius"
    return canonical_name(base)


def default_priors(names) -> dict:
    r"""The default prior of each parameter in `names` (physical units).

    | parameter | default | why |
    |---|---|---|
    | $G$ `shear_modulus` | `LogUniform(1, 1e6)` Pa | soft solids, scale-free |
    | $\alpha$ `stiffening` | `Uniform(0, 1)` | $\alpha \ge 0$; see below |
    | $\mu$ `viscosity` | `LogUniform(1e-4, 10)` Pa s | below water to a very viscous gel |
    | $R_0$ `R0` | `LogUniform(2e-9, 5e-6)` m | a cavitation nucleus, a few nm to a few um |
    | $R_0$ of a laser scene | `LogUniform(1e-7, 1e-3)` m | $R_{eq}$ (`start_radius` fitted) |
    | $R_\max$ `start_radius` | `LogUniform(1e-6, 1e-2)` m | laser bubbles |
    | $t_0$ `t_offset` | `Uniform(-1e-3, 1e-3)` s | flat; far wider than any record's cycle |

    $\alpha$: Table I has 0.015-0.028 and gel fits reach ~0.5; uniform rather than
    log-uniform because $\alpha = 0$, the neo-Hookean limit, is a physical value, and a
    log-uniform prior would need an arbitrary lower cut-off that would then decide where
    the $G/\alpha$ valley ends.

    A parameter of several records (`"R0[trial_01]"`) gets its base name's prior.

    **Arguments:**

    - `names`: fitted parameter names (flat names, aliases, or suffixed with a record).

    **Returns:** `{name: prior}` in the order of `names`.

    **Raises:** `ValueError` for a name without a default (e.g. `amplitude`): no flat
    prior is assumed silently, since an improper prior on a parameter the data do not
    identify gives an improper posterior; pass one in `priors=` instead.
    """
    names = tuple(names)
    laser = any(_base_name(n) == "start_radius" for n in names)
    out = {}
    for n in names:
        base = _base_name(n)
        if base == "R0" and laser:
            out[n] = LASER_R0_PRIOR
        elif base in DEFAULT_PRIORS:
            out[n] = DEFAULT_PRIORS[base]
        else:
            raise ValueError(
                f"no default prior for {n!r}; give one, e.g. "
                f"`priors={{{n!r}: imrax.rheometry.posterior.Uniform(lo, hi)}}` (or Flat() "
                f"if the data identify it). Defaults exist for {sorted(DEFAULT_PRIORS)}."
            )
    return out


def resolve_priors(names, priors: dict | None = None) -> dict:
    """The prior of every name in `names`: `priors` overriding
    [`imrax.rheometry.posterior.default_priors`][].

    **Arguments:**

    - `names`: the fitted parameters (e.g. `fit.names`).
    - `priors`: `{name: prior}`; a key may be a flat name, an alias or label (`G`, `alpha`,
      `mu`, `t0`, `R_max`), a record's parameter (`"R0[trial_01]"`), or a base name that
      applies to every record (`"R0"`). A record's own key wins over its base name.

    **Returns:** `{name: prior}` in the order of `names`.
    """
    names = tuple(names)
    priors = {} if priors is None else priors
    if not isinstance(priors, dict):
        raise ValueError(f"`priors` must be a dict {{name: prior}}, got {type(priors).__name__}.")
    for k, v in priors.items():
        if not isinstance(v, AbstractPrior):
            raise ValueError(
                f"`priors[{k!r}]` must be a prior (Uniform, LogUniform, Normal, LogNormal, "
                f"Flat), got {v!r}."
            )
    exact = {}
    by_base = {}
    for k, v in priors.items():
        if not isinstance(k, str):
            raise ValueError(f"`priors` keys must be parameter names, got {k!r}.")
        key = k if k in names else None
        if key is None:
            m = _SUFFIX.match(k)
            if m and m.group("record") is not None:
                cand = f"{_base_name(k)}[{m.group('record')}]"
                key = cand if cand in names else None
        if key is not None:
            exact[key] = v
            continue
        base = _base_name(k)
        if not any(_base_name(n) == base for n in names):
            raise ValueError(f"`priors` names {k!r}, which is not fitted; fitted: {names}.")
        by_base[base] = v
    need = [n for n in names if n not in exact and _base_name(n) not in by_base]
    defaults = default_priors(need) if need else {}
    if need and any(_base_name(n) == "start_radius" for n in names):
        defaults = {n: (LASER_R0_PRIOR if _base_name(n) == "R0" else defaults[n]) for n in need}
    return {n: exact.get(n, by_base.get(_base_name(n), defaults.get(n))) for n in names}


# --------------------------------------------------------------------------------------
# The log posterior


class _ProblemResiduals(eqx.Module):
    """`z -> problem_residuals(z, problem)`: the fits' residuals of a problem."""

    problem: eqx.Module

    def __call__(self, z):
        return problem_residuals(z, self.problem)


class LogPosterior(eqx.Module):
    r"""The log posterior density in the unconstrained coordinates $z$ (up to a constant):

    $$\ln p(z) = \ln L(z) + \sum_k \bigl[\ln \pi_k(x_k(z_k)) + \ln|dx_k/dz_k|\bigr],$$

    with $\ln L = -\tfrac N2 \ln \sum r^2$ (noise level unknown, Jeffreys prior,
    marginalised; default) or $-\sum r^2 / 2\sigma^2$ (known `sigma`).

    **Fields:**

    - `residual_fn`: `z -> r`, the residual vector (a callable Module or function).
    - `space`: the [`imrax.rheometry.ParameterSpace`][] of $z$.
    - `priors`: one prior per parameter, in the order of `space.names`.
    - `n_frames`: $N$, the frames with a positive weight (padded frames have $r = 0$).
    - `sigma`: the known noise level in the residuals' units, or `None`.
    """

    residual_fn: Callable[[jax.Array], jax.Array]
    space: ParameterSpace
    priors: tuple
    n_frames: int = eqx.field(static=True)
    sigma: float | None = eqx.field(static=True, default=None)

    def log_likelihood(self, z):
        r = self.residual_fn(z)
        S = jnp.sum(r**2)
        if self.sigma is None:
            return -0.5 * self.n_frames * jnp.log(S)
        return -0.5 * S / self.sigma**2

    def log_prior(self, z):
        r"""$\sum_k \ln \pi_k(x_k) + \ln|dx_k/dz_k|$ at `z`."""
        x = self.space.to_physical(z)
        jac = jnp.log(jnp.abs(self.space.derivative(z)))
        lp = sum(p.log_prob(x[n]) for p, n in zip(self.priors, self.space.names, strict=True))
        return lp + jnp.sum(jac, axis=-1)

    def __call__(self, z):
        return self.log_likelihood(z) + self.log_prior(z)


@eqx.filter_custom_vjp
def _guarded(z, logdensity):
    """`logdensity(z)`, with a non-finite value or gradient turned into $-\\infty$ and a
    zero gradient (a rejected point, never a NaN inside the sampler)."""
    return _guarded_value_and_grad(z, logdensity)[0]


def _guarded_value_and_grad(z, logdensity):
    v, g = jax.value_and_grad(logdensity)(z)
    ok = jnp.isfinite(v) & jnp.all(jnp.isfinite(g))
    return jnp.where(ok, v, -jnp.inf), jnp.where(ok, g, 0.0)


@_guarded.def_fwd
def _guarded_fwd(perturbed, z, logdensity):
    v, g = _guarded_value_and_grad(z, logdensity)
    return v, g


@_guarded.def_bwd
def _guarded_bwd(g, ct, perturbed, z, logdensity):
    return ct * g


class _BoundMap(eqx.Module):
    r"""The sampler's coordinates $u$ -> the fit's $z$, removing the priors' bounds.

    A prior with a bounded support has a hard wall in $z$, where NUTS's trajectories
    diverge and the step size collapses. Each bounded coordinate is mapped smoothly onto
    $\mathbb{R}$ by a softened clamp of scale $s$ (the coordinate's Laplace standard
    deviation): $z = z_l + s\,\mathrm{sp}((u - z_l)/s)$ for a lower bound, $z = z_h -
    s\,\mathrm{sp}((z_h - u)/s)$ for an upper one, $z = z_l + s\,[\mathrm{sp}((u -
    z_l)/s) - \mathrm{sp}((u - z_h)/s)]$ for two ($\mathrm{sp}$ = softplus), $z = u$
    without bounds; $\ln|dz/du|$ is added to the density. More than a few $s$ from a
    bound the map is the identity to $e^{-d/s}$, so a posterior away from its bounds is
    sampled in the fit's own coordinates, where the Laplace metric is exact; a posterior
    that reaches a bound meets an exponential tail of scale $s$ in $u$ instead of a wall.
    (The logistic map that Stan uses for two bounds is nowhere the identity: on a
    nucleus 1 log-unit below its prior's upper end it bent a thin $\mu$-$R_0$ ridge, and
    the Table I posterior mixed along it at a bulk ESS of 5-17 % of its draws.)
    """

    lo: jnp.ndarray
    hi: jnp.ndarray
    scale: jnp.ndarray

    def _parts(self):
        fl, fh = jnp.isfinite(self.lo), jnp.isfinite(self.hi)
        lo = jnp.where(fl, self.lo, 0.0)
        hi = jnp.where(fh, self.hi, 1.0)
        return fl, fh, lo, hi, self.scale

    def to_z(self, u):
        fl, fh, lo, hi, s = self._parts()
        lower = lo + s * jax.nn.softplus((u - lo) / s)
        upper = hi - s * jax.nn.softplus((hi - u) / s)
        # (clipped: far out, the difference of two large softplus values rounds past hi)
        both = jnp.clip(lower - s * jax.nn.softplus((u - hi) / s), lo, hi)
        return jnp.where(fl & fh, both, jnp.where(fl, lower, jnp.where(fh, upper, u)))

    def log_jacobian(self, u):
        r"""$\sum_k \ln|dz_k/du_k|$."""
        fl, fh, lo, hi, s = self._parts()
        a, b = (u - lo) / s, (u - hi) / s
        # sigmoid(a) - sigmoid(b) = sigmoid(a) sigmoid(-b) (1 - exp(b - a)), b - a < 0
        both = (
            jax.nn.log_sigmoid(a)
            + jax.nn.log_sigmoid(-b)
            + jnp.log(-jnp.expm1(jnp.where(fl & fh, (lo - hi) / s, -1.0)))
        )
        lj = jnp.where(
            fl & fh,
            both,
            jnp.where(fl, jax.nn.log_sigmoid(a), jnp.where(fh, jax.nn.log_sigmoid(-b), 0.0)),
        )
        return jnp.sum(lj, axis=-1)

    def derivative(self, u):
        """$dz_k/du_k$."""
        fl, fh, lo, hi, s = self._parts()
        sa, sb = jax.nn.sigmoid((u - lo) / s), jax.nn.sigmoid((u - hi) / s)
        return jnp.where(fl & fh, sa - sb, jnp.where(fl, sa, jnp.where(fh, 1 - sb, 1.0)))

    def to_u(self, z):
        fl, fh, lo, hi, s = self._parts()
        z = jnp.asarray(z, dtype=float)

        def log_expm1(d):
            # ln(e^d - 1) for d > 0
            d = jnp.maximum(d, 1e-300)
            return d + jnp.log(-jnp.expm1(-d))

        dl, dh = (z - lo) / s, (hi - z) / s
        lower = lo + s * log_expm1(dl)
        upper = hi - s * log_expm1(dh)
        # (z - lo)/s = ln((1 + e^a) / (1 + e^(a - W))), W = (hi - lo)/s: solved for a
        both = lo + s * (log_expm1(dl) - jnp.log(-jnp.expm1(-jnp.maximum(dh, 1e-300))))
        return jnp.where(fl & fh, both, jnp.where(fl, lower, jnp.where(fh, upper, z)))


class _InSupport(eqx.Module):
    """`z -> bool`: inside every prior's support (the priors alone, no solve)."""

    logdensity: LogPosterior

    def __call__(self, z):
        return jnp.isfinite(self.logdensity.log_prior(z))


class _InSamplerCoordinates(eqx.Module):
    r"""$\ln p(u) = \ln p(z(u)) + \ln|dz/du|$."""

    logdensity: LogPosterior
    bounds: _BoundMap

    def __call__(self, u):
        return self.logdensity(self.bounds.to_z(u)) + self.bounds.log_jacobian(u)


# --------------------------------------------------------------------------------------
# NUTS


def _where_chain(ok, a, b):
    ok = jnp.reshape(ok, ok.shape + (1,) * (a.ndim - ok.ndim))
    return jnp.where(ok, a, b)


def _pooled_metric(s1, s2, cnt, inv_mass):
    """The pooled covariance of the chains' stage-1 positions (sums `s1`, `s2` of `cnt`
    draws), shrunk toward the regularised Laplace covariance `inv_mass` (Stan's shrinkage,
    toward a better target), and whether it is a usable metric."""
    mean = s1 / jnp.maximum(cnt, 1)
    S = (s2 - cnt * jnp.outer(mean, mean)) / jnp.maximum(cnt - 1, 1)
    S = 0.5 * (S + S.T)
    S = (cnt / (cnt + 5.0)) * S + (5.0 / (cnt + 5.0)) * inv_mass
    return S, jnp.all(jnp.isfinite(S)) & jnp.all(jnp.linalg.eigvalsh(S) > 0)


def _run(
    logdensity,
    z_init,
    z_fallback,
    inv_mass,
    step0,
    key,
    n_warm1,
    n_warm2,
    n_draws,
    max_depth,
    target,
    vectorized,
    segment=None,
    carry_in=None,
    chain_slice=None,
):
    """The whole sampling program: one `lax.scan` over warm-up and draws, the chains
    advanced inside each iteration (`vmap` or `lax.map`), so that the NUTS kernel is
    traced once and the warm-up can pool the chains to estimate the metric.

    Chains split over devices run it in two segments, so that the metric pools every
    device's chains: `segment="stage1"` (the first `n_warm1` iterations from the starts;
    returns the carry with the pooling sums, no metric switch) and `segment="rest"` (from
    `carry_in`, whose sums the host has replaced by the pooled ones: the switch first, then
    the remaining iterations). `chain_slice = (first, total)`: these chains are
    `first, first + 1, ...` of `total` (their random keys are those chains' keys)."""
    import blackjax
    from blackjax.adaptation.step_size import dual_averaging_adaptation

    def ld(z):
        return _guarded(z, logdensity)

    kernel = blackjax.nuts.build_kernel()
    n_chains, p = z_init.shape
    n_warm = n_warm1 + n_warm2
    total = n_warm + n_draws
    first = n_warm1 // 2  # the stage-1 iterations pooled for the metric: [first, n_warm1)
    da_init, da_update, da_final = dual_averaging_adaptation(target)
    da_init, da_update, da_final = jax.vmap(da_init), jax.vmap(da_update), jax.vmap(da_final)

    def select(c, a, b):
        return jax.tree_util.tree_map(lambda u, v: jnp.where(c, u, v), a, b)

    def switch_metric(da, metric, s1, s2, cnt):
        # end of stage 1: the pooled metric; the step sizes restart
        S, good = _pooled_metric(s1, s2, cnt, inv_mass)
        return da_init(da_final(da)), jnp.where(good, S, metric)

    local_switch = segment is None and bool(n_warm1 and n_warm2)

    def body(carry, inp):
        i, k = inp
        states, da, metric, eps_fixed, s1, s2, cnt = carry
        warm = i < n_warm
        eps = jnp.where(warm, jnp.exp(da.log_step_size), eps_fixed)

        def step(args):
            kk, st, e = args
            return kernel(kk, st, ld, e, metric, max_num_doublings=max_depth)

        c0, c_all = (0, n_chains) if chain_slice is None else chain_slice
        chain_args = (jax.random.split(k, c_all)[c0 : c0 + n_chains], states, eps)
        # vectorized: one batched trajectory (each leapfrog step is one batched gradient,
        # as long as the longest chain's); sequential: each chain its own
        states, info = jax.vmap(step)(chain_args) if vectorized else jax.lax.map(step, chain_args)
        acc = jnp.where(jnp.isfinite(info.acceptance_rate), info.acceptance_rate, 0.0)
        da = select(warm, da_update(da, acc), da)
        # pool the chains' positions of stage 1's second half
        take = (i >= first) & (i < n_warm1)
        x = states.position
        s1 = s1 + jnp.where(take, jnp.sum(x, axis=0), 0.0)
        s2 = s2 + jnp.where(take, x.T @ x, 0.0)
        cnt = cnt + jnp.where(take, n_chains, 0)
        if local_switch:
            da_s, metric_s = switch_metric(da, metric, s1, s2, cnt)
            sw = i == n_warm1 - 1
            da = select(sw, da_s, da)
            metric = jnp.where(sw, metric_s, metric)
        eps_fixed = jnp.where(i == n_warm - 1, da_final(da), eps_fixed)
        out = {
            "position": x,
            "lp": states.logdensity,
            "acceptance_rate": info.acceptance_rate,
            "diverging": info.is_divergent,
            "n_steps": info.num_integration_steps,
            "tree_depth": info.num_trajectory_expansions,
            "energy": info.energy,
        }
        return (states, da, metric, eps_fixed, s1, s2, cnt), out

    if carry_in is None:
        # the starts and the fallback in one batched evaluation (one copy of the gradient's
        # program besides the kernel's: compiling it is most of the compile time)
        both = jax.vmap(lambda z: blackjax.nuts.init(z, ld))(
            jnp.concatenate([z_init, z_fallback[None]], axis=0)
        )
        states = jax.tree_util.tree_map(lambda a: a[:n_chains], both)
        fb = jax.tree_util.tree_map(lambda a: a[n_chains], both)
        ok = jnp.isfinite(states.logdensity)
        fb_ok = jnp.isfinite(fb.logdensity)
        states = jax.tree_util.tree_map(lambda a, b: _where_chain(ok, a, b), states, fb)
        carry = (
            states,
            da_init(step0),
            inv_mass,
            step0,
            jnp.zeros(p),
            jnp.zeros((p, p)),
            jnp.asarray(0),
        )
    else:
        carry, ok, fb_ok = carry_in
        states, da, metric, eps_fixed, s1, s2, cnt = carry
        if n_warm1 and n_warm2:
            da, metric = switch_metric(da, metric, s1, s2, cnt)
        carry = (states, da, metric, eps_fixed, s1, s2, cnt)
    i0, i1 = {None: (0, total), "stage1": (0, n_warm1), "rest": (n_warm1, total)}[segment]
    inputs = (jnp.arange(i0, i1), jax.random.split(key, total)[i0:i1])
    carry, trace = jax.lax.scan(body, carry, inputs)
    # (iterations, chains, ...) -> (chains, iterations, ...)
    trace = jax.tree_util.tree_map(lambda a: jnp.swapaxes(a, 0, 1), trace)
    _, _, metric, eps, *_ = carry
    return trace, eps, metric, ok, fb_ok, (carry, ok, fb_ok)


class Chains(eqx.Module):
    """What [`imrax.rheometry.posterior.nuts`][] returns (host arrays).

    - `z`: draws, shape `(chains, draws, p)`.
    - `stats`: `{"lp", "acceptance_rate", "diverging", "n_steps", "tree_depth", "energy"}`,
      each `(chains, draws)`.
    - `step_size`: the adapted step size of each chain; `metric`: the inverse mass matrix
      used for the draws (`(p, p)`).
    - `warmup_steps`, `warmup_divergences`: leapfrog steps and divergences per warm-up
      iteration, `(chains, warmup)`.
    - `started_at_fallback`: chains whose start had a non-finite density (started at the
      fallback point instead).
    - `wall_time`, `compile_time`: seconds (all; tracing and compiling).
    - `chain_method`: `"vectorized"` or `"sequential"`; `n_devices`: the devices the
      chains were split over.
    """

    z: np.ndarray
    stats: dict
    step_size: np.ndarray
    metric: np.ndarray
    warmup_steps: np.ndarray
    warmup_divergences: np.ndarray
    started_at_fallback: np.ndarray
    wall_time: float
    compile_time: float
    chain_method: str
    n_devices: int = 1

    @property
    def gradients(self) -> int:
        """Log-density gradients evaluated, all chains, warm-up included (one per leapfrog
        step, plus one per chain at the start)."""
        return int(np.sum(self.stats["n_steps"]) + np.sum(self.warmup_steps) + self.z.shape[0] + 1)

    @property
    def gradient_rounds(self) -> int:
        """For `"vectorized"` chains: the batched gradient evaluations run in sequence, at
        least the longest chain's steps per iteration (a lower bound: the batched tree
        doublings each run as long as the longest chain's). For `"sequential"` chains the
        cost is `gradients` instead."""
        return int(
            np.sum(np.max(self.stats["n_steps"], axis=0))
            + np.sum(np.max(self.warmup_steps, axis=0, initial=0))
            + 2
        )


def nuts(
    logdensity,
    z_init,
    *,
    inverse_mass_matrix,
    seed: int = 0,
    warmup: int = 300,
    draws: int = 500,
    max_tree_depth: int = 5,
    target_accept: float = 0.8,
    adapt_metric: bool = True,
    step_size: float = 0.5,
    z_fallback=None,
    chain_method: str | None = None,
    devices=None,
) -> Chains:
    r"""NUTS on any log density, every chain and the warm-up in one compiled program.

    The warm-up adapts each chain's step size by dual averaging (target acceptance
    `target_accept`). With `adapt_metric`, it runs in two stages: 40 % with
    `inverse_mass_matrix`, then 60 % with the covariance of the pooled draws of the
    first stage's second half (shrunk toward `inverse_mass_matrix`), step sizes
    re-adapted. Draws then use the final step sizes and metric.

    **Arguments:**

    - `logdensity`: `z -> ln p(z)` (traceable; a non-finite value is a rejected point).
    - `z_init`: starts, shape `(chains, p)`.
    - `inverse_mass_matrix`: `(p, p)`, e.g. the Laplace covariance (whitening).
    - `seed`, `warmup`, `draws`: the random seed and iteration counts.
    - `max_tree_depth`: the cap on NUTS doublings (at most $2^d - 1$ leapfrog steps a draw).
    - `target_accept`: dual averaging's target mean acceptance.
    - `adapt_metric`: re-estimate the metric from the warm-up (see above).
    - `step_size`: the initial step size (in whitened units, ~0.5 suits an $O(1)$ problem).
    - `z_fallback`: the start (`(p,)`) of a chain whose `z_init` has a non-finite density
      (default the first start).
    - `chain_method`: `"vectorized"` (`jax.vmap` over the chains) or `"sequential"`
      (`jax.lax.map`); default sequential on a CPU, vectorized otherwise.
    - `devices`: the devices the chains are split over, a number or a sequence of
      devices; default as many of `jax.local_devices()` as divide the number of chains.
      Each device runs its share of the chains (by `chain_method`) in its own program and
      thread; the warm-up's metric pools every device's chains (the program runs in two
      segments, the pooled sums passed between them) and every chain keeps its random
      keys: the same algorithm as on one device (the pooled sums are added in another
      order, and that rounding can make long chains part ways). On a CPU with
      several cores, start Python with `XLA_FLAGS=--xla_force_host_platform_device_count=N`
      (or call `jax.config.update("jax_num_cpu_devices", N)` before any computation) to
      get N host devices: 4 chains on 2 devices sampled 1.03-1.98x faster than on one in
      three runs on a 2-core VM (whose timings vary by ~30 %), compiling took 2-3x longer
      (`benchmarks/posterior_devices.py`, `docs/posterior.md`).

    **Returns:** a [`imrax.rheometry.posterior.Chains`][].
    """
    z_init = jnp.asarray(z_init, dtype=float)
    if z_init.ndim != 2:
        raise ValueError(f"`z_init` must have shape (chains, p), got {z_init.shape}.")
    chains, p = z_init.shape
    M = jnp.asarray(inverse_mass_matrix, dtype=float)
    if M.shape != (p, p):
        raise ValueError(f"`inverse_mass_matrix` must have shape ({p}, {p}), got {M.shape}.")
    for name, v, lo in (
        ("warmup", warmup, 0),
        ("draws", draws, 1),
        ("max_tree_depth", max_tree_depth, 1),
    ):
        if not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"`{name}` must be an integer >= {lo}, got {v!r}.")
    if not 0 < target_accept < 1:
        raise ValueError(f"`target_accept` must lie in (0, 1), got {target_accept!r}.")
    if not (math.isfinite(step_size) and step_size > 0):
        raise ValueError(f"`step_size` must be positive, got {step_size!r}.")
    if chain_method is None:
        chain_method = "sequential" if jax.default_backend() == "cpu" else "vectorized"
    if chain_method not in ("vectorized", "sequential"):
        raise ValueError(
            f"`chain_method` must be 'vectorized' or 'sequential', got {chain_method!r}."
        )
    vectorized = chain_method == "vectorized"
    devs = _chain_devices(devices, chains)
    n1 = int(round(0.4 * warmup)) if (adapt_metric and warmup >= 20) else 0
    n2 = int(warmup) - n1
    zf = z_init[0] if z_fallback is None else jnp.asarray(z_fallback, dtype=float)
    eps0 = jnp.full((chains,), float(step_size))
    key = jax.random.key(int(seed))
    per = chains // len(devs)
    # one program per device, each with its share of the chains (device 0 the first ones,
    # with the seed's key, so that its chains are those of a one-device run of them)
    parts = []
    for d, dev in enumerate(devs):
        sl = slice(d * per, (d + 1) * per)
        dyn = (
            logdensity,
            z_init[sl],
            zf,
            M,
            eps0[sl],
            key,
        )
        if len(devs) > 1:
            dyn = jax.tree_util.tree_map(
                lambda x, dev=dev: jax.device_put(x, dev) if eqx.is_array(x) else x, dyn
            )
        parts.append(
            (*dyn, n1, n2, int(draws), int(max_tree_depth), float(target_accept), vectorized)
        )
    where = [(d * per, chains) for d in range(len(devs))]
    t0 = time.perf_counter()
    program = eqx.filter_jit(_run)
    if len(devs) == 1 or not (n1 and n2):
        compiled = _on_devices(
            lambda aw: program.lower(*aw[0], chain_slice=aw[1]).compile(), list(zip(parts, where))
        )
        t_compile = time.perf_counter() - t0
        outs = _on_devices(
            lambda caw: jax.block_until_ready(caw[0](*caw[1], chain_slice=caw[2])),
            list(zip(compiled, parts, where)),
        )
    else:
        # stage 1 on every device, the pooled sums of all chains, then the rest: the
        # same adaptation as on one device
        def first(aw):
            a, w = aw
            c = program.lower(*a, "stage1", chain_slice=w).compile()
            t = time.perf_counter()
            return jax.block_until_ready(c(*a, "stage1", chain_slice=w)), time.perf_counter() - t

        res1 = _on_devices(first, list(zip(parts, where)))
        t_compile = time.perf_counter() - t0 - max(t for _, t in res1)
        outs1 = [o for o, _ in res1]
        carries = [o[5][0] for o in outs1]
        pooled = [sum(np.asarray(c[k]) for c in carries) for k in (4, 5, 6)]

        def rest(arg):
            a, o, dev, w = arg
            carry, ok1, fb1 = o[5]
            cin = ((*carry[:4], *(jax.device_put(v, dev) for v in pooled)), ok1, fb1)
            t = time.perf_counter()
            c = program.lower(*a, "rest", cin, chain_slice=w).compile()
            dt = time.perf_counter() - t
            return jax.block_until_ready(c(*a, "rest", cin, chain_slice=w)), dt

        res2 = _on_devices(rest, list(zip(parts, outs1, devs, where)))
        t_compile += max(t for _, t in res2)
        outs = [
            (
                jax.tree_util.tree_map(lambda u, v: np.concatenate([u, v], axis=1), o1[0], o2[0]),
                *o2[1:3],
                o1[3],
                o1[4],
            )
            for o1, (o2, _) in zip(outs1, res2, strict=True)
        ]
    if not bool(outs[0][4]) and not all(bool(np.all(o[3])) for o in outs):
        raise ValueError(
            "the log density is not finite at `z_fallback` nor at some start "
            "(a failed solve, or a start outside a prior's support)."
        )
    trace = {k: np.concatenate([np.asarray(o[0][k]) for o in outs], axis=0) for k in outs[0][0]}
    eps = np.concatenate([np.asarray(o[1]) for o in outs])
    metric = np.asarray(outs[0][2])
    ok = np.concatenate([np.asarray(o[3]) for o in outs])
    n_warm = n1 + n2
    warm = {k: v[:, :n_warm] for k, v in trace.items()}
    trace = {k: v[:, n_warm:] for k, v in trace.items()}
    z = trace.pop("position")
    return Chains(
        z=z,
        stats=trace,
        step_size=eps,
        metric=metric,
        warmup_steps=warm["n_steps"],
        warmup_divergences=warm["diverging"],
        started_at_fallback=~ok,
        wall_time=time.perf_counter() - t0,
        compile_time=t_compile,
        chain_method=chain_method,
        n_devices=len(devs),
    )


def _on_devices(fn, items):
    """`[fn(x) for x in items]`, each in its own thread when there are several (XLA
    releases the GIL while it compiles and runs, and a CPU device runs a program on the
    calling thread: one thread per device is what puts each device on its own core)."""
    if len(items) == 1:
        return [fn(items[0])]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(len(items)) as pool:
        return list(pool.map(fn, items))


def _chain_devices(devices, chains: int) -> list:
    """The devices the chains are split over (in equal shares)."""
    local = jax.local_devices()
    if devices is None:
        n = max(d for d in range(1, len(local) + 1) if chains % d == 0)
        devs = local[:n]
    elif isinstance(devices, bool):
        raise ValueError(f"`devices` must be a number of devices or a sequence, got {devices}.")
    elif isinstance(devices, (int, np.integer)):
        if not 1 <= devices <= len(local):
            raise ValueError(
                f"`devices` must lie in [1, {len(local)}] (the local devices), got {devices}; "
                "for more host devices set XLA_FLAGS=--xla_force_host_platform_device_count=N "
                "before jax starts."
            )
        devs = local[: int(devices)]
    else:
        devs = list(devices)
        if not devs:
            raise ValueError("`devices` must name at least one device.")
    if chains % len(devs):
        raise ValueError(
            f"`chains` ({chains}) must be a multiple of the number of devices ({len(devs)}): "
            "change `chains` or `devices`."
        )
    return devs


# --------------------------------------------------------------------------------------
# Diagnostics (ArviZ)


# --------------------------------------------------------------------------------------
# Tempered SMC


class Particles(eqx.Module):
    """What [`imrax.rheometry.posterior.smc`][] returns (host arrays).

    - `z`: equal-weight draws at the target, shape `(runs, particles, p)`.
    - `lp`: their log densities, `(runs, particles)`.
    - `temperatures`: each run's tempering schedule (from 0, the reference, to 1).
    - `acceptance`, `jump_acceptance`: each run's mean acceptance per stage of the
      random-walk steps and of the jumps proposed from the reference.
    - `log_evidence`: each run's estimate of $\\ln \\int p$ (the reference is
      normalised): runs that disagree by much more than a few tenths found different
      parts of the target.
    - `evaluations`: log-density evaluations, all runs (batched over the particles).
    - `wall_time`: seconds, all runs; `compile_time`: seconds of the first stage
      (tracing and compiling, and that stage's run).
    """

    z: np.ndarray
    lp: np.ndarray
    temperatures: list
    acceptance: list
    jump_acceptance: list
    log_evidence: np.ndarray
    evaluations: int
    wall_time: float
    compile_time: float


def _log_normal(d, L):
    r"""$\ln N(d; 0, LL^T)$ less $\tfrac p2 \ln 2\pi$ ($L$ lower-triangular)."""
    w = jax.scipy.linalg.solve_triangular(L, d, lower=True)
    return -0.5 * jnp.sum(w**2) - jnp.sum(jnp.log(jnp.diag(L)))


class _Tempering(eqx.Module):
    r"""The tempering path of [`imrax.rheometry.posterior.smc`][]: the reference
    $\ln q$ (a mixture of Gaussians $N(m_k, L_kL_k^T)$: the rows of `mean`, `chol`,
    with weights $e^{w_k}$, `log_weight`; padded components have weight 0, so that a
    number of centres compiles once for every count up to a multiple of 16) and the
    increment $\ln p - \ln q$."""

    logdensity: Callable
    mean: jnp.ndarray
    chol: jnp.ndarray
    log_weight: jnp.ndarray
    support: Callable | None = None
    log_inside: jnp.ndarray | float = 0.0

    def _inside(self, u):
        return jnp.asarray(True) if self.support is None else self.support(u)

    def reference(self, u):
        # the mixture truncated to the support (renormalised by the fraction inside)
        lk = self._responsibilities(u)
        lq = jax.scipy.special.logsumexp(lk) - 0.5 * self.mean.shape[1] * math.log(2 * math.pi)
        return jnp.where(self._inside(u), lq - self.log_inside, -1e150)

    def draw_reference(self, key):
        ka, kb = jax.random.split(key)
        k = jax.random.categorical(ka, self.log_weight)
        eps = jax.random.normal(kb, self.mean.shape[1:], dtype=self.mean.dtype)
        return self.mean[k] + self.chol[k] @ eps

    def _responsibilities(self, u):
        return jax.vmap(lambda m, L: _log_normal(u - m, L))(self.mean, self.chol) + self.log_weight

    def _local_chol(self, u, scale):
        """The local random walk's $cL_k$: $k$ the reference component nearest `u`
        (highest responsibility), $c$ = `scale`."""
        return scale * self.chol[jnp.argmax(self._responsibilities(u))]

    def _local_step(self, u, v, scale):
        r"""$\ln Q(v \mid u)$ of the local random walk, $N(u, c^2 L_k L_k^T)$."""
        return _log_normal(v - u, self._local_chol(u, scale))

    def move(self, rng_key, state, logdensity_fn, scale):
        """One move of a particle at the current temperature: an independence
        Metropolis-Hastings step proposing from the reference (a jump anywhere along the
        valley its centres cover), then a random-walk Metropolis step shaped by the
        reference component nearest the particle (the valley's local cross-section:
        a global covariance of particles spread along a curved valley proposes off it),
        `scale` times that component's covariance. Returns the state and both
        acceptances."""
        import blackjax

        rw = blackjax.mcmc.random_walk
        k1, k2 = jax.random.split(rng_key)
        # blackjax's energy of a -> b is -ln p(b) - f(b, a), its acceptance
        # exp(E(b -> a) - E(a -> b)): the Metropolis-Hastings ratio
        # p(b) Q(a | b) / (p(a) Q(b | a)) needs f(b, a) = ln Q(a | b)
        state, jump = rw.build_rmh()(
            k1,
            state,
            logdensity_fn,
            lambda key, u: self.draw_reference(key),
            lambda b, a: self.reference(a.position),
        )

        def local(key, u):
            return u + self._local_chol(u, scale) @ jax.random.normal(key, u.shape, dtype=u.dtype)

        state, walk = rw.build_rmh()(
            k2,
            state,
            logdensity_fn,
            local,
            lambda b, a: self._local_step(b.position, a.position, scale),
        )
        return state, (walk.acceptance_rate, jump.acceptance_rate)

    def increment(self, u):
        # zero density as a finite -1e150: the tempered density q^(1-b) p^b at b = 0 is
        # then q, where -inf would give 0 x -inf = NaN. Outside the support the model is
        # not solved at all (a point far outside, alpha = 130, can take a solver's every
        # step): it is evaluated at the first centre instead and the value discarded
        inside = self._inside(u)
        v = self.logdensity(jnp.where(inside, u, self.mean[0]))
        return jnp.where(inside & jnp.isfinite(v), v - self.reference(u), -1e150)


def _smc_kernel(path: _Tempering, target_ess: float):
    import blackjax
    from blackjax.smc import adaptive_tempered, resampling

    return adaptive_tempered.build_kernel(
        logprior_fn=path.reference,
        loglikelihood_fn=path.increment,
        mcmc_step_fn=path.move,
        mcmc_init_fn=blackjax.mcmc.random_walk.init,
        resampling_fn=resampling.systematic,
        target_ess=target_ess,
    )


@eqx.filter_jit
def _batched_logdensity(logdensity, u):
    return jax.vmap(logdensity)(u)


@eqx.filter_jit
def _batched_jacobian(residual_fn, z):
    return jax.vmap(jax.jacfwd(residual_fn))(z)


@eqx.filter_jit
def _smc_stage(path, keys, states, scales, mcmc_steps, target_ess):
    """One SMC stage of every run together (`jax.vmap` over the runs: one batch of all
    their particles per move): resample, `mcmc_steps` moves (`_Tempering.move`, the
    local walk's scale `scales`) at the current temperature, re-weight to the next (a run
    already at 1 stays there, its weights uniform). Returns the states, each run's mean
    acceptances (walk, jump) and log evidence increment."""

    def one(key, state, scale):
        new, info = _smc_kernel(path, target_ess)(key, state, mcmc_steps, {"scale": scale[None]})
        walk, jump = info.update_info
        return new, jnp.mean(walk), jnp.mean(jump), info.log_likelihood_increment

    return jax.vmap(one)(keys, states, scales)


def smc(
    logdensity,
    mean,
    cov,
    *,
    particles: int = 256,
    runs: int = 2,
    mcmc_steps: int = 5,
    target_ess: float = 0.5,
    reference_scale: float = 2.0,
    seed: int = 0,
    max_stages: int = 60,
    support=None,
) -> Particles:
    r"""Adaptive tempered sequential Monte Carlo (blackjax) on any log density.

    Particles drawn from a Gaussian reference $q = N(\text{mean}, s^2\,\text{cov})$
    ($s$ = `reference_scale`; with several means, an equal mixture of such Gaussians,
    one at each: points along a valley) are carried along $\pi_\beta \propto q^{1-\beta}
    p^{\beta}$ from $\beta = 0$ to 1: each stage resamples them (systematic), moves
    each by `mcmc_steps` random-walk Metropolis steps at the current $\beta$ (the
    proposal: the particles' covariance times $2.38^2/p$, that factor adapted toward an
    acceptance of 0.3) and picks the next $\beta$ so that the re-weighting keeps an
    effective sample size of `target_ess` x `particles`. Once at $\beta = 1$ a last
    stage resamples and moves them once more, so the draws have equal weights.

    Unlike a chain, the particles do not have to find their way along the target: they
    start spread over the reference and the re-weighting moves them to where the target
    is, in proportion to its mass, also between separate stretches of a valley that a
    chain started on one of them never leaves. The runs are `jax.vmap`ped together:
    each random-walk step is one batched evaluation of all `runs * particles` log
    densities (plus three a stage). On a CPU a batch of 256 solves of the 82-frame QLKV
    record cost 1.4 ms a solve, against 52 ms for one solve alone. No gradients are
    needed.

    **Arguments:**

    - `logdensity`: `u -> ln p(u)` (traceable; a non-finite value is zero density).
    - `mean`, `cov`: the reference's centre `(p,)` (or centres `(k, p)`) and covariance
      `(p, p)` (or one per centre, `(k, p, p)`; e.g. the Laplace approximation at each
      centre); it should cover the target:
      `reference_scale` widens it, and centres spread along a valley (the re-fitted
      points of a profile) lengthen it.
    - `particles`, `runs`: particles per run; independent runs (their draws are
      reported as separate "chains", so that R-hat compares them).
    - `mcmc_steps`: random-walk steps per stage.
    - `target_ess`: the fraction of particles kept effective at each re-weighting
      (smaller: fewer stages, each a bigger step in $\beta$).
    - `seed`: the random seed.
    - `max_stages`: a run still short of $\beta = 1$ after this many stages raises an
      error (the reference is too far from the target).
    - `support`: `u -> bool`, cheap (no solve), false where the target is zero (outside
      the priors' supports). The reference is then truncated to it: the particles start
      inside (without it, a reference half outside a bound leaves every step in $\beta$
      with half the particles at zero weight, below `target_ess`, and the tempering never
      starts), and the log density is never evaluated outside.

    **Returns:** a [`imrax.rheometry.posterior.Particles`][].
    """
    require_sampler("tempered SMC")
    from blackjax.smc import tempered

    mean = jnp.asarray(mean, dtype=float)
    cov = jnp.asarray(cov, dtype=float)
    p = mean.shape[-1] if mean.ndim in (1, 2) else -1
    k = 1 if mean.ndim == 1 else mean.shape[0]
    if mean.ndim not in (1, 2) or k == 0 or cov.shape not in ((p, p), (k, p, p)):
        raise ValueError(
            "`mean` must have shape (p,) or (k, p) and `cov` (p, p) or (k, p, p), got "
            f"{mean.shape} and {cov.shape}."
        )
    if not bool(jnp.all(jnp.isfinite(mean))):
        raise ValueError("`mean` must be finite.")
    mean = jnp.atleast_2d(mean)
    for name, v, lo in (
        ("particles", particles, 8),
        ("runs", runs, 1),
        ("mcmc_steps", mcmc_steps, 1),
        ("max_stages", max_stages, 1),
    ):
        if not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"`{name}` must be an integer >= {lo}, got {v!r}.")
    if not 0 < target_ess < 1:
        raise ValueError(f"`target_ess` must lie in (0, 1), got {target_ess!r}.")
    if not (math.isfinite(reference_scale) and reference_scale > 0):
        raise ValueError(f"`reference_scale` must be positive, got {reference_scale!r}.")
    try:
        chol = np.broadcast_to(np.linalg.cholesky(np.asarray(cov)), (k, p, p))
    except np.linalg.LinAlgError:
        raise ValueError("`cov` must be symmetric positive definite.") from None
    pad = -k % 16 if k > 1 else 0
    path = _Tempering(
        support=support,
        logdensity=logdensity,
        mean=jnp.concatenate([mean, jnp.broadcast_to(mean[:1], (pad, p))]),
        chol=reference_scale
        * jnp.asarray(np.concatenate([chol, np.broadcast_to(chol[:1], (pad, p, p))])),
        log_weight=jnp.asarray(np.r_[np.full(k, -math.log(k)), np.full(pad, -np.inf)]),
    )
    n, m = int(runs), int(particles)
    key, k0 = jax.random.split(jax.random.key(int(seed)))
    # the starts: reference draws inside the support (8x as many drawn, the first kept)
    x0 = jax.vmap(jax.vmap(path.draw_reference))(jax.random.split(k0, (n, 8 * m)))
    if support is not None:
        ins = np.asarray(jax.vmap(jax.vmap(support))(x0))
        frac = float(ins.mean())
        if ins.sum(axis=1).min() < m:
            raise ValueError(
                f"tempered SMC: only {100 * frac:.2g} % of the reference lies inside the "
                "support; centre it inside (`mean`) or narrow it (`reference_scale`)."
            )
        order = np.argsort(~ins, axis=1, kind="stable")[:, :m]
        x0 = jnp.take_along_axis(x0, jnp.asarray(order)[..., None], axis=1)
        path = eqx.tree_at(lambda t: t.log_inside, path, jnp.asarray(math.log(frac)))
    else:
        x0 = x0[:, :m]
    states = jax.vmap(tempered.init)(x0)
    t_start = time.perf_counter()
    t_compile = 0.0
    # the local random walk's scale, in units of the reference components' own widths
    scales = np.full(n, 2.38 / math.sqrt(p) / float(reference_scale))
    beta = np.zeros(n)
    schedule, logz = [[0.0] for _ in range(n)], np.zeros(n)
    accept, jumps = [[] for _ in range(n)], [[] for _ in range(n)]
    evaluations, done = 0, np.zeros(n, dtype=bool)
    for stage in range(int(max_stages) + 1):
        final = beta >= 1.0  # runs at 1 before this stage: its moves are their last
        key, k = jax.random.split(key)
        t0 = time.perf_counter()
        states, acc, acc_jump, inc = _smc_stage(
            path,
            jax.random.split(k, n),
            states,
            jnp.asarray(scales),
            int(mcmc_steps),
            float(target_ess),
        )
        acc, acc_jump, inc = np.asarray(acc), np.asarray(acc_jump), np.asarray(inc)
        if stage == 0:
            t_compile = time.perf_counter() - t0  # the first call: tracing and compiling
        evaluations += n * m * (2 * int(mcmc_steps) + 3)
        beta_new = np.asarray(states.tempering_param, dtype=float)
        for r in range(n):
            if done[r]:
                continue
            accept[r].append(float(acc[r]))
            jumps[r].append(float(acc_jump[r]))
            if final[r]:
                done[r] = True
            else:
                schedule[r].append(float(beta_new[r]))
                logz[r] += float(inc[r])
        if done.all():
            break
        beta = beta_new
        # each proposal's scale toward an acceptance of 0.3
        scales = scales * np.exp(2.0 * np.clip(acc - 0.3, -0.25, 0.25))
    else:
        raise ValueError(
            f"tempered SMC: a run reached beta = {beta.min():.3g} after {max_stages} "
            "stages; the reference does not cover the target (widen `reference_scale` "
            "or centre it better) or raise `max_stages`."
        )
    z = np.asarray(states.particles)
    lp = np.asarray(_batched_logdensity(path.logdensity, states.particles.reshape(n * m, p)))
    evaluations += n * m
    return Particles(
        z=z,
        lp=lp.reshape(n, m),
        temperatures=[np.asarray(t) for t in schedule],
        acceptance=[np.asarray(a) for a in accept],
        jump_acceptance=[np.asarray(a) for a in jumps],
        log_evidence=logz,
        evaluations=evaluations,
        wall_time=time.perf_counter() - t_start,
        compile_time=t_compile,
    )


def _arviz():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ArviZ 0.x announces its 1.0 refactor on import
        import arviz

    return arviz


def _diagnostics(draws: dict) -> dict:
    """`{name: (rhat, ess_bulk, ess_tail)}` by ArviZ (rank-normalised split R-hat)."""
    az = _arviz()
    out = {}
    for n, x in draws.items():
        x = np.asarray(x, dtype=np.float64)
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            rh = float(az.rhat(x)) if x.shape[0] > 1 else math.nan
            eb = float(az.ess(x, method="bulk"))
            et = float(az.ess(x, method="tail"))
        out[n] = (rh, eb, et)
    return out


# --------------------------------------------------------------------------------------
# The result


def _finite_or_none(v):
    v = float(v)
    return v if math.isfinite(v) else None


class Posterior(eqx.Module):
    """Posterior draws of a fit's parameters (host-side, SI units).

    **Fields:**

    - `names`: the parameters (as in the fit: flat names, `R0[trial_01]` for a record's).
    - `draws`: `{name: array (chains, draws)}` in physical units.
    - `z`: the draws in the fit's unconstrained coordinates, `(chains, draws, p)`.
    - `sample_stats`: `{"lp", "acceptance_rate", "diverging", "n_steps", "tree_depth",
      "energy"}`, each `(chains, draws)`.
    - `priors`: `{name: prior}`.
    - `diagnostics`: `{name: (rhat, ess_bulk, ess_tail)}` (ArviZ).
    - `laplace`: `{name: (value, lower, upper)}`: the fit's Laplace estimate and interval
      at `level`, for comparison.
    - `level`: the intervals' coverage.
    - `settings`: the sampler's settings and adapted step sizes.
    - `wall_time`, `compile_time`: seconds (the sampling program; compiling).
    - `gradients`, `gradient_rounds`: see [`imrax.rheometry.posterior.Chains`][].
    - `warmup_divergences`: divergent transitions during the warm-up (not in the draws).
    - `evaluations`: log-density evaluations (SMC; 0 for NUTS, which counts `gradients`).

    For `sampler="smc"` a "chain" is one independent SMC run and its "draws" are its
    equal-weight particles; `sample_stats` has `lp` and `diverging` (all false) only.
    """

    names: tuple
    draws: dict
    z: np.ndarray
    sample_stats: dict
    priors: dict
    diagnostics: dict
    laplace: dict
    level: float
    settings: dict
    wall_time: float
    compile_time: float
    gradients: int
    gradient_rounds: int
    warmup_divergences: int
    evaluations: int = 0
    derived: dict = eqx.field(default_factory=dict)

    def with_derived(self, label: str, values, unit: str = "") -> Posterior:
        """The posterior with a derived quantity's summary added (`values`: the quantity at
        every draw, `(chains, draws)`): median and equal-tailed interval at `level`, in
        `summary()["derived"]` and `format()`."""
        x = np.ravel(np.asarray(values, dtype=np.float64))
        if x.size != self.n_chains * self.n_draws:
            raise ValueError(
                f"`values` must hold one value per draw ({self.n_chains} x {self.n_draws}), "
                f"got {np.shape(values)}."
            )
        lo, med, hi = np.quantile(x, [(1 - self.level) / 2, 0.5, (1 + self.level) / 2])
        row = {
            "label": label,
            "unit": unit,
            "median": float(med),
            "lower": float(lo),
            "upper": float(hi),
            "level": self.level,
        }
        return eqx.tree_at(lambda p: p.derived, self, {**self.derived, label: row})

    @property
    def sampler(self) -> str:
        """`"nuts"` or `"smc"`."""
        return self.settings.get("sampler", "nuts")

    @property
    def n_chains(self) -> int:
        return int(self.z.shape[0])

    @property
    def n_draws(self) -> int:
        return int(self.z.shape[1])

    @property
    def divergences(self) -> int:
        """Divergent transitions among the draws (a trajectory that hit a prior bound or a
        failed solve counts too)."""
        return int(np.sum(self.sample_stats["diverging"]))

    def interval(self, name: str, level: float | None = None) -> tuple[float, float]:
        """The equal-tailed `level` interval of `name` (default the posterior's level)."""
        x = np.ravel(self.draws[self._name(name)])
        lv = self.level if level is None else float(level)
        if not 0 < lv < 1:
            raise ValueError(f"`level` must lie in (0, 1), got {level!r}.")
        lo, hi = np.quantile(x, [(1 - lv) / 2, (1 + lv) / 2])
        return float(lo), float(hi)

    def _name(self, name: str) -> str:
        if name in self.names:
            return name
        for n in self.names:
            if _base_name(n) == _base_name(name) and "[" not in n:
                return n
        raise ValueError(f"{name!r} was not sampled; sampled: {self.names}.")

    def table(self) -> list[dict]:
        """One JSON-ready row per parameter: `name`, `label`, `unit`, `mean`, `sd`,
        `median`, `lower`, `upper` (equal-tailed, at `level`), `rhat`, `ess_bulk`,
        `ess_tail`, `prior`, and the Laplace `laplace_value`, `laplace_lower`,
        `laplace_upper`."""
        rows = []
        for n in self.names:
            x = np.ravel(self.draws[n])
            lo, hi = self.interval(n)
            rh, eb, et = self.diagnostics[n]
            lap = self.laplace.get(n)
            base = _base_name(n)
            rows.append(
                {
                    "name": n,
                    "label": _LABELS.get(base, base) + n[len(n.split("[")[0]) :],
                    "unit": _UNITS.get(base, ""),
                    "mean": float(np.mean(x)),
                    "sd": float(np.std(x, ddof=1)),
                    "median": float(np.median(x)),
                    "lower": lo,
                    "upper": hi,
                    "level": self.level,
                    "rhat": _finite_or_none(rh),
                    "ess_bulk": _finite_or_none(eb),
                    "ess_tail": _finite_or_none(et),
                    "prior": self.priors[n].to_dict(),
                    "laplace_value": None if lap is None else _finite_or_none(lap[0]),
                    "laplace_lower": None if lap is None else _finite_or_none(lap[1]),
                    "laplace_upper": None if lap is None else _finite_or_none(lap[2]),
                }
            )
        return rows

    def summary(self) -> dict:
        """A JSON-ready dict: the table, the sampler's settings and statistics (divergences,
        acceptance, tree depth), cost (gradients, wall time) and the worst R-hat / ESS."""
        st = self.sample_stats
        rh = [d[0] for d in self.diagnostics.values() if math.isfinite(d[0])]
        ess = [d[1] for d in self.diagnostics.values() if math.isfinite(d[1])]
        if self.sampler == "smc":
            return {
                "kind": "posterior",
                "sampler": "adaptive tempered SMC, random-walk moves (blackjax)",
                "chains": self.n_chains,
                "draws": self.n_draws,
                "level": self.level,
                "parameters": self.table(),
                "settings": dict(self.settings),
                "divergences": 0,
                "acceptance_rate_mean": self.settings["acceptance_rate_mean"],
                "evaluations": int(self.evaluations),
                "gradients": 0,
                "wall_time_s": float(self.wall_time),
                "compile_time_s": float(self.compile_time),
                "max_rhat": max(rh) if rh else None,
                "min_ess_bulk": min(ess) if ess else None,
                "derived": dict(self.derived),
            }
        return {
            "kind": "posterior",
            "sampler": "NUTS (blackjax)",
            "chains": self.n_chains,
            "draws": self.n_draws,
            "level": self.level,
            "parameters": self.table(),
            "settings": dict(self.settings),
            "divergences": self.divergences,
            "warmup_divergences": int(self.warmup_divergences),
            "acceptance_rate_mean": float(np.mean(st["acceptance_rate"])),
            "tree_depth_mean": float(np.mean(st["tree_depth"])),
            "hit_max_tree_depth": float(
                np.mean(st["tree_depth"] >= self.settings["max_tree_depth"])
            ),
            "leapfrog_steps_mean": float(np.mean(st["n_steps"])),
            "gradients": int(self.gradients),
            "gradient_rounds": int(self.gradient_rounds),
            "wall_time_s": float(self.wall_time),
            "compile_time_s": float(self.compile_time),
            "max_rhat": max(rh) if rh else None,
            "min_ess_bulk": min(ess) if ess else None,
            "derived": dict(self.derived),
        }

    def to_json(self, path=None, indent: int = 2) -> str:
        """The summary as JSON text (written to `path` if given)."""
        text = json.dumps(self.summary(), indent=indent)
        if path is not None:
            with open(path, "w") as f:
                f.write(text + "\n")
        return text

    def format(self) -> str:
        """A plain-text table: median, interval, Laplace interval, R-hat and ESS per
        parameter, then divergences and cost."""
        pct = f"{100 * self.level:g} %"
        lines = [
            f"{'parameter':<12} {'median':>11}   {pct + ' posterior':<25} "
            f"{pct + ' Laplace':<25} {'R-hat':>6} {'ESS':>6}  prior"
        ]
        for r in self.table():
            lap = (
                ""
                if r["laplace_lower"] is None or r["laplace_upper"] is None
                else f"[{r['laplace_lower']:10.4g}, {r['laplace_upper']:10.4g}]"
            )
            rh = "  n/a" if r["rhat"] is None else f"{r['rhat']:6.3f}"
            es = "   n/a" if r["ess_bulk"] is None else f"{r['ess_bulk']:6.0f}"
            lines.append(
                f"{r['label']:<12} {r['median']:11.5g}   "
                f"[{r['lower']:10.4g}, {r['upper']:10.4g}] {lap:<25} {rh:>6} {es:>6}"
                f"  {self.priors[r['name']]}"
            )
        for d in self.derived.values():
            lines.append(
                f"{d['label']}: median {d['median']:.5g} {d['unit']}, {pct} posterior "
                f"[{d['lower']:.5g}, {d['upper']:.5g}]"
            )
        s = self.summary()
        if self.sampler == "smc":
            st = self.settings
            lines.append(
                f"tempered SMC: {self.n_chains} runs x {self.n_draws} particles, "
                f"{'/'.join(str(k) for k in st['stages'])} stages, {st['mcmc_steps']} "
                f"random-walk moves a stage (acceptance {st['acceptance_rate_mean']:.2f}); "
                "log evidence of the runs " + ", ".join(f"{v:.2f}" for v in st["log_evidence"])
            )
            lines.append(
                f"{self.evaluations} log-density evaluations (batched over the particles); "
                f"{self.wall_time:.1f} s ({self.compile_time:.1f} s in first calls)"
            )
            return "\n".join(lines)
        lines.append(
            f"{self.n_chains} chains x {self.n_draws} draws "
            f"(warm-up {self.settings['warmup']}); divergences {s['divergences']} "
            f"(warm-up {s['warmup_divergences']}); acceptance "
            f"{s['acceptance_rate_mean']:.2f}; tree depth {s['tree_depth_mean']:.2f} "
            f"(max {self.settings['max_tree_depth']} reached in "
            f"{100 * s['hit_max_tree_depth']:.0f} %)"
        )
        how = self.settings.get("chain_method", "sequential")
        rounds = f", {self.gradient_rounds} batched rounds" if how == "vectorized" else ""
        ndev = self.settings.get("devices", 1)
        on = f" on {ndev} devices" if ndev > 1 else ""
        lines.append(
            f"{self.gradients} gradients ({how} chains{on}{rounds}); "
            f"{self.wall_time:.1f} s ({self.compile_time:.1f} s compiling)"
        )
        return "\n".join(lines)

    def to_inference_data(self):
        """An ArviZ `InferenceData`: `posterior` (physical units), `sample_stats` (`lp`,
        `acceptance_rate`, `diverging`, `n_steps`, `tree_depth`, `energy`; `lp` is the log
        posterior in the fit's $z$), and in the attributes (of the data and of its
        `posterior` group) the priors, units and sampler settings as JSON text."""
        az = _arviz()
        attrs = {
            "inference_library": "blackjax",
            "sampler": "NUTS" if self.sampler == "nuts" else "adaptive tempered SMC",
            "priors": json.dumps({n: self.priors[n].to_dict() for n in self.names}),
            "units": json.dumps({n: _UNITS.get(_base_name(n), "") for n in self.names}),
            "settings": json.dumps(self.settings),
            "level": self.level,
        }
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            idata = az.from_dict(
                posterior={n: np.asarray(self.draws[n]) for n in self.names},
                sample_stats={k: np.asarray(v) for k, v in self.sample_stats.items()},
                attrs=attrs,
            )
        idata.posterior.attrs.update(attrs)  # pyright: ignore[reportAttributeAccessIssue] - arviz adds the groups at runtime
        return idata

    def plot_corner(self, path=None, **kwargs):
        """[`imrax.rheometry.posterior.plot_corner`][] of these draws."""
        return plot_corner(self, path, **kwargs)


# --------------------------------------------------------------------------------------
# Entry points


def _z_support(prior: AbstractPrior, transform):
    """The prior's support mapped to z (NaN, outside the transform's range, -> +-inf)."""
    lo, hi = prior.support()
    with np.errstate(all="ignore"):
        zl = float(transform.inverse(jnp.asarray(lo))) if math.isfinite(lo) else -math.inf
        zh = float(transform.inverse(jnp.asarray(hi))) if math.isfinite(hi) else math.inf
    return (-math.inf if not zl == zl else zl), (math.inf if not zh == zh else zh)


def _z_precision(prior: AbstractPrior, transform) -> float:
    """$1/w^2$, $w$ the prior's central-95 % width in z over 3.92 (0 for an improper
    prior or one the transform cannot map)."""
    if not prior.proper:
        return 0.0
    with np.errstate(all="ignore"):
        a = float(transform.inverse(jnp.asarray(prior.quantile(0.025))))
        b = float(transform.inverse(jnp.asarray(prior.quantile(0.975))))
    w = (b - a) / 3.92
    return 1.0 / w**2 if math.isfinite(w) and w > 0 else 0.0


def sample_least_squares(
    residual_fn,
    z,
    space: ParameterSpace,
    *,
    n_frames: int | None = None,
    residuals=None,
    jacobian=None,
    priors: dict | None = None,
    sigma: float | None = None,
    chains: int = 4,
    draws: int = 500,
    warmup: int = 300,
    seed: int = 0,
    max_tree_depth: int = 5,
    target_accept: float = 0.8,
    level: float = 0.95,
    adapt_metric: bool = True,
    init_scale: float = 1.0,
    laplace: dict | None = None,
    chain_method: str | None = None,
    devices=None,
    sampler: str = "nuts",
    mcmc_steps: int = 5,
    target_ess: float = 0.5,
    reference_scale: float = 2.0,
    reference_points=None,
) -> Posterior:
    r"""Sample the posterior of a least-squares problem $r(z)$ around its optimum `z`.

    The engine of [`imrax.rheometry.posterior.sample`][], for any residual function.
    The metric is the Laplace covariance regularised by the priors:
    $(J^TJ/s^2 + \mathrm{diag}(1/w_k^2))^{-1}$, $s^2 = S/N$ (or $\sigma^2$), $w_k$ prior
    $k$'s width in $z$ (95 % range / 3.92; none for a `Flat` prior). The chains start at
    Laplace draws (scaled by `init_scale`), moved back inside the priors' supports.

    **Arguments:**

    - `residual_fn`: `z -> r` (traceable; reverse-mode differentiable).
    - `z`: the optimum, `(p,)`, inside every prior's support.
    - `space`: the [`imrax.rheometry.ParameterSpace`][] of `z` (names and transforms).
    - `n_frames`: $N$ (default the length of $r$).
    - `residuals`, `jacobian`: $r$ and $\partial r/\partial z$ at `z` (default
      evaluated here, the Jacobian by forward-mode AD); a fit passes its own.
    - `priors`: `{name: prior}` overriding the defaults
      ([`imrax.rheometry.posterior.resolve_priors`][]).
    - `sigma`: the known noise level in the residuals' units; default unknown
      (Jeffreys prior, marginalised).
    - `chains`, `draws`, `warmup`, `seed`, `max_tree_depth`, `target_accept`,
      `adapt_metric`, `chain_method`, `devices`: as [`imrax.rheometry.posterior.nuts`][].
    - `level`: the coverage of the reported intervals.
    - `init_scale`: the spread of the starts, in Laplace standard deviations.
    - `laplace`: `{name: (value, lower, upper)}` to report beside the posterior (default
      computed from $J$: Student-$t$ intervals, as [`imrax.rheometry.laplace`][]).
    - `sampler`: `"nuts"` (chains, [`imrax.rheometry.posterior.nuts`][]) or `"smc"`
      (tempered sequential Monte Carlo, [`imrax.rheometry.posterior.smc`][]: `chains`
      independent runs of `draws` particles each, from the Laplace approximation widened
      by `reference_scale`; `warmup`, `max_tree_depth`, `target_accept`,
      `adapt_metric`, `init_scale`, `chain_method` and `devices` are NUTS's and unused).
    - `mcmc_steps`, `target_ess`, `reference_scale`: SMC's, as
      [`imrax.rheometry.posterior.smc`][].
    - `reference_points`: SMC: more centres of its reference, `(k, p)` in z (e.g. a
      profile's re-fitted points, `Profile.z`, along a valley), each with its own
      regularised Laplace covariance; points outside a prior's support are left out.

    **Returns:** a [`imrax.rheometry.posterior.Posterior`][].
    """
    require_sampler("posterior sampling")
    if sampler not in ("nuts", "smc"):
        raise ValueError(f"`sampler` must be 'nuts' or 'smc', got {sampler!r}.")
    if not 0 < level < 1:
        raise ValueError(f"`level` must lie in (0, 1), got {level!r}.")
    if not isinstance(chains, (int, np.integer)) or chains < 1:
        raise ValueError(f"`chains` must be a positive integer, got {chains!r}.")
    if sigma is not None and not (math.isfinite(float(sigma)) and float(sigma) > 0):
        raise ValueError(f"`sigma` must be a positive noise level, got {sigma!r}.")
    if not (math.isfinite(init_scale) and init_scale >= 0):
        raise ValueError(f"`init_scale` must be >= 0, got {init_scale!r}.")
    names = space.names
    z = np.asarray(z, dtype=np.float64)
    p = len(names)
    if z.shape != (p,):
        raise ValueError(f"`z` must have shape ({p},) for parameters {names}, got {z.shape}.")
    pri = resolve_priors(names, priors)
    if residuals is None:
        residuals = eqx.filter_jit(lambda f, zz: f(zz))(residual_fn, jnp.asarray(z))
    if jacobian is None:
        jacobian = eqx.filter_jit(lambda f, zz: jax.jacfwd(f)(zz))(residual_fn, jnp.asarray(z))
    r0 = np.asarray(residuals, dtype=np.float64).ravel()
    if not np.all(np.isfinite(r0)):
        raise ValueError("the residuals at the optimum `z` are not finite.")
    N = r0.size if n_frames is None else int(n_frames)
    if N <= p:
        raise ValueError(f"`n_frames` = {N} cannot determine {p} parameters.")
    J = np.asarray(jacobian, dtype=np.float64)
    if J.shape != (r0.size, p) or not np.all(np.isfinite(J)):
        raise ValueError(f"`jacobian` must be a finite ({r0.size}, {p}) array at `z`.")
    # the optimum must be admissible
    x_hat = {k: float(v) for k, v in space.to_physical(jnp.asarray(z)).items()}
    for n in names:
        if not np.isfinite(float(pri[n].log_prob(x_hat[n]))):
            raise ValueError(
                f"the optimum {n} = {x_hat[n]:.6g} lies outside its prior {pri[n]}; "
                f"widen it: `priors={{{n!r}: ...}}`."
            )
    S = float(r0 @ r0)
    s2 = S / N if sigma is None else float(sigma) ** 2
    prec = np.array(
        [_z_precision(pri[n], tr) for n, tr in zip(names, space.transforms, strict=True)]
    )
    H = J.T @ J / s2 + np.diag(prec)
    H = H + np.eye(p) * 1e-10 * max(float(np.max(np.diag(H))), 1e-300)
    cov = np.linalg.inv(H)
    cov = 0.5 * (cov + cov.T)
    L = np.linalg.cholesky(cov)
    # starts: Laplace draws, coordinates outside a prior's support put back at the optimum
    rng = np.random.default_rng(int(seed))
    z0 = z + init_scale * rng.standard_normal((chains, p)) @ L.T
    zlh = np.array([_z_support(pri[n], tr) for n, tr in zip(names, space.transforms, strict=True)])
    out = (z0 <= zlh[:, 0]) | (z0 >= zlh[:, 1])
    z0 = np.where(out, z, z0)
    logpost = LogPosterior(
        residual_fn=residual_fn,
        space=space,
        priors=tuple(pri[n] for n in names),
        n_frames=N,
        sigma=None if sigma is None else float(sigma),
    )
    if sampler == "smc":
        # in z itself: a particle outside a support has zero weight and a random-walk
        # move there is rejected, no wall to diverge at; the bound map's u would stretch
        # the reference over its exponential tails instead (near a bound, where
        # dz/du ~ 0, a Laplace width in z is a very wide one in u)
        centres, covs = z[None], cov[None]
        if reference_points is not None:
            extra = np.asarray(reference_points, dtype=np.float64).reshape(-1, p)
            extra = extra[np.isfinite(np.asarray(jax.vmap(logpost.log_prior)(jnp.asarray(extra))))]
            if extra.size:
                # each centre's own regularised Laplace covariance (the valley's local
                # cross-section), the noise level of the optimum's
                # (padded to a multiple of 16 points: one compiled program for many counts)
                padded = np.concatenate([extra, np.broadcast_to(extra[:1], (-len(extra) % 16, p))])
                Js = np.asarray(_batched_jacobian(residual_fn, jnp.asarray(padded)))[: len(extra)]
                Hs = np.einsum("kni,knj->kij", Js, Js) / s2 + np.diag(prec)
                good = np.all(np.isfinite(Hs), axis=(1, 2))
                cs = np.linalg.inv(Hs[good] + np.eye(p) * 1e-10 * np.max(np.diag(H)))
                centres = np.concatenate([centres, extra[good]])
                covs = np.concatenate([covs, 0.5 * (cs + np.swapaxes(cs, 1, 2))])
        return _smc_posterior(
            logpost,
            centres,
            covs,
            space,
            pri,
            laplace
            if laplace is not None
            else _laplace_from_jacobian(z, r0, J, N, space, level, sigma),
            level=level,
            runs=chains,
            particles=draws,
            mcmc_steps=mcmc_steps,
            target_ess=target_ess,
            reference_scale=reference_scale,
            seed=seed,
            settings={
                "noise": (
                    "unknown (Jeffreys prior, marginalised)"
                    if sigma is None
                    else f"known sigma = {float(sigma):g}"
                ),
                "n_frames": N,
            },
        )
    # the sampler's coordinates: the priors' bounds removed, the metric mapped to them
    # the bound map's scale: each coordinate's Laplace standard deviation (at most a
    # quarter of a two-sided support)
    width = np.where(np.isfinite(zlh).all(axis=1), zlh[:, 1] - zlh[:, 0], np.inf)
    scale = np.minimum(np.sqrt(np.diag(cov)), width / 4)
    bounds = _BoundMap(
        lo=jnp.asarray(zlh[:, 0]), hi=jnp.asarray(zlh[:, 1]), scale=jnp.asarray(scale)
    )
    u_hat = np.asarray(bounds.to_u(jnp.asarray(z)))
    D = np.asarray(bounds.derivative(jnp.asarray(u_hat)))
    cov_u = cov / np.outer(D, D)
    ch = nuts(
        _InSamplerCoordinates(logpost, bounds),
        np.asarray(bounds.to_u(jnp.asarray(z0))),
        inverse_mass_matrix=cov_u,
        seed=seed,
        warmup=warmup,
        draws=draws,
        max_tree_depth=max_tree_depth,
        target_accept=target_accept,
        adapt_metric=adapt_metric,
        z_fallback=u_hat,
        chain_method=chain_method,
        devices=devices,
    )
    zs = np.asarray(bounds.to_z(jnp.asarray(ch.z)))
    stats = dict(ch.stats)
    # the log posterior in z (the sampler's lp less the bound map's log Jacobian)
    stats["lp"] = stats["lp"] - np.asarray(bounds.log_jacobian(jnp.asarray(ch.z)))
    phys = space.to_physical(jnp.asarray(zs))
    draws_x = {n: np.asarray(phys[n], dtype=np.float64) for n in names}
    if laplace is None:
        laplace = _laplace_from_jacobian(z, r0, J, N, space, level, sigma)
    settings = {
        "chains": int(chains),
        "draws": int(draws),
        "warmup": int(warmup),
        "seed": int(seed),
        "max_tree_depth": int(max_tree_depth),
        "target_accept": float(target_accept),
        "adapt_metric": bool(adapt_metric),
        "init_scale": float(init_scale),
        "chain_method": ch.chain_method,
        "devices": ch.n_devices,
        "noise": (
            "unknown (Jeffreys prior, marginalised)"
            if sigma is None
            else f"known sigma = {float(sigma):g}"
        ),
        "n_frames": N,
        "sampler": "nuts",
        "step_size": [float(e) for e in ch.step_size],
        "started_at_optimum": int(np.sum(ch.started_at_fallback)),
    }
    return Posterior(
        names=names,
        draws=draws_x,
        z=zs,
        sample_stats=stats,
        priors=pri,
        diagnostics=_diagnostics(draws_x),
        laplace=laplace,
        level=float(level),
        settings=settings,
        wall_time=ch.wall_time,
        compile_time=ch.compile_time,
        gradients=ch.gradients,
        gradient_rounds=ch.gradient_rounds,
        warmup_divergences=int(np.sum(ch.warmup_divergences)),
    )


def _smc_posterior(
    logdensity,
    z_hat,
    cov,
    space,
    pri,
    laplace,
    *,
    level,
    runs,
    particles,
    mcmc_steps,
    target_ess,
    reference_scale,
    seed,
    settings,
) -> Posterior:
    """`sample_least_squares(..., sampler="smc")`: the SMC draws as a `Posterior`."""
    pt = smc(
        logdensity,
        z_hat,
        cov,
        support=_InSupport(logdensity),
        particles=particles,
        runs=runs,
        mcmc_steps=mcmc_steps,
        target_ess=target_ess,
        reference_scale=reference_scale,
        seed=seed,
    )
    zs, lp = pt.z, pt.lp
    phys = space.to_physical(jnp.asarray(zs))
    names = space.names
    draws_x = {n: np.asarray(phys[n], dtype=np.float64) for n in names}
    acc = np.concatenate(pt.acceptance)
    jump = np.concatenate(pt.jump_acceptance)
    return Posterior(
        names=names,
        draws=draws_x,
        z=zs,
        sample_stats={"lp": lp, "diverging": np.zeros(lp.shape, dtype=bool)},
        priors=pri,
        diagnostics=_diagnostics(draws_x),
        laplace=laplace,
        level=float(level),
        settings={
            "sampler": "smc",
            "runs": int(runs),
            "particles": int(particles),
            "mcmc_steps": int(mcmc_steps),
            "target_ess": float(target_ess),
            "reference_scale": float(reference_scale),
            "reference_centres": int(np.shape(z_hat)[0]),
            "seed": int(seed),
            **settings,
            "stages": [int(t.size) - 1 for t in pt.temperatures],
            "acceptance_rate_mean": float(np.mean(acc)),
            "jump_acceptance_rate_mean": float(np.mean(jump)),
            "log_evidence": [float(v) for v in pt.log_evidence],
        },
        wall_time=pt.wall_time,
        compile_time=pt.compile_time,
        gradients=0,
        gradient_rounds=0,
        warmup_divergences=0,
        evaluations=pt.evaluations,
    )


def _laplace_from_jacobian(z, r, J, N, space, level, sigma):
    from .uncertainty import student_t_quantile

    p = z.size
    dof = max(N - p, 1)
    s2 = float(r @ r) / dof if sigma is None else float(sigma) ** 2
    q = student_t_quantile(0.5 + level / 2, dof) if sigma is None else _ndtri(0.5 + level / 2)
    with np.errstate(all="ignore"):
        cov = s2 * np.linalg.pinv(J.T @ J)
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    mid = space.to_physical(jnp.asarray(z))
    lo = space.to_physical(jnp.asarray(z - q * se))
    hi = space.to_physical(jnp.asarray(z + q * se))
    return {n: (float(mid[n]), float(lo[n]), float(hi[n])) for n in space.names}


def sample(
    fit,
    *,
    priors: dict | None = None,
    chains: int = 4,
    draws: int = 500,
    warmup: int = 300,
    seed: int = 0,
    max_tree_depth: int = 5,
    target_accept: float = 0.8,
    sigma: float | None = None,
    level: float = 0.95,
    adapt_metric: bool = True,
    init_scale: float = 1.0,
    chain_method: str | None = None,
    devices=None,
    sampler: str = "nuts",
    mcmc_steps: int = 5,
    target_ess: float = 0.5,
    reference_scale: float = 2.0,
    reference_points="valley",
) -> Posterior:
    r"""Sample the posterior of a fit's parameters with NUTS (or tempered SMC).

    The likelihood is the fit's own residual function
    ([`imrax.rheometry.engine.problem_residuals`][], one record or several) with the
    noise level unknown and marginalised (Jeffreys prior; `sigma=` for a known one); the
    priors are [`imrax.rheometry.posterior.default_priors`][] overridden by `priors`.
    The chains start near the optimum `fit.z`, with the metric from `fit.jacobian`.

    **Arguments:**

    - `fit`: a [`imrax.rheometry.FitResult`][].
    - `priors`: `{name: prior}`, e.g. `{"mu": Flat(), "G": LogUniform(100, 1e5)}`.
    - `chains`, `draws`, `warmup`: chains (run together, `jax.vmap`) and iterations of
      each. The cost is about `gradient_rounds` (at most `(warmup + draws)` times
      $2^{d}-1$) batched gradients of the record's misfit.
    - `seed`: the random seed (starts and the sampler).
    - `max_tree_depth`: $d$, the cap on NUTS doublings (default 5: at most 31 leapfrog
      steps a draw; the whitened posterior rarely needs more than 7).
    - `target_accept`: the step-size adaptation's target acceptance.
    - `sigma`: the known noise level in the residuals' units (those of the record's
      `R_scale`, or its noise); default unknown.
    - `level`: the coverage of the reported intervals.
    - `adapt_metric`: re-estimate the metric from the warm-up draws (a curved posterior).
    - `init_scale`: the starts' spread around the optimum, in Laplace standard deviations.
    - `chain_method`: `"vectorized"` (the chains `jax.vmap`ped: one batched trajectory,
      each leapfrog step one batched gradient; the default on a GPU) or `"sequential"`
      (`jax.lax.map`: each chain its own trajectory; the default on a CPU, where a
      batched solve costs nearly as much as the solves one after another).
    - `devices`: the devices the chains are split over (default as many local devices
      as divide `chains`; see [`imrax.rheometry.posterior.nuts`][] for host devices on a
      multi-core CPU).
    - `sampler`: `"nuts"` or `"smc"`: tempered sequential Monte Carlo,
      [`imrax.rheometry.posterior.smc`][], `chains` runs of `draws` particles. Choose
      SMC where chains started near the optimum stay on one stretch of a long curved
      valley (QLKV's $G$-$\alpha$ valley on one weakly informative record: NUTS's
      R-hat 2.3-3.3, where SMC's runs agree; `docs/rheometry.md`).
    - `mcmc_steps`, `target_ess`, `reference_scale`: SMC's, as
      [`imrax.rheometry.posterior.smc`][].
    - `reference_points`: SMC: more centres of its reference, `(k, p)` in z, as
      [`imrax.rheometry.posterior.sample_least_squares`][]; `"valley"` (default): the
      points of the least identified parameter's profile
      ([`imrax.rheometry.profile.valley_points`][]: one profile, seconds to a minute),
      because a valley longer than the Laplace approximation at the optimum is missed
      by a reference around the optimum alone; `None`: the optimum alone.

    **Returns:** a [`imrax.rheometry.posterior.Posterior`][].
    """
    require_sampler("posterior sampling")
    for attr in ("misfit", "z", "jacobian", "residuals"):
        if not hasattr(fit, attr):
            raise ValueError(f"`fit` must be an imrax.rheometry.FitResult, got {fit!r}.")
    if sampler == "smc" and isinstance(reference_points, str):
        if reference_points != "valley":
            raise ValueError(
                f"`reference_points` must be 'valley', None or an array, got {reference_points!r}."
            )
        from .profile import valley_points

        reference_points = valley_points(fit)
    problem = as_problem(fit.misfit) if isinstance(fit.misfit, Misfit) else fit.misfit
    space = fit.space
    r = np.asarray(fit.residuals, dtype=np.float64).ravel()
    J = np.asarray(fit.jacobian, dtype=np.float64)
    unc = fit.uncertainty(level) if sigma is None else None
    if unc is not None:
        lap = {
            n: (float(unc.estimate[k]), float(unc.lower[k]), float(unc.upper[k]))
            for k, n in enumerate(unc.names)
        }
    else:
        lap = None
    post = sample_least_squares(
        _ProblemResiduals(problem),
        np.asarray(fit.z),
        space,
        n_frames=fit.n_frames,
        residuals=r,
        jacobian=J.reshape(r.size, -1),
        priors=priors,
        sigma=sigma,
        chains=chains,
        draws=draws,
        warmup=warmup,
        seed=seed,
        max_tree_depth=max_tree_depth,
        target_accept=target_accept,
        level=level,
        adapt_metric=adapt_metric,
        init_scale=init_scale,
        laplace=lap,
        chain_method=chain_method,
        devices=devices,
        sampler=sampler,
        mcmc_steps=mcmc_steps,
        target_ess=target_ess,
        reference_scale=reference_scale,
        reference_points=reference_points,
    )
    from .profile import ElasticPressure, _fixed_params, _has_elastic_pressure

    if _has_elastic_pressure(fit):  # the elastic quantity the record identifies
        pe = ElasticPressure()
        R = pe.resolve(fit)
        at = {n: np.asarray(v) for n, v in post.draws.items()}
        values = pe.value({**at, **(_fixed_params(fit) or {})}, R)
        post = post.with_derived(f"elastic pressure at R_max, {pe.label(R)}", values, "Pa")
    return post


# --------------------------------------------------------------------------------------
# Corner plot


#: Display units of the corner plot: SI unit -> (factor, label).
_DISPLAY = {"m": (1e6, "um"), "s": (1e6, "us")}


def plot_corner(
    posterior: Posterior,
    path=None,
    *,
    names=None,
    truth: dict | None = None,
    bins: int = 30,
    max_points: int = 4000,
):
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
