"""Abstract gas model: the bubble-content pressure and its internal state."""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:
    from .._medium import Medium


class AbstractGas(eqx.Module):
    r"""Bubble contents: a homobaric gas whose pressure $p_b(t)$ is part of the state.

    A gas model may carry extra (dimensionless) state, such as the temperature field of the
    energy equation; `n_extra` says how many components.
    """

    @property
    @abc.abstractmethod
    def n_extra(self) -> int:
        """Number of extra state components (static)."""

    @abc.abstractmethod
    def initial_extra(self, medium, p_b=None) -> jnp.ndarray:
        """Extra state at $t = 0$ (gas at the medium temperature), given the initial bubble
        pressure `p_b` [Pa] (which a model whose state depends on it, such as the vapour
        content of [`imrax.gas.VaporDiffusion`][], needs; `imrax.Bubble` passes it)."""

    @abc.abstractmethod
    def rates(self, R, Rdot, p_b, extra, medium) -> tuple[jnp.ndarray, jnp.ndarray]:
        r"""Return `(dp_b/dt [Pa/s], d(extra)/dt [1/s])` at the given SI state."""

    def rate_dependencies(self) -> tuple[np.ndarray, np.ndarray] | None:
        r"""Which extra components the rates depend on, for a sparse Jacobian (static).

        `None` (the default) means "any": the Jacobian is treated as dense. Otherwise a pair
        of numpy boolean arrays `(pdot_on, extra_on)`: `pdot_on[j]` says whether
        $\dot p_b$ depends on `extra[j]`, and `extra_on[i, j]` whether the rate of
        `extra[i]` does. Every rate may depend on $R$, $\dot R$ and $p_b$. A pattern that
        misses a dependence gives a wrong Jacobian: `tests/test_sparsity.py` checks each
        model's pattern against the dense Jacobian.
        """
        return None

    def temperature(
        self, extra: jax.Array, medium: Medium, p_b: jax.Array | None = None
    ) -> jax.Array | None:
        """Gas temperature [K] at the grid nodes (centre to wall), or `None` when not resolved;
        `p_b` [Pa], the bubble pressure, for a model whose wall temperature depends on it."""
        return None

    def temperature_invalid(self, extra, medium):
        """True where the resolved temperature left its valid range (always False here)."""
        return jnp.asarray(False)
