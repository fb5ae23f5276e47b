r"""`imrax.RodasAdjoint`: reverse mode for `imrax.Rodas5P` over the stored accepted steps.

The forward pass keeps, per accepted step, its start state and its eight stage increments
$K_i$ (the dense output of `Rodas5P` is linear in them). The backward pass then walks the
accepted steps from last to first and applies the transpose of each Rosenbrock step by hand:
per step one Jacobian and one inverse of $I/(h\gamma) - J$ at the step's start, eight
transposed stage solves, eight vector-Jacobian products of the vector field at the stage
states, and (for the exact derivative) one second-order product for the dependence of $J$
and $\partial f/\partial t$ on the state and the parameters.

It returns the same gradient as differentiating the discrete solver through
`diffrax.RecursiveCheckpointAdjoint` (the accepted step sizes are constants of the
derivative there too, diffrax stops their gradient), without replaying any step and without
differentiating through diffrax's loop, the step-size controller or the saving.
"""

from __future__ import annotations

from typing import Any, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._rosenbrock import _A, _B, _C, _CT, _D, _GAMMA, _H, Rodas5P, _dense_weights


class RodasAdjoint(eqx.Module):
    r"""Reverse-mode adjoint for [`imrax.Rodas5P`][] in [`imrax.simulate`][] (the default
    there for that solver).

    Gives the derivative of the discrete solution (that of differentiating every accepted
    step, with the step sizes held constant, as diffrax does) with no step replayed: it
    stores each accepted step's start state and stage increments, `9 n` numbers per step
    (`n` state components) for `max_steps` steps, allocated when differentiated, and
    transposes the steps by hand on the way back. With
    `Rodas5P(differentiate_jacobian=False)` it drops the second-order terms, as that solver
    does.

    On the 0.3 % agarose energy-gas scene (rtol = atol = 1e-7, 4 parameters, one CPU
    thread) the gradient costs 3.7 solves against 6.0 with diffrax's automatic derivative
    of the same steps, and the two agree to 1e-12 (`tests/test_adjoint.py` checks 1e-8);
    with the frozen Jacobian, 3.0 solves (`docs/performance.md`).

    Reverse mode only: for `jax.jacfwd` pass `adjoint=diffrax.ForwardMode()`.
    """


def _dense_weight_derivatives(s):
    r"""$\mathrm{d}w_j/\mathrm{d}s$ of `_dense_weights`."""
    H = jnp.asarray(_H)
    q = H[0] + s * (H[1] + s * H[2])
    dq = H[1] + 2 * s * H[2]
    return jnp.asarray(_B) + (1 - 2 * s) * q + s * (1 - s) * dq


@eqx.filter_custom_vjp
def solve(vjp_arg, static, run):
    """Solve with `run(bubble, ts, y0, dense)` -> `(sol, outputs)`; reverse mode by hand
    (`_solve_fwd`, `_solve_bwd`)."""
    bubble_dyn, ts, y0 = vjp_arg
    _, out = run(eqx.combine(bubble_dyn, static), ts, y0, False)
    return out


@solve.def_fwd
def _solve_fwd(perturbed, vjp_arg, static, run):
    del perturbed
    bubble_dyn, ts, y0 = vjp_arg
    sol, out = run(eqx.combine(bubble_dyn, static), ts, y0, True)
    interp = sol.interpolation
    return out, (interp.ts, interp.ts_size, interp.infos["y0"], interp.infos["ks"])


@solve.def_bwd
def _solve_bwd(residuals, grad_obj, perturbed, vjp_arg, static, run):
    bubble_dyn, ts, y_init = vjp_arg
    # Only the parameters being differentiated get cotangents (fewer, cheaper products).
    pert, fixed = eqx.partition(bubble_dyn, perturbed[0])
    solver: Rodas5P = run.solver
    dts, ts_size, y0s, kss = residuals
    ys_bar, ylast_bar, steps_bar = grad_obj["ys"], grad_obj["y_last"], grad_obj["steps_y"]
    n = y_init.shape[0]
    dtype = y_init.dtype
    max_steps = y0s.shape[0]
    n_acc = ts_size - 1  # accepted steps

    # Cotangents of the saved values: a save time s in (t_k, t_{k+1}] was interpolated in
    # step k as y_k + sum_j w_j(theta) K_j; the saves of step k are the contiguous run
    # `k_of == k` of the sorted save times, visited inside the backward loop (no
    # max_steps-sized buffers).
    if ys_bar is None:
        ys_bar = jnp.zeros((ts.shape[0], n), dtype=dtype)
    k_of = jnp.searchsorted(dts, ts, side="left") - 1
    k_of = jnp.where(k_of < n_acc, k_of, max_steps)  # after the last step: no cotangent
    y_init_bar = jnp.sum(jnp.where((k_of < 0)[:, None], ys_bar, 0.0), axis=0)
    # Cotangents pass through as they come (a NaN stays a NaN, as in diffrax's derivative).
    # steps_bar: (max_steps, m), for the first m components after each step.
    lam0 = jnp.zeros(n, dtype=dtype) if ylast_bar is None else ylast_bar

    def f(t, y, dyn):
        return eqx.combine(dyn, fixed, static).vector_field(t, y, None)

    A, B, C, CT, D = (np.asarray(a) for a in (_A, _B, _C, _CT, _D))
    exact = solver.differentiate_jacobian

    def saves_bar(k, t0, h, ks, kbar, y0bar, ts_bar):
        def body(carry):
            j, kbar, y0bar, ts_bar = carry
            theta = (ts[j] - t0) / h
            c = ys_bar[j]
            kbar = kbar + _dense_weights(theta)[:, None] * c[None, :]
            slope = (_dense_weight_derivatives(theta) @ ks) / h
            return j + 1, kbar, y0bar + c, ts_bar.at[j].set(jnp.dot(slope, c))

        lo = jnp.searchsorted(k_of, k, side="left")
        hi = jnp.searchsorted(k_of, k, side="right")
        _, kbar, y0bar, ts_bar = jax.lax.while_loop(
            lambda c: c[0] < hi, body, (lo, kbar, y0bar, ts_bar)
        )
        return kbar, y0bar, ts_bar

    def step_bar(k, lam, dyn_bar, ts_bar):
        t0 = dts[k]
        h = dts[k + 1] - t0
        y0 = y0s[k]
        ks = kss[k]
        if steps_bar is not None:
            lam = lam.at[: steps_bar.shape[1]].add(steps_bar[k])
        kbar, y0bar, ts_bar = saves_bar(
            k, t0, h, ks, jnp.asarray(B)[:, None] * lam[None, :], lam, ts_bar
        )
        kbar = [kbar[j] for j in range(8)]
        # The stage states, and the vector field's Jacobian at each (one batch of coloured
        # forward products): the stage transposes below are then matrix-vector products.
        # (Eight sequential vector-Jacobian products instead cost ~5x more here: their
        # transposed slicing compiles to ~1300 small kernels per step on the CPU.)
        us = [y0 + sum(A[i, j] * ks[j] for j in range(i) if A[i, j] != 0) for i in range(8)]
        us = jnp.stack(us)
        t_st = t0 + jnp.asarray(CT) * h
        F = jax.vmap(lambda t, u: solver._jacobian(lambda z: f(t, z, pert), u))(t_st, us)
        M_inv = solver._inverse(jnp.eye(n, dtype=dtype) / (h * _GAMMA) - F[0])  # u_0 = y0
        rbar: list[Any] = [None] * 8  # every entry is set in the loop below
        for i in range(7, -1, -1):
            rbar[i] = M_inv.T @ kbar[i]
            ubar = F[i].T @ rbar[i]
            y0bar = y0bar + ubar
            for j in range(i):
                kbar[j] = kbar[j] + (C[i, j] / h) * rbar[i] + A[i, j] * ubar
        R = jnp.stack(rbar)
        # The parameters' share of all eight stages at once.
        dbar = jax.vmap(lambda t, u, r: jax.vjp(lambda d: f(t, u, d), pert)[1](r)[0])(t_st, us, R)
        dyn_bar = jax.tree_util.tree_map(lambda a, b: a + jnp.sum(b, axis=0), dyn_bar, dbar)
        if exact:
            # J and f_t enter every stage: (y0, parameters) -> sum_i rbar_i . (J K_i)
            # + ftbar . f_t, one forward-over-reverse product.
            # (some D[i] are nonzero, so the sum is an array, never the int start 0)
            ftbar = cast(jax.Array, sum((D[i] * h) * rbar[i] for i in range(8) if D[i] != 0))

            def pullback(t, y, c):  # (y, parameters) cotangents of c . f(t, y)
                return jax.vjp(lambda z, d: f(t, z, d), y, pert)[1](c)

            # Forward-over-reverse: the derivative of the pullback along each stage
            # increment (cotangent rbar_i) and along time (cotangent ftbar) is the
            # gradient of rbar_i . (J K_i) and of ftbar . f_t.
            dts_ = jnp.concatenate([jnp.zeros(8, dtype=dtype), jnp.ones(1, dtype=dtype)])
            dys = jnp.concatenate([ks, jnp.zeros((1, n), dtype=dtype)])
            cs = jnp.concatenate([R, ftbar[None]])
            gy, gd = jax.vmap(
                lambda dt_, dy, c: jax.jvp(lambda t, y: pullback(t, y, c), (t0, y0), (dt_, dy))[1]
            )(dts_, dys, cs)
            gy = jnp.sum(gy, axis=0)
            gd = jax.tree_util.tree_map(lambda a: jnp.sum(a, axis=0), gd)
            y0bar = y0bar + gy
            dyn_bar = jax.tree_util.tree_map(jnp.add, dyn_bar, gd)
        return y0bar, dyn_bar, ts_bar

    def cond(carry):
        return carry[0] >= 0

    def body(carry):
        k, lam, dyn_bar, ts_bar = carry
        lam, dyn_bar, ts_bar = step_bar(k, lam, dyn_bar, ts_bar)
        return k - 1, lam, dyn_bar, ts_bar

    dyn_zero = jax.tree_util.tree_map(jnp.zeros_like, pert)
    _, lam, dyn_bar, ts_bar = jax.lax.while_loop(
        cond, body, (n_acc - 1, lam0, dyn_zero, jnp.zeros_like(ts))
    )
    return dyn_bar, ts_bar, lam + y_init_bar
