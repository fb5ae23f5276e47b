"""A new parameter value never recompiles `imrax.simulate` (counted by `_solve.trace_count()`,
equinox's trace counter); a new model structure does."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import imrax
import imrax._solve as solve_mod
from imrax import _cache

KW = dict(solver="Rodas5P", rtol=1e-6, atol=1e-8, n_save=51)


@pytest.fixture(autouse=True, scope="module")
def _traced_not_loaded():
    """Trace counts need traces: with the program cache on, a second run of the suite (the
    cache warm from the first) loads these programs instead of tracing them. The cache's
    own behaviour is tested in test_cache.py."""
    folder = _cache.directory()
    _cache.disable()
    yield
    if folder is not None:
        _cache.enable(folder)


def test_new_parameter_values_do_not_retrace():
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    first = imrax.simulate(b, 5e-6, **KW)
    count = solve_mod.trace_count()
    changes = [
        dict(shear_modulus=900.0),
        dict(stiffening=0.05),
        dict(viscosity=0.02),
        dict(R0=0.4e-6),
        dict(amplitude=-30e6),
        dict(frequency=0.8e6),
        dict(delay=0.7e-6),
        dict(density=1060.0, sound_speed=1430.0),
        dict(polytropic_exponent=1.2),
    ]
    radii = []
    for kw in changes:
        tr = imrax.simulate(imrax.with_parameters(b, **kw), 5e-6, **KW)
        assert bool(tr.ok), kw
        radii.append(float(tr.R[-1]))
    tr = imrax.simulate(b, 6e-6, **KW)  # a new end time is a traced value too
    assert solve_mod.trace_count() == count
    # ... and the new values were really used (every run differs from the first).
    assert np.all(np.abs(np.array(radii) / float(first.R[-1]) - 1) > 1e-4)
    assert float(tr.t[-1]) == 6e-6


def test_jitted_loss_traces_once():
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")

    @jax.jit
    def final_radius(G, mu):
        bb = imrax.with_parameters(b, shear_modulus=G, viscosity=mu)
        return imrax.simulate(bb, 5e-6, **KW).R[-1]

    final_radius(440.0, 0.079).block_until_ready()
    count = solve_mod.trace_count()
    out = [float(final_radius(G, mu)) for G, mu in [(300.0, 0.05), (2e3, 0.1), (5e3, 0.2)]]
    assert solve_mod.trace_count() == count
    assert len(set(out)) == 3


def test_structure_change_does_retrace():
    """The counter is live: a different gas model (new state size) compiles anew."""
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    imrax.simulate(b, 5e-6, **KW)
    count = solve_mod.trace_count()
    imrax.simulate(imrax.preset("agarose-0.3-qlkv", gas="reduced"), 5e-6, **KW)
    assert solve_mod.trace_count() == count + 1
    # Explicit save times: one new trace; new times of the same shape: none.
    imrax.simulate(b, 5e-6, ts=jnp.linspace(0.0, 5e-6, 51), **KW)
    assert solve_mod.trace_count() == count + 2
    imrax.simulate(b, 5e-6, ts=jnp.linspace(1e-6, 4e-6, 51), **KW)
    assert solve_mod.trace_count() == count + 2
