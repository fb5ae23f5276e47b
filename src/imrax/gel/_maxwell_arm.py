r"""Spring-plus-Maxwell-arm gels: a finite-strain spring in parallel with a Maxwell arm.

imrax's own memory law (not the IMR codes' standard linear solid, which is
[`imrax.StandardLinearSolid`][]: there the elastic stress relaxes too, and the relaxing
integral is weighted by $R^3$). The spring is the quadratic-law (QLKV) or neo-Hookean
elasticity of [`imrax.QuadraticKelvinVoigt`][] and never relaxes; the Maxwell arm is a
dashpot of viscosity $\mu$ in series with a spring, relaxing in $\lambda$ (its modulus is
$\mu/\lambda$). The arm's share of the stress integral,
$S = \int_R^\infty 3\tau^M_{rr}/r\,dr$, obeys a linear Maxwell law written for the
integral itself (imrax's closure; the IMR codes relax $R^3 S$ instead, which adds
$3(\dot R/R)S$ at finite strain, Warnez & Johnsen, Phys. Fluids 27, 2015),

$$\lambda\dot S + S = -4\mu\dot R/R,$$

so that $J = J_E(R) + S$. Its field is $\tau^M_{rr}(r) = S\,(R/r)^3$: the shape of the
Newtonian viscous stress, exact to first order in the strain (the model is linear in its
memory). Linearised, its complex modulus is $G + \mu s/(1 + \lambda s)$; the IMR codes'
standard linear solid's is $(G + \mu s)/(1 + \lambda s)$ (without solvent), so the two
coincide only at $\lambda = 0$. Limits: $\lambda \to 0$ is the Kelvin-Voigt gel of the same spring and viscosity
($S \to -4\mu\dot R/R$); $\lambda \to \infty$ at fixed $\mu$ the spring alone ($S \to 0$).
The state is $S$ [Pa], zero at $t = 0$ (the arm relaxed).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import equinox as eqx
import jax.numpy as jnp

from .._checks import check_nonnegative, check_positive
from .._declared import RELAXATION_TIME, SHEAR_MODULUS, STIFFENING, VISCOSITY, Parameter
from ._base import AbstractGel
from ._qlkv import _qlkv_integral, _qlkv_stress


class _AbstractMaxwellArm(AbstractGel):
    """The Maxwell arm (state, rates, stress integral, fields) over an elastic spring; a
    subclass has the fields `shear_modulus`, `viscosity`, `relaxation_time` (declared
    there, so that its positional arguments are in its own order)."""

    if TYPE_CHECKING:
        # For the type checker only: at runtime a stringified `eqx.AbstractVar` (this module
        # has `from __future__ import annotations`) is a plain field, which would put these
        # first in the subclasses' argument order.
        shear_modulus: eqx.AbstractVar[jnp.ndarray]
        viscosity: eqx.AbstractVar[jnp.ndarray]
        relaxation_time: eqx.AbstractVar[jnp.ndarray]

    n_state: ClassVar[int] = 1

    def _alpha(self) -> Any:
        return 0.0

    def elastic_integral(self, R, R0):
        return _qlkv_integral(self.shear_modulus, self._alpha(), R0 / R)

    def elastic_stress(self, stretch):
        """The spring's radial deviatoric stress at hoop stretch `stretch` [Pa]."""
        return _qlkv_stress(self.shear_modulus, self._alpha(), stretch)

    def state_rates(self, R, Rdot, R0, state):
        return -(state + (4.0 * self.viscosity * Rdot / R)[..., None]) / self.relaxation_time

    def stress_integral(self, R, Rdot, R0, state):
        return self.elastic_integral(R, R0) + state[..., 0]

    def radial_stresses(self, R, Rdot, R0, state, r, stretch):
        return self.elastic_stress(stretch), state[..., 0] * (R / r) ** 3


class QuadraticMaxwellArm(_AbstractMaxwellArm):
    r"""A quadratic-law spring beside a Maxwell arm (imrax's law, formerly `QuadraticZener`):
    $J = J_E(R; G, \alpha) + S$, $\lambda\dot S = -S - 4\mu\dot R/R$ (module docstring).

    **Arguments:**

    - `shear_modulus`: $G$ [Pa] of the spring, >= 0.
    - `stiffening`: $\alpha$ [-], >= 0.
    - `viscosity`: $\mu$ [Pa s] of the Maxwell arm, >= 0.
    - `relaxation_time`: $\lambda$ [s] of the Maxwell arm, > 0.
    """

    shear_modulus: jnp.ndarray = eqx.field(converter=jnp.asarray)
    stiffening: jnp.ndarray = eqx.field(converter=jnp.asarray)
    viscosity: jnp.ndarray = eqx.field(converter=jnp.asarray)
    relaxation_time: jnp.ndarray = eqx.field(converter=jnp.asarray)
    parameters: ClassVar[tuple[Parameter, ...]] = (
        SHEAR_MODULUS,
        STIFFENING,
        VISCOSITY,
        RELAXATION_TIME,
    )

    def __check_init__(self):
        check_nonnegative(self.shear_modulus, "shear_modulus", " Pa")
        check_nonnegative(self.stiffening, "stiffening")
        check_nonnegative(self.viscosity, "viscosity", " Pa s")
        check_positive(self.relaxation_time, "relaxation_time", " s")

    def _alpha(self):
        return self.stiffening


class NeoHookeanMaxwellArm(_AbstractMaxwellArm):
    r"""A neo-Hookean spring beside a Maxwell arm ([`imrax.QuadraticMaxwellArm`][] at
    $\alpha = 0$; formerly `NeoHookeanZener`).

    **Arguments:**

    - `shear_modulus`: $G$ [Pa] of the spring, >= 0.
    - `viscosity`: $\mu$ [Pa s] of the Maxwell arm, >= 0.
    - `relaxation_time`: $\lambda$ [s] of the Maxwell arm, > 0.
    """

    shear_modulus: jnp.ndarray = eqx.field(converter=jnp.asarray)
    viscosity: jnp.ndarray = eqx.field(converter=jnp.asarray)
    relaxation_time: jnp.ndarray = eqx.field(converter=jnp.asarray)
    parameters: ClassVar[tuple[Parameter, ...]] = (SHEAR_MODULUS, VISCOSITY, RELAXATION_TIME)

    def __check_init__(self):
        check_nonnegative(self.shear_modulus, "shear_modulus", " Pa")
        check_nonnegative(self.viscosity, "viscosity", " Pa s")
        check_positive(self.relaxation_time, "relaxation_time", " s")
