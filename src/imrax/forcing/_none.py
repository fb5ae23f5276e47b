"""No far-field forcing."""

import jax.numpy as jnp

from ._base import AbstractForcing


class NoForcing(AbstractForcing):
    """$p_f(t) = 0$: free oscillation (laser scene) or equilibrium tests."""

    def pressure(self, t):
        return jnp.zeros_like(jnp.asarray(t, dtype=float))

    def breakpoints(self):
        return ()
