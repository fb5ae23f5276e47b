"""Abstract bubble-wall equation."""

from __future__ import annotations

import abc

import equinox as eqx


class AbstractWall(eqx.Module):
    """Equation of motion of the bubble wall: returns $\\ddot R$."""

    @abc.abstractmethod
    def acceleration(self, t, R, Rdot, p_b, pdot_b, R0, medium, gel, forcing):
        """$\\ddot R$ [m/s^2] given the SI state, $\\dot p_b$ [Pa/s] and the components."""

    def denominator(self, R, Rdot, medium, gel):
        """Coefficient of $\\ddot R$; the model is singular where it vanishes."""
        return R

    def speed_limit(self, medium):
        """Largest wall speed $|\\dot R|$ [m/s] at which the equation still means something,
        or `None` for no limit beyond the `denominator` guard. A state past it stops the solve
        with `RESULTS.supersonic_wall`."""
        return None
