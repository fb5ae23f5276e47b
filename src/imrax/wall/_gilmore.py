r"""Gilmore's wall equation (Kirkwood-Bethe hypothesis) with a Tait liquid."""

from __future__ import annotations

from typing import Literal

import equinox as eqx

from ._tait import AbstractTaitWall


class Gilmore(AbstractTaitWall):
    r"""Gilmore's equation (Gilmore 1952, Caltech report 26-4; the Kirkwood-Bethe
    hypothesis) for a Tait liquid:

    $(1 - \tfrac{\dot R}{C})R\ddot R + \tfrac32(1 - \tfrac{\dot R}{3C})\dot R^2
    = (1 + \tfrac{\dot R}{C})H + (1 - \tfrac{\dot R}{C})\tfrac{R}{C}\dot H$,

    $H = h(p_w) - h(p_\infty(t))$, $\dot H = \dot p_w/\rho(p_w) - \dot p_\infty/\rho(p_\infty)$,
    $C = C(p_w) = \sqrt{c_0^2 + (n-1)h(p_w)}$ the liquid's sound speed at the wall, and $h$,
    $\rho$ of the Tait liquid ([`imrax.wall.AbstractTaitWall`][]); $p_w = p_b - 2S/R + J$,
    $p_\infty = P_0 + p_f(t)$. With $\dot p_w = \dot p_w^{(0)} - (\eta/R)\ddot R$:

    $\ddot R = \dfrac{(1 + \dot R/C)H + (1 - \dot R/C)\tfrac RC\dot H^{(0)}
    - \tfrac32(1 - \tfrac{\dot R}{3C})\dot R^2}{(1 - \dot R/C)(R + \eta/(\rho_w C))}$.

    The wall speed is bounded by the local sound speed $C$, which grows with the wall
    pressure: Gilmore stays meaningful through collapses where the far-field Mach number
    $|\dot R|/c_0$ exceeds one. As $c_0 \to \infty$ it is Rayleigh-Plesset, and it differs
    from [`imrax.KellerMiksis`][] at $O(\dot R^2/c^2)$.

    **Arguments:**

    - `tait_exponent`: $n$ [-], > 1. Default 7.15 (water).
    - `tait_pressure`: $B$ [Pa], or `None` (default) for $\rho_0 c^2/n - P_0$ (the
      medium's sound speed far away).
    - `convention`: `"gilmore"` (default, the equation above) or `"imr"` (IMRv2's
      `radial = 4`: $(R/C)\dot H$ without the factor $(1 - \dot R/C)$, the denominator
      $(1 - \dot R/C)R + \eta/(\rho_w C)$, and the far field linearised as
      $H = h(p_w) - p_f(t)/\rho_0$, $\dot H = \dot p_w/\rho_w - \dot p_f/\rho_0$). On the
      laser scene of `benchmarks/imrv2_memory_gels.py` `"imr"` is IMRv2 to 6e-8 of
      $R_\max$, and the two conventions are 3.2e-2 of $R_\max$ apart (first rebound 5 %).
    """

    convention: Literal["gilmore", "imr"] = eqx.field(default="gilmore", static=True)

    def __check_init__(self):
        if self.convention not in ("gilmore", "imr"):
            raise ValueError(f"`convention` must be 'gilmore' or 'imr', got {self.convention!r}.")

    def denominator(self, R, Rdot, medium, p_w):
        rho_w = self.density(p_w.value, medium)
        C = self.sound_speed(p_w.value, medium)
        if self.convention == "gilmore":
            return (1 - Rdot / C) * (R + p_w.instant_viscosity / (rho_w * C))
        return (1 - Rdot / C) * R + p_w.instant_viscosity / (rho_w * C)

    def acceleration(self, t, R, Rdot, p_w, medium, forcing):
        P0, rho0 = medium.ambient_pressure, medium.density
        rho_w = self.density(p_w.value, medium)
        C = self.sound_speed(p_w.value, medium)
        p_f, p_f_rate = forcing.pressure(t), forcing.pressure_rate(t)
        if self.convention == "gilmore":
            H = self.enthalpy(p_w.value, medium) - self.enthalpy(P0 + p_f, medium)
            H_rate = p_w.rate / rho_w - p_f_rate / self.density(P0 + p_f, medium)
            H_term = (1 - Rdot / C) * R / C * H_rate
        else:
            H = self.enthalpy(p_w.value, medium) - p_f / rho0
            H_term = R / C * (p_w.rate / rho_w - p_f_rate / rho0)
        num = (1 + Rdot / C) * H + H_term - 1.5 * (1 - Rdot / (3 * C)) * Rdot**2
        return num / self.denominator(R, Rdot, medium, p_w)
