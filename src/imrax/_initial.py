"""Initial states of the bubble (the scene's start)."""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp

from ._checks import check_positive


class AbstractInitialState(eqx.Module):
    """Radius, wall speed and gas pressure at $t = 0$."""

    @abc.abstractmethod
    def state(self, R0, medium) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
        """Return `(R, Rdot, p_b)` at $t = 0$ in SI units."""


class Equilibrium(AbstractInitialState):
    r"""At rest at the stress-free radius, $p_b = P_0 + 2S/R_0$ (the histotripsy scene)."""

    def state(self, R0, medium):
        p = medium.ambient_pressure + 2 * medium.surface_tension / R0
        return R0, jnp.zeros_like(R0), p


class FreeOscillation(AbstractInitialState):
    r"""At rest at `start_radius` (e.g. $R_{max}$ of a laser-nucleated bubble) holding the gas of
    a bubble at equilibrium at the stress-free radius $R_0$ (= $R_{eq}$), expanded isothermally:
    $p_b(0) = (P_0 + 2S/R_0)(R_0/R_{start})^3 + p_v$ (`model.md` section 9).

    **Arguments:**

    - `start_radius`: radius at $t = 0$ [m].
    - `vapor_pressure`: added vapour pressure [Pa], default 0 (impervious interface).
    """

    start_radius: jnp.ndarray = eqx.field(converter=jnp.asarray)
    vapor_pressure: jnp.ndarray = eqx.field(default=0.0, converter=jnp.asarray)

    def __check_init__(self):
        check_positive(self.start_radius, "start_radius", " m")

    def state(self, R0, medium):
        p_eq = medium.ambient_pressure + 2 * medium.surface_tension / R0
        p = p_eq * (R0 / self.start_radius) ** 3 + self.vapor_pressure
        return self.start_radius, jnp.zeros_like(self.start_radius), p
