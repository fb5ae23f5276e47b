r"""Air and water vapour in the bubble, with vapour diffusion and condensation at the wall.

The equations, their sources and the checks are in `docs/mass_transfer.md`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._checks import check_nonnegative, check_positive
from ._base import AbstractGas
from ._energy import (
    check_conducting_gas,
    kirchhoff_radicand,
    kirchhoff_reference,
    kirchhoff_temperature,
    mapped_derivatives,
    radial_derivatives,
)
from ._liquid_heat import (
    LiquidHeat,
    conduction_wall_temperature,
    liquid_dependencies,
    liquid_temperature,
    newton_root,
)
from ._vapor import VAPOR_B, saturation_vapor_pressure

if TYPE_CHECKING:
    from .._medium import Medium

#: Universal gas constant [J/(mol K)] and molar masses [kg/mol] of water and air (IMRv2's
#: `default_case.m` values), giving the specific gas constants below.
UNIVERSAL_GAS_CONSTANT = 8.3144598
WATER_MOLAR_MASS = 18.01528e-3
AIR_MOLAR_MASS = 28.966e-3


class VaporDiffusion(AbstractGas):
    r"""Homobaric air-vapour mixture with heat conduction and vapour diffusion.

    Temperature $T(y)$ and vapour mass fraction $k(y)$ resolved on $y = r/R \in [0, 1]$; at
    the wall $T = T_\infty$ and the vapour is saturated, $k_w = R_a p_v^* / (R_a p_v^* +
    R_v(p_b - p_v^*))$; the pressure rate

    $\dot p_b = \frac{3}{R}\left[(\kappa-1)K_m\partial_r T|_R - \kappa p_b\dot R +
    \kappa p_b\frac{R_v D}{R_m(1-k_w)}\partial_r k|_R\right]$

    carries the vapour that evaporates or condenses through the wall
    (Preston, Colonius & Brennen 2007; Warnez & Johnsen 2015; Estrada et al. 2018: the
    bubble contents of the IMR codes). `docs/mass_transfer.md` gives every equation. With
    `saturation_pressure=0` there is no vapour and the model is
    [`imrax.gas.EnergyEquation`][] exactly.

    The state is $[\tau_j/(K_a(T_\infty)T_\infty) \mid k_j]$, $j = 0..N-1$, with $\tau$ the
    air's Kirchhoff variable (the energy equation's). $p_b$ is the total pressure (air and
    vapour).

    **Arguments:**

    - `n_points`: $N \ge 3$ grid points per field (static: changing it recompiles).
    - `heat_capacity_ratio`: $\kappa$ [-] of both species, default 1.4.
    - `conductivity_slope`, `conductivity_offset`: air's $K_a = A_a T + B_a$ [W/(m K^2)],
      [W/(m K)] (defaults as the energy equation).
    - `vapor_conductivity_slope`, `vapor_conductivity_offset`: vapour's $K_v = A_v T +
      B_v$, defaults 3.30e-5 W/(m K^2), 1.742e-2 W/(m K) (IMRv2).
    - `diffusivity`: binary diffusion coefficient $D$ [m^2/s], default 24.2e-6 (IMR).
    - `vapor_gas_constant`, `gas_constant`: $R_v$, $R_a$ [J/(kg K)], defaults
      $R_u/M$ for water (461.5) and air (287.0).
    - `saturation_pressure`: $p_v^*$ at the wall [Pa]; `None` (default) for
      $p_v(T_\infty)$ of [`imrax.gas.saturation_vapor_pressure`][] at the medium's
      temperature; 0 for no vapour.
    - `stretching`: grid stretching $\beta$ (static), nodes $y_j = \tanh(\beta j/N)/\tanh\beta$;
      default 3 puts half of the nodes in the outer 10 % of the radius, where the air-rich
      diffusion layer of a condensing bubble sits; 0 is the uniform grid of the IMR codes.
    - `pressure`: how $\dot p_b$ is found (static). `"air-mass"` (default) from the air's mass
      held fixed, $d/dt\,[4\pi R^3 p_b\int_0^1(1-k)y^2/(R_mT)\,dy] = 0$, which conserves the air
      exactly on any grid; `"wall-flux"` from the heat and vapour fluxes through the wall (the
      formula above, the IMR codes' choice), which on a coarse uniform grid loses or gains air
      when vapour condenses fast (at N = 25 a laser bubble kept 2 % of its air).
    - `max_temperature`: as for the energy equation (static; default 1e6 K).
    - `liquid`: `None` (default: the wall at $T_\infty$, a cold liquid) or an
      [`imrax.gas.LiquidHeat`][]: heat conduction in the surrounding material; the wall
      temperature $T_w$ then solves the balance of the gas's and the liquid's heat fluxes
      and the latent heat of the vapour crossing the wall, and the vapour at the wall is
      saturated at $T_w$ (`docs/liquid_heat.md`). Its $M - 1$ nodes follow the gas's in the
      state.

    Cost and accuracy (laser bubble, R_max 385 um, R_eq 47 um, NH 7.5 kPa / 0.1 Pa s, Rodas5P
    at rtol 1e-6, 150 us, warm, 2 cores): N = 25 0.8 s, radius at the first rebound's descent
    (60 us) 1.7 % below the N = 400 value; N = 50 1.9 s, 0.3 %; N = 100 6.9 s, 0.1 %
    (`docs/mass_transfer.md`).
    """

    n_points: int = eqx.field(default=25, static=True)
    heat_capacity_ratio: jnp.ndarray = eqx.field(default=1.4, converter=jnp.asarray)
    conductivity_slope: jnp.ndarray = eqx.field(default=5.28e-5, converter=jnp.asarray)
    conductivity_offset: jnp.ndarray = eqx.field(default=1.165e-2, converter=jnp.asarray)
    vapor_conductivity_slope: jnp.ndarray = eqx.field(default=3.30e-5, converter=jnp.asarray)
    vapor_conductivity_offset: jnp.ndarray = eqx.field(default=1.742e-2, converter=jnp.asarray)
    diffusivity: jnp.ndarray = eqx.field(default=24.2e-6, converter=jnp.asarray)
    vapor_gas_constant: jnp.ndarray = eqx.field(
        default=UNIVERSAL_GAS_CONSTANT / WATER_MOLAR_MASS, converter=jnp.asarray
    )
    gas_constant: jnp.ndarray = eqx.field(
        default=UNIVERSAL_GAS_CONSTANT / AIR_MOLAR_MASS, converter=jnp.asarray
    )
    saturation_pressure: jnp.ndarray | None = None
    stretching: float = eqx.field(default=3.0, static=True)
    pressure: str = eqx.field(default="air-mass", static=True)
    max_temperature: float = eqx.field(default=1e6, static=True)
    liquid: LiquidHeat | None = None

    def __check_init__(self):
        check_conducting_gas(self, "the mass-transfer gas needs at least 3 points per field")
        check_positive(self.vapor_conductivity_offset, "vapor_conductivity_offset", " W/(m K)")
        check_nonnegative(self.vapor_conductivity_slope, "vapor_conductivity_slope", " W/(m K^2)")
        check_positive(self.diffusivity, "diffusivity", " m^2/s")
        check_positive(self.vapor_gas_constant, "vapor_gas_constant", " J/(kg K)")
        check_positive(self.gas_constant, "gas_constant", " J/(kg K)")
        if self.saturation_pressure is not None:
            check_nonnegative(self.saturation_pressure, "saturation_pressure", " Pa")
        if self.pressure not in ("wall-flux", "air-mass"):
            raise ValueError(
                f"`pressure` must be 'wall-flux' or 'air-mass', got {self.pressure!r}."
            )
        if not isinstance(self.stretching, (int, float)) or not 0 <= self.stretching <= 6:
            raise ValueError(
                f"`stretching` must be a number in [0, 6], got {self.stretching!r}: 0 is the "
                "uniform grid, larger values put more nodes next to the wall."
            )

    @property
    def n_extra(self):
        return 2 * self.n_points + (self.liquid.n_extra if self.liquid is not None else 0)

    def _mapping(self):
        # Nodes y_j = tanh(b xi_j)/tanh(b) on xi_j = j/N, with y' and y'' (static numpy).
        b = float(self.stretching)
        xi = np.linspace(0.0, 1.0, self.n_points + 1)
        if b == 0.0:
            return xi, np.ones_like(xi), np.zeros_like(xi)
        t = np.tanh(b * xi)
        return t / np.tanh(b), b * (1 - t**2) / np.tanh(b), -2 * b**2 * t * (1 - t**2) / np.tanh(b)

    @property
    def grid(self):
        """Node positions $y_j$, centre to wall inclusive (length $N + 1$): $j/N$, or
        $\\tanh(\\beta j/N)/\\tanh\\beta$ with `stretching` $\\beta > 0$."""
        return jnp.asarray(self._mapping()[0])

    def _quadrature(self):
        # Weights of int_0^1 f(y) dy on the nodes (Simpson's rule in xi for even N,
        # trapezoid otherwise), times y'(xi): static numpy.
        _, dy, _ = self._mapping()
        N = self.n_points
        if N % 2 == 0:
            w = np.ones(N + 1)
            w[1:-1:2], w[2:-1:2] = 4.0, 2.0
            w = w / (3.0 * N)
        else:
            w = np.full(N + 1, 1.0 / N)
            w[0] = w[-1] = 0.5 / N
        return w * dy

    def _derivatives(self, f, wall_value):
        if self.stretching == 0:
            return radial_derivatives(f, wall_value)
        y, dy, d2y = (jnp.asarray(a) for a in self._mapping())
        return mapped_derivatives(f, wall_value, dy, d2y, y)

    def rate_dependencies(self):
        # Each node's rates use the three-point stencils of both fields (the mixture's
        # conductivity and gas constant, the gradients) and p_b's rate; p_b's rate uses the
        # last two nodes of both fields (wall gradients) or, with the air-mass pressure,
        # every node. At the centre the gradients vanish by symmetry: tau_0's rate uses
        # tau_0, tau_1, k_0 and p_b's rate; k_0's only k_0 and k_1.
        N = self.n_points
        idx = np.arange(N)
        band = np.abs(idx[:, None] - idx[None, :]) <= 1
        near_wall = idx >= N - 2 if self.pressure == "wall-flux" else np.ones(N, dtype=bool)
        pdot_on = np.concatenate([near_wall, near_wall])
        stencil = np.block([[band, band], [band, band]])
        stencil[0, N + 1] = False  # tau_0: no k_1
        extra_on = stencil | pdot_on[None, :]
        extra_on[N, :] = False  # k_0: k_0 and k_1 only, and not p_b's rate
        extra_on[N, [N, N + 1]] = True
        if self.liquid is None:
            return pdot_on, extra_on
        # The wall temperature uses the last two nodes of both fields (and the first two of
        # the liquid); every rate but k_0's uses it (the nodes next to the wall directly,
        # the others through p_b's rate). The air-mass rate also uses the wall
        # temperature's rate, hence the rates of the first two liquid nodes (three nodes).
        near = idx >= N - 2
        uses_wall = np.ones(2 * N, dtype=bool)
        uses_wall[N] = False
        return liquid_dependencies(
            self.liquid,
            extra_on,
            pdot_on,
            np.concatenate([near, near]),
            uses_wall,
            pdot_liquid=2 if self.pressure == "wall-flux" else 3,
        )

    # ---- mixture -------------------------------------------------------------------------
    def vapor_pressure_at_wall(self, medium, T_w=None):
        r"""$p_v^*$ [Pa]: `saturation_pressure`, or $p_v(T_\infty)$ when it is `None`; at a
        wall temperature `T_w` [K] (with `liquid`), that value times
        $p_v(T_w)/p_v(T_\infty)$."""
        if self.saturation_pressure is None:
            pv = saturation_vapor_pressure(medium.temperature)
        else:
            pv = jnp.asarray(self.saturation_pressure, dtype=float)
        if T_w is None:
            return pv
        Ti = medium.temperature
        return pv * saturation_vapor_pressure(T_w) / saturation_vapor_pressure(Ti)

    def wall_mass_fraction(self, p_b, medium, T_w=None):
        r"""Saturated vapour mass fraction at the wall, $k_w(p_b)$ [-] (at $T_\infty$, or
        at the wall temperature `T_w` [K])."""
        pv = self.vapor_pressure_at_wall(medium, T_w)
        Rv, Ra = self.vapor_gas_constant, self.gas_constant
        # p_b > p_v* in any solution (the air is there); the floor only keeps a wild trial
        # state of a Newton iteration from dividing by zero.
        excess = jnp.maximum(p_b - pv, 1e-9 * p_b)
        return Ra * pv / (Ra * pv + Rv * excess)

    def _mixture_gas_constant(self, k):
        return k * self.vapor_gas_constant + (1 - k) * self.gas_constant

    def _conductivity_ratio(self, T, k):
        K_a = self.conductivity_slope * T + self.conductivity_offset
        K_v = self.vapor_conductivity_slope * T + self.vapor_conductivity_offset
        return (k * K_v + (1 - k) * K_a) / K_a

    # ---- contract ------------------------------------------------------------------------
    def initial_extra(self, medium, p_b=None):
        """Gas at $T_\\infty$ and vapour in equilibrium with the wall, $k = k_w(p_b(0))$."""
        N = self.n_points
        if p_b is None:
            raise ValueError(
                "VaporDiffusion.initial_extra needs the initial bubble pressure `p_b` (the "
                "vapour starts saturated at it); imrax.Bubble passes it."
            )
        k0 = self.wall_mass_fraction(jnp.asarray(p_b, dtype=float), medium)
        parts = [jnp.zeros((N,)), jnp.full((N,), k0)]
        if self.liquid is not None:
            parts.append(self.liquid.initial_extra())
        return jnp.concatenate(parts)

    def _tau_of_temperature(self, T, medium):
        A, B, Ti = self.conductivity_slope, self.conductivity_offset, medium.temperature
        return 0.5 * A * (T**2 - Ti**2) + B * (T - Ti)

    def _wall_balance(self, T_w, x, medium):
        # The flux balance at the wall, in W/m per unit of y: gas conduction + latent heat
        # of the vapour entering the bubble - liquid conduction; x = (tau_{N-1}, tau_{N-2},
        # k_{N-1}, k_{N-2}, theta_1, theta_2, p_b).
        N, liquid = self.n_points, self.liquid
        assert liquid is not None
        g = 0.5 * N / self._mapping()[1][-1]  # one-sided wall gradient: g (3 f_w - 4 f_1 + f_2)
        tau1, tau2, k1, k2, th1, th2, p = (x[i] for i in range(7))
        k_w = self.wall_mass_fraction(p, medium, T_w)
        phi_w = self._conductivity_ratio(T_w, k_w)
        tau_y = g * (3 * self._tau_of_temperature(T_w, medium) - 4 * tau1 + tau2)
        k_y = g * (3 * k_w - 4 * k1 + k2)
        rho_w = p / (self._mixture_gas_constant(k_w) * T_w)
        latent = liquid.latent_heat * rho_w * self.diffusivity * k_y / (1 - k_w)
        c, d = liquid.wall_gradient(jnp.stack([th1, th2]), medium)
        return phi_w * tau_y + latent - (c * T_w + d)

    def _wall_inputs(self, extra, p_b, medium):
        N = self.n_points
        tau = extra[..., :N] * kirchhoff_reference(self, medium)
        k, th = extra[..., N : 2 * N], extra[..., 2 * N :]
        cols = [tau[..., -1], tau[..., -2], k[..., -1], k[..., -2], th[..., 0], th[..., 1]]
        return jnp.stack([*cols, jnp.broadcast_to(p_b, cols[0].shape)], axis=-1)

    def _solve_wall(self, x, medium):
        # Newton's method from the conduction-only root (phi = 1, no latent heat).
        N, liquid = self.n_points, self.liquid
        assert liquid is not None
        g = 0.5 * N / self._mapping()[1][-1]
        c, d = liquid.wall_gradient(x[4:6], medium)
        T0 = conduction_wall_temperature(
            3 * g,
            g * (x[1] - 4 * x[0]),
            self.conductivity_slope,
            self.conductivity_offset,
            c,
            d,
            medium.temperature,
        )
        return newton_root(lambda T, xx: self._wall_balance(T, xx, medium), T0, x)

    def wall_temperature(self, extra: jax.Array, medium: Medium, p_b=None) -> jax.Array:
        r"""$T_w$ [K]: $T_\infty$, or with `liquid` the root of the wall's energy balance
        (Newton's method from the conduction-only root, to round-off); `p_b` [Pa] is
        needed then."""
        if self.liquid is None:
            return jnp.broadcast_to(medium.temperature, extra.shape[:-1]) * 1.0
        if p_b is None:
            raise ValueError(
                "VaporDiffusion with `liquid`: the wall temperature needs the bubble "
                "pressure `p_b` (the vapour at the wall is saturated at it)."
            )
        x = self._wall_inputs(extra, jnp.asarray(p_b, dtype=float), medium)
        flat = x.reshape((-1, 7))
        T_w = jax.vmap(lambda xi: self._solve_wall(xi, medium))(flat)
        return T_w.reshape(x.shape[:-1])

    def temperature(self, extra, medium, p_b=None):
        N = self.n_points
        tau = extra[..., :N] * kirchhoff_reference(self, medium)
        tau_w = self._tau_of_temperature(self.wall_temperature(extra, medium, p_b), medium)
        tau_full = jnp.concatenate([tau, tau_w[..., None]], axis=-1)
        return kirchhoff_temperature(self, tau_full, medium)

    def liquid_temperature(self, extra: jax.Array, medium: Medium, p_b=None) -> jax.Array | None:
        """The liquid's temperature [K] at the wall and the interior nodes of
        `liquid.grid` (`None` without `liquid`)."""
        return liquid_temperature(self, extra, medium, p_b)

    def mass_fraction(self, extra, p_b, medium):
        """Vapour mass fraction [-] at the grid nodes, centre to wall (wall: $k_w(p_b)$ at
        the wall temperature)."""
        N = self.n_points
        k = extra[..., N : 2 * N]
        T_w = self.wall_temperature(extra, medium, p_b) if self.liquid is not None else None
        k_w = self.wall_mass_fraction(jnp.asarray(p_b), medium, T_w)
        return jnp.concatenate([k, jnp.expand_dims(k_w, -1) * jnp.ones(k.shape[:-1] + (1,))], -1)

    def gas_mass(self, R, p_b, extra, medium):
        r"""Mass of air [kg], $4\pi R^3\int_0^1 \rho(1-k)y^2\,dy$ (Simpson's rule for even $N$,
        trapezoid otherwise): for conservation checks."""
        T = self.temperature(extra, medium, p_b)
        k = self.mass_fraction(extra, p_b, medium)
        p = jnp.expand_dims(jnp.asarray(p_b), -1)
        f = p / (self._mixture_gas_constant(k) * T) * (1 - k) * self.grid**2
        return 4 * jnp.pi * jnp.asarray(R) ** 3 * jnp.sum(f * self._quadrature(), axis=-1)

    def temperature_invalid(self, extra, medium):
        tau = extra[..., : self.n_points] * kirchhoff_reference(self, medium)
        rad = kirchhoff_radicand(self, tau, medium)
        T = kirchhoff_temperature(self, tau, medium)
        return jnp.any(rad <= 0) | jnp.any(T > self.max_temperature) | jnp.any(T <= 0)

    def rates(self, R, Rdot, p_b, extra, medium):
        N = self.n_points
        kappa = self.heat_capacity_ratio
        D = self.diffusivity
        dR = self.vapor_gas_constant - self.gas_constant
        tau_ref = kirchhoff_reference(self, medium)
        tau = extra[:N] * tau_ref
        k = extra[N : 2 * N]
        T = kirchhoff_temperature(self, tau, medium)
        if self.liquid is None:
            T_w, tau_w = medium.temperature, 0.0
            k_w = self.wall_mass_fraction(p_b, medium)
        else:
            x = self._wall_inputs(extra, p_b, medium)
            T_w = self._solve_wall(x, medium)
            tau_w = self._tau_of_temperature(T_w, medium)
            k_w = self.wall_mass_fraction(p_b, medium, T_w)

        tau_y, lap_tau, tau_y_wall = self._derivatives(tau, tau_w)
        k_y, lap_k, k_y_wall = self._derivatives(k, k_w)
        phi = self._conductivity_ratio(T, k)
        phi_wall = self._conductivity_ratio(T_w, k_w)
        phi_y, _, _ = self._derivatives(phi, phi_wall)
        R_m = self._mixture_gas_constant(k)
        R_m_wall = self._mixture_gas_constant(k_w)
        y = self.grid[:N]
        K_a = self.conductivity_slope * T + self.conductivity_offset
        T_y = tau_y / K_a
        # The rates of tau and k are affine in pdot: field_rates(0) + slope * pdot, with the
        # pdot terms of the compression and of the velocity u (its -y R pdot / (3 kappa p)).
        u0 = (kappa - 1) * phi * tau_y / (R * kappa * p_b) + D * dR / R_m * k_y / R
        convect0 = (y * Rdot - u0) / R
        div_flux = (phi * lap_tau + phi_y * tau_y) / R**2
        taudot0 = (
            (kappa - 1) / kappa * T * K_a / p_b * div_flux
            + convect0 * tau_y
            + D * dR / R_m * k_y * tau_y / R**2
        )
        kdot0 = D / R**2 * (lap_k - k_y * (T_y / T + dR / R_m * k_y)) + convect0 * k_y
        tau_slope = (kappa - 1) / kappa * T * K_a / p_b + y * tau_y / (3 * kappa * p_b)
        k_slope = y * k_y / (3 * kappa * p_b)
        if self.pressure == "wall-flux":
            # Heat conducted and vapour carried through the wall (one 1/R per r-gradient).
            pdot = (
                3.0
                / R
                * (
                    (kappa - 1) * phi_wall * tau_y_wall / R
                    - kappa * p_b * Rdot
                    + kappa
                    * p_b
                    * self.vapor_gas_constant
                    * D
                    * k_y_wall
                    / (R * R_m_wall * (1 - k_w))
                )
            )
        if self.liquid is not None:
            theta_dot = self.liquid.rates(R, Rdot, T_w, extra[2 * N :], medium)
        if self.pressure == "air-mass":
            wall = (T_w, 0.0, 0.0)
            if self.liquid is not None:
                wall = self._wall_temperature_rate(
                    T_w, x, taudot0, tau_slope, kdot0, k_slope, theta_dot, medium
                )
            pdot = self._air_mass_pressure_rate(
                R, Rdot, p_b, T, k, k_w, K_a, taudot0, tau_slope, kdot0, k_slope, wall, medium
            )
        taudot = taudot0 + tau_slope * pdot
        kdot = kdot0 + k_slope * pdot
        if self.liquid is None:
            return pdot, jnp.concatenate([taudot / tau_ref, kdot])
        return pdot, jnp.concatenate([taudot / tau_ref, kdot, theta_dot])

    def _wall_temperature_rate(self, T_w, x, taudot0, tau_slope, kdot0, k_slope, th_dot, medium):
        # T_w(x) solves F(T_w, x) = 0, so dT_w/dt = -F_x . dx/dt / F_T; dx/dt is affine in
        # pdot (the gas nodes' rates; the liquid's do not use it; dp/dt = pdot): return
        # (T_w, dT_w/dt at pdot = 0, its slope in pdot).
        F = lambda T, xx: self._wall_balance(T, xx, medium)  # noqa: E731
        F_T = jax.grad(F, argnums=0)(T_w, x)
        z = jnp.zeros(())
        x_dot0 = jnp.stack(
            [taudot0[-1], taudot0[-2], kdot0[-1], kdot0[-2], th_dot[0], th_dot[1], z]
        )
        x_dot1 = jnp.stack([tau_slope[-1], tau_slope[-2], k_slope[-1], k_slope[-2], z, z, z + 1.0])
        _, F0 = jax.jvp(lambda xx: F(T_w, xx), (x,), (x_dot0,))
        _, F1 = jax.jvp(lambda xx: F(T_w, xx), (x,), (x_dot1,))
        return T_w, -F0 / F_T, -F1 / F_T

    def _air_mass_pressure_rate(
        self, R, Rdot, p_b, T, k, k_w, K_a, taudot0, tau_slope, kdot0, k_slope, wall, medium
    ):
        # m_a = 4 pi R^3 p I with I = sum_j w_j g_j, g = (1 - k) y^2 / (R_m T) (the wall
        # node at T_w, k_w(p, T_w)). d ln m_a / dt = 3 Rdot/R + pdot/p + dI/dt / I = 0, with
        # dI/dt affine in pdot: solve for pdot. `wall` = (T_w, its rate at pdot = 0, the
        # rate's slope in pdot): (T_inf, 0, 0) at a cold wall.
        T_w, Tw_dot0, Tw_dot1 = wall
        w = jnp.asarray(self._quadrature())
        y2 = self.grid**2
        Rv = self.vapor_gas_constant
        T_all = jnp.concatenate([T, jnp.reshape(T_w, (1,))])
        k_all = jnp.concatenate([k, jnp.reshape(k_w, (1,))])
        R_m = self._mixture_gas_constant(k_all)
        g = (1 - k_all) * y2 / (R_m * T_all)
        dg_dk = -y2 * Rv / (R_m**2 * T_all)
        dg_dT = -g / T_all
        # k_w(p, T_w) = Ra pv / (Ra pv + Rv (p - pv)), pv = pv(T_w): its partial derivatives.
        pv = self.vapor_pressure_at_wall(medium, None if self.liquid is None else T_w)
        Ra = self.gas_constant
        excess = p_b - pv
        live = excess > 1e-9 * p_b
        den = (Ra * pv + Rv * excess) ** 2
        dkw_dp = jnp.where(live, -Ra * pv * Rv / den, 0.0)
        # d pv/dT = pv B / T^2 (the saturation law); dk_w/dpv = Ra Rv p / den.
        dkw_dT = jnp.where(live, Ra * Rv * p_b / den * pv * VAPOR_B / T_w**2, 0.0)
        one = lambda v: jnp.reshape(v, (1,))  # noqa: E731
        Tdot0 = jnp.concatenate([taudot0 / K_a, one(Tw_dot0)])
        Tdot1 = jnp.concatenate([tau_slope / K_a, one(Tw_dot1)])
        kdot0_all = jnp.concatenate([kdot0, one(dkw_dT * Tw_dot0)])
        kdot1_all = jnp.concatenate([k_slope, one(dkw_dp + dkw_dT * Tw_dot1)])
        air = jnp.sum(w * g)
        I0 = jnp.sum(w * (dg_dk * kdot0_all + dg_dT * Tdot0))
        I1 = jnp.sum(w * (dg_dk * kdot1_all + dg_dT * Tdot1))
        return -(3 * Rdot / R + I0 / air) / (1 / p_b + I1 / air)
