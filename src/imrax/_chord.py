"""The root finder of the implicit (Kvaerno, implicit Euler) solves: diffrax's `VeryChord`
with the stage Jacobian built as a matrix.

diffrax's `VeryChord` linearises the stage relation with `jax.linearize` and lets lineax
materialise the linear map for its LU factorisation. Tracing that is most of the cost of
tracing a Kvaerno step (the Jacobian is traced in three places per step, and the step four
times per solve). Here the Jacobian is one `jax.jacfwd`, or, given the bubble's sparsity
pattern, one forward-mode product per colour (`_rosenbrock._sparse_jacobian`), and LU
factorises that matrix. The iteration, its tolerances (diffrax fills them in from the step
controller) and its convergence test are diffrax's own.

Measured (agarose-0.3-qlkv, energy gas, 40 us, one thread, docs/cold_start.md): trace and
lowering of the solve 4.6 -> 1.9 s, XLA compilation 3.8 -> 3.2 s, the solve 1.12 -> 0.99 s;
R_max equal to 1e-15 (same steps, same accept/reject sequence).
"""

from __future__ import annotations

import dataclasses
import functools

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx

from ._rosenbrock import _sparse_jacobian


@functools.cache
def _state_template():
    """`diffrax.VeryChord`'s own state for a one-element problem, as shapes: the solver loop
    expects that state type, which diffrax does not export; its public `init` makes one (an
    abstract trace of a 1x1 problem), and `MatrixChord.init` fills in its
    fields with `dataclasses.replace`."""
    finder = diffrax.VeryChord(rtol=1.0, atol=1.0)
    y = jnp.zeros(1)
    return eqx.filter_eval_shape(
        lambda: finder.init(
            lambda z, _: (z, None),
            y,
            None,
            {},
            jax.ShapeDtypeStruct((1,), y.dtype),
            None,
            frozenset(),
        )
    )


def _available() -> bool:
    try:
        state = _state_template()
    except Exception:  # pragma: no cover - another diffrax: its stock root finder is used
        return False
    names = {f.name for f in dataclasses.fields(state)}
    return {"linear_state", "diff", "diffsize", "diffsize_prev", "result", "step"} <= names


#: Whether the matrix-Jacobian root finder can be used with the installed diffrax
#: (`tests/test_chord.py` checks that it is).
AVAILABLE = hasattr(diffrax, "VeryChord") and _available()


class MatrixChord(diffrax.VeryChord):
    """`diffrax.VeryChord` whose Jacobian is a matrix from compressed forward-mode products.

    - `sparsity`: the vector field's structural nonzeros (`Bubble.jacobian_sparsity()`, the
      diagonal is added for the stage relation), or `None` for a dense `jax.jacfwd`.
    """

    sparsity: tuple | None = eqx.field(default=None, static=True)

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        if "init_state" in options:
            return super().init(fn, y, args, options, f_struct, aux_struct, tags)

        def relation(z):
            return fn(z, args)[0]

        if self.sparsity is None or jnp.ndim(y) != 1:
            J = jax.jacfwd(relation)(y)
        else:
            pattern = tuple(tuple(sorted(set(cols) | {i})) for i, cols in enumerate(self.sparsity))
            J = _sparse_jacobian(relation, y, pattern)
        operator = lx.MatrixLinearOperator(jax.lax.stop_gradient(J))
        factors = jax.lax.stop_gradient(self.linear_solver.init(operator, options={}))
        dtype = jnp.real(jnp.zeros((), y.dtype)).dtype  # the norms' dtype (real)
        return dataclasses.replace(
            _state_template(),
            linear_state=(operator, factors),
            diff=jnp.full(y.shape, jnp.inf, y.dtype),
            diffsize=jnp.array(jnp.inf, dtype=dtype),
            diffsize_prev=jnp.array(1.0, dtype=dtype),
            result=optx.RESULTS.successful,
            step=jnp.array(0),
        )

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        y, aux, stats = super().postprocess(fn, y, aux, args, options, state, tags, result)
        # A diverged iteration can leave a non-finite root. diffrax rejects that step, but
        # the root find's implicit-function derivative is still evaluated there, and lineax
        # raises on a non-finite solution (under `EQX_ON_ERROR=raise`, a library caller's
        # default): hand it a finite root, which the rejected step never uses.
        y = jnp.where(jnp.isfinite(y), y, jnp.zeros_like(y))
        return y, aux, stats


def root_finder(sparsity):
    """The implicit solvers' root finder for a bubble of Jacobian pattern `sparsity` (tolerances
    from the step controller, as diffrax's default), or None where unavailable."""
    if not AVAILABLE:
        return None
    return diffrax.with_stepsize_controller_tols(MatrixChord)(
        linear_solver=lx.LU(), sparsity=sparsity
    )
