"""Rodas5P: convergence order, stiff accuracy, dense output, exact discrete derivatives, and
agreement with Kvaerno5 on the bubble model."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import imrax


def _pendulum(t, y, args):
    return jnp.stack([y[1], -jnp.sin(y[0]) + 0.1 * jnp.cos(t)])


def _solve(vf, solver, y0, t1, ts, **kw):
    return diffrax.diffeqsolve(
        diffrax.ODETerm(vf),
        solver,
        0.0,
        t1,
        kw.pop("dt0", None),
        y0,
        saveat=diffrax.SaveAt(ts=ts),
        max_steps=100_000,
        **kw,
    )


@pytest.fixture(scope="module")
def pendulum_reference():
    ts = jnp.linspace(0.0, 5.0, 11)
    ctrl = diffrax.PIDController(rtol=1e-13, atol=1e-13)
    sol = _solve(
        _pendulum,
        diffrax.Dopri8(),
        jnp.array([1.0, 0.0]),
        5.0,
        ts,
        dt0=1e-3,
        stepsize_controller=ctrl,
    )
    return ts, np.asarray(sol.ys)


def test_fifth_order_convergence(pendulum_reference):
    """Halving a constant step divides the end-of-step error by ~2^5."""
    ts, ref = pendulum_reference
    errs = []
    for n in (40, 80, 160):
        sol = _solve(_pendulum, imrax.Rodas5P(), jnp.array([1.0, 0.0]), 5.0, ts, dt0=5.0 / n)
        errs.append(np.max(np.abs(np.asarray(sol.ys) - ref)))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > 4.5), rates


def test_dense_output_converges_between_steps():
    """Save times that fall strictly inside steps: the continuous extension is accurate to
    (at least) fourth order, as accurate as the step ends."""
    ctrl = diffrax.PIDController(rtol=1e-13, atol=1e-13)
    errs = []
    for n in (40, 80, 160):
        dt = 5.0 / n
        ts = jnp.asarray(dt * (np.arange(0, n, 7) + 0.37))
        ref = _solve(
            _pendulum,
            diffrax.Dopri8(),
            jnp.array([1.0, 0.0]),
            5.0,
            ts,
            dt0=1e-3,
            stepsize_controller=ctrl,
        ).ys
        sol = _solve(_pendulum, imrax.Rodas5P(), jnp.array([1.0, 0.0]), 5.0, ts, dt0=dt)
        errs.append(float(jnp.max(jnp.abs(sol.ys - ref))))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > 4.0), rates
    assert errs[1] < 1e-8


def test_stiff_prothero_robinson_is_exact_to_tolerance():
    """y' = L (y - phi(t)) + phi'(t), L = -1e6: the exact solution phi is recovered with
    large steps (stiff accuracy; non-autonomous, so the f_t term matters)."""
    lam = -1e6

    def vf(t, y, args):
        return lam * (y - jnp.sin(t)) + jnp.cos(t)

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vf),
        imrax.Rodas5P(),
        0.0,
        3.0,
        1e-3,
        jnp.array(0.0),
        saveat=diffrax.SaveAt(steps=True),
        stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-10),
        max_steps=1000,
    )
    t, y = np.asarray(sol.ts), np.asarray(sol.ys)
    keep = np.isfinite(t)
    assert np.max(np.abs(y[keep] - np.sin(t[keep]))) < 1e-8  # at every step
    assert int(sol.stats["num_steps"]) < 200  # an explicit method would need ~1e6 steps


def test_derivatives_are_those_of_the_discrete_solution():
    """With constant steps the discrete map is smooth: reverse and forward AD agree with
    each other and with central finite differences of the discrete solution."""

    def solve(p, adjoint=diffrax.RecursiveCheckpointAdjoint()):
        def vf(t, y, args):
            return jnp.stack([y[1], -p[0] * jnp.sin(y[0]) - p[1] * y[1] * (1 + y[0] ** 2)])

        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vf),
            imrax.Rodas5P(),
            0.0,
            4.0,
            0.1,
            jnp.array([1.0, 0.0]),
            saveat=diffrax.SaveAt(t1=True),
            max_steps=100,
            adjoint=adjoint,
        )
        return jnp.sum(sol.ys[-1] ** 2)

    p0 = jnp.array([2.0, 30.0])  # stiff damping
    g_rev = np.asarray(jax.grad(solve)(p0))
    g_fwd = np.asarray(jax.jacfwd(lambda p: solve(p, diffrax.ForwardMode()))(p0))
    eps = 1e-6
    g_fd = np.array(
        [(solve(p0.at[i].add(eps)) - solve(p0.at[i].add(-eps))) / (2 * eps) for i in range(2)]
    )
    np.testing.assert_allclose(g_rev, g_fwd, rtol=1e-10)
    np.testing.assert_allclose(g_rev, g_fd, rtol=1e-6, atol=1e-9)


@pytest.mark.slow  # ~15 s: an opt-in approximation, not the default gradient
def test_frozen_jacobian_gradient_is_approximate_but_close():
    def solve(p, solver):
        def vf(t, y, args):
            return jnp.stack([y[1], -p[0] * jnp.sin(y[0]) - p[1] * y[1] * (1 + y[0] ** 2)])

        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vf),
            solver,
            0.0,
            4.0,
            0.1,
            jnp.array([1.0, 0.0]),
            saveat=diffrax.SaveAt(t1=True),
        )
        return jnp.sum(sol.ys[-1] ** 2)

    p0 = jnp.array([2.0, 3.0])
    exact = np.asarray(jax.grad(solve)(p0, imrax.Rodas5P()))
    frozen = np.asarray(jax.grad(solve)(p0, imrax.Rodas5P(differentiate_jacobian=False)))
    assert solve(p0, imrax.Rodas5P()) == solve(p0, imrax.Rodas5P(differentiate_jacobian=False))
    assert not np.allclose(frozen, exact, rtol=1e-10)  # it is an approximation ...
    np.testing.assert_allclose(frozen, exact, rtol=0.05)  # ... of the right gradient


@pytest.mark.slow
def test_bubble_agrees_with_kvaerno5():
    """Same scene, two different solver families, tight tolerances: R(t) agrees to well below
    the benchmark's 1e-4 accuracy level (polytropic gas keeps this test quick)."""
    b = imrax.preset("agarose-1.0-qlkv", gas="polytropic")
    ts = jnp.linspace(0.0, 20e-6, 401)
    a = imrax.simulate(b, 20e-6, ts=ts, solver="Rodas5P", rtol=1e-9, atol=1e-11)
    k = imrax.simulate(b, 20e-6, ts=ts, solver="Kvaerno5", rtol=1e-9, atol=1e-11)
    assert bool(a.ok) and bool(k.ok)
    R_max = float(k.max_radius()[0])
    assert np.max(np.abs(np.asarray(a.R) - np.asarray(k.R))) / R_max < 1e-6
    # Fewer steps than Kvaerno5 at the same tolerance (no Newton failures to recover from).
    assert int(a.stats["num_steps"]) < int(k.stats["num_steps"])


@pytest.mark.slow  # ~22 s; RodasAdjoint vs diffrax and central differences: test_adjoint
def test_simulate_default_adjoint_gradient_equals_forward_mode():
    """Through `imrax.simulate`, the default reverse-mode gradient of a Rodas5P solve equals
    the forward-mode one. (With diffrax's recomputing checkpoints it did not: replayed steps
    are not bit-identical, the accept/reject sequence can change, and the gradient came out
    4e-5 off here and 0.28 off on the energy-gas scene.)"""
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")

    def loss(G, adjoint=None):
        tr = imrax.simulate(
            imrax.with_parameters(b, shear_modulus=G),
            20e-6,
            n_save=51,
            solver="Rodas5P",
            rtol=1e-7,
            atol=1e-7,
            max_steps=4096,
            adjoint=adjoint,
        )
        return jnp.sum((tr.R / 1e-6) ** 2)

    g_rev = float(jax.grad(loss)(440.0))
    g_fwd = float(jax.jacfwd(lambda G: loss(G, diffrax.ForwardMode()))(440.0))
    assert g_rev == pytest.approx(g_fwd, rel=1e-7)
