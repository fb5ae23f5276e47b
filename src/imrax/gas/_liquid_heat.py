r"""Heat in the surrounding material: conduction in the liquid/gel outside the bubble.

The thermal model of the IMR codes' "warm liquid" option (Warnez & Johnsen 2015, appendix;
Estrada et al. 2018; IMRv2's `medtherm = 1`): the temperature $T_l(r, t)$ of the
incompressible liquid obeys

$$
\partial_t T_l + \frac{R^2\dot R}{r^2}\,\partial_r T_l = D_l\nabla^2 T_l ,
\qquad D_l = \frac{K_l}{\rho c_l},
$$

with $T_l \to T_\infty$ far away, and at the wall the temperature and the heat flux are
continuous with the gas's: $T_l(R) = T(R) = T_w$ and
$K_g\partial_r T|_{R^-} - K_l\partial_r T_l|_{R^+} + \mathcal L\dot m'' = 0$ ($\dot m''$ the
vapour mass flux into the bubble, $\mathcal L$ the latent heat; zero without vapour). The
wall temperature is not state: it is the root of that balance at every instant.
`docs/liquid_heat.md` gives the discretisation, the checks and the cost.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._checks import check_positive

if TYPE_CHECKING:
    from .._medium import Medium


class LiquidHeat(eqx.Module):
    r"""Heat conduction in the liquid/gel outside the bubble (the IMR codes' warm liquid).

    An option of the conducting gases ([`imrax.gas.EnergyEquation`][],
    [`imrax.gas.VaporDiffusion`][]: their `liquid` argument). Without it the wall is held at
    $T_\infty$ (the cold-liquid limit of Warnez & Johnsen 2015); with it the liquid's
    temperature is resolved on the mapped radial grid of the IMR codes (Estrada et al.
    2018; IMRv2 `f_imr_fd`, `medtherm = 1`),

    $r/R = 1 + L\,s/(1 - s)$, $s_j = j/M$, $j = 0..M$ (the wall at $s = 0$, $r = \infty$ at
    $s = 1$),

    and the wall temperature solves the balance of heat fluxes (and, with vapour, the latent
    heat of the vapour that crosses the wall). The liquid's advection-diffusion equation

    $\partial_t T_l|_y = \frac{\dot R}{R}\left(y - \frac{1}{y^2}\right)\partial_y T_l +
    \frac{D_l}{R^2}\left(\partial_{yy}T_l + \frac{2}{y}\partial_y T_l\right)$,
    $y = r/R$, $D_l = K_l/(\rho c_l)$,

    is discretised by second-order central differences in $s$ (mapped by $y'(s)$, $y''(s)$),
    the wall gradient one-sided second order. The state holds $T_l/T_\infty - 1$ at the
    $M - 1$ interior nodes. The viscous heating of the liquid is not included (IMRv2 adds
    it; `docs/liquid_heat.md` measures what it changes).

    The liquid heats in a layer ~$\sqrt{D_l t}$ thick (a few um), far thinner than the
    default grid's first cell (0.16 radii): on a laser record with vapour IMRv2's
    `Mt = 25, Lt = 2` is 0.5 of R_max from its `Mt = 97, Lt = 0.2`
    (`docs/liquid_heat.md`). Use `length` 0.1-0.2 with `n_points` >= 48 and refine to
    check; the defaults are IMRv2's grid, for comparisons with it.

    **Arguments:**

    - `n_points`: $M \ge 3$ grid intervals (static); $M - 1$ unknowns. IMRv2's `Mt` is
      $M + 1$ (its default 25 nodes is $M = 24$).
    - `conductivity`: $K_l$ [W/(m K)], default 0.55 (IMRv2's, water-like gel).
    - `specific_heat`: $c_l$ [J/(kg K)], default 4181 (water); the density is the medium's.
    - `latent_heat`: $\mathcal L$ [J/kg] of evaporation, default 2264.76e3 (IMRv2); used
      only with a vapour-carrying gas.
    - `length`: $L$ (static), the stretching length of the grid in bubble radii: half of
      the nodes lie within $L$ radii of the wall; default 2 (IMRv2's `Lt`).
    """

    n_points: int = eqx.field(default=25, static=True)
    conductivity: jnp.ndarray = eqx.field(default=0.55, converter=jnp.asarray)
    specific_heat: jnp.ndarray = eqx.field(default=4181.0, converter=jnp.asarray)
    latent_heat: jnp.ndarray = eqx.field(default=2264.76e3, converter=jnp.asarray)
    length: float = eqx.field(default=2.0, static=True)

    def __check_init__(self):
        if not isinstance(self.n_points, int) or self.n_points < 3:
            raise ValueError(
                f"LiquidHeat `n_points` must be an integer >= 3, got {self.n_points!r}: the "
                "wall gradient needs two interior nodes (25 is the default)."
            )
        check_positive(self.conductivity, "conductivity", " W/(m K)")
        check_positive(self.specific_heat, "specific_heat", " J/(kg K)")
        check_positive(self.latent_heat, "latent_heat", " J/kg")
        if not isinstance(self.length, (int, float)) or not self.length > 0:
            raise ValueError(
                f"LiquidHeat `length` must be a positive number of bubble radii, got "
                f"{self.length!r} (2 is the default, IMRv2's Lt)."
            )

    @property
    def n_extra(self) -> int:
        """Number of state components, $M - 1$ (static)."""
        return self.n_points - 1

    def _mapping(self):
        # Interior nodes j = 1..M-1: y = 1 + L s/(1-s), y' = L/(1-s)^2, y'' = 2L/(1-s)^3.
        M, L = self.n_points, float(self.length)
        s = np.arange(1, M) / M
        return 1 + L * s / (1 - s), L / (1 - s) ** 2, 2 * L / (1 - s) ** 3

    @property
    def grid(self) -> jax.Array:
        """$r/R$ at the interior nodes $j = 1..M-1$ (the wall, 1, and $\\infty$ excluded)."""
        return jnp.asarray(self._mapping()[0])

    def initial_extra(self) -> jax.Array:
        """The liquid at $T_\\infty$: zeros."""
        return jnp.zeros((self.n_extra,))

    def diffusivity(self, medium: Medium) -> jax.Array:
        """$D_l = K_l/(\\rho c_l)$ [m^2/s]."""
        return self.conductivity / (medium.density * self.specific_heat)

    def wall_gradient(self, theta: jax.Array, medium: Medium) -> tuple[jax.Array, jax.Array]:
        r"""The liquid's wall gradient as `(c, d)`: $K_l\partial_y T_l|_{y=1} = c\,T_w + d$
        [W/m per unit of $y$], one-sided second order in $s$ ($y'(0) = L$)."""
        M, L, Ti = self.n_points, float(self.length), medium.temperature
        T1, T2 = Ti * (1 + theta[0]), Ti * (1 + theta[1])
        scale = self.conductivity * M / (2 * L)
        return -3 * scale, scale * (4 * T1 - T2)

    def rates(self, R, Rdot, T_w, theta: jax.Array, medium: Medium) -> jax.Array:
        """$d\\theta/dt$ [1/s] of the state $\\theta = T_l/T_\\infty - 1$, given the wall
        temperature `T_w` [K]."""
        M = self.n_points
        h = 1.0 / M
        y, dy, d2y = (jnp.asarray(a) for a in self._mapping())
        wall = jnp.reshape(T_w / medium.temperature - 1, (1,)).astype(theta.dtype)
        full = jnp.concatenate([wall, theta, jnp.zeros((1,), theta.dtype)])
        left, right = full[:-2], full[2:]
        th_s = (right - left) / (2 * h)
        th_ss = (right - 2 * theta + left) / h**2
        th_y = th_s / dy
        th_yy = (th_ss - d2y * th_y) / dy**2
        D = self.diffusivity(medium)
        return Rdot / R * (y - 1 / y**2) * th_y + D / R**2 * (th_yy + 2 * th_y / y)

    def rate_dependencies(self) -> np.ndarray:
        """Which liquid nodes each liquid rate uses, besides the wall temperature (static):
        the three-point stencil."""
        idx = np.arange(self.n_extra)
        return np.abs(idx[:, None] - idx[None, :]) <= 1


def conduction_wall_temperature(gas_a, gas_b, A, B, liquid_c, liquid_d, T_inf):
    r"""Wall temperature [K] of a gas whose wall heat flux is $a\tau(T_w) + b$, $\tau$ the
    Kirchhoff variable of $K = AT + B$, against a liquid flux $cT_w + d$: the positive root
    of $a\tau(T_w) + b = cT_w + d$ (a quadratic in $u = T_w - T_\infty$; $a > 0 > c$)."""
    K_i = A * T_inf + B
    alpha = 0.5 * gas_a * A
    beta = gas_a * K_i - liquid_c
    gamma = gas_b - liquid_c * T_inf - liquid_d
    disc = jnp.maximum(beta**2 - 4 * alpha * gamma, 0.0)
    return T_inf - 2 * gamma / (beta + jnp.sqrt(disc))


def newton_root(F, x0, args, iterations: int = 40, max_step: float = 10.0):
    """The root in `x` of the scalar, increasing `F(x, args)` near `x0`: `iterations` Newton
    steps, each at most `max_step`, on values without derivatives (`lax.fori_loop`), then
    one Newton step carrying them, so that forward- and reverse-mode derivatives are the
    implicit function's, $-F_{args}/F_x$ (exact at the root)."""
    dF = jax.grad(F)
    fixed = jax.lax.stop_gradient(args)

    def step(i, x):
        return x - jnp.clip(F(x, fixed) / dF(x, fixed), -max_step, max_step)

    x = jax.lax.stop_gradient(jax.lax.fori_loop(0, iterations, step, jax.lax.stop_gradient(x0)))
    return x - F(x, args) / dF(x, args)


def liquid_dependencies(liquid, gas_on, gas_pdot_on, wall_uses, uses_wall, pdot_liquid=2):
    r"""The rate pattern `(pdot_on, extra_on)` of a conducting gas with a liquid block after
    its own nodes. `gas_on`, `gas_pdot_on`: the gas's own pattern (its $\dot p_b$ columns
    included) at a cold wall; `wall_uses`: the gas nodes the wall temperature uses (with the
    first two liquid nodes); `uses_wall`: the gas rates that use the wall temperature,
    directly or through $\dot p_b$ (which uses it through the wall gradients). The first
    liquid node's rate uses the wall temperature, each liquid rate its three-point stencil;
    $\dot p_b$ uses the first `pdot_liquid` liquid nodes (3 when it uses the wall
    temperature's rate, which uses the first two nodes' rates)."""
    n_g, n_l = gas_on.shape[0], liquid.n_extra
    wall = np.concatenate([wall_uses, np.arange(n_l) < 2])
    pdot_on = np.concatenate([gas_pdot_on, np.arange(n_l) < pdot_liquid]) | wall
    on = np.zeros((n_g + n_l, n_g + n_l), dtype=bool)
    on[:n_g, :n_g] = gas_on
    on[n_g:, n_g:] = liquid.rate_dependencies()
    on[:n_g] |= np.where(uses_wall[:, None], pdot_on[None, :], False)
    on[n_g] |= wall
    return pdot_on, on


def liquid_temperature(gas, extra, medium, p_b=None):
    """The liquid's temperature [K], wall first, at the nodes of `gas.liquid.grid`."""
    if gas.liquid is None:
        return None
    theta = extra[..., gas.n_extra - gas.liquid.n_extra :]
    T_w = gas.wall_temperature(extra, medium, p_b)
    return jnp.concatenate([T_w[..., None], medium.temperature * (1 + theta)], axis=-1)
