"""Polytropic and isothermal gas."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .._checks import check_positive
from ._base import AbstractGas


class Polytropic(AbstractGas):
    r"""Polytropic gas, $p_b R^{3k}$ constant, so $\dot p_b = -3k\,p_b\dot R/R$.

    `polytropic_exponent=1.4` (default, air) is adiabatic; `1` is isothermal.

    **Arguments:**

    - `polytropic_exponent`: polytropic exponent $k$ [-].
    """

    polytropic_exponent: jnp.ndarray = eqx.field(default=1.4, converter=jnp.asarray)

    def __check_init__(self):
        check_positive(self.polytropic_exponent, "polytropic_exponent")

    @property
    def n_extra(self):
        return 0

    def initial_extra(self, medium, p_b=None):
        return jnp.zeros((0,))

    def rates(self, R, Rdot, p_b, extra, medium):
        return -3.0 * self.polytropic_exponent * p_b * Rdot / R, jnp.zeros((0,))


class Isothermal(AbstractGas):
    r"""Isothermal gas, $p_b R^3$ constant (the polytropic law with $k = 1$)."""

    @property
    def n_extra(self):
        return 0

    def initial_extra(self, medium, p_b=None):
        return jnp.zeros((0,))

    def rates(self, R, Rdot, p_b, extra, medium):
        return -3.0 * p_b * Rdot / R, jnp.zeros((0,))
