r"""The IMR codes' upper-convected Maxwell / Oldroyd-B gel (a viscoelastic liquid).

The law of IMRv2's finite-difference solver (`f_stress.m`, stress model 5), after Warnez &
Johnsen (Phys. Fluids 27, 063103, 2015): the polymer stress integral is carried as two
$R^3$-weighted parts, $Z_1$ (upper-convected stretching $+2\dot R/R$) and $Z_2$
($-\dot R/R$), each relaxing in $\lambda$ and loaded by the polymer viscosity
$(1 - \Lambda)\mu$:

$$\dot Z_1 = -(1/\lambda - 2\dot R/R)Z_1 - 2(1-\Lambda)(\mu/\lambda)R^2\dot R,\qquad
\dot Z_2 = -(1/\lambda + \dot R/R)Z_2 - 2(1-\Lambda)(\mu/\lambda)R^2\dot R,$$
$$J = (Z_1 + Z_2)/R^3 - 4\Lambda\mu\dot R/R,$$

with $\mu$ the total (zero-shear) viscosity, $\lambda$ the relaxation time and $\Lambda$
the solvent fraction ($\Lambda = \lambda_2/\lambda_1$, the retardation over the relaxation
time, IMRv2's `LAM`): $\Lambda = 0$ is the upper-convected Maxwell (UCM) liquid,
$\Lambda > 0$ Oldroyd-B (Oldroyd 1950). No elasticity at rest (IMRv2 sets `Ca = Inf`).
imrax holds $S_i = Z_i/R^3$ [Pa]:

$$\lambda\dot S_1 = -S_1 - 2(1-\Lambda)\mu\dot R/R - \lambda(\dot R/R)S_1,\qquad
\lambda\dot S_2 = -S_2 - 2(1-\Lambda)\mu\dot R/R - 4\lambda(\dot R/R)S_2.$$

Linearised about $R_0$ both parts obey $\lambda\dot S_i = -S_i - 2\mu_p\dot x$: the linear
Maxwell liquid of viscosity $(1-\Lambda)\mu$ beside the solvent, complex modulus
$(1-\Lambda)\mu s/(1 + \lambda s) + \Lambda\mu s$. Limits: $\lambda \to 0$ and
$\Lambda = 1$ are the Newtonian liquid of viscosity $\mu$.

The field: $(S_1 + S_2)(R/r)^3$ (the linear-viscoelastic shape) and the solvent's
$-4\Lambda\mu R^2\dot R/r^3$, which integrate to $J$; no elastic part. The state starts
at rest, $S_1 = S_2 = 0$ (as in IMRv2).
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._checks import check_fraction, check_nonnegative, check_positive
from .._declared import RELAXATION_TIME, VISCOSITY, Parameter
from ._base import AbstractGel


class OldroydB(AbstractGel):
    r"""The IMR codes' Oldroyd-B liquid (upper-convected Maxwell at $\Lambda = 0$), IMRv2
    stress model 5 (module docstring for the equations).

    **Arguments:**

    - `viscosity`: $\mu$ [Pa s], the total zero-shear viscosity (IMRv2's `mu`), >= 0.
    - `relaxation_time`: $\lambda$ [s] (IMRv2's `lambda1`), > 0.
    - `solvent_fraction`: $\Lambda$ [-] in [0, 1], the solvent's share of $\mu$ (IMRv2's
      `LAM = lambda2/lambda1`). Default 0 (UCM). Held (not fitted).
    """

    viscosity: jnp.ndarray = eqx.field(converter=jnp.asarray)
    relaxation_time: jnp.ndarray = eqx.field(converter=jnp.asarray)
    solvent_fraction: jnp.ndarray = eqx.field(default=0.0, converter=jnp.asarray)
    parameters: ClassVar[tuple[Parameter, ...]] = (VISCOSITY, RELAXATION_TIME)
    n_state: ClassVar[int] = 2

    def __check_init__(self):
        check_nonnegative(self.viscosity, "viscosity", " Pa s")
        check_positive(self.relaxation_time, "relaxation_time", " s")
        check_fraction(self.solvent_fraction, "solvent_fraction")

    def state_dependencies(self):
        return np.eye(2, dtype=bool)  # each part relaxes on its own

    def state_rates(self, R, Rdot, R0, state):
        rate, lam = Rdot / R, self.relaxation_time
        load = 2.0 * (1.0 - self.solvent_fraction) * self.viscosity * rate / lam
        stretch = jnp.asarray([1.0, 4.0])
        return -state / lam - stretch * rate[..., None] * state - load[..., None]

    def stress_integral(self, R, Rdot, R0, state):
        solvent = 4.0 * self.solvent_fraction * self.viscosity * Rdot / R
        return state[..., 0] + state[..., 1] - solvent

    def radial_stresses(self, R, Rdot, R0, state, r, stretch):
        viscous = self.stress_integral(R, Rdot, R0, state) * (R / r) ** 3
        return jnp.zeros_like(viscous), viscous
