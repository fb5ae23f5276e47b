"""Rodas5P: a stiffly accurate, L-stable Rosenbrock-Wanner method as a diffrax solver."""

from __future__ import annotations

import functools
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jax.flatten_util import ravel_pytree

# Rodas5P tableau (Steinebach, "Construction of Rosenbrock-Wanner method Rodas5P and numerical
# benchmarks within the Julia Differential Equations package", BIT Numer. Math. 63, 2023), in
# the transformed form of Hairer & Wanner (Solving ODEs II, sec. IV.7): stage increments
# K_i solve (I/(h g) - J) K_i = f(t + c_i h, y + sum_j A_ij K_j) + sum_j (C_ij/h) K_j + h d_i f_t.
_GAMMA = 0.21193756319429014
_A = np.zeros((8, 8))
_A[1, 0] = 3.0
_A[2, :2] = [2.849394379747939, 0.45842242204463923]
_A[3, :3] = [-6.954028509809101, 2.489845061869568, -10.358996098473584]
_A[4, :4] = [2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641]
_A[5, :5] = [
    -7.502846399306121,
    2.561846144803919,
    -11.627539656261098,
    -0.18268767659942256,
    0.030198172008377946,
]
_A[6, :6] = list(_A[5, :5]) + [1.0]  # stiffly accurate: U_7 = U_6 + K_6, U_8 = U_7 + K_7
_A[7, :7] = list(_A[6, :6]) + [1.0]
_B = np.concatenate([_A[7, :7], [1.0]])  # y_1 = U_8 + K_8; the embedded solution is U_8
_C = np.zeros((8, 8))
_C[1, 0] = -14.155112264123755
_C[2, :2] = [-17.97296035885952, -2.859693295451294]
_C[3, :3] = [147.12150275711716, -1.41221402718213, 71.68940251302358]
_C[4, :4] = [165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306]
_C[5, :5] = [
    24.854864614690072,
    -3.0009227002832186,
    47.4931110020768,
    5.5814197821558125,
    -0.6610691825249471,
]
_C[6, :6] = [
    30.91273214028599,
    -3.1208243349937974,
    77.79954646070892,
    34.28646028294783,
    -19.097331116725623,
    -28.087943162872662,
]
_C[7, :7] = [
    37.80277123390563,
    -3.2571969029072276,
    112.26918849496327,
    66.9347231244047,
    -40.06618937091002,
    -54.66780262877968,
    -9.48861652309627,
]
_CT = np.array(
    [
        0.0,
        0.6358126895828704,
        0.4095798393397535,
        0.9769306725060716,
        0.4288403609558664,
        1.0,
        1.0,
        1.0,
    ]
)
_D = np.array(
    [
        0.21193756319429014,
        -0.42387512638858027,
        -0.3384627126235924,
        1.8046452872882734,
        2.325825639765069,
        0.0,
        0.0,
        0.0,
    ]
)
# Dense output: y(s) = (1-s) y0 + s (y1 + (1-s)(k1 + s (k2 + s k3))), k_r = sum_j H_rj K_j.
_H = np.array(
    [
        [
            25.948786856663858,
            -2.5579724845846235,
            10.433815404888879,
            -2.3679251022685204,
            0.524948541321073,
            1.1241088310450404,
            0.4272876194431874,
            -0.17202221070155493,
        ],
        [
            -9.91568850695171,
            -0.9689944594115154,
            3.0438037242978453,
            -24.495224566215796,
            20.176138334709044,
            15.98066361424651,
            -6.789040303419874,
            -6.710236069923372,
        ],
        [
            11.419903575922262,
            2.8879645146136994,
            72.92137995996029,
            80.12511834622643,
            -52.072871366152654,
            -59.78993625266729,
            -0.15582684282751913,
            4.883087185713722,
        ],
    ]
)


def _dense_weights(s):
    r"""Weights $w_j(s)$ of the continuous extension, $y(t_0 + s h) = y_0 + \sum_j w_j(s) K_j$:
    $w_j = s B_j + s (1 - s) (H_{0j} + s H_{1j} + s^2 H_{2j})$ (so $w_j(1) = B_j$)."""
    H = jnp.asarray(_H)
    return s * jnp.asarray(_B) + s * (1 - s) * (H[0] + s * (H[1] + s * H[2]))


@functools.lru_cache(maxsize=64)
def _colouring(sparsity):
    """Greedy column colouring of a sparsity pattern (rows of nonzero column indices): two
    columns share a colour only when no row has a nonzero in both (Curtis, Powell & Reid
    1974), so one forward-mode product per colour recovers every entry. Returns
    `(colour of each column, number of colours, dense boolean pattern)`."""
    n = len(sparsity)
    pat = np.zeros((n, n), dtype=bool)
    for i, cols in enumerate(sparsity):
        pat[i, list(cols)] = True
    colour = -np.ones(n, dtype=int)
    used_rows = []  # per colour: rows already covered
    for j in np.argsort(-pat.sum(0), kind="stable"):  # densest columns first
        rows = pat[:, j]
        for c, covered in enumerate(used_rows):
            if not np.any(covered & rows):
                colour[j] = c
                used_rows[c] = covered | rows
                break
        else:
            colour[j] = len(used_rows)
            used_rows.append(rows.copy())
    return colour, len(used_rows), pat


def _sparse_jacobian(fy, y, sparsity):
    r"""$\partial f/\partial y$ from one forward-mode product per colour of `sparsity`."""
    colour, n_colours, pat = _colouring(sparsity)
    n = y.shape[0]
    seeds = np.zeros((n_colours, n))
    seeds[colour, np.arange(n)] = 1.0
    seeds = jnp.asarray(seeds, dtype=y.dtype)
    # (n_colours, n): row c is the sum of the Jacobian's columns of colour c.
    compressed = jax.vmap(lambda v: jax.jvp(fy, (y,), (v,))[1])(seeds)
    # Decompress, J[i, j] = compressed[colour[j], i], with a masked matrix product: a gather
    # here made the solve 1.3x and its forward-mode tangents 1.6x slower (single thread).
    return (compressed.T @ seeds) * jnp.asarray(pat, dtype=y.dtype)


@functools.lru_cache(maxsize=64)
def _bordered(sparsity):
    """Split a sparsity pattern into a small dense *head* and a tridiagonal *body*.

    The head is every index whose column has more than three nonzeros (on the energy
    equation: ln R, Rdot, ln p_b and the two nodes next to the wall, on which every rate
    depends); the body is the rest, in order. Returns `(head, body)` as index arrays when
    the body block is tridiagonal and the head is at most a quarter of the state, else
    `None` (dense).
    """
    n = len(sparsity)
    pat = np.zeros((n, n), dtype=bool)
    for i, cols in enumerate(sparsity):
        pat[i, list(cols)] = True
    pat |= np.eye(n, dtype=bool)
    head = np.flatnonzero(pat.sum(0) > 3)
    body = np.setdiff1d(np.arange(n), head)
    if len(body) < 3 or len(head) > max(1, n // 4):
        return None
    sub = pat[np.ix_(body, body)]
    i, j = np.nonzero(sub)
    if np.any(np.abs(i - j) > 1):
        return None
    return head, body


def _runs(idx):
    """`idx` (increasing or not) as maximal runs of consecutive integers, `[(start, stop)]`."""
    runs = []
    for i in np.asarray(idx).tolist():
        if runs and runs[-1][1] == i:
            runs[-1][1] = i + 1
        else:
            runs.append([i, i + 1])
    return [tuple(r) for r in runs]


def _take(x, idx, axis):
    """`jnp.take(x, idx, axis)` for a static index array, as slices of its runs of
    consecutive indices: a gather here (batched, 256 members) cost 20 % of the step."""
    parts = [jax.lax.slice_in_dim(x, a, b, axis=axis) for a, b in _runs(idx)]
    return parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=axis)


def _bordered_inverse(M, head, body):
    r"""$M^{-1}$ for a matrix whose `body` block is tridiagonal, by block elimination: one
    tridiagonal solve (LAPACK `gtsv`, partial pivoting) for $D^{-1} [C, I]$, a dense inverse
    of the small Schur complement $S = A - B D^{-1} C$, and the block-inverse formula. On the
    energy equation with 25 points (5 head, 23 body) this costs ~40 % less than a dense LU
    and inverse per step (`docs/performance.md`). Blocks are cut and put back with slices
    (the head and body are a few runs of consecutive indices), never with gathers."""
    m = len(body)
    rows_h, rows_b = _take(M, head, 0), _take(M, body, 0)
    A, B = _take(rows_h, head, 1), _take(rows_h, body, 1)
    C, D = _take(rows_b, head, 1), _take(rows_b, body, 1)
    zero = jnp.zeros(1, dtype=M.dtype)
    dl = jnp.concatenate([zero, jnp.diagonal(D, -1)])
    du = jnp.concatenate([jnp.diagonal(D, 1), zero])
    X = jax.lax.linalg.tridiagonal_solve(
        dl, jnp.diagonal(D), du, jnp.concatenate([C, jnp.eye(m, dtype=M.dtype)], axis=1)
    )
    Z, D_inv = X[:, : len(head)], X[:, len(head) :]
    S_inv = jnp.linalg.inv(A - B @ Z)
    SBD = S_inv @ (B @ D_inv)
    inv_p = jnp.block([[S_inv, -SBD], [-Z @ S_inv, D_inv + Z @ SBD]])
    order = np.argsort(np.concatenate([head, body]))  # back from (head, body) order
    return _take(_take(inv_p, order, 0), order, 1)


class _RodasInterpolation(diffrax.AbstractLocalInterpolation):
    """The fourth-order continuous extension of Rodas5P on one step."""

    t0: jax.Array  # pyright: ignore[reportIncompatibleVariableOverride] - diffrax's AbstractVar
    t1: jax.Array  # pyright: ignore[reportIncompatibleVariableOverride] - diffrax's AbstractVar
    y0: jax.Array
    ks: jax.Array  # (8, n): the step's stage increments K_i

    def evaluate(self, t0, t1=None, left=True):
        del left
        if t1 is not None:
            return jax.tree_util.tree_map(lambda a, b: a - b, self.evaluate(t1), self.evaluate(t0))
        y0, unravel = ravel_pytree(self.y0)
        s = (t0 - self.t0) / (self.t1 - self.t0)
        return unravel(y0 + _dense_weights(s) @ self.ks)


class Rodas5P(diffrax.AbstractAdaptiveSolver):
    r"""Rodas5P (Steinebach 2023): an 8-stage, order-5, stiffly accurate and L-stable
    Rosenbrock-Wanner method with an embedded order-4 error estimate and a fourth-order dense
    output.

    Each step computes the Jacobian $J = \partial f/\partial y$ once (forward-mode AD) and
    one LU factorisation of $I/(h\gamma) - J$; the eight stages are then linear solves, with no
    Newton iteration that could diverge. On the bubble model (energy gas) this takes 3-5x less
    time than `diffrax.Kvaerno5` for the same error (see `docs/performance.md`).

    Reverse mode: [`imrax.RodasAdjoint`][] (the default of `imrax.simulate` for this
    solver), or `diffrax.RecursiveCheckpointAdjoint(checkpoints=max_steps)` (the same
    gradient, 1.8x slower). With recomputing checkpoints the replayed steps are not
    bit-identical and the gradient can be wrong.

    Derivatives are those of the discrete solution: the step is differentiable in $y_0$ and in
    every parameter, with the linear solves differentiated implicitly (the LU factors are
    never differentiated).

    **Arguments:**

    - `differentiate_jacobian`: if `False`, the step's linearisation (the Jacobian and the
      explicit time derivative) is treated as a constant under autodiff (a W-method-like
      derivative). The solution itself is unchanged; reverse-mode gradients and
      forward-mode Jacobians then cost 20-45 % less, and are no longer the exact
      derivatives of the discrete solution: on the bubble model (energy gas, rtol = atol =
      1e-7) the gradient's error against that of a tight (rtol 1e-10) solve was 3e-4,
      against 4e-5 for the exact one (see `docs/performance.md`). Default `True`.
    - `sparsity`: the Jacobian's structural nonzeros (a tuple, per row, of the column
      indices), `"dense"`, or `None` (default: `imrax.simulate` fills in the bubble's
      pattern, `Bubble.jacobian_sparsity()`; dense anywhere else). With a pattern the step
      Jacobian comes from one forward-mode product per colour of a column colouring (8
      instead of 28 on the energy equation with 25 points) instead of one per state
      component, which also makes its derivatives cheaper (reverse mode 12 % on the
      bubble model, `docs/performance.md`). A pattern that misses a nonzero
      gives a wrong Jacobian (the solution then converges more slowly, and derivatives
      are wrong); `tests/test_sparsity.py` checks the models' patterns.
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = _RodasInterpolation

    differentiate_jacobian: bool = eqx.field(default=True, static=True)
    sparsity: tuple | str | None = eqx.field(default=None, static=True)

    def __check_init__(self):
        if isinstance(self.sparsity, str) and self.sparsity != "dense":
            raise ValueError(
                f"`sparsity` must be None, 'dense' or a tuple of column-index "
                f"tuples, got {self.sparsity!r}."
            )

    def order(self, terms):
        return 5

    def error_order(self, terms):
        return 5

    def init(self, terms, t0, t1, y0, args):
        return None

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def _jacobian(self, fy, y):
        r"""$\partial f_y/\partial y$ at `y`: coloured forward products given a pattern."""
        n = y.shape[0]
        if self.sparsity is None or isinstance(self.sparsity, str):
            return jax.jacfwd(fy)(y)
        if len(self.sparsity) != n:
            raise ValueError(
                f"Rodas5P: `sparsity` has {len(self.sparsity)} rows but the "
                f"state has {n} components."
            )
        return _sparse_jacobian(fy, y, self.sparsity)

    def _linearise(self, f, t0, y):
        r"""The step's linearisation at `(t0, y)`: $J = \partial f/\partial y$ and
        $\partial f/\partial t$ (with `differentiate_jacobian=False`, constant under autodiff)."""
        J = self._jacobian(lambda y: f(t0, y), y)
        f_t = jax.jvp(lambda t: f(t, y), (t0,), (jnp.ones_like(t0),))[1]
        if not self.differentiate_jacobian:
            # The step's linearisation (J and the explicit time derivative f_t) is treated as
            # constant: derivatives skip their second-order terms.
            J = jax.lax.stop_gradient(J)
            f_t = jax.lax.stop_gradient(f_t)
        return J, f_t

    def _inverse(self, M):
        r"""$M^{-1}$ of the step matrix $M = I/(h\gamma) - J$ (never differentiated).

        One factorisation per step, turned into an explicit inverse: the eight stage solves
        are then matrix-vector products (20 % faster per step here than eight
        triangular-solve pairs, and batched solves become batched matmuls). Accuracy: the
        stage increments have the same forward error as LU solves (cond(M) eps); see
        tests/test_rosenbrock. A bordered-tridiagonal pattern (the energy equation) is
        inverted by block elimination (`_bordered_inverse`)."""
        M = jax.lax.stop_gradient(M)
        split = (
            None
            if self.sparsity is None or isinstance(self.sparsity, str)
            else _bordered(self.sparsity)
        )
        if split is None:
            return jsl.lu_solve(jsl.lu_factor(M), jnp.eye(M.shape[0], dtype=M.dtype))
        return _bordered_inverse(M, *split)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del solver_state, made_jump
        flat0, unravel = ravel_pytree(y0)
        n = flat0.shape[0]
        dtype = flat0.dtype
        h = t1 - t0

        def f(t, y):
            return ravel_pytree(terms.vf(t, unravel(y), args))[0]

        J, f_t = self._linearise(f, t0, flat0)
        f0 = f(t0, flat0)
        M = jnp.eye(n, dtype=dtype) / (h * _GAMMA) - J
        M_inv = self._inverse(M)

        def solve(rhs):
            # Differentiated through `M @ x` (implicit function theorem), never through LU.
            return jax.lax.custom_linear_solve(
                lambda x: M @ x,
                rhs,
                solve=lambda _, r: M_inv @ r,
                transpose_solve=lambda _, r: M_inv.T @ r,
            )

        ks = []
        for i in range(8):
            if i == 0:
                fi = f0
            else:
                ui = flat0 + sum(_A[i, j] * ks[j] for j in range(i) if _A[i, j] != 0)
                fi = f(t0 + _CT[i] * h, ui)
            rhs = fi
            if _D[i] != 0:
                rhs = rhs + (_D[i] * h) * f_t
            if i > 0:
                rhs = rhs + sum((_C[i, j] / h) * ks[j] for j in range(i))
            ks.append(solve(rhs))
        y1 = flat0 + sum(_B[j] * ks[j] for j in range(8))
        y_err = ks[7]
        # A step into a region where the vector field is undefined is rejected (diffrax
        # shrinks the step on an infinite error) rather than propagated.
        bad = ~(jnp.all(jnp.isfinite(y1)) & jnp.all(jnp.isfinite(y_err)))
        y_err = jnp.where(bad, jnp.inf, y_err)
        y1 = jnp.where(bad, flat0, y1)
        # Dense output keeps the eight increments (the continuous extension is linear in
        # them): `imrax.RodasAdjoint` differentiates the accepted steps from these.
        dense_info = dict(y0=y0, ks=jnp.stack(ks))
        y1 = unravel(y1)
        return y1, unravel(y_err), dense_info, None, diffrax.RESULTS.successful
