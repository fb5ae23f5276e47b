"""The single-cycle histotripsy pulse of Mancia et al. (2021), Eq. (1)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._checks import _concrete, check_finite, check_positive
from ._base import AbstractForcing


class HistotripsyPulse(AbstractForcing):
    r"""Single negative lobe
    $p_f(t) = p_A\left[\tfrac12\left(1 + \cos\omega(t-d)\right)\right]^n$ for
    $|t - d| \le \pi/\omega$, zero otherwise, with $\omega = 2\pi f$.

    **Arguments:**

    - `amplitude`: $p_A$ [Pa] (negative: tension). Default -24 MPa.
    - `frequency`: $f$ [Hz]. Default 1 MHz.
    - `exponent`: $n$ [-]. Default 3.7.
    - `delay`: $d$ [s], time of the peak. Default `None` means $\pi/\omega$ (the lobe spans
      $[0, 1/f]$).
    """

    amplitude: jnp.ndarray = eqx.field(default=-24e6, converter=jnp.asarray)
    frequency: jnp.ndarray = eqx.field(default=1e6, converter=jnp.asarray)
    exponent: jnp.ndarray = eqx.field(default=3.7, converter=jnp.asarray)
    delay: jnp.ndarray | None = eqx.field(
        default=None, converter=lambda x: x if x is None else jnp.asarray(x)
    )

    def __post_init__(self):
        if self.delay is None:
            f = _concrete(self.frequency)  # host arithmetic when concrete: no eager dispatch
            if f is None or f.ndim:
                self.delay = jnp.pi / (2 * jnp.pi * jnp.asarray(self.frequency))
            else:  # a Python float, so weakly typed like a given delay (no new trace)
                self.delay = jnp.asarray(float(np.pi / (2 * np.pi * f)))

    def __check_init__(self):
        check_finite(self.amplitude, "amplitude")
        check_positive(self.frequency, "frequency", " Hz")
        check_positive(self.exponent, "exponent")
        check_finite(self.delay, "delay")

    def pressure(self, t):
        omega = 2 * jnp.pi * self.frequency
        phase = omega * (t - self.delay)
        base = 0.5 * (1 + jnp.cos(phase))
        inside = (jnp.abs(phase) <= jnp.pi) & (base > 0)
        # Safe power: avoids 0 ** n (NaN gradient with respect to n) outside the lobe.
        safe = jnp.where(inside, base, 1.0)
        return jnp.where(inside, self.amplitude * safe**self.exponent, 0.0)

    def breakpoints(self):
        f = _concrete(self.frequency)
        d = _concrete(self.delay)
        if f is None or d is None or f.ndim or d.ndim:
            # Traced or batched: step on a grid relative to the (traced) delay.
            half = jnp.pi / (2 * jnp.pi * self.frequency)
            assert self.delay is not None  # set in __post_init__
            return self.delay + half * jnp.linspace(-1.0, 1.0, 17)
        half = 0.5 / float(f)
        return tuple(float(d) + half * k / 8 for k in range(-8, 9))
