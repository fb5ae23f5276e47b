r"""Keller-Miksis equation in the liquid's enthalpy, with a Tait liquid."""

from __future__ import annotations

from typing import Literal

import equinox as eqx

from ._tait import AbstractTaitWall


class KellerMiksisEnthalpy(AbstractTaitWall):
    r"""Keller-Miksis equation written in the enthalpy $H$ of a Tait liquid at the wall (the
    form of the IMR codes, IMRv2's `radial = 3`; Keller & Miksis, JASA 68, 1980, with the
    enthalpy of Prosperetti & Lezzi, JFM 168, 1986):

    $(1 - \tfrac{\dot R}{c})R\ddot R + \tfrac32(1 - \tfrac{\dot R}{3c})\dot R^2
    = (1 + \tfrac{\dot R}{c})H + \tfrac{R}{c}\dot H$,
    $H = h(p_w) - h(p_\infty)$, $\dot H = \dot p_w/\rho(p_w)$,

    with $c$ the medium's (far-field) sound speed, $h$ and $\rho$ the Tait liquid's
    ([`imrax.wall.AbstractTaitWall`][]), $p_w = p_b - 2S/R + J$. Since
    $\dot p_w = \dot p_w^{(0)} - (\eta/R)\ddot R$, the explicit form is

    $\ddot R = \dfrac{(1 + \dot R/c)H + \tfrac{R}{\rho_w c}\dot p_w^{(0)}
    - \tfrac32(1 - \tfrac{\dot R}{3c})\dot R^2}{(1 - \dot R/c)R + \eta/(\rho_w c)}$,
    $\rho_w = \rho(p_w)$.

    As $c \to \infty$ it is Rayleigh-Plesset; it differs from [`imrax.KellerMiksis`][]
    (pressure form) at $O(\dot R^2/c^2)$: $H = (p_w - p_\infty)/\rho_0 + O(p^2/\rho_0^2c^2)$.

    **Arguments:**

    - `tait_exponent`: $n$ [-], > 1. Default 7.15 (water).
    - `tait_pressure`: $B$ [Pa], or `None` (default) for $\rho_0 c^2/n - P_0$, the value
      that makes the Tait liquid's sound speed the medium's.
    - `convention`: `"advanced"` (default, as [`imrax.KellerMiksis`][]):
      $p_\infty = P_0 + p_f(t + R/c)$ and $H$ the exact Tait difference. `"imr"` (IMRv2's):
      $H = h(p_w) - p_f(t)/\rho_0$ with $-\tfrac{R}{\rho_0 c}\dot p_f$ added (the far field
      linearised). They agree without forcing. With IMRv2's Tait constants it is IMRv2
      to 6e-8 of $R_\max$ on the laser scene of `benchmarks/imrv2_memory_gels.py`.
    """

    convention: Literal["advanced", "imr"] = eqx.field(default="advanced", static=True)

    def __check_init__(self):
        if self.convention not in ("advanced", "imr"):
            raise ValueError(f"`convention` must be 'advanced' or 'imr', got {self.convention!r}.")

    def denominator(self, R, Rdot, medium, p_w):
        c = medium.sound_speed
        return (1 - Rdot / c) * R + p_w.instant_viscosity / (self.density(p_w.value, medium) * c)

    def acceleration(self, t, R, Rdot, p_w, medium, forcing):
        c, rho0, P0 = medium.sound_speed, medium.density, medium.ambient_pressure
        rho_w = self.density(p_w.value, medium)
        if self.convention == "advanced":
            H = self.enthalpy(p_w.value, medium) - self.enthalpy(
                P0 + forcing.pressure(t + R / c), medium
            )
            extra = 0.0
        else:
            H = self.enthalpy(p_w.value, medium) - forcing.pressure(t) / rho0
            extra = -R / (rho0 * c) * forcing.pressure_rate(t)
        num = (
            (1 + Rdot / c) * H
            + R / (rho_w * c) * p_w.rate
            - 1.5 * (1 - Rdot / (3 * c)) * Rdot**2
            + extra
        )
        return num / self.denominator(R, Rdot, medium, p_w)
