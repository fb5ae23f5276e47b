"""Rayleigh-Plesset wall equation (incompressible medium)."""

from __future__ import annotations

import equinox as eqx

from ._base import AbstractWall


class RayleighPlesset(AbstractWall):
    r"""Rayleigh-Plesset equation, the $c \to \infty$ limit of Keller-Miksis:
    $R\ddot R + \tfrac32\dot R^2 = (p_w - p_\infty(t))/\rho$,
    $p_w = p_b - 2S/R + J$ (for a Kelvin-Voigt gel $J = J_E - 4\mu\dot R/R$).

    **Arguments:**

    - `max_mach`: the largest wall Mach number $|\dot R|/c$ integrated; a state past it
      stops the solve with `RESULTS.supersonic_wall`. Default 1: an incompressible model has
      no meaning there, and nothing else bounds it (unguarded, the histotripsy scenes of
      Table I collapse at $|\dot R| \sim 3\times10^5$ m/s on the 1 % gel and $5\times10^8$
      m/s on the 0.3 % gel, and report success). `None` integrates the model as it is (for
      its analytic limits, e.g. the Rayleigh collapse of an empty cavity). Use Keller-Miksis
      through a collapse."""

    max_mach: float | None = eqx.field(default=1.0, static=True)

    def acceleration(self, t, R, Rdot, p_w, medium, forcing):
        P0, rho = medium.ambient_pressure, medium.density
        p_inf = P0 + forcing.pressure(t)
        return ((p_w.value - p_inf) / rho - 1.5 * Rdot**2) / R

    def speed_limit(self, medium):
        """`max_mach` times the medium's sound speed (`None`: no limit)."""
        return None if self.max_mach is None else self.max_mach * medium.sound_speed
