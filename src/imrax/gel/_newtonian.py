"""Newtonian (purely viscous) medium."""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .._checks import check_nonnegative
from .._declared import VISCOSITY, Parameter
from ._base import AbstractKelvinVoigt


class Newtonian(AbstractKelvinVoigt):
    r"""Newtonian liquid: no elasticity ($G = 0$), $J = -4\mu\dot R/R$.

    **Arguments:**

    - `viscosity`: $\mu$ [Pa s], >= 0. Default 1e-3 (water).
    """

    viscosity: jnp.ndarray = eqx.field(default=1e-3, converter=jnp.asarray)
    parameters: ClassVar[tuple[Parameter, ...]] = (VISCOSITY,)

    def __check_init__(self):
        check_nonnegative(self.viscosity, "viscosity", " Pa s")

    @property
    def shear_modulus_value(self):
        return jnp.zeros_like(self.viscosity)

    def elastic_integral(self, R, R0):
        return jnp.zeros_like(R)

    def elastic_integral_derivative(self, R, R0):
        return jnp.zeros_like(R)

    def elastic_stress(self, stretch):
        return jnp.zeros_like(stretch)
