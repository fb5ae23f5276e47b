"""Abstract bubble-wall equation."""

from __future__ import annotations

import abc
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp


class WallPressure(NamedTuple):
    r"""The liquid's pressure at the wall, $p_w = p_b - 2S/R + J$ [Pa], assembled once (the
    bubble hands the gas's and surface tension's part to the gel, which adds its stress
    integral), and its time derivative split as
    $\dot p_w = $ `rate` $-$ (`instant_viscosity`$/R$) $\ddot R$: `instant_viscosity`
    $= -R\,\partial\dot p_w/\partial\ddot R$ [Pa s] is $4\mu$ for a Kelvin-Voigt gel, 0 for a
    gel without instantaneous viscosity (the spring-plus-Maxwell-arm gel), $4\Lambda\mu$ for
    the IMR codes' standard linear solid and Oldroyd-B (their solvent)."""

    value: jnp.ndarray
    rate: jnp.ndarray
    instant_viscosity: jnp.ndarray


class AbstractWall(eqx.Module):
    """Equation of motion of the bubble wall: returns $\\ddot R$."""

    @abc.abstractmethod
    def acceleration(self, t, R, Rdot, p_w: WallPressure, medium, forcing) -> jnp.ndarray:
        """$\\ddot R$ [m/s^2] given the SI wall state, the wall pressure and its rates, the
        medium and the far-field forcing."""

    def denominator(self, R, Rdot, medium, p_w: WallPressure):
        """Coefficient of $\\ddot R$; the model is singular where it vanishes."""
        return R

    def speed_limit(self, medium) -> jnp.ndarray | None:
        """Largest wall speed $|\\dot R|$ [m/s] at which the equation still means something,
        or `None` for no limit beyond the `denominator` guard. A state past it stops the solve
        with `RESULTS.supersonic_wall`."""
        return None
