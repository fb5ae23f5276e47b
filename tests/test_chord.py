"""The implicit solvers' root finder (`imrax._chord.MatrixChord`): its Jacobian is the stage
relation's exact Jacobian, a named solver gets it and a solver object does not, and the
solution agrees with diffrax's own `VeryChord` (an independent Jacobian path: linearise and
materialise)."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import imrax
from imrax import _chord, _solve


def _bubble(n_points=8):
    return imrax.preset("agarose-0.3-qlkv", n_points=n_points)


def test_available_with_this_diffrax():
    """The fast path needs diffrax's VeryChord state type; a diffrax without it would fall
    back to the stock root finder silently, so say so here."""
    assert _chord.AVAILABLE


@pytest.mark.parametrize("sparse", [True, False])
def test_jacobian_is_the_stage_relations(sparse):
    """The matrix handed to LU equals `jax.jacfwd` of the stage relation
    f(z) = z - h g vf(y + a z), with the bubble's sparsity pattern and without."""
    b = _bubble()
    y0 = b.initial_state()
    y = y0 + 0.01 * jnp.sin(jnp.arange(y0.size))
    h = 1e-3

    def fn(z, args):
        return z - h * 0.25 * b.vector_field(0.0, y + 0.3 * z, None), None

    finder = _chord.MatrixChord(
        rtol=1e-6, atol=1e-9, sparsity=b.jacobian_sparsity() if sparse else None
    )
    z = jnp.linspace(-1.0, 1.0, y0.size)
    J = jax.jit(
        lambda q: finder.init(fn, q, None, {}, None, None, frozenset()).linear_state[0].as_matrix()
    )(z)
    J_ref = jax.jacfwd(lambda q: fn(q, None)[0])(z)
    assert b.jacobian_sparsity() is not None  # the energy gas declares its pattern
    np.testing.assert_allclose(J, J_ref, rtol=1e-13, atol=1e-15)


def test_named_solver_gets_it_objects_do_not():
    b = _bubble()
    named, _ = _solve._resolve("Kvaerno5", None, b)
    assert isinstance(named.root_finder, _chord.MatrixChord)
    assert named.root_finder.sparsity == b.jacobian_sparsity()
    given, _ = _solve._resolve(diffrax.Kvaerno5(), None, b)
    assert type(given.root_finder) is diffrax.VeryChord


@pytest.mark.slow  # 30 s (diffrax's own root finder traces 2.4x longer); the default run
# checks the matrix exactly (above) and every energy-gas solve against SciPy (test_scipy_*)
def test_solution_agrees_with_diffrax_verychord():
    """Same scene, same tolerances: the default (named) Kvaerno5 against `diffrax.Kvaerno5()`
    with diffrax's root finder agree to the solver tolerance over growth and collapse."""
    b = _bubble()
    kw = dict(n_save=200, rtol=1e-8, atol=1e-10)
    ours = imrax.simulate(b, 30e-6, **kw)
    theirs = imrax.simulate(b, 30e-6, solver=diffrax.Kvaerno5(), **kw)
    assert ours.result == imrax.RESULTS.successful
    assert theirs.result == imrax.RESULTS.successful
    np.testing.assert_allclose(ours.R, theirs.R, rtol=2e-5)
    assert abs(ours.max_radius()[0] / theirs.max_radius()[0] - 1) < 1e-7
