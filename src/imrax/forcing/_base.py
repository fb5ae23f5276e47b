"""Abstract far-field forcing."""

from __future__ import annotations

import abc
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp


class AbstractForcing(eqx.Module):
    r"""Far-field acoustic pressure $p_f(t)$ [Pa]; the far field is $p_\infty = P_0 + p_f$.

    Negative values are tension. Subclasses implement `pressure` and `breakpoints`.
    """

    @abc.abstractmethod
    def pressure(self, t: Any) -> jax.Array:
        """Acoustic pressure at time `t` [s], in Pa."""

    @abc.abstractmethod
    def breakpoints(self) -> Any:
        """Times [s] the solver must step onto, so that no feature of the waveform is skipped
        (a 1-us pulse in a 100-us run). An empty tuple means none."""

    def pressure_rate(self, t: Any) -> jax.Array:
        r"""$\dot p_f(t)$ [Pa/s], by forward-mode AD so it can never disagree with `pressure`."""
        t = jnp.asarray(t)
        return jax.jvp(self.pressure, (t,), (jnp.ones_like(t),))[1]
