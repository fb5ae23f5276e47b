r"""The log posterior density: the fits' residuals as a likelihood, the priors through the
change of variables, the guard that turns a failed solve into a rejected point, and the
map that removes the priors' bounds for NUTS."""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp

from ..engine import problem_residuals
from ..transforms import ParameterSpace

__all__ = ["LogPosterior"]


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

    def log_likelihood(self, z: jax.Array) -> jax.Array:
        r"""$\ln L(z)$ (see the class)."""
        r = self.residual_fn(z)
        S = jnp.sum(r**2)
        if self.sigma is None:
            return -0.5 * self.n_frames * jnp.log(S)
        return -0.5 * S / self.sigma**2

    def log_prior(self, z: jax.Array) -> jax.Array:
        r"""$\sum_k \ln \pi_k(x_k) + \ln|dx_k/dz_k|$ at `z`."""
        x = self.space.to_physical(z)
        jac = jnp.log(jnp.abs(self.space.derivative(z)))
        lp = sum(p.log_prob(x[n]) for p, n in zip(self.priors, self.space.names, strict=True))
        return lp + jnp.sum(jac, axis=-1)

    def __call__(self, z: jax.Array) -> jax.Array:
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
