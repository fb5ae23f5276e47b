"""Homobaric gas with a resolved temperature field (energy equation)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._checks import check_positive
from ._base import AbstractGas
from ._liquid_heat import (
    LiquidHeat,
    conduction_wall_temperature,
    liquid_dependencies,
    liquid_temperature,
)

if TYPE_CHECKING:
    from .._medium import Medium


class EnergyEquation(AbstractGas):
    r"""Homobaric ideal gas with heat conduction (Prosperetti 1991; Warnez & Johnsen 2015).

    $\dot p_b = \frac{3}{R}\left[(\kappa-1)K\partial_r T|_R - \kappa p_b\dot R\right]$ and the
    energy equation for $T(r, t)$ with cold-wall $T(R) = T_\infty$ and $\partial_r T(0) = 0$,
    written in $y = r/R \in [0, 1]$ for the Kirchhoff variable
    $\tau = \int_{T_\infty}^T K\,dT = \tfrac A2(T^2 - T_\infty^2) + B(T - T_\infty)$:

    $\partial_t\tau|_y = \frac{\kappa-1}{\kappa}\frac{TK}{p_b}\left[\dot p_b +
    \frac{1}{R^2}\left(\tau_{yy} + \frac2y\tau_y\right)\right] + \frac{y\dot R - v}{R}\tau_y$,
    $v = \left[(\kappa-1)\tau_y/R - y R\dot p_b/3\right]/(\kappa p_b)$.

    Discretisation: `n_points` = $N$ unknowns at $y_j = j/N$, $j = 0..N-1$ ($\tau_N = 0$ at the
    wall); second-order central differences; at the centre $\tau_y = 0$ and the Laplacian is
    $3\tau_{yy}$; the wall gradient is one-sided second order. The state holds
    $\tau/(K(T_\infty)T_\infty)$.

    **Arguments:**

    - `n_points`: $N \ge 3$ (static: changing it recompiles).
    - `heat_capacity_ratio`: $\kappa$ [-], default 1.4 (air).
    - `conductivity_slope`: $A$ in $K = AT + B$ [W/(m K^2)].
    - `conductivity_offset`: $B$ [W/(m K)].
    - `max_temperature`: the solve stops with `RESULTS.temperature_invalid` above this [K]
      (static; default 1e6 K). It is a numerical guard against runaway heating, not a
      physical bound: the ideal-gas model with $K = AT + B$ is not physical above
      ~1e4 K, yet the paper's own 0.3 % case peaks near 8e4 K at collapse.
    - `liquid`: `None` (default: the wall at $T_\infty$, a cold liquid) or an
      [`imrax.gas.LiquidHeat`][]: heat conduction in the surrounding material, the wall
      temperature $T_w$ set by the continuity of the heat flux, $\tau_N = \tau(T_w)$
      (`docs/liquid_heat.md`). Its $M - 1$ nodes follow the gas's in the state.
    """

    n_points: int = eqx.field(default=25, static=True)
    heat_capacity_ratio: jnp.ndarray = eqx.field(default=1.4, converter=jnp.asarray)
    conductivity_slope: jnp.ndarray = eqx.field(default=5.28e-5, converter=jnp.asarray)
    conductivity_offset: jnp.ndarray = eqx.field(default=1.165e-2, converter=jnp.asarray)
    max_temperature: float = eqx.field(default=1e6, static=True)
    liquid: LiquidHeat | None = None

    def __check_init__(self):
        check_conducting_gas(self, "the energy equation needs at least 3 grid points")

    @property
    def n_extra(self):
        return self.n_points + (self.liquid.n_extra if self.liquid is not None else 0)

    @property
    def grid(self):
        """Node positions $y_j = j/N$, centre to wall inclusive (length $N + 1$)."""
        return jnp.linspace(0.0, 1.0, self.n_points + 1)

    def rate_dependencies(self):
        # Three-point stencil; the wall gradient (hence p_b's rate, and through it every
        # node's) uses the last two nodes. With the liquid, the wall temperature uses the
        # last two gas nodes and the first two liquid nodes.
        N = self.n_points
        idx = np.arange(N)
        extra_on = np.abs(idx[:, None] - idx[None, :]) <= 1
        pdot_on = idx >= N - 2
        extra_on = extra_on | pdot_on[None, :]
        if self.liquid is not None:
            every = np.ones(N, dtype=bool)
            return liquid_dependencies(self.liquid, extra_on, pdot_on, pdot_on, every)
        return pdot_on, extra_on

    def _tau_ref(self, medium):
        return kirchhoff_reference(self, medium)

    def _radicand(self, tau, medium):
        return kirchhoff_radicand(self, tau, medium)

    def _temperature_from_tau(self, tau, medium):
        return kirchhoff_temperature(self, tau, medium)

    def initial_extra(self, medium, p_b=None):
        return jnp.zeros((self.n_extra,))

    def wall_temperature(self, extra: jax.Array, medium: Medium, p_b=None) -> jax.Array:
        r"""$T_w$ [K]: $T_\infty$, or with `liquid` the root of the flux balance
        $K\partial_y T|_{1^-} = K_l\partial_y T_l|_{1^+}$ (a quadratic in $T_w$)."""
        N = self.n_points
        if self.liquid is None:
            return jnp.broadcast_to(medium.temperature, extra.shape[:-1]) * 1.0
        tau = extra[..., :N] * self._tau_ref(medium)
        theta = extra[..., N:]
        c, d = self.liquid.wall_gradient(jnp.moveaxis(theta, -1, 0), medium)
        # One-sided wall gradient of tau, (3 tau_w - 4 tau_{N-1} + tau_{N-2}) N / 2.
        a, b = 1.5 * N, 0.5 * N * (tau[..., N - 2] - 4 * tau[..., N - 1])
        return conduction_wall_temperature(
            a, b, self.conductivity_slope, self.conductivity_offset, c, d, medium.temperature
        )

    def _tau_of_temperature(self, T, medium):
        A, B, Ti = self.conductivity_slope, self.conductivity_offset, medium.temperature
        return 0.5 * A * (T**2 - Ti**2) + B * (T - Ti)

    def temperature(self, extra, medium, p_b=None):
        tau = extra[..., : self.n_points] * self._tau_ref(medium)
        tau_w = self._tau_of_temperature(self.wall_temperature(extra, medium), medium)
        tau_full = jnp.concatenate([tau, tau_w[..., None]], axis=-1)
        return self._temperature_from_tau(tau_full, medium)

    def liquid_temperature(self, extra: jax.Array, medium: Medium, p_b=None) -> jax.Array | None:
        """The liquid's temperature [K] at the wall and the interior nodes of
        `liquid.grid` (`None` without `liquid`)."""
        return liquid_temperature(self, extra, medium, p_b)

    def temperature_invalid(self, extra, medium):
        tau = extra[..., : self.n_points] * self._tau_ref(medium)
        rad = self._radicand(tau, medium)
        T = self._temperature_from_tau(tau, medium)
        return jnp.any(rad <= 0) | jnp.any(T > self.max_temperature) | jnp.any(T <= 0)

    def rates(self, R, Rdot, p_b, extra, medium):
        N = self.n_points
        kappa = self.heat_capacity_ratio
        tau_ref = self._tau_ref(medium)
        tau = extra[:N] * tau_ref
        if self.liquid is None:
            T_w, tau_w = medium.temperature, 0.0  # tau_N = 0 at a cold wall
        else:
            T_w = self.wall_temperature(extra, medium)
            tau_w = self._tau_of_temperature(T_w, medium)
        tau_y, lap, wall_grad = radial_derivatives(tau, tau_w)
        y = jnp.arange(N, dtype=float) / N
        pdot = 3.0 / R * ((kappa - 1) * wall_grad / R - kappa * p_b * Rdot)
        T = self._temperature_from_tau(tau, medium)
        K = self.conductivity_slope * T + self.conductivity_offset
        v = ((kappa - 1) * tau_y / R - y * R * pdot / 3.0) / (kappa * p_b)
        taudot = (kappa - 1) / kappa * T * K / p_b * (pdot + lap / R**2) + (
            y * Rdot - v
        ) / R * tau_y
        if self.liquid is None:
            return pdot, taudot / tau_ref
        theta_dot = self.liquid.rates(R, Rdot, T_w, extra[N:], medium)
        return pdot, jnp.concatenate([taudot / tau_ref, theta_dot])


def check_conducting_gas(gas, what: str) -> None:
    r"""The checks of a gas with a resolved temperature field (`n_points`, $\kappa$, $K(T)$,
    `max_temperature`); `what` says why 3 points are the least."""
    if not isinstance(gas.n_points, int) or gas.n_points < 3:
        raise ValueError(
            f"`n_points` must be an integer >= 3, got {gas.n_points!r}: {what} (25 is the default)."
        )
    check_positive(gas.heat_capacity_ratio - 1.0, "heat_capacity_ratio - 1")
    check_positive(gas.conductivity_offset, "conductivity_offset", " W/(m K)")
    check_positive(gas.conductivity_slope, "conductivity_slope", " W/(m K^2)")
    check_positive(gas.max_temperature, "max_temperature", " K")


def kirchhoff_reference(gas, medium):
    r"""$K(T_\infty)T_\infty$, the scale of the Kirchhoff variable in the state, for a gas
    with `conductivity_slope` $A$ and `conductivity_offset` $B$ ($K = AT + B$)."""
    T = medium.temperature
    return (gas.conductivity_slope * T + gas.conductivity_offset) * T


def kirchhoff_radicand(gas, tau, medium):
    r"""$B^2 + 2A(\tau + AT_\infty^2/2 + BT_\infty)$: positive for a physical temperature."""
    A, B, Ti = gas.conductivity_slope, gas.conductivity_offset, medium.temperature
    return B**2 + 2 * A * (tau + 0.5 * A * Ti**2 + B * Ti)


def kirchhoff_temperature(gas, tau, medium):
    r"""$T(\tau)$, the inverse of $\tau = \int_{T_\infty}^T K\,dT$ (guarded square root: an
    invalid radicand is reported by the gas's `temperature_invalid`)."""
    A, B = gas.conductivity_slope, gas.conductivity_offset
    rad = kirchhoff_radicand(gas, tau, medium)
    return (-B + jnp.sqrt(jnp.maximum(rad, 1e-300))) / A


def _central(f, wall_value):
    # First and second central differences on the uniform grid j/N (ghost f_{-1} = f_1 at the
    # centre, f_N = wall_value), and the one-sided second-order gradient at the wall.
    N = f.shape[-1]
    h = 1.0 / N
    full = jnp.concatenate([f, jnp.reshape(jnp.asarray(wall_value, dtype=f.dtype), (1,))])
    left = jnp.concatenate([full[1:2], full[: N - 1]])
    right = full[1:]
    f_y = jnp.where(jnp.arange(N) == 0, 0.0, (right - left) / (2 * h))
    f_yy = (right - 2 * f + left) / h**2
    wall_grad = (3.0 * full[N] - 4.0 * full[N - 1] + full[N - 2]) / (2 * h)
    return f_y, f_yy, wall_grad


def radial_derivatives(f, wall_value):
    r"""Derivatives in $y = r/R$ of a radial field on the gas grid: `(f_y, lap, f_y(1))`.

    `f` holds the $N$ unknowns at $y_j = j/N$, $j = 0..N-1$; `wall_value` is $f_N$ at
    $y = 1$. Second-order central differences; at the centre $f_y = 0$ (symmetry) and the
    Laplacian $f_{yy} + 2f_y/y$ is $3 f_{yy}$; the wall gradient is the one-sided
    $(3f_N - 4f_{N-1} + f_{N-2})/(2h)$.
    """
    N = f.shape[-1]
    f_y, f_yy, wall_grad = _central(f, wall_value)
    y = jnp.arange(N, dtype=float) / N
    y_safe = jnp.where(y == 0, 1.0, y)
    lap = jnp.where(y == 0, 3.0 * f_yy, f_yy + 2.0 * f_y / y_safe)
    return f_y, lap, wall_grad


def mapped_derivatives(f, wall_value, dy, d2y, y):
    r"""As [`radial_derivatives`][] on nodes $y_j = y(\xi_j)$ mapped from the uniform
    $\xi_j = j/N$ by an odd map with $y(1) = 1$: `dy`, `d2y` are $y'(\xi_j)$ and
    $y''(\xi_j)$, `y` the nodes ($j = 0..N$). $f_y = f_\xi/y'$ and
    $f_{yy} = (f_{\xi\xi} - y'' f_y)/y'^2$, second order in $1/N$; at the centre $f_y = 0$
    and the Laplacian is $3 f_{yy}$ ($y''(0) = 0$ for an odd map).
    """
    N = f.shape[-1]
    f_xi, f_xixi, wall_xi = _central(f, wall_value)
    f_y = f_xi / dy[:N]
    f_yy = (f_xixi - d2y[:N] * f_y) / dy[:N] ** 2
    centre = jnp.arange(N) == 0
    y_safe = jnp.where(centre, 1.0, y[:N])
    lap = jnp.where(centre, 3.0 * f_yy, f_yy + 2.0 * f_y / y_safe)
    return f_y, lap, wall_xi / dy[N]
