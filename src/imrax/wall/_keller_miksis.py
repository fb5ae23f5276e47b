"""Keller-Miksis wall equation (weakly compressible medium)."""

from __future__ import annotations

from typing import Literal

import equinox as eqx

from ._base import AbstractWall


class KellerMiksis(AbstractWall):
    r"""Keller-Miksis equation in the explicit form of `model.md` section 3:

    $\ddot R = \dfrac{(1 + \dot R/c)(p_w - p_\infty)/\rho + \tfrac{R}{\rho c}\,\dot p_w^{(0)}
    - \tfrac32(1 - \tfrac{\dot R}{3c})\dot R^2}{(1 - \dot R/c)R + \eta/(\rho c)}$,
    $p_w = p_b - 2S/R + J$, with $\dot p_w^{(0)}$ the wall pressure's rate at $\ddot R = 0$
    and $\eta = -R\,\partial\dot p_w/\partial\ddot R$ (`WallPressure.instant_viscosity`): for a
    Kelvin-Voigt gel $\dot p_w^{(0)} = \dot p_b + 2S\dot R/R^2 + \dot J_E + 4\mu\dot R^2/R^2$
    and $\eta = 4\mu$.

    **Arguments:**

    - `convention`: `"advanced"` (default, the paper's): $p_\infty = P_0 + p_f(t + R/c)$.
      `"imr"` (the IMR codes'): $p_\infty = P_0 + p_f(t)$ with
      $-\tfrac{R}{\rho c}\dot p_f$ added to the numerator. They agree to $O(1/c)$.
    """

    convention: Literal["advanced", "imr"] = eqx.field(default="advanced", static=True)

    def __check_init__(self):
        if self.convention not in ("advanced", "imr"):
            raise ValueError(f"`convention` must be 'advanced' or 'imr', got {self.convention!r}.")

    def denominator(self, R, Rdot, medium, p_w):
        c, rho = medium.sound_speed, medium.density
        return (1 - Rdot / c) * R + p_w.instant_viscosity / (rho * c)

    def acceleration(self, t, R, Rdot, p_w, medium, forcing):
        c, rho, P0 = medium.sound_speed, medium.density, medium.ambient_pressure
        if self.convention == "advanced":
            p_inf = P0 + forcing.pressure(t + R / c)
            extra = 0.0
        else:
            p_inf = P0 + forcing.pressure(t)
            extra = -R / (rho * c) * forcing.pressure_rate(t)
        num = (
            (1 + Rdot / c) * (p_w.value - p_inf) / rho
            + R / (rho * c) * p_w.rate
            - 1.5 * (1 - Rdot / (3 * c)) * Rdot**2
            + extra
        )
        return num / self.denominator(R, Rdot, medium, p_w)
