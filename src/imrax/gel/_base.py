"""Abstract gel (constitutive) model."""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp


class AbstractGel(eqx.Module):
    r"""A Kelvin-Voigt-type gel: elastic stress of the stretch plus Newtonian viscosity.

    The wall equation needs the stress integral
    $J = \int_R^\infty 3\tau_{rr}/r\,dr = J_E(R) - 4\mu\dot R/R$, and the field post-processing
    needs the local radial deviatoric stresses. With $x = R_0/R$ and hoop stretch $\lambda$.

    A gel declares what a rheometry fit estimates of it: `fitted`, the names of its
    material parameters (fields), and `initial`, a generic starting value of each (SI
    units). A gel without `fitted` cannot be fitted (the fit says so, rather than fitting
    a guess of its parameters).
    """

    viscosity: eqx.AbstractVar[jnp.ndarray]
    fitted: ClassVar[tuple[str, ...] | None] = None
    initial: ClassVar[dict] = {}

    @abc.abstractmethod
    def elastic_integral(self, R, R0):
        """$J_E(R)$ [Pa], with `R0` the stress-free radius."""

    @abc.abstractmethod
    def elastic_integral_derivative(self, R, R0):
        """$dJ_E/dR$ [Pa/m], analytic."""

    @abc.abstractmethod
    def elastic_stress(self, stretch):
        r"""Elastic radial deviatoric stress $\tau^E_{rr}(\lambda)$ [Pa] at hoop stretch
        $\lambda = r/r_0$."""

    @property
    @abc.abstractmethod
    def shear_modulus_value(self):
        """Shear modulus [Pa] (zero for a Newtonian medium)."""

    def viscous_stress(self, R, Rdot, r):
        r"""Viscous radial deviatoric stress $\tau^V_{rr} = -4\mu R^2\dot R/r^3$ [Pa]."""
        return -4.0 * self.viscosity * R**2 * Rdot / r**3
