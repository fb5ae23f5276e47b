"""The gel contract: what the bubble wall needs of a constitutive model, and its state."""

from __future__ import annotations

import abc
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._declared import Parameter


class StressIntegral(NamedTuple):
    r"""The gel's stress integral $J = \int_R^\infty 3\tau_{rr}/r\,dr$ [Pa] at one state, and
    its time derivative split as the wall equation needs it:
    $\dot J = $ `rate` $+$ `rate_per_acceleration` $\cdot\,\ddot R$."""

    value: jnp.ndarray
    rate: jnp.ndarray  # dJ/dt at Rddot = 0 [Pa/s]
    rate_per_acceleration: jnp.ndarray  # dJ/dRdot [Pa s/m]


class AbstractGel(eqx.Module):
    r"""A constitutive model of the gel around the bubble.

    The wall equation needs the stress integral
    $J = \int_R^\infty 3\tau_{rr}/r\,dr$ [Pa] ($\tau_{rr}$ the radial deviatoric stress) and
    its rate; the field post-processing needs the local radial stresses. A gel may carry
    internal state (a memory gel's relaxing stress), as a gas model does:

    - `n_state` (static): how many state components; 0 for an elastic-plus-viscous
      (Kelvin-Voigt) gel, whose stress is a function of the current $R$, $\dot R$.
    - `initial_state(R0)`: the state at $t = 0$ [SI]; `state_rates(R, Rdot, R0, state)`
      its time derivative [SI/s], a function of the wall's $R$, $\dot R$ and the state only.
    - `state_scale(medium)`: the state's unit in the solver (stresses: $P_0$).
    - `stress_integral(R, Rdot, R0, state)`: $J$ [Pa]. `stress_integral_rates(...)`: $J$
      and its rate as a [`imrax.gel.StressIntegral`][] (from `jax.jvp`), which
      `wall_pressure` adds to the gas's part (a gel with a closed form overrides that).
    - `radial_stresses(R, Rdot, R0, state, r, stretch)`: the elastic and the viscous (or
      relaxing) radial deviatoric stress at radius `r`, whose Lagrangian hoop stretch is
      `stretch`.

    A gel declares what a rheometry fit estimates of it, once: `parameters`, one
    [`imrax.Parameter`][] per fitted material parameter (a field: its label, unit, aliases,
    default transform, start, default prior and laser-grid axis). `fitted` (their names) and
    `initial` (their starts, SI units) are derived from it. A gel without `parameters`
    cannot be fitted (the fit says so, rather than fitting a guess of its parameters).
    """

    parameters: ClassVar[tuple[Parameter, ...]] = ()
    fitted: ClassVar[tuple[str, ...] | None] = None
    initial: ClassVar[Mapping[str, float]] = MappingProxyType({})
    n_state: ClassVar[int] = 0

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "parameters" in cls.__dict__:  # derived from the declaration, never written twice
            cls.fitted = tuple(p.name for p in cls.parameters)
            cls.initial = MappingProxyType({p.name: p.start for p in cls.parameters})

    # ---- state ---------------------------------------------------------------------------
    def initial_state(self, R0):
        """The gel's state at $t = 0$ [SI], shape `(n_state,)` (the gel at rest)."""
        return jnp.zeros((self.n_state,), dtype=jnp.result_type(float))

    def state_rates(self, R, Rdot, R0, state):
        """Time derivative of the state [SI/s] (shape of `state`)."""
        return jnp.zeros_like(state)

    def state_scale(self, medium):
        """The unit of each state component in the scaled solver state (a stress: $P_0$)."""
        return medium.ambient_pressure

    def state_dependencies(self):
        """Which state components each state rate depends on (static `(n, n)` boolean
        numpy array), or `None` for all of them."""
        return None

    # ---- the wall's stress ---------------------------------------------------------------
    @abc.abstractmethod
    def stress_integral(self, R, Rdot, R0, state) -> jax.Array:
        r"""$J = \int_R^\infty 3\tau_{rr}/r\,dr$ [Pa]."""

    def stress_integral_rates(self, R, Rdot, R0, state, state_rate) -> StressIntegral:
        r"""$J$ and $\dot J = \partial_R J\,\dot R + \partial_s J\,\dot s + \partial_{\dot R} J\,
        \ddot R$ (the last coefficient returned apart: the wall solves for $\ddot R$)."""

        def J(R, Rdot, state):
            return self.stress_integral(R, Rdot, R0, state)

        value, rate = jax.jvp(J, (R, Rdot, state), (Rdot, jnp.zeros_like(Rdot), state_rate))
        _, per_acc = jax.jvp(
            J, (R, Rdot, state), (jnp.zeros_like(R), jnp.ones_like(Rdot), jnp.zeros_like(state))
        )
        return StressIntegral(value, rate, per_acc)

    def wall_pressure(self, p, p_rate, R, Rdot, R0, state, state_rate):
        r"""The wall pressure $p_w = p + J$ (`p` $= p_b - 2S/R$, the gas's and surface
        tension's part, with its rate `p_rate`) as an [`imrax.wall.WallPressure`][]."""
        from ..wall import WallPressure

        J = self.stress_integral_rates(R, Rdot, R0, state, state_rate)
        return WallPressure(p + J.value, p_rate + J.rate, -R * J.rate_per_acceleration)

    # ---- fields --------------------------------------------------------------------------
    @abc.abstractmethod
    def radial_stresses(self, R, Rdot, R0, state, r, stretch) -> tuple[Any, Any]:
        r"""`(elastic, viscous)` radial deviatoric stresses $\tau_{rr}$ [Pa] at radius `r`
        (hoop stretch `stretch` $= r/r_0$), for the wall state `R`, `Rdot` and gel `state`."""

    def elastic_integral(self, R, R0):
        """$J_E(R)$ [Pa]: the part of $J$ stored elastically at radius `R` (what the
        elastic combination of a fit measures)."""
        return jnp.zeros_like(R)


class AbstractKelvinVoigt(AbstractGel):
    r"""A Kelvin-Voigt gel: an elastic stress of the stretch plus Newtonian viscosity, no state.

    $J = J_E(R) - 4\mu\dot R/R$ with $J_E$ from `elastic_integral`, and the local stresses
    $\tau^E_{rr}(\lambda)$ (`elastic_stress`) and $\tau^V_{rr} = -4\mu R^2\dot R/r^3$.
    With $x = R_0/R$ and hoop stretch $\lambda$.
    """

    if TYPE_CHECKING:
        # For the type checker only: equinox refuses a stringified `AbstractVar` (this module
        # has `from __future__ import annotations`), and a plain annotation would make it the
        # first field of every subclass. Each subclass declares `viscosity` in its own order.
        viscosity: eqx.AbstractVar[jnp.ndarray]

    @abc.abstractmethod
    def elastic_integral(self, R, R0) -> jax.Array:
        """$J_E(R)$ [Pa], with `R0` the stress-free radius."""

    @abc.abstractmethod
    def elastic_integral_derivative(self, R, R0) -> jax.Array:
        """$dJ_E/dR$ [Pa/m], analytic."""

    @abc.abstractmethod
    def elastic_stress(self, stretch) -> jax.Array:
        r"""Elastic radial deviatoric stress $\tau^E_{rr}(\lambda)$ [Pa] at hoop stretch
        $\lambda = r/r_0$."""

    def viscous_stress(self, R, Rdot, r):
        r"""Viscous radial deviatoric stress $\tau^V_{rr} = -4\mu R^2\dot R/r^3$ [Pa]."""
        return -4.0 * self.viscosity * R**2 * Rdot / r**3

    def stress_integral(self, R, Rdot, R0, state):
        return self.elastic_integral(R, R0) - 4.0 * self.viscosity * Rdot / R

    def wall_pressure(self, p, p_rate, R, Rdot, R0, state, state_rate):
        # closed form, summed in the order the wall equations always used (bit-identical)
        from ..wall import WallPressure

        mu = self.viscosity
        value = p + self.elastic_integral(R, R0) - 4 * mu * Rdot / R
        rate = p_rate + self.elastic_integral_derivative(R, R0) * Rdot + 4 * mu * Rdot**2 / R**2
        return WallPressure(value, rate, 4 * mu)

    def radial_stresses(self, R, Rdot, R0, state, r, stretch):
        return self.elastic_stress(stretch), self.viscous_stress(R, Rdot, r)
