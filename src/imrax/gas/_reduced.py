"""Reduced-order gas: uniform-pressure bubble with a lumped wall heat flux."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._checks import check_nonnegative, check_positive
from ._base import AbstractGas


def transfer_coefficient(peclet):
    r"""Real part of the exact linear heat-transfer coefficient of a sphere.

    For small oscillations at angular frequency $\omega$, the homobaric energy equation gives
    the wall flux as $K\,\partial_r T|_R = -\beta(\mathrm{Pe})\,K\,(\bar T - T_\infty)/R$ with
    $z = \sqrt{i\,\mathrm{Pe}}$, $\mathrm{Pe} = \omega R^2/D$ and

    $\beta = \dfrac{z\coth z - 1}{1 - 3(z\coth z - 1)/z^2}$

    (Preston, Colonius & Brennen 2007). $\beta \to 5$ as $\mathrm{Pe} \to 0$ (a parabolic
    profile) and grows like $\sqrt{\mathrm{Pe}/2}$ for large $\mathrm{Pe}$ (a thin thermal
    boundary layer).

    **Arguments:**

    - `peclet`: thermal Péclet number $\omega R^2/D$ [-] (float or NumPy array, > 0).

    **Returns:** $\mathrm{Re}\,\beta$ [-] as a NumPy float or array.
    """
    pe = np.asarray(peclet, dtype=float)
    if np.any(~np.isfinite(pe)) or np.any(pe <= 0):
        raise ValueError(f"`peclet` must be positive and finite, got {peclet!r}.")
    z = np.sqrt(1j * pe)
    small = np.abs(z) < 1e-2
    zs = np.where(small, 1.0, z)
    g = zs / np.tanh(zs) - 1.0
    beta = g / (1.0 - 3.0 * g / zs**2)
    beta = np.where(small, 5.0 + 0j, beta)  # the series limit, 5 + O(Pe)
    return np.real(beta)[()]


class ReducedHeatTransfer(AbstractGas):
    r"""Homobaric ideal gas with a lumped wall heat flux (Preston, Colonius & Brennen 2007).

    Between the polytropic law and the resolved [`imrax.EnergyEquation`][]: the temperature
    field is replaced by its bubble mean $\bar T$ (ideal gas at fixed mass, so
    $\bar T \propto p_b R^3$), and the wall flux by a transfer coefficient $\beta$:

    $\dot p_b = \frac{3}{R}\left[-\kappa p_b \dot R - (\kappa - 1)\,\beta\,
    \tau(\bar T)/R\right]$, $\quad\tau(T) = \int_{T_\infty}^{T}K\,dT = \tfrac A2
    (T^2 - T_\infty^2) + B(T - T_\infty)$.

    The Kirchhoff variable $\tau$ carries $K(T) = AT + B$ exactly as in the energy equation
    (for constant $K$ the flux is the familiar $\beta K(\bar T - T_\infty)/R$). One extra
    state holds $\ln(\bar T/T_\infty)$, whose rate is $\dot p_b/p_b + 3\dot R/R$.

    Limits: $\beta = 0$ is the adiabatic polytropic law ($k = \kappa$); $\beta \to \infty$ pins
    $\bar T = T_\infty$, the isothermal law. The default $\beta = 5$ is the low-Péclet limit of
    the exact linear transfer function ([`imrax.gas.transfer_coefficient`][]); see
    `docs/performance.md` for its measured error against the energy equation.

    **Arguments:**

    - `heat_transfer_coefficient`: $\beta$ [-] (>= 0), default 5.
    - `heat_capacity_ratio`: $\kappa$ [-], default 1.4 (air).
    - `conductivity_slope`: $A$ in $K = AT + B$ [W/(m K^2)].
    - `conductivity_offset`: $B$ [W/(m K)].
    """

    heat_transfer_coefficient: jnp.ndarray = eqx.field(default=5.0, converter=jnp.asarray)
    heat_capacity_ratio: jnp.ndarray = eqx.field(default=1.4, converter=jnp.asarray)
    conductivity_slope: jnp.ndarray = eqx.field(default=5.28e-5, converter=jnp.asarray)
    conductivity_offset: jnp.ndarray = eqx.field(default=1.165e-2, converter=jnp.asarray)

    def __check_init__(self):
        check_nonnegative(self.heat_transfer_coefficient, "heat_transfer_coefficient")
        check_positive(self.heat_capacity_ratio - 1.0, "heat_capacity_ratio - 1")
        check_nonnegative(self.conductivity_slope, "conductivity_slope", " W/(m K^2)")
        check_positive(self.conductivity_offset, "conductivity_offset", " W/(m K)")

    @property
    def n_extra(self):
        return 1

    def initial_extra(self, medium, p_b=None):
        return jnp.zeros((1,))

    def temperature(self, extra, medium, p_b=None):
        """Bubble-mean temperature $\\bar T$ [K], shape `(..., 1)`."""
        return medium.temperature * jnp.exp(extra)

    def rates(self, R, Rdot, p_b, extra, medium):
        kappa = self.heat_capacity_ratio
        A, B, Ti = self.conductivity_slope, self.conductivity_offset, medium.temperature
        T_mean = Ti * jnp.exp(extra[0])
        tau = 0.5 * A * (T_mean**2 - Ti**2) + B * (T_mean - Ti)
        pdot = (
            3.0 / R * (-kappa * p_b * Rdot - (kappa - 1) * self.heat_transfer_coefficient * tau / R)
        )
        return pdot, jnp.reshape(pdot / p_b + 3.0 * Rdot / R, (1,))
