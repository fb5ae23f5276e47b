"""Keller-Miksis wall equation (weakly compressible medium)."""

from __future__ import annotations

from typing import Literal

import equinox as eqx

from ._base import AbstractWall


class KellerMiksis(AbstractWall):
    r"""Keller-Miksis equation in the explicit form of `model.md` section 3:

    $\ddot R = \dfrac{(1 + \dot R/c)(p_w - p_\infty)/\rho + \tfrac{R}{\rho c}\left(\dot p_b
    + 2S\dot R/R^2 + \dot J_E + 4\mu\dot R^2/R^2\right) - \tfrac32(1 - \tfrac{\dot R}{3c})\dot R^2}
    {(1 - \dot R/c)R + 4\mu/(\rho c)}$, $p_w = p_b - 2S/R + J_E - 4\mu\dot R/R$.

    **Arguments:**

    - `convention`: `"advanced"` (default, the paper's): $p_\infty = P_0 + p_f(t + R/c)$.
      `"imr"` (the IMR codes'): $p_\infty = P_0 + p_f(t)$ with
      $-\tfrac{R}{\rho c}\dot p_f$ added to the numerator. They agree to $O(1/c)$.
    """

    convention: Literal["advanced", "imr"] = eqx.field(default="advanced", static=True)

    def __check_init__(self):
        if self.convention not in ("advanced", "imr"):
            raise ValueError(
                f"`convention` must be 'advanced' or 'imr', got {self.convention!r}."
            )

    def denominator(self, R, Rdot, medium, gel):
        c, rho = medium.sound_speed, medium.density
        return (1 - Rdot / c) * R + 4 * gel.viscosity / (rho * c)

    def acceleration(self, t, R, Rdot, p_b, pdot_b, R0, medium, gel, forcing):
        c, rho, S, P0 = (
            medium.sound_speed,
            medium.density,
            medium.surface_tension,
            medium.ambient_pressure,
        )
        mu = gel.viscosity
        JE = gel.elastic_integral(R, R0)
        JEdot = gel.elastic_integral_derivative(R, R0) * Rdot
        p_w = p_b - 2 * S / R + JE - 4 * mu * Rdot / R
        if self.convention == "advanced":
            p_inf = P0 + forcing.pressure(t + R / c)
            extra = 0.0
        else:
            p_inf = P0 + forcing.pressure(t)
            extra = -R / (rho * c) * forcing.pressure_rate(t)
        num = (
            (1 + Rdot / c) * (p_w - p_inf) / rho
            + R / (rho * c) * (pdot_b + 2 * S * Rdot / R**2 + JEdot + 4 * mu * Rdot**2 / R**2)
            - 1.5 * (1 - Rdot / (3 * c)) * Rdot**2
            + extra
        )
        return num / self.denominator(R, Rdot, medium, gel)
