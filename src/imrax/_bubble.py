"""The bubble model: components assembled into one scaled vector field."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._checks import check_positive
from ._initial import AbstractInitialState, Equilibrium
from ._medium import Medium
from .forcing import AbstractForcing, HistotripsyPulse
from .gas import AbstractGas, EnergyEquation
from .gel import AbstractGel, QuadraticKelvinVoigt
from .wall import AbstractWall, KellerMiksis, WallPressure


class Scales(eqx.Module):
    r"""Characteristic scales used to non-dimensionalise the state.

    Length $L = R_0$, velocity $U = \sqrt{P_0/\rho}$, time $L/U$, pressure $P_0$.
    """

    length: jnp.ndarray
    velocity: jnp.ndarray
    pressure: jnp.ndarray

    @property
    def time(self):
        return self.length / self.velocity


class Bubble(eqx.Module):
    r"""A spherical gas bubble in an infinite gel: every physical parameter is a pytree leaf.

    **Arguments:**

    - `R0`: stress-free (equilibrium) radius $R_0$ [m].
    - `medium`: [`imrax.Medium`][].
    - `gel`: an `imrax.gel` model (default: QLKV of the 0.3 % agarose gel).
    - `gas`: an `imrax.gas` model (default: energy equation, 25 points).
    - `forcing`: an `imrax.forcing` model (default: the histotripsy pulse).
    - `wall`: an `imrax.wall` equation (default: Keller-Miksis, advanced time).
    - `initial`: the initial state (default: [`imrax.Equilibrium`][]).

    The solver state is `[ln(R/R0), Rdot/U, ln(p_b/P0) | gas extra... | gel state...]` in
    time units of $R_0/U$ (`slices` names the three parts): logarithms keep the five decades
    of R and the twelve of p_b well conditioned, and make non-positive radius or pressure
    unrepresentable; the gel's state is in units of `gel.state_scale(medium)`.
    """

    R0: jnp.ndarray = eqx.field(converter=jnp.asarray)
    medium: Medium = Medium()
    gel: AbstractGel = QuadraticKelvinVoigt(440.0, 0.015, 0.079)
    gas: AbstractGas = EnergyEquation()
    forcing: AbstractForcing = HistotripsyPulse()
    wall: AbstractWall = KellerMiksis()
    initial: AbstractInitialState = Equilibrium()

    def __check_init__(self):
        check_positive(self.R0, "R0", " m")

    @property
    def scales(self) -> Scales:
        # The scales are a numerical change of variables, not physics: they carry no
        # gradient. Otherwise d/dR0 (or d/dP0, d/drho) would move the scaled time grid
        # (t_end/T, save times, pulse step times) while the adaptive controller's steps do
        # not move, and forward/reverse derivatives with respect to R0 come out wrong.
        m = self.medium
        sg = jax.lax.stop_gradient
        return Scales(
            sg(self.R0), sg(jnp.sqrt(m.ambient_pressure / m.density)), sg(m.ambient_pressure)
        )

    # ---- state packing -------------------------------------------------------------------
    @property
    def slices(self) -> dict:
        """Where each part of the scaled state lies: `"wall"` (ln R/R0, Rdot/U, ln p_b/P0),
        `"gas"` (the gas model's extra state), `"gel"` (the gel's state); static."""
        n_gas, n_gel = self.gas.n_extra, self.gel.n_state
        return {
            "wall": slice(0, 3),
            "gas": slice(3, 3 + n_gas),
            "gel": slice(3 + n_gas, 3 + n_gas + n_gel),
        }

    def initial_state(self):
        """Scaled state vector at $t = 0$."""
        R, Rd, p = self.initial.state(self.R0, self.medium)
        sc = self.scales
        head = jnp.stack([jnp.log(R / self.R0), Rd / sc.velocity, jnp.log(p / sc.pressure)]).astype(
            float
        )
        parts = [head, self.gas.initial_extra(self.medium, p)]
        if self.gel.n_state:
            scale = jax.lax.stop_gradient(self.gel.state_scale(self.medium))
            parts.append(self.gel.initial_state(self.R0) / scale)
        return jnp.concatenate(parts)

    def unpack(self, y):
        """SI `(R, Rdot, p_b, extra)` from a scaled state (works on batches of states);
        `extra` is the gas model's state (the gel's: `unpack_gel`)."""
        sc = self.scales
        R = self.R0 * jnp.exp(y[..., 0])
        Rd = sc.velocity * y[..., 1]
        p = sc.pressure * jnp.exp(y[..., 2])
        return R, Rd, p, y[..., self.slices["gas"]]

    def unpack_gel(self, y):
        """The gel's state in SI units from a scaled state (shape `(..., n_state)`)."""
        scale = jax.lax.stop_gradient(self.gel.state_scale(self.medium))
        return y[..., self.slices["gel"]] * scale

    # ---- dynamics ------------------------------------------------------------------------
    def wall_pressure(self, R, Rd, p, pdot, gel_state, gel_rate) -> WallPressure:
        """The liquid's pressure at the wall, $p_w = p_b - 2S/R + J$, and its rates."""
        S = self.medium.surface_tension
        return self.gel.wall_pressure(
            p - 2 * S / R, pdot + 2 * S * Rd / R**2, R, Rd, self.R0, gel_state, gel_rate
        )

    def rates(self, t, R, Rd, p, extra, gel_state=None):
        """SI rates `(Rdot, Rddot, pdot, extra_dot, gel_state_dot)` at SI time `t`."""
        if gel_state is None:
            gel_state = self.gel.initial_state(self.R0)
        pdot, extra_dot = self.gas.rates(R, Rd, p, extra, self.medium)
        gel_rate = self.gel.state_rates(R, Rd, self.R0, gel_state)
        p_w = self.wall_pressure(R, Rd, p, pdot, gel_state, gel_rate)
        Rdd = self.wall.acceleration(t, R, Rd, p_w, self.medium, self.forcing)
        return Rd, Rdd, pdot, extra_dot, gel_rate

    def vector_field(self, tau, y, args):
        """Scaled right-hand side for diffrax: `tau` is time in units of `scales.time`."""
        return _vector_field(self, tau, y)

    def _vector_field(self, tau, y):
        sc = self.scales
        T = sc.time
        R, Rd, p, extra = self.unpack(y)
        gel_state = self.unpack_gel(y)
        _, Rdd, pdot, extra_dot, gel_rate = self.rates(tau * T, R, Rd, p, extra, gel_state)
        head = jnp.stack([T * Rd / R, T * Rdd / sc.velocity, T * pdot / p])
        parts = [head, T * extra_dot]
        if self.gel.n_state:
            scale = jax.lax.stop_gradient(self.gel.state_scale(self.medium))
            parts.append(T * gel_rate / scale)
        return jnp.concatenate(parts)

    def jacobian_sparsity(self):
        r"""The structural nonzeros of the scaled vector field's Jacobian, as a tuple of
        sorted column-index tuples per row (static, hashable), or `None` when dense.

        Every rate may depend on the three head variables `(ln R, Rdot, ln p_b)`; the
        wall acceleration and $\dot p_b$ depend on the gas extras that $\dot p_b$ uses,
        and each extra rate on the extras its gas model declares
        (`AbstractGas.rate_dependencies`); the wall acceleration depends on the gel's state,
        and each gel state rate on the gel state its model declares
        (`AbstractGel.state_dependencies`), never on the gas's. Used by the implicit solvers
        to build the step Jacobian from a few compressed forward-mode products.
        """
        dep = self.gas.rate_dependencies()
        n_x, n_s = self.gas.n_extra, self.gel.n_state
        if dep is None or n_x == 0:
            return None
        pdot_on, extra_on = (np.asarray(a, dtype=bool) for a in dep)
        gas, gel = self.slices["gas"], self.slices["gel"]
        n = 3 + n_x + n_s
        pat = np.zeros((n, n), dtype=bool)
        pat[:, :3] = True
        pat[1, gas] = pdot_on  # Keller-Miksis uses dp_b/dt
        pat[2, gas] = pdot_on
        pat[gas, gas] = extra_on
        if n_s:
            own = self.gel.state_dependencies()
            pat[1, gel] = True
            pat[gel, gel] = True if own is None else np.asarray(own, dtype=bool)
        return tuple(tuple(int(j) for j in np.flatnonzero(row)) for row in pat)

    def guards(self, y):
        """Failure flags of a scaled state, as a dict of booleans (see `imrax.RESULTS`)."""
        R, Rd, p, extra = self.unpack(y)
        gel_state = self.unpack_gel(y)
        p_w = self.gel.wall_pressure(
            p, jnp.zeros_like(p), R, Rd, self.R0, gel_state, jnp.zeros_like(gel_state)
        )
        denom = self.wall.denominator(R, Rd, self.medium, p_w)
        supersonic = denom <= 1e-3 * R
        limit = self.wall.speed_limit(self.medium)
        if limit is not None:  # e.g. Rayleigh-Plesset: |Rdot| >= c has no meaning
            supersonic = supersonic | (jnp.abs(Rd) >= limit)
        return {
            "nonphysical_state": ~jnp.all(jnp.isfinite(y)) | (R < 1e-4 * self.R0),
            "supersonic_wall": supersonic,
            "temperature_invalid": self.gas.temperature_invalid(extra, self.medium),
        }


@jax.jit
def _vector_field(bubble, tau, y):
    # One jitted function: a solver step differentiates and batches the vector field
    # several times (its stage Jacobian, per trace of the step); JAX keeps the inner
    # program and its forward-mode and batched forms, so each is traced once per solve.
    return bubble._vector_field(tau, y)
