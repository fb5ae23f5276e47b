"""A measured far-field waveform, linearly interpolated."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._checks import _concrete, check_finite
from ._base import AbstractForcing


class TabulatedForcing(AbstractForcing):
    r"""Acoustic pressure given at sample times, linearly interpolated, zero outside.

    **Arguments:**

    - `times`: strictly increasing sample times [s].
    - `pressures`: $p_f$ at those times [Pa].
    """

    times: jnp.ndarray = eqx.field(converter=jnp.asarray)
    pressures: jnp.ndarray = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        check_finite(self.times, "times")
        check_finite(self.pressures, "pressures")
        t = _concrete(self.times)
        p = _concrete(self.pressures)
        if t is not None and p is not None:
            if t.ndim != 1 or t.shape != p.shape or t.size < 2:
                raise ValueError(
                    "`times` and `pressures` must be 1-D arrays of the same length >= 2, got "
                    f"shapes {t.shape} and {p.shape}."
                )
            if not np.all(np.diff(t) > 0):
                raise ValueError("`times` must be strictly increasing: sort the waveform samples.")

    def pressure(self, t):
        inside = (t >= self.times[0]) & (t <= self.times[-1])
        return jnp.where(inside, jnp.interp(t, self.times, self.pressures), 0.0)

    def breakpoints(self):
        t = _concrete(self.times)
        if t is None:
            return self.times
        if t.size > 2000:  # step on a subsample: the controller resolves the rest
            t = t[:: int(np.ceil(t.size / 2000))]
        return tuple(float(x) for x in t)
