"""Quadratic-law Kelvin-Voigt (strain-stiffening) gel; neo-Hookean is its alpha = 0 case."""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .._checks import check_nonnegative
from .._declared import SHEAR_MODULUS, STIFFENING, VISCOSITY, Parameter
from ._base import AbstractKelvinVoigt


def _qlkv_integral(G, a, x):
    return 0.5 * G * (3 * a - 1) * (5 - 4 * x - x**4) + 2 * G * a * (
        27.0 / 40.0 + x**8 / 8 + x**5 / 5 + x**2 - 2 / x
    )


def _qlkv_integral_dx(G, a, x):
    return 0.5 * G * (3 * a - 1) * (-4 - 4 * x**3) + 2 * G * a * (x**7 + x**4 + 2 * x + 2 / x**2)


def _qlkv_stress(G, a, lam):
    lm4 = lam**-4
    return (2.0 * G / 3.0) * (1 + a * (lm4 + 2 * lam**2 - 3)) * (lm4 - lam**2)


class QuadraticKelvinVoigt(AbstractKelvinVoigt):
    r"""Quadratic-law Kelvin-Voigt gel (Yang, Cramer & Franck 2020; Mancia et al. 2021):

    $J_E = \tfrac{G(3\alpha-1)}{2}(5 - 4x - x^4)
           + 2G\alpha\left(\tfrac{27}{40} + \tfrac{x^8}{8} + \tfrac{x^5}{5} + x^2 - \tfrac2x\right)$,
    $x = R_0/R$, and
    $\tau^E_{rr} = \tfrac{2G}{3}\left[1 + \alpha(\lambda^{-4} + 2\lambda^2 - 3)\right](\lambda^{-4} - \lambda^2)$.

    **Arguments:**

    - `shear_modulus`: $G$ [Pa], >= 0.
    - `stiffening`: $\alpha$ [-], >= 0.
    - `viscosity`: $\mu$ [Pa s], >= 0.
    """

    shear_modulus: jnp.ndarray = eqx.field(converter=jnp.asarray)
    stiffening: jnp.ndarray = eqx.field(converter=jnp.asarray)
    viscosity: jnp.ndarray = eqx.field(converter=jnp.asarray)
    parameters: ClassVar[tuple[Parameter, ...]] = (SHEAR_MODULUS, STIFFENING, VISCOSITY)

    def __init__(self, shear_modulus, stiffening, viscosity):
        self.shear_modulus = shear_modulus
        self.stiffening = stiffening
        self.viscosity = viscosity

    def __check_init__(self):
        check_nonnegative(self.shear_modulus, "shear_modulus", " Pa")
        check_nonnegative(self.stiffening, "stiffening")
        check_nonnegative(self.viscosity, "viscosity", " Pa s")

    @property
    def shear_modulus_value(self):
        return self.shear_modulus

    def elastic_integral(self, R, R0):
        return _qlkv_integral(self.shear_modulus, self.stiffening, R0 / R)

    def elastic_integral_derivative(self, R, R0):
        x = R0 / R
        return _qlkv_integral_dx(self.shear_modulus, self.stiffening, x) * (-x / R)

    def elastic_stress(self, stretch):
        return _qlkv_stress(self.shear_modulus, self.stiffening, stretch)


class NeoHookean(AbstractKelvinVoigt):
    r"""Neo-Hookean Kelvin-Voigt gel, $J_E = -\tfrac G2(5 - 4x - x^4)$: QLKV with $\alpha = 0$.

    **Arguments:**

    - `shear_modulus`: $G$ [Pa], >= 0.
    - `viscosity`: $\mu$ [Pa s], >= 0.
    """

    shear_modulus: jnp.ndarray = eqx.field(converter=jnp.asarray)
    viscosity: jnp.ndarray = eqx.field(converter=jnp.asarray)
    parameters: ClassVar[tuple[Parameter, ...]] = (SHEAR_MODULUS, VISCOSITY)

    def __init__(self, shear_modulus, viscosity):
        self.shear_modulus = shear_modulus
        self.viscosity = viscosity

    def __check_init__(self):
        check_nonnegative(self.shear_modulus, "shear_modulus", " Pa")
        check_nonnegative(self.viscosity, "viscosity", " Pa s")

    @property
    def shear_modulus_value(self):
        return self.shear_modulus

    def elastic_integral(self, R, R0):
        x = R0 / R
        return -0.5 * self.shear_modulus * (5 - 4 * x - x**4)

    def elastic_integral_derivative(self, R, R0):
        x = R0 / R
        return -0.5 * self.shear_modulus * (-4 - 4 * x**3) * (-x / R)

    def elastic_stress(self, stretch):
        lm4 = stretch**-4
        return (2.0 * self.shear_modulus / 3.0) * (lm4 - stretch**2)
