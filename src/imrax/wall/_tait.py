r"""The Tait liquid shared by the enthalpy-form wall equations.

Tait's equation of state in the form of Gilmore (1952) and the IMR codes:
$(p + B)/(P_0 + B) = (\rho/\rho_0)^n$, with $\rho_0$ the medium's density at $P_0$. Its
enthalpy and sound speed,

$$h(p) = \int_{P_0}^p \frac{dp'}{\rho} = \frac{n}{n-1}\,\frac{P_0 + B}{\rho_0}
\left[\left(\frac{p + B}{P_0 + B}\right)^{(n-1)/n} - 1\right],\qquad
C^2(p) = \frac{n(p + B)}{\rho(p)} = c_0^2 + (n-1)h(p),$$

with $c_0^2 = n(P_0 + B)/\rho_0$. By default $B$ is set from the medium's sound speed,
$B = \rho_0 c^2/n - P_0$ (307 MPa for water, $c = 1484$ m/s, $n = 7.15$), so that the
liquid's far-field sound speed is the medium's; IMRv2's defaults are $n = 7.15$,
$B = 304.913$ MPa (`GAM`), with its sound speed set apart (`C8`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._checks import check_positive
from .._medium import Medium
from ._base import AbstractWall


def _optional_array(x):
    return None if x is None else jnp.asarray(x)


class AbstractTaitWall(AbstractWall):
    """A wall equation in the liquid's enthalpy with a Tait liquid (fields `tait_exponent`,
    `tait_pressure`)."""

    tait_exponent: jnp.ndarray = eqx.field(default=7.15, converter=jnp.asarray)
    tait_pressure: jnp.ndarray | None = eqx.field(default=None, converter=_optional_array)

    def __check_init__(self):
        check_positive(jnp.asarray(self.tait_exponent) - 1.0, "tait_exponent - 1")
        if self.tait_pressure is not None:
            check_positive(self.tait_pressure, "tait_pressure", " Pa")

    def tait_constants(self, medium: Medium) -> tuple[jax.Array, jax.Array]:
        r"""`(n, B)`: the Tait exponent and pressure constant [Pa] used with `medium`."""
        n = self.tait_exponent
        if self.tait_pressure is None:
            rho, c = medium.density, medium.sound_speed
            return n, rho * c**2 / n - medium.ambient_pressure
        return n, self.tait_pressure

    def enthalpy(self, p: jax.Array, medium: Medium) -> jax.Array:
        r"""$h(p) = \int_{P_0}^p dp'/\rho$ [J/kg] of the Tait liquid."""
        n, B = self.tait_constants(medium)
        ref = medium.ambient_pressure + B
        return n / (n - 1) * ref / medium.density * (((p + B) / ref) ** ((n - 1) / n) - 1)

    def density(self, p: jax.Array, medium: Medium) -> jax.Array:
        r"""$\rho(p)$ [kg/m^3] of the Tait liquid."""
        n, B = self.tait_constants(medium)
        return medium.density * ((p + B) / (medium.ambient_pressure + B)) ** (1 / n)

    def sound_speed(self, p: jax.Array, medium: Medium) -> jax.Array:
        r"""$C(p) = \sqrt{n(p + B)/\rho(p)}$ [m/s] of the Tait liquid."""
        n, B = self.tait_constants(medium)
        return jnp.sqrt(n * (p + B) / self.density(p, medium))
