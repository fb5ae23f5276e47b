"""The sparse step Jacobian of Rodas5P: each model's declared pattern holds every nonzero of
the dense Jacobian, the compressed Jacobian equals the dense one, and a sparse solve (and its
gradient) equals the dense solve."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import imrax
from imrax._rosenbrock import _bordered, _bordered_inverse, _colouring, _sparse_jacobian, _take


def _bubbles():
    yield "histotripsy energy N25", imrax.preset("agarose-0.3-qlkv")
    yield "histotripsy energy N3 rp", imrax.preset("agarose-1.0-nh", n_points=3, wall="rp")
    yield "histotripsy energy N4", imrax.preset("agarose-1.0-qlkv", n_points=4)
    yield (
        "laser energy N12 vapour",
        imrax.scenes.laser_bubble(
            300e-6, 40e-6, imrax.NeoHookean(3e3, 0.1), vapor=True, n_points=12
        ),
    )
    liquid = imrax.gas.LiquidHeat(n_points=6)
    for pressure, b in (("air-mass", 3.0), ("wall-flux", 0.0)):
        for heat in (None, liquid):
            yield (
                f"laser vapour diffusion N8 {pressure}" + ("" if heat is None else " liquid M6"),
                imrax.scenes.laser_bubble(
                    300e-6,
                    40e-6,
                    imrax.NeoHookean(3e3, 0.1),
                    vapor="diffusion",
                    gas=imrax.gas.VaporDiffusion(
                        n_points=8, stretching=b, pressure=pressure, liquid=heat
                    ),
                ),
            )
    yield (
        "laser energy N8 liquid M6",
        imrax.scenes.laser_bubble(
            300e-6,
            40e-6,
            imrax.NeoHookean(3e3, 0.1),
            gas=imrax.gas.EnergyEquation(8, liquid=liquid),
        ),
    )
    yield (
        "laser energy N10 newtonian",
        imrax.scenes.laser_bubble(250e-6, 50e-6, imrax.Newtonian(0.05), n_points=10),
    )
    # the memory gels' state and the enthalpy wall equations (issue 33)
    yield (
        "laser energy N8 gilmore oldroyd-b",
        imrax.scenes.laser_bubble(
            250e-6, 50e-6, imrax.OldroydB(0.05, 1e-6, 0.2), n_points=8, wall="gilmore"
        ),
    )
    yield (
        "laser energy N8 km-enthalpy sls",
        imrax.scenes.laser_bubble(
            250e-6,
            50e-6,
            imrax.StandardLinearSolid(3e3, 0.05, 1e-6, 0.2),
            n_points=8,
            wall="km-enthalpy",
        ),
    )


BUBBLES = list(_bubbles())


def _states(bubble, n=6, seed=0):
    """Generic states (random perturbations of the initial state): every structural
    nonzero is nonzero there."""
    rng = np.random.default_rng(seed)
    y0 = np.asarray(bubble.initial_state())
    for _ in range(n):
        y = y0.copy()
        y[:3] += rng.uniform(-1.0, 1.0, 3) * np.array([1.0, 0.5, 1.0])
        y[3:] += rng.uniform(-0.3, 0.3, y.size - 3)
        yield jnp.asarray(y)


@pytest.mark.parametrize("label,bubble", BUBBLES, ids=[b[0] for b in BUBBLES])
def test_pattern_holds_every_nonzero_and_compression_is_exact(label, bubble):
    sp = bubble.jacobian_sparsity()
    assert sp is not None
    colour, n_colours, pat = _colouring(sp)
    # Colouring is valid: no row has two nonzero columns of one colour.
    for c in range(n_colours):
        assert np.all(pat[:, colour == c].sum(axis=1) <= 1)
    term = lambda y: bubble.vector_field(0.3, y, None)  # noqa: E731
    for y in _states(bubble):
        dense = np.asarray(jax.jacfwd(term)(y))
        assert np.all(dense[~pat] == 0.0), "a nonzero outside the declared pattern"
        # The gas block of the pattern is tight (no declared entry is structurally zero).
        assert np.all(dense[3:, 3:][pat[3:, 3:]] != 0.0)
        sparse = np.asarray(_sparse_jacobian(term, y, sp))
        np.testing.assert_allclose(sparse, dense, rtol=1e-13, atol=0.0)


def test_energy_equation_needs_eight_products():
    """3 head columns, the 2 wall nodes, and 3 colours for the tridiagonal interior."""
    for n_points in (12, 25, 50):
        sp = imrax.preset("agarose-0.3-qlkv", n_points=n_points).jacobian_sparsity()
        assert _colouring(sp)[1] == 8


def test_polytropic_is_dense():
    assert imrax.preset("agarose-0.3-qlkv", gas="polytropic").jacobian_sparsity() is None


@pytest.mark.slow  # ~45 s: dense and coloured Jacobians, solve and gradient (energy gas)
def test_sparse_solve_and_gradient_equal_dense():
    b = imrax.preset("agarose-0.3-qlkv", n_points=12)
    sp = b.jacobian_sparsity()
    dense = imrax.Rodas5P()
    sparse = dataclasses.replace(dense, sparsity=sp)
    ts = jnp.linspace(0.0, 20e-6, 41)

    def R(G, solver):
        bb = imrax.with_parameters(b, shear_modulus=G)
        # Passing the dense solver with `sparsity=None` would be filled in by simulate:
        # give the dense one a pattern of all ones instead (the dense Jacobian).
        return imrax.simulate(bb, 20e-6, ts=ts, solver=solver, rtol=1e-7, atol=1e-7).R

    n = len(sp)
    full = tuple(tuple(range(n)) for _ in range(n))
    dense = dataclasses.replace(dense, sparsity=full)
    assert _colouring(full)[1] == n
    Rd, Rs = R(440.0, dense), R(440.0, sparse)
    np.testing.assert_allclose(np.asarray(Rs), np.asarray(Rd), rtol=1e-9)
    loss = lambda G, s: jnp.sum((R(G, s) / 1e-6 - 1.0) ** 2)  # noqa: E731
    gd = jax.grad(loss)(440.0, dense)
    gs = jax.grad(loss)(440.0, sparse)
    np.testing.assert_allclose(float(gs), float(gd), rtol=1e-7)


def test_simulate_fills_the_pattern_and_checks_its_size():
    b = imrax.preset("agarose-0.3-qlkv", n_points=5)
    wrong = imrax.Rodas5P(sparsity=((0,),) * 4)
    with pytest.raises(ValueError, match="sparsity"):
        imrax.simulate(b, 1e-6, solver=wrong)
    flat, _ = ravel_pytree(b.initial_state())
    assert len(b.jacobian_sparsity()) == flat.size


def test_bordered_inverse_equals_dense_inverse():
    """The energy equation's step matrix, from tiny to huge steps (conditioning 1 to 1e6+),
    and a random matrix with the same pattern: block elimination = dense inverse."""
    b = imrax.preset("agarose-0.3-qlkv")
    sp = b.jacobian_sparsity()
    split = _bordered(sp)
    assert split is not None and len(split[0]) == 5  # ln R, Rdot, ln p_b, two wall nodes
    y = b.initial_state()
    J = _sparse_jacobian(lambda z: b.vector_field(0.0, z, None), y, sp)
    n = J.shape[0]
    for h in (1e-6, 1e-2, 1.0, 1e3):
        M = jnp.eye(n) / (0.2119 * h) - J
        ref = np.linalg.inv(np.asarray(M))
        got = np.asarray(_bordered_inverse(M, *split))
        assert np.max(np.abs(got - ref)) <= 1e-10 * np.max(np.abs(ref))
    rng = np.random.default_rng(3)
    pat = np.zeros((n, n), dtype=bool)
    for i, cols in enumerate(sp):
        pat[i, list(cols)] = True
    M = np.where(pat, rng.normal(size=(n, n)), 0.0) + 8 * np.eye(n)
    ref = np.linalg.inv(M)
    got = np.asarray(_bordered_inverse(jnp.asarray(M), *split))
    np.testing.assert_allclose(got, ref, atol=1e-12 * np.max(np.abs(ref)))


def test_take_by_runs_equals_gather():
    """The block cutting of the bordered inverse (slices of runs) = a plain gather, for
    scattered, permuted and contiguous index arrays, on either axis."""
    rng = np.random.default_rng(5)
    x = jnp.asarray(rng.normal(size=(9, 11)))
    for idx in ([0, 1, 2, 9, 10], [3, 4, 5], [4, 2, 3, 0, 1, 10], list(rng.permutation(9)), [7]):
        for axis in (0, 1):
            if max(idx) >= x.shape[axis]:
                continue
            np.testing.assert_array_equal(
                np.asarray(_take(x, np.asarray(idx), axis)), np.take(np.asarray(x), idx, axis=axis)
            )


def test_bordered_split_refuses_other_patterns():
    n = 12
    dense = tuple(tuple(range(n)) for _ in range(n))
    assert _bordered(dense) is None
    penta = tuple(tuple(j for j in range(n) if abs(i - j) <= 2) for i in range(n))
    assert _bordered(penta) is None
