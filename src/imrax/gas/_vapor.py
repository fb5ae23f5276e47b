r"""Water vapour in the bubble, in the limit of infinitely fast evaporation and condensation.

$p_b = p_g + p_v$ with $p_v$ the saturation pressure at the (cold) wall, held constant; only
the gas part $p_g$ is compressed. The laser scene (`imrax.scenes.laser_bubble(...,
vapor=True)`) builds it; see `imrax.scenes` for the assumptions.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .._checks import check_nonnegative
from ._base import AbstractGas

#: Coefficients of $p_v(T) = A\,e^{-B/T}$ (`model.md` section 1): A [Pa], B [K].
VAPOR_A = 1.17e11
VAPOR_B = 5200.0


def saturation_vapor_pressure(T):
    r"""Saturation vapour pressure of water, $p_v(T) = 1.17\times10^{11}\,e^{-5200/T}$ [Pa].

    **Arguments:**

    - `T`: temperature [K].

    **Returns:** $p_v$ [Pa] (3.11 kPa at 298.15 K).
    """
    return VAPOR_A * jnp.exp(-VAPOR_B / jnp.asarray(T, dtype=float))


class WithVapor(AbstractGas):
    r"""A gas model plus a constant vapour partial pressure: $p_b = p_g + p_v$.

    The wrapped `gas` evolves the gas part $p_g = p_b - p_v$ (its rate, temperature field
    and validity checks all see $p_g$); $\dot p_b = \dot p_g$. See the module docstring
    for the assumptions.

    **Arguments:**

    - `gas`: the wrapped gas model (polytropic, isothermal or the energy equation).
    - `vapor_partial_pressure`: $p_v$ [Pa], >= 0.
    """

    gas: AbstractGas
    vapor_partial_pressure: jnp.ndarray = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        if isinstance(self.gas, WithVapor):
            raise ValueError("`gas` is already a WithVapor: wrap the bare gas model once.")
        check_nonnegative(self.vapor_partial_pressure, "vapor_partial_pressure", " Pa")

    @property
    def n_extra(self):
        return self.gas.n_extra

    @property
    def grid(self):
        """The wrapped gas's temperature grid (energy equation), if it has one."""
        return getattr(self.gas, "grid", None)

    def initial_extra(self, medium, p_b=None):
        return self.gas.initial_extra(medium, None if p_b is None else self._gas_pressure(p_b))

    def _gas_pressure(self, p_b):
        # p_g > 0 in any exact solution (it only scales with the volume); the floor only
        # keeps a wildly wrong trial point of an optimiser from producing NaN.
        return jnp.maximum(p_b - self.vapor_partial_pressure, 1e-12 * p_b)

    def rates(self, R, Rdot, p_b, extra, medium):
        return self.gas.rates(R, Rdot, self._gas_pressure(p_b), extra, medium)

    def rate_dependencies(self):
        return self.gas.rate_dependencies()

    def temperature(self, extra, medium, p_b=None):
        p_g = None if p_b is None else self._gas_pressure(p_b)
        return self.gas.temperature(extra, medium, p_g)

    def temperature_invalid(self, extra, medium):
        return self.gas.temperature_invalid(extra, medium)
