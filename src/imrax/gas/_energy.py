"""Homobaric gas with a resolved temperature field (energy equation)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._checks import check_positive
from ._base import AbstractGas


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
    """

    n_points: int = eqx.field(default=25, static=True)
    heat_capacity_ratio: jnp.ndarray = eqx.field(default=1.4, converter=jnp.asarray)
    conductivity_slope: jnp.ndarray = eqx.field(default=5.28e-5, converter=jnp.asarray)
    conductivity_offset: jnp.ndarray = eqx.field(default=1.165e-2, converter=jnp.asarray)
    max_temperature: float = eqx.field(default=1e6, static=True)

    def __check_init__(self):
        if not isinstance(self.n_points, int) or self.n_points < 3:
            raise ValueError(
                f"`n_points` must be an integer >= 3, got {self.n_points!r}: the energy equation "
                "needs at least 3 grid points (25 is the default)."
            )
        check_positive(self.heat_capacity_ratio - 1.0, "heat_capacity_ratio - 1")
        check_positive(self.conductivity_offset, "conductivity_offset", " W/(m K)")
        check_positive(self.conductivity_slope, "conductivity_slope", " W/(m K^2)")
        check_positive(self.max_temperature, "max_temperature", " K")

    @property
    def n_extra(self):
        return self.n_points

    @property
    def grid(self):
        """Node positions $y_j = j/N$, centre to wall inclusive (length $N + 1$)."""
        return jnp.linspace(0.0, 1.0, self.n_points + 1)

    def rate_dependencies(self):
        # Three-point stencil; the wall gradient (hence p_b's rate, and through it every
        # node's) uses the last two nodes.
        N = self.n_points
        idx = np.arange(N)
        extra_on = np.abs(idx[:, None] - idx[None, :]) <= 1
        pdot_on = idx >= N - 2
        extra_on = extra_on | pdot_on[None, :]
        return pdot_on, extra_on

    def _tau_ref(self, medium):
        T = medium.temperature
        return (self.conductivity_slope * T + self.conductivity_offset) * T

    def _radicand(self, tau, medium):
        A, B, Ti = self.conductivity_slope, self.conductivity_offset, medium.temperature
        return B**2 + 2 * A * (tau + 0.5 * A * Ti**2 + B * Ti)

    def _temperature_from_tau(self, tau, medium):
        A, B = self.conductivity_slope, self.conductivity_offset
        rad = self._radicand(tau, medium)
        # Guarded square root: an invalid radicand is reported by `temperature_invalid`.
        return (-B + jnp.sqrt(jnp.maximum(rad, 1e-300))) / A

    def initial_extra(self, medium):
        return jnp.zeros((self.n_points,))

    def temperature(self, extra, medium):
        tau = extra * self._tau_ref(medium)
        tau_full = jnp.concatenate([tau, jnp.zeros(tau.shape[:-1] + (1,))], axis=-1)
        return self._temperature_from_tau(tau_full, medium)

    def temperature_invalid(self, extra, medium):
        tau = extra * self._tau_ref(medium)
        rad = self._radicand(tau, medium)
        T = self._temperature_from_tau(tau, medium)
        return jnp.any(rad <= 0) | jnp.any(T > self.max_temperature) | jnp.any(T <= 0)

    def rates(self, R, Rdot, p_b, extra, medium):
        N = self.n_points
        h = 1.0 / N
        kappa = self.heat_capacity_ratio
        A, B = self.conductivity_slope, self.conductivity_offset
        tau_ref = self._tau_ref(medium)
        tau = extra * tau_ref
        full = jnp.concatenate([tau, jnp.zeros((1,))])  # tau_N = 0 at the wall
        y = jnp.arange(N, dtype=float) * h
        left = jnp.concatenate([full[1:2], full[: N - 1]])  # ghost tau_{-1} = tau_1 at the centre
        right = full[1:]
        tau_y = jnp.where(jnp.arange(N) == 0, 0.0, (right - left) / (2 * h))
        tau_yy = (right - 2 * tau + left) / h**2
        y_safe = jnp.where(y == 0, 1.0, y)
        lap = jnp.where(y == 0, 3.0 * tau_yy, tau_yy + 2.0 * tau_y / y_safe)
        wall_grad = (-4.0 * full[N - 1] + full[N - 2]) / (
            2 * h
        )  # (3 tau_N - 4 tau_{N-1} + tau_{N-2})/2h
        pdot = 3.0 / R * ((kappa - 1) * wall_grad / R - kappa * p_b * Rdot)
        T = self._temperature_from_tau(tau, medium)
        K = A * T + B
        v = ((kappa - 1) * tau_y / R - y * R * pdot / 3.0) / (kappa * p_b)
        taudot = (kappa - 1) / kappa * T * K / p_b * (pdot + lap / R**2) + (
            y * Rdot - v
        ) / R * tau_y
        return pdot, taudot / tau_ref
