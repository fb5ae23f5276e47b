"""Rayleigh-Plesset wall equation (incompressible medium)."""

from __future__ import annotations

from ._base import AbstractWall


class RayleighPlesset(AbstractWall):
    r"""Rayleigh-Plesset equation, the $c \to \infty$ limit of Keller-Miksis:
    $R\ddot R + \tfrac32\dot R^2 = (p_w - p_\infty(t))/\rho$,
    $p_w = p_b - 2S/R + J_E - 4\mu\dot R/R$."""

    def acceleration(self, t, R, Rdot, p_b, pdot_b, R0, medium, gel, forcing):
        S, P0, rho = medium.surface_tension, medium.ambient_pressure, medium.density
        p_w = p_b - 2 * S / R + gel.elastic_integral(R, R0) - 4 * gel.viscosity * Rdot / R
        p_inf = P0 + forcing.pressure(t)
        return ((p_w - p_inf) / rho - 1.5 * Rdot**2) / R
