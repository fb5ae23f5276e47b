r"""Priors of the posterior: densities in physical units, the physical defaults, and how a
user's `priors=` dict resolves against the fitted names."""

from __future__ import annotations

import abc
import math
import re
from collections.abc import Iterable, Mapping
from types import MappingProxyType

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from ..transforms import LABELS, PARAMETERS, UNITS, canonical_name, declared

__all__ = [
    "DEFAULT_PRIORS",
    "LASER_R0_PRIOR",
    "AbstractPrior",
    "Flat",
    "LogNormal",
    "LogUniform",
    "Normal",
    "Uniform",
    "default_priors",
    "resolve_priors",
]

#: Labels and SI units of the sampled parameters (the fits' tables, and R_max of a laser scene).
_LABELS: Mapping[str, str] = MappingProxyType({**LABELS, "start_radius": "R_max"})
_UNITS: Mapping[str, str] = MappingProxyType({**UNITS, "start_radius": "m"})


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
    def log_prob(self, x: ArrayLike) -> jax.Array:
        r"""$\ln \pi(x)$ at the physical value `x` (traceable)."""

    @abc.abstractmethod
    def support(self) -> tuple[float, float]:
        """`(lo, hi)`: the closed interval outside which the density is 0."""

    @abc.abstractmethod
    def quantile(self, q: float) -> float:
        """The `q` quantile ($0 < q < 1$) of a proper prior (host side)."""

    @abc.abstractmethod
    def to_dict(self) -> dict[str, str | float]:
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

    def log_prob(self, x: ArrayLike) -> jax.Array:
        return jnp.zeros_like(jnp.asarray(x, dtype=float))

    def support(self) -> tuple[float, float]:
        return (-math.inf, math.inf)

    def quantile(self, q: float) -> float:
        raise ValueError("a Flat prior is improper: it has no quantiles.")

    def to_dict(self) -> dict[str, str | float]:
        return {"type": "Flat"}

    @property
    def proper(self) -> bool:
        return False


class Uniform(AbstractPrior):
    r"""Uniform on $[\,$`lo`$,\,$`hi`$\,]$: $\pi(x) = 1/(hi - lo)$.

    **Arguments:**

    - `lo`, `hi`: finite bounds, `lo < hi`, in the parameter's units.
    """

    lo: float = eqx.field(static=True)
    hi: float = eqx.field(static=True)

    def __init__(self, lo: float, hi: float):
        lo = _real(lo, "lo", "Uniform")
        hi = _real(hi, "hi", "Uniform")
        if not hi > lo:
            raise ValueError(f"`hi` = {hi!r} must exceed `lo` = {lo!r} (Uniform prior).")
        self.lo, self.hi = lo, hi

    def log_prob(self, x: ArrayLike) -> jax.Array:
        x = jnp.asarray(x, dtype=float)
        inside = (x >= self.lo) & (x <= self.hi)
        return jnp.where(inside, -math.log(self.hi - self.lo), -jnp.inf)

    def support(self) -> tuple[float, float]:
        return (self.lo, self.hi)

    def quantile(self, q: float) -> float:
        return self.lo + float(q) * (self.hi - self.lo)

    def to_dict(self) -> dict[str, str | float]:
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

    def __init__(self, lo: float, hi: float):
        lo = _real(lo, "lo", "LogUniform")
        hi = _real(hi, "hi", "LogUniform")
        if not lo > 0:
            raise ValueError(f"`lo` = {lo!r} must be positive (LogUniform prior).")
        if not hi > lo:
            raise ValueError(f"`hi` = {hi!r} must exceed `lo` = {lo!r} (LogUniform prior).")
        self.lo, self.hi = lo, hi

    def log_prob(self, x: ArrayLike) -> jax.Array:
        x = jnp.asarray(x, dtype=float)
        inside = (x >= self.lo) & (x <= self.hi)
        xs = jnp.where(inside, x, self.lo)
        return jnp.where(inside, -jnp.log(xs) - math.log(math.log(self.hi / self.lo)), -jnp.inf)

    def support(self) -> tuple[float, float]:
        return (self.lo, self.hi)

    def quantile(self, q: float) -> float:
        return self.lo * (self.hi / self.lo) ** float(q)

    def to_dict(self) -> dict[str, str | float]:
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

    def __init__(self, mean: float, sd: float):
        self.mean = _real(mean, "mean", "Normal")
        sd = _real(sd, "sd", "Normal")
        if not sd > 0:
            raise ValueError(f"`sd` = {sd!r} must be positive (Normal prior).")
        self.sd = sd

    def log_prob(self, x: ArrayLike) -> jax.Array:
        u = (jnp.asarray(x, dtype=float) - self.mean) / self.sd
        return -0.5 * u**2 - math.log(self.sd * math.sqrt(2 * math.pi))

    def support(self) -> tuple[float, float]:
        return (-math.inf, math.inf)

    def quantile(self, q: float) -> float:
        return self.mean + self.sd * _ndtri(q)

    def to_dict(self) -> dict[str, str | float]:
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

    def __init__(self, median: float, sigma: float):
        median = _real(median, "median", "LogNormal")
        if not median > 0:
            raise ValueError(f"`median` = {median!r} must be positive (LogNormal prior).")
        sigma = _real(sigma, "sigma", "LogNormal")
        if not sigma > 0:
            raise ValueError(f"`sigma` = {sigma!r} must be positive (LogNormal prior).")
        self.median, self.sigma = median, sigma

    def log_prob(self, x: ArrayLike) -> jax.Array:
        x = jnp.asarray(x, dtype=float)
        pos = x > 0
        lx = jnp.log(jnp.where(pos, x, 1.0))
        u = (lx - math.log(self.median)) / self.sigma
        val = -0.5 * u**2 - lx - math.log(self.sigma * math.sqrt(2 * math.pi))
        return jnp.where(pos, val, -jnp.inf)

    def support(self) -> tuple[float, float]:
        return (0.0, math.inf)

    def quantile(self, q: float) -> float:
        return self.median * math.exp(self.sigma * _ndtri(q))

    def to_dict(self) -> dict[str, str | float]:
        return {"type": "LogNormal", "median": self.median, "sigma": self.sigma}


#: The default priors (physical units), by flat parameter name. See `default_priors`.
def _declared_prior(name: str, gel: object = None) -> AbstractPrior | None:
    """The default prior the parameter's declaration gives (`imrax._declared.Parameter`:
    the gel's own where `gel` declares `name`, else the registry's), or `None`."""
    p = declared(name, gel)
    if p is None or p.prior is None:
        return None
    kind, lo, hi = p.prior
    return {"LogUniform": LogUniform, "Uniform": Uniform}[kind](lo, hi)


#: The default priors (physical units), by flat parameter name, as the gels and the
#: experiment's registry declare them (`imrax.rheometry.transforms.PARAMETERS`).
#: See `default_priors`.
DEFAULT_PRIORS: Mapping[str, AbstractPrior] = MappingProxyType(
    {n: pr for n in PARAMETERS if (pr := _declared_prior(n)) is not None}
)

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


def default_priors(names: Iterable[str], gel: object = None) -> dict[str, AbstractPrior]:
    r"""The default prior of each parameter in `names` (physical units), as the parameter's
    declaration gives it (each gel declares its own parameters' priors; the experiment's,
    $R_0$, $t_0$, $R_\max$, are in `imrax._declared.EXPERIMENT`):

    | parameter | default | why |
    |---|---|---|
    | $G$ `shear_modulus` | `LogUniform(1, 1e6)` Pa | soft solids, scale-free |
    | $\alpha$ `stiffening` | `Uniform(0, 1)` | $\alpha \ge 0$; see below |
    | $\mu$ `viscosity` | `LogUniform(1e-4, 10)` Pa s | below water to a very viscous gel |
    | $R_0$ `R0` | `LogUniform(2e-9, 5e-6)` m | a cavitation nucleus, a few nm to a few um |
    | $R_0$ of a laser scene | `LogUniform(1e-7, 1e-3)` m | $R_{eq}$ (`start_radius` fitted) |
    | $R_\max$ `start_radius` | `LogUniform(1e-6, 1e-2)` m | laser bubbles |
    | $t_0$ `t_offset` | `Uniform(-1e-3, 1e-3)` s | flat; far wider than any record's cycle |
    | $\tau$ `relaxation_time` (Zener gels) | `LogUniform(1e-9, 1e-3)` s | ns to ms |

    $\alpha$: Table I has 0.015-0.028 and gel fits reach ~0.5; uniform rather than
    log-uniform because $\alpha = 0$, the neo-Hookean limit, is a physical value, and a
    log-uniform prior would need an arbitrary lower cut-off that would then decide where
    the $G/\alpha$ valley ends.

    A parameter of several records (`"R0[trial_01]"`) gets its base name's prior.

    **Arguments:**

    - `names`: fitted parameter names (flat names, aliases, or suffixed with a record).
    - `gel`: the fit's gel (or its class), whose own declarations come first (default:
      the registry's, `imrax.rheometry.transforms.PARAMETERS`).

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
        elif (declared_prior := _declared_prior(base, gel)) is not None:
            out[n] = declared_prior
        else:
            raise ValueError(
                f"no default prior for {n!r}; give one, e.g. "
                f"`priors={{{n!r}: imrax.rheometry.posterior.Uniform(lo, hi)}}` (or Flat() "
                f"if the data identify it). Defaults exist for {sorted(DEFAULT_PRIORS)}."
            )
    return out


def resolve_priors(
    names: Iterable[str], priors: Mapping[str, AbstractPrior] | None = None, gel: object = None
) -> dict[str, AbstractPrior]:
    """The prior of every name in `names`: `priors` overriding
    [`imrax.rheometry.posterior.default_priors`][].

    **Arguments:**

    - `names`: the fitted parameters (e.g. `fit.names`).
    - `priors`: `{name: prior}`; a key may be a flat name, an alias or label (`G`, `alpha`,
      `mu`, `t0`, `R_max`), a record's parameter (`"R0[trial_01]"`), or a base name that
      applies to every record (`"R0"`). A record's own key wins over its base name.
    - `gel`: the fit's gel, whose declared priors come first (`default_priors`).

    **Returns:** `{name: prior}` in the order of `names`.
    """
    names = tuple(names)
    priors = {} if priors is None else priors
    if not isinstance(priors, Mapping):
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
    defaults = default_priors(need, gel) if need else {}
    if need and any(_base_name(n) == "start_radius" for n in names):
        defaults = {n: (LASER_R0_PRIOR if _base_name(n) == "R0" else defaults[n]) for n in need}
    return {n: exact.get(n, by_base.get(_base_name(n), defaults.get(n))) for n in names}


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
