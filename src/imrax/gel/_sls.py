r"""The IMR codes' standard linear solid (SLS, Zener) gel: a relaxing elastic stress.

The law of IMRv2's finite-difference solver (`f_stress.m`, stress models 3 and 4: "linear
Maxwell, Jeffreys, Zener"), after the Maxwell-type models of Warnez & Johnsen (Phys.
Fluids 27, 063103, 2015). With $J_E(R)$ the finite-strain spring's stress integral
(neo-Hookean, or the quadratic law of [`imrax.QuadraticKelvinVoigt`][]), $\mu$ the total
viscosity, $\lambda$ the relaxation time and $\Lambda$ the solvent fraction
($\Lambda = \lambda_2/\lambda_1$, IMRv2's `LAM`), the relaxing integral $Z$ obeys

$$\lambda\dot Z = -(Z - R^3 J_E(R)) - 4\mu(1 - \Lambda)R^2\dot R,\qquad
J = Z/R^3 - 4\Lambda\mu\dot R/R.$$

imrax holds $S = Z/R^3$ [Pa] (well scaled over the five decades of $R^3$), so that

$$\lambda\dot S = -(S - J_E) - 4\mu(1 - \Lambda)\dot R/R - 3\lambda(\dot R/R)S,$$

the same equation. Unlike [`imrax.QuadraticMaxwellArm`][], the elastic stress relaxes too
(the spring sits in series with the dashpot's memory), the $R^3$ weighting adds
$-3(\dot R/R)S$, and the solvent viscosity $\Lambda\mu$ acts at once (it is the wall's
instantaneous viscosity $4\Lambda\mu$). Linearised about $R_0$
($x = R/R_0 - 1$, $J_E \approx -4Gx$), the complex modulus is
$(G + (1-\Lambda)\mu s)/(1 + \lambda s) + \Lambda\mu s$: the standard linear solid with
relaxed modulus $G$ and unrelaxed modulus $G_\infty = (1-\Lambda)\mu/\lambda$ (plus the
solvent). Limits: $\lambda \to 0$ is the Kelvin-Voigt gel of the same spring and viscosity
$\mu$; $G = 0$ is IMRv2's Jeffreys gel ($\Lambda = 0$: Maxwell).

The field: the spring's stress of the hoop stretch, plus the departure $S - J_E$ in the
linear-viscoelastic shape $(R/r)^3$ and the solvent's $-4\Lambda\mu R^2\dot R/r^3$, which
integrate to $J$. The state starts at $S = 0$ (IMRv2's default, `collapse = 0`).

One term of IMRv2 is not the law's: its Keller-Miksis denominator holds the whole
viscosity's $4\mu/(\rho c)$ (as for a Kelvin-Voigt gel), where only the solvent's
$4\Lambda\mu$ acts at once; `convention="imr"` reproduces it (R(t) to 1e-8 of $R_\max$
on the laser scene, against 7e-2 without it: `benchmarks/imrv2_memory_gels.py`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

import equinox as eqx
import jax.numpy as jnp

from .._checks import check_fraction, check_nonnegative, check_positive
from .._declared import RELAXATION_TIME, SHEAR_MODULUS, STIFFENING, VISCOSITY, Parameter
from ._base import AbstractGel
from ._qlkv import _qlkv_integral, _qlkv_stress


class _AbstractStandardLinearSolid(AbstractGel):
    """The IMR codes' SLS over a spring; a subclass declares the fields `shear_modulus`,
    `viscosity`, `relaxation_time`, `solvent_fraction` (in its own argument order)."""

    if TYPE_CHECKING:
        # For the type checker only (see `_maxwell_arm._AbstractMaxwellArm`).
        shear_modulus: eqx.AbstractVar[jnp.ndarray]
        viscosity: eqx.AbstractVar[jnp.ndarray]
        relaxation_time: eqx.AbstractVar[jnp.ndarray]
        solvent_fraction: eqx.AbstractVar[jnp.ndarray]
        convention: eqx.AbstractVar[str]

    n_state: ClassVar[int] = 1

    def _alpha(self):
        return 0.0

    def _check(self):
        check_nonnegative(self.shear_modulus, "shear_modulus", " Pa")
        check_nonnegative(self.viscosity, "viscosity", " Pa s")
        check_positive(self.relaxation_time, "relaxation_time", " s")
        check_fraction(self.solvent_fraction, "solvent_fraction")
        if self.convention not in ("consistent", "imr"):
            raise ValueError(
                f"`convention` must be 'consistent' or 'imr', got {self.convention!r}."
            )

    def elastic_integral(self, R, R0):
        return _qlkv_integral(self.shear_modulus, self._alpha(), R0 / R)

    def elastic_stress(self, stretch):
        """The spring's radial deviatoric stress at hoop stretch `stretch` [Pa]."""
        return _qlkv_stress(self.shear_modulus, self._alpha(), stretch)

    def state_rates(self, R, Rdot, R0, state):
        S, rate = state[..., 0], Rdot / R
        arm = (1.0 - self.solvent_fraction) * self.viscosity
        dS = -(S - self.elastic_integral(R, R0) + 4.0 * arm * rate) / self.relaxation_time
        return (dS - 3.0 * rate * S)[..., None]

    def stress_integral(self, R, Rdot, R0, state):
        return state[..., 0] - 4.0 * self.solvent_fraction * self.viscosity * Rdot / R

    def wall_pressure(self, p, p_rate, R, Rdot, R0, state, state_rate):
        w = super().wall_pressure(p, p_rate, R, Rdot, R0, state, state_rate)
        if self.convention == "consistent":
            return w
        # IMRv2's Keller-Miksis denominator: the whole 4 mu (`JdotA = 4/Re8`)
        return w._replace(instant_viscosity=4.0 * self.viscosity * jnp.ones_like(R))

    def radial_stresses(self, R, Rdot, R0, state, r, stretch):
        departure = state[..., 0] - self.elastic_integral(R, R0)
        solvent = 4.0 * self.solvent_fraction * self.viscosity * Rdot / R
        return self.elastic_stress(stretch), (departure - solvent) * (R / r) ** 3


class StandardLinearSolid(_AbstractStandardLinearSolid):
    r"""The IMR codes' standard linear solid with a neo-Hookean spring (IMRv2 stress model
    3): $\lambda\dot Z = -(Z - R^3J_E) - 4\mu(1-\Lambda)R^2\dot R$,
    $J = Z/R^3 - 4\Lambda\mu\dot R/R$, $J_E = -\tfrac G2(5 - 4x - x^4)$, $x = R_0/R$
    (module docstring).

    **Arguments:**

    - `shear_modulus`: $G$ [Pa], the relaxed (long-time) modulus, >= 0.
    - `viscosity`: $\mu$ [Pa s], the total viscosity (IMRv2's `mu`), >= 0.
    - `relaxation_time`: $\lambda$ [s] (IMRv2's `lambda1`), > 0.
    - `solvent_fraction`: $\Lambda$ [-] in [0, 1], the share of $\mu$ that acts at once
      (IMRv2's `LAM = lambda2/lambda1`). Default 0. Held (not fitted).
    - `convention`: `"consistent"` (default): the wall's instantaneous viscosity is the
      solvent's, $4\Lambda\mu$, the only part of $J$ that depends on $\dot R$ at once.
      `"imr"`: IMRv2's, which puts the whole $4\mu$ in the Keller-Miksis denominator
      (`JdotA = 4/Re8` for stress models 3 and 4) while its $\dot J$ holds only the
      solvent's; this one term moves R(t) of the laser scene by 7e-2 of $R_\max$
      (`benchmarks/imrv2_memory_gels.py`). Use it to reproduce IMRv2's SLS fits.
    """

    shear_modulus: jnp.ndarray = eqx.field(converter=jnp.asarray)
    viscosity: jnp.ndarray = eqx.field(converter=jnp.asarray)
    relaxation_time: jnp.ndarray = eqx.field(converter=jnp.asarray)
    solvent_fraction: jnp.ndarray = eqx.field(default=0.0, converter=jnp.asarray)
    convention: Literal["consistent", "imr"] = eqx.field(default="consistent", static=True)
    parameters: ClassVar[tuple[Parameter, ...]] = (SHEAR_MODULUS, VISCOSITY, RELAXATION_TIME)

    def __check_init__(self):
        self._check()


class QuadraticStandardLinearSolid(_AbstractStandardLinearSolid):
    r"""The IMR codes' standard linear solid with a quadratic-law spring (IMRv2 stress
    model 4): [`imrax.StandardLinearSolid`][] with the $J_E(R; G, \alpha)$ of
    [`imrax.QuadraticKelvinVoigt`][].

    **Arguments:**

    - `shear_modulus`: $G$ [Pa], >= 0.
    - `stiffening`: $\alpha$ [-], >= 0.
    - `viscosity`: $\mu$ [Pa s], the total viscosity, >= 0.
    - `relaxation_time`: $\lambda$ [s], > 0.
    - `solvent_fraction`: $\Lambda$ [-] in [0, 1]. Default 0. Held (not fitted).
    - `convention`: `"consistent"` (default) or `"imr"`, as [`imrax.StandardLinearSolid`][].
    """

    shear_modulus: jnp.ndarray = eqx.field(converter=jnp.asarray)
    stiffening: jnp.ndarray = eqx.field(converter=jnp.asarray)
    viscosity: jnp.ndarray = eqx.field(converter=jnp.asarray)
    relaxation_time: jnp.ndarray = eqx.field(converter=jnp.asarray)
    solvent_fraction: jnp.ndarray = eqx.field(default=0.0, converter=jnp.asarray)
    convention: Literal["consistent", "imr"] = eqx.field(default="consistent", static=True)
    parameters: ClassVar[tuple[Parameter, ...]] = (
        SHEAR_MODULUS,
        STIFFENING,
        VISCOSITY,
        RELAXATION_TIME,
    )

    def __check_init__(self):
        self._check()
        check_nonnegative(self.stiffening, "stiffening")

    def _alpha(self):
        return self.stiffening
