"""The surrounding medium (liquid/gel bulk properties)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ._checks import check_nonnegative, check_positive


class Medium(eqx.Module):
    r"""Bulk properties of the medium around the bubble, SI units.

    Defaults are those of Mancia et al. (2021) (water-like agarose at 25 C). Other published gel
    values (`density=1060.0, sound_speed=1430.0`) are a one-argument change.

    **Arguments:**

    - `density`: $\rho$ [kg/m^3].
    - `sound_speed`: $c$ [m/s].
    - `surface_tension`: $S$ [N/m].
    - `ambient_pressure`: $P_0$ [Pa].
    - `temperature`: $T_\infty$ [K], medium and initial gas temperature.
    """

    density: jnp.ndarray = eqx.field(default=998.2, converter=jnp.asarray)
    sound_speed: jnp.ndarray = eqx.field(default=1484.0, converter=jnp.asarray)
    surface_tension: jnp.ndarray = eqx.field(default=0.056, converter=jnp.asarray)
    ambient_pressure: jnp.ndarray = eqx.field(default=101325.0, converter=jnp.asarray)
    temperature: jnp.ndarray = eqx.field(default=298.15, converter=jnp.asarray)

    def __check_init__(self):
        check_positive(self.density, "density", " kg/m^3")
        check_positive(self.sound_speed, "sound_speed", " m/s")
        check_nonnegative(self.surface_tension, "surface_tension", " N/m")
        check_positive(self.ambient_pressure, "ambient_pressure", " Pa")
        check_positive(self.temperature, "temperature", " K")


#: Rayleigh's (1917) collapse-time constant, $t_R = 0.914681\,R_\max\sqrt{\rho/\Delta p}$.
RAYLEIGH_CONSTANT = 0.914681

#: The constant Mancia et al. (2021) scale their durations by (0.915, rounded).
PAPER_RAYLEIGH_CONSTANT = 0.915


def rayleigh_collapse_time(
    R_max, medium: Medium = Medium(), *, vapor_pressure=0.0, constant=RAYLEIGH_CONSTANT
):
    r"""Rayleigh's collapse time of an empty cavity,
    $t_R = 0.914681\,R_\max\sqrt{\rho/(P_0 - p_v)}$ [s].

    **Arguments:**

    - `R_max`: the radius the collapse starts from [m].
    - `medium`: supplies $\rho$ and $P_0$.
    - `vapor_pressure`: $p_v$ [Pa] inside the cavity (default 0).
    - `constant`: the prefactor (default Rayleigh's, `RAYLEIGH_CONSTANT`; the paper's scaled
      durations use `PAPER_RAYLEIGH_CONSTANT` = 0.915).

    **Returns:** $t_R$ [s].
    """
    dp = medium.ambient_pressure - vapor_pressure
    return constant * jnp.asarray(R_max) * jnp.sqrt(medium.density / dp)
