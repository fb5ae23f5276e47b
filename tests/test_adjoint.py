"""`imrax.RodasAdjoint` (hand-written reverse mode over the stored Rodas5P steps) against
diffrax's automatic differentiation of the same discrete solve, and against finite
differences."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import imrax

T_END = 12e-6
RODAS = imrax.RodasAdjoint()


def _loss_factory(bubble, solver, n_save=41, use_steps=True):
    th0 = np.array(
        [
            float(bubble.gel.shear_modulus),
            float(bubble.gel.stiffening),
            float(bubble.gel.viscosity),
            float(bubble.R0),
        ]
    )
    target = (
        1.02
        * np.asarray(
            imrax.simulate(bubble, T_END, n_save=n_save, solver=solver, rtol=1e-7, atol=1e-7).R
        )
        / th0[3]
    )

    def loss(u, adjoint=RODAS):
        th = u * th0
        bb = imrax.with_parameters(
            bubble, shear_modulus=th[0], stiffening=th[1], viscosity=th[2], R0=th[3]
        )
        tr = imrax.simulate(
            bb,
            T_END,
            n_save=n_save,
            solver=solver,
            rtol=1e-7,
            atol=1e-7,
            max_steps=4096,
            adjoint=adjoint,
        )
        out = jnp.mean((tr.R / th0[3] - target) ** 2)
        if use_steps:  # R_max located on the accepted steps: the steps' own cotangent
            R_steps = jnp.where(jnp.isfinite(tr.steps[1]), tr.steps[1], 0.0)
            out = out + 0.1 * jnp.max(R_steps) / th0[3]
        return out

    return loss


DIFFRAX = diffrax.RecursiveCheckpointAdjoint(checkpoints=4096)  # every step stored


# ~60 s and ~40 s: `slow`; the default run checks the same adjoint on the polytropic gas.
@pytest.mark.slow
@pytest.mark.parametrize("frozen", [False, True], ids=["exact", "frozen-J"])
def test_energy_gas_gradient_equals_diffrax_autodiff(frozen):
    """Energy-equation gas (coloured Jacobian, bordered-tridiagonal inverse), gradient in
    (G, alpha, mu, R0), including R0's effect through the time scale of the save times and
    the R_max of the accepted steps: the hand-transposed steps give diffrax's automatic
    derivative of the same steps to roundoff."""
    b = imrax.preset("agarose-0.3-qlkv", n_points=10)
    solver = imrax.Rodas5P(differentiate_jacobian=not frozen)
    loss = _loss_factory(b, solver)
    u0 = jnp.ones(4)
    g_ours = np.asarray(jax.jit(jax.grad(loss))(u0))
    g_ad = np.asarray(jax.jit(jax.grad(lambda u: loss(u, DIFFRAX)))(u0))
    assert np.all(np.abs(g_ours) > 0)
    np.testing.assert_allclose(g_ours, g_ad, rtol=1e-8, atol=1e-12 * np.max(np.abs(g_ad)))


def test_polytropic_gradient_equals_diffrax_and_finite_differences():
    """Dense Jacobian path (no pattern): equal to diffrax's derivative, and to central
    differences of the solve at a tight tolerance."""
    b = imrax.preset("agarose-1.0-qlkv", gas="polytropic")
    loss = _loss_factory(b, imrax.Rodas5P(), use_steps=False)
    u0 = jnp.ones(4)
    g_ours = np.asarray(jax.grad(loss)(u0))
    g_ad = np.asarray(jax.grad(lambda u: loss(u, DIFFRAX))(u0))
    np.testing.assert_allclose(g_ours, g_ad, rtol=1e-8)
    eps = 1e-5
    lf = jax.jit(loss)
    g_fd = np.array(
        [(lf(u0.at[i].add(eps)) - lf(u0.at[i].add(-eps))) / (2 * eps) for i in range(4)]
    )
    # The solve's own error (rtol 1e-7) bounds the agreement with finite differences.
    np.testing.assert_allclose(g_ours, g_fd, rtol=2e-3, atol=1e-4 * np.max(np.abs(g_fd)))


@pytest.mark.slow  # ~20 s; the per-member gradient is checked by the tests above
def test_vmapped_gradients_equal_one_at_a_time():
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")

    def loss(G):
        tr = imrax.simulate(
            imrax.with_parameters(b, shear_modulus=G),
            T_END,
            n_save=21,
            solver="Rodas5P",
            rtol=1e-7,
            atol=1e-7,
            max_steps=4096,
            adjoint=RODAS,
        )
        return jnp.sum((tr.R / 1e-6) ** 2)

    Gs = jnp.array([300.0, 440.0, 700.0])
    batched = np.asarray(jax.vmap(jax.grad(loss))(Gs))
    single = np.array([float(jax.grad(loss)(G)) for G in Gs])
    # (vmap reorders roundoff in the solve: 1e-9 here)
    np.testing.assert_allclose(batched, single, rtol=1e-7)


def test_rodas_adjoint_needs_rodas5p():
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    with pytest.raises(ValueError, match="RodasAdjoint"):
        imrax.simulate(b, T_END, solver="Kvaerno5", adjoint=imrax.RodasAdjoint())
