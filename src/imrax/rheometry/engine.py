r"""The inversion engine: one problem type, one optimisation loop.

A problem is $K \ge 1$ records of one material
([`imrax.rheometry.problem.JointMisfit`][]): shared parameters (the gel's), per-record ones
(a nucleus radius, a time offset, ...), and one residual vector, the records' weighted
residuals stacked. A single record is $K = 1$ with every parameter shared
([`imrax.rheometry.engine.as_problem`][]).

[`imrax.rheometry.engine.solve`][] minimises $\tfrac12\lVert r(z)\rVert^2$ with an
optimistix solver object, inside one compiled program:

- a least-squares solver (default [`imrax.rheometry.LevenbergMarquardt`][]: optimistix's
  Levenberg-Marquardt with a statistical stopping rule) through `optimistix.least_squares`,
  on [`imrax.rheometry.engine.problem_residuals`][], whose Jacobian is one vmapped
  forward-mode solve per record carrying that record's $s + l$ tangents, assembled into
  the block-sparse $(\sum_k n_k) \times (s + K l)$ matrix;
- a minimiser (`optimistix.OptaxMinimiser` around an optax optimiser, such as L-BFGS, or
  any `optimistix.AbstractMinimiser`) through `optimistix.minimise` on the loss, with
  reverse-mode gradients through diffrax; the Jacobian at the optimum is computed once
  afterwards, for the uncertainty.

A batch of starts (shape `(B, P)`) is one `jax.vmap` of the same program (multi-start).
Progress (iteration, loss) can be reported to the host after every iteration.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
from jax.typing import ArrayLike

from .. import _cache
from .._results import code_of
from .problem import (
    JointMisfit,
    Misfit,
    _count,
    _raw_residuals,
    counts,
    reset_counts,
    residuals,
    unreached_frames,
    value_and_jacobian,
)
from .result import FitResult
from .transforms import canonical_name

__all__ = [
    "LevenbergMarquardt",
    "Solution",
    "Subspace",
    "as_problem",
    "fit_joint",
    "jacobian",
    "record_residuals",
    "problem_residuals",
    "problem_loss",
    "solve",
]


# --------------------------------------------------------------------------------------
# The problem's residuals and Jacobian


def as_problem(misfit: Misfit) -> JointMisfit:
    """The single-record misfit as a problem with $K = 1$ (every parameter shared)."""
    stacked = jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], misfit)
    return JointMisfit(
        stacked=stacked, shared=tuple(misfit.space.names), local=(), names=("",), n_records=1
    )


def _unstack(problem):
    """The one record of a problem with K = 1 (no vmap of one: less to trace)."""
    return jax.tree_util.tree_map(lambda x: x[0], problem.stacked)


def _per_record_residuals(problem, z):
    zk = problem.per_record(z)
    if problem.n_records == 1:
        return _raw_residuals(zk[0], _unstack(problem))[None]
    return jax.vmap(lambda zz, m: _raw_residuals(zz, m))(zk, problem.stacked)


@eqx.filter_custom_jvp
def problem_residuals(z: ArrayLike, problem: JointMisfit) -> jax.Array:
    r"""The stacked residuals of every record, shape `(K n,)` (padded frames are 0). Under
    `jax.jvp` / `jax.linearize` the Jacobian is one forward-mode solve per record with
    $s + l$ tangents ([`imrax.rheometry.value_and_jacobian`][], vmapped over records),
    computed once per point."""
    r = _per_record_residuals(problem, z)
    _count("solves", r)
    return r.reshape(-1)


@problem_residuals.def_jvp
def _problem_residuals_jvp(primals, tangents):
    z, problem = primals
    tz, tp = tangents
    if any(leaf is not None for leaf in jax.tree_util.tree_leaves(tp)):
        raise NotImplementedError("problem_residuals differentiates only with respect to z.")
    zk = problem.per_record(z)
    if problem.n_records == 1:
        r, J1 = value_and_jacobian(zk[0], _unstack(problem))
        r, Jk = r[None], J1[None]
    else:
        r, Jk = jax.vmap(value_and_jacobian)(zk, problem.stacked)
    if tz is None:
        return r.reshape(-1), jnp.zeros(r.size)
    return r.reshape(-1), jnp.einsum("knp,kp->kn", Jk, problem.per_record(tz)).reshape(-1)


@eqx.filter_jit
def record_residuals(z: jax.Array, problem: JointMisfit) -> jax.Array:
    """The residuals of every record of `problem` at `z`, shape `(K, n)` (host or traced;
    no Jacobian rule: for perturbed problems, e.g. finite differences in a held value)."""
    return _per_record_residuals(problem, z)


def problem_loss(z: jax.Array, problem: JointMisfit) -> jax.Array:
    r"""$\tfrac12\lVert r(z)\rVert^2$, reverse-mode differentiable (through diffrax)."""
    zk = problem.per_record(z)
    r = jax.vmap(residuals)(zk, problem.stacked)
    return 0.5 * jnp.sum(r**2)


class Subspace(eqx.Module):
    r"""A problem restricted to an affine subspace of its parameters:
    $z = z_0 + B w$, with $w$ the $Q$ free coordinates. A profile likelihood fixes one
    combination $c^\top z$ at each of several values and re-fits the others: one
    `Subspace` per value (the same basis $B$ spanning $c^\perp$, the origin $z_0$ moved
    along $c$). Give `origin` a leading batch axis to solve several at once
    ([`imrax.rheometry.engine.solve`][] with a batch of starts, one per origin).

    A profiled quantity that is not log-linear ($\ln q = z_k + g(z)$, $g$ free of $z_k$:
    [`imrax.rheometry.profile.ElasticPressure`][]) holds on a curved set: `curve` then resets
    $z_k$ of $z_0 + B w$ so that $\ln q$ keeps its value at the origin ($B$ spans the
    complement of $e_k$).

    **Fields:** `problem` (a [`imrax.rheometry.problem.JointMisfit`][]), `origin` `(P,)`
    or `(B, P)`, `basis` `(P, Q)`, `curve` (`None`, or a module `curve(z, origin)`)."""

    problem: JointMisfit
    origin: jax.Array
    basis: jax.Array
    curve: Callable[[jax.Array, jax.Array], jax.Array] | None = None

    @property
    def stacked(self) -> Misfit:
        return self.problem.stacked

    @property
    def n_records(self) -> int:
        return self.problem.n_records

    @property
    def n_params(self) -> int:
        return int(self.basis.shape[1])

    def full(self, w: jax.Array) -> jax.Array:
        """The full parameter vector $z_0 + B w$ (moved onto the curve, if any)."""
        z = self.origin + self.basis @ w
        return z if self.curve is None else self.curve(z, self.origin)


def _residuals(z, problem):
    """The residuals of a problem or of a problem on a subspace."""
    if isinstance(problem, Subspace):
        return problem_residuals(problem.full(z), problem.problem)
    return problem_residuals(z, problem)


def _loss(z, problem):
    if isinstance(problem, Subspace):
        return problem_loss(problem.full(z), problem.problem)
    return problem_loss(z, problem)


@eqx.filter_jit
def jacobian(z: jax.Array, problem: JointMisfit | Subspace) -> tuple[jax.Array, jax.Array]:
    """`(r, J)`: the stacked residuals and the Jacobian `(K n, P)` at `z` (`(K n, Q)`, in
    the free coordinates, for a [`imrax.rheometry.engine.Subspace`][])."""
    r, lin = jax.linearize(lambda zz: _residuals(zz, problem), z)
    return r, jax.vmap(lin, out_axes=1)(jnp.eye(z.shape[-1]))


# --------------------------------------------------------------------------------------
# Levenberg-Marquardt with a statistical stop


def identified_decrement(
    r: jax.Array, J: jax.Array, n_frames: ArrayLike, identified_se: float = 1.0
) -> jax.Array:
    """Traceable: the Gauss-Newton step left at the point, in standard errors, over the
    directions whose standard error (in z) is below `identified_se`."""
    p = J.shape[-1]
    s2 = jnp.sum(r**2) / jnp.asarray(jnp.maximum(n_frames - p, 1), dtype=r.dtype)
    U, sv, _ = jnp.linalg.svd(J, full_matrices=False)
    proj = U.T @ r
    se = jnp.sqrt(s2) / jnp.maximum(sv, 1e-300)
    ident = se < identified_se
    return jnp.sqrt(jnp.sum(jnp.where(ident, proj**2, 0.0)) / jnp.maximum(s2, 1e-300))


def gn_decrement(r: ArrayLike, J: ArrayLike, n_frames: int, identified_se: float = 1.0) -> float:
    """Host-side [`imrax.rheometry.engine.identified_decrement`][] (inf when the Jacobian
    is not finite)."""
    J = np.asarray(J, dtype=np.float64)
    if not np.all(np.isfinite(J)):
        return float("inf")
    return float(identified_decrement(jnp.asarray(r), jnp.asarray(J), n_frames, identified_se))


def _quiet(**_):
    return None


class MarquardtDescent(optx.DampedNewtonDescent):
    r"""Levenberg-Marquardt's damped Gauss-Newton step with Marquardt's scaling:
    $(J^TJ + \lambda\,\mathrm{diag}(J^TJ))\,\delta = -J^Tr$, $\lambda$ = `damping` /
    step size (optimistix's `DampedNewtonDescent` damps with $\lambda I$). The damping is
    then the same for every parameter in units of how well the data determine it, which
    matters along a long, poorly identified valley (QLKV's $G$-$\alpha$); the normal
    equations are solved directly (a handful of parameters, float64)."""

    damping: float = 1e-2

    def step(self, step_size: jax.Array, state: Any) -> tuple[Any, Any]:
        f_info = state.f_info
        J = f_info.jac.as_matrix()
        r = f_info.residual
        tiny = step_size <= jnp.finfo(step_size.dtype).eps
        lam = jnp.where(tiny, 1e30, self.damping / jnp.where(tiny, 1.0, step_size))
        A = J.T @ J
        d = jnp.diag(A)
        d = jnp.maximum(d, 1e-12 * jnp.maximum(jnp.max(d), 1e-300))
        diff = jnp.linalg.solve(A + lam * jnp.diag(d), J.T @ r)
        return -diff, optx.RESULTS.successful


class LevenbergMarquardt(optx.AbstractGaussNewton):
    r"""optimistix's Levenberg-Marquardt (the same descent and trust region as
    `optimistix.LevenbergMarquardt`: `DampedNewtonDescent` + `ClassicalTrustRegion`) with
    one more, statistical, stopping rule: stop when the Gauss-Newton step still left is
    below `decrement_tol` standard errors in every direction the data identify (standard
    error in $z$ below `identified_se`). Directions the data do not identify (for QLKV at
    large stretch, $G/\alpha$ at fixed $G\alpha$) would otherwise be crawled along for
    many iterations at no gain.

    **Arguments:**

    - `rtol`, `atol`: optimistix's Cauchy termination tolerances.
    - `decrement_tol`: the statistical stopping threshold (standard errors).
    - `identified_se`: directions with a larger standard error (in $z$) are not waited for.
    - `good_ratio`: the trust region widens (the damping falls by 3.5x) after a step whose
      actual loss reduction is at least this fraction of the predicted one (optimistix's
      default 0.99 widens it only after near-perfect steps; the joint fits use 0.5).
    - `marquardt`: damp with Marquardt's scaling ([`imrax.rheometry.engine.MarquardtDescent`][],
      the joint fits' choice) instead of optimistix's $\lambda I$.
    - `scaled`: work in coordinates in which every column of the start's Jacobian has unit
      norm (one more Jacobian; [`imrax.rheometry.engine.solve`][]'s `scaled`).

    The damping and the scaling are the solver's, chosen by the strategy: a single record's
    `fit_lm` uses the defaults, the joint fits `LevenbergMarquardt.joint(...)`.
    """

    rtol: float
    atol: float
    norm: object  # pyright: ignore[reportIncompatibleMethodOverride] - optimistix's AbstractVar
    descent: optx.DampedNewtonDescent | MarquardtDescent  # pyright: ignore[reportIncompatibleVariableOverride]
    search: optx.ClassicalTrustRegion  # pyright: ignore[reportIncompatibleVariableOverride]
    verbose: object  # pyright: ignore[reportIncompatibleMethodOverride] - optimistix's AbstractVar
    decrement_tol: float
    identified_se: float
    scaled: bool = eqx.field(static=True)

    def __init__(
        self,
        rtol: float = 1e-8,
        atol: float = 1e-8,
        decrement_tol: float = 0.1,
        identified_se: float = 1.0,
        good_ratio: float = 0.99,
        marquardt: bool = False,
        scaled: bool = False,
    ):
        self.rtol = rtol
        self.atol = atol
        self.norm = optx.max_norm  # pyright: ignore[reportIncompatibleMethodOverride]
        self.descent = MarquardtDescent() if marquardt else optx.DampedNewtonDescent()  # pyright: ignore[reportIncompatibleVariableOverride]
        self.search = optx.ClassicalTrustRegion(high_cutoff=good_ratio)  # pyright: ignore[reportIncompatibleVariableOverride]
        self.verbose = _quiet  # pyright: ignore[reportIncompatibleMethodOverride]
        self.decrement_tol = decrement_tol
        self.identified_se = identified_se
        self.scaled = scaled

    @classmethod
    def joint(
        cls,
        rtol: float = 1e-8,
        atol: float = 1e-8,
        decrement_tol: float = 0.05,
        identified_se: float = 1e4,
    ) -> LevenbergMarquardt:
        """The joint fits' solver: Marquardt's damping, the trust region widened after
        every step that gains half the predicted loss, the start's Jacobian columns
        normalised, and the statistical stop over every direction but null ones."""
        return cls(
            rtol, atol, decrement_tol, identified_se, good_ratio=0.5, marquardt=True, scaled=True
        )

    def terminate(
        self, fn: Any, y: Any, args: Any, options: Any, state: Any, tags: Any
    ) -> tuple[jax.Array, Any]:
        base, result = super().terminate(fn, y, args, options, state, tags)
        problem, scale = args
        n = jnp.sum(problem.stacked.weights > 0)
        J = state.f_info.jac.as_matrix() * scale  # the Jacobian in z (the solver sees z * scale)
        dec = identified_decrement(state.f_info.residual, J, n, self.identified_se)
        stat = jnp.invert(state.first_step) & (dec < self.decrement_tol)
        return base | stat, result


# --------------------------------------------------------------------------------------
# Progress


def _emit(report, count, loss):
    """Host side of a progress report: one line per iteration (the lowest loss of a batch
    of starts)."""
    loss = np.asarray(loss)
    report(
        f"iteration {int(np.max(count))}: loss {float(np.min(loss)):.6g}"
        + (f" (best of {loss.size} starts)" if loss.size > 1 else "")
    )


class _Reporting(eqx.Module):
    """Wraps a solver: after each iteration the host hears the iteration count (carried in
    the state) and the loss, through `report` (dropped from programs traced for the program
    cache, which cannot hold callbacks)."""

    solver: optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser
    report: Callable[[str], object] = eqx.field(static=True)

    @property
    def rtol(self):
        return self.solver.rtol

    @property
    def atol(self):
        return self.solver.atol

    @property
    def norm(self):
        return self.solver.norm

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        inner = self.solver.init(fn, y, args, options, f_struct, aux_struct, tags)
        return inner, jnp.zeros((), dtype=jnp.int32)

    def step(self, fn, y, args, options, state, tags):
        inner, count = state
        y, inner, aux = self.solver.step(fn, y, args, options, inner, tags)
        count = count + 1
        f = getattr(getattr(inner, "f_info", None), "residual", None)
        loss = 0.5 * jnp.sum(f**2) if f is not None else getattr(inner, "f", jnp.nan)
        if not _cache.exporting():
            jax.debug.callback(functools.partial(_emit, self.report), count, loss)
        return y, (inner, count), aux

    def terminate(self, fn, y, args, options, state, tags):
        return self.solver.terminate(fn, y, args, options, state[0], tags)

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return self.solver.postprocess(fn, y, aux, args, options, state[0], tags, result)


class _ReportingLS(_Reporting, optx.AbstractLeastSquaresSolver):  # pyright: ignore[reportIncompatibleVariableOverride] - rtol/atol as properties
    pass


class _ReportingMin(_Reporting, optx.AbstractMinimiser):  # pyright: ignore[reportIncompatibleVariableOverride] - rtol/atol as properties
    pass


# --------------------------------------------------------------------------------------
# The loop


def _scaled_residuals(u, args):
    problem, scale = args
    return _residuals(u / scale, problem)


def _scaled_loss(u, args):
    problem, scale = args
    return _loss(u / scale, problem)


def _core(z0, problem, solver, max_iterations, scaled):
    if scaled:
        # Marquardt's scaling, fixed at the start: the solver works in u = z * |J_j|, in
        # which every column of the Jacobian has unit norm, so that optimistix's
        # (identity) damping treats well and poorly determined parameters alike
        _, J0 = jacobian(z0, problem)
        norms = jnp.sqrt(jnp.sum(jnp.where(jnp.isfinite(J0), J0, 0.0) ** 2, axis=0))
        scale = jnp.where(norms > 1e-12 * jnp.max(norms), norms, 1.0)
    else:
        scale = jnp.ones_like(z0)
    args = (problem, scale)
    if isinstance(solver, optx.AbstractLeastSquaresSolver):
        sol = optx.least_squares(
            _scaled_residuals, solver, z0 * scale, args=args, max_steps=max_iterations, throw=False
        )
        z = sol.value / scale
        state = sol.state[0] if isinstance(solver, _Reporting) else sol.state
        f_info = getattr(state, "f_info", None)
        if f_info is not None and hasattr(f_info, "jac"):
            return (
                z,
                f_info.residual,
                f_info.jac.as_matrix() * scale,
                sol.stats["num_steps"],
                code_of(sol.result, _OPTX_NAMES, optx.RESULTS),
            )
    else:
        sol = optx.minimise(
            _scaled_loss, solver, z0 * scale, args=args, max_steps=max_iterations, throw=False
        )
        z = sol.value / scale
    r, J = jacobian(z, problem)
    return z, r, J, sol.stats["num_steps"], code_of(sol.result, _OPTX_NAMES, optx.RESULTS)


@_cache.cached(name="imrax.rheometry.engine.solve")
def _solve_one(z0, problem, solver, max_iterations, scaled):
    return _core(z0, problem, solver, max_iterations, scaled)


@_cache.cached(name="imrax.rheometry.engine.solve_batch")
def _solve_batch(z0, problem, solver, max_iterations, scaled):
    return jax.vmap(lambda z: _core(z, problem, solver, max_iterations, scaled))(z0)


@_cache.cached(name="imrax.rheometry.engine.solve_subspaces")
def _solve_subspaces(w0, problem, solver, max_iterations, scaled):
    """A batch of subspaces (one origin per start), one vmap."""

    def one(w, origin):
        sub = Subspace(
            problem=problem.problem, origin=origin, basis=problem.basis, curve=problem.curve
        )
        return _core(w, sub, solver, max_iterations, scaled)

    return jax.vmap(one)(w0, problem.origin)


def _compile_seconds(fn, *args) -> float:
    """Trace + compile `fn` for these arguments ahead of time; returns the seconds it took
    (a fraction of a millisecond when JAX already holds the program: its own trace and
    compilation caches serve it, and the call that follows reuses the executable). With the
    program cache on, this is loading (or exporting) the program and compiling it
    (`imrax.cache`)."""
    if hasattr(fn, "prepare"):  # an `imrax._cache.cached` program
        seconds = fn.prepare(*args)
        if seconds is not None:
            return seconds
        fn = fn.jitted
    t = time.perf_counter()
    fn.lower(*args).compile()
    return time.perf_counter() - t


#: optimistix's outcomes by name (public attributes of `optx.RESULTS`), in code order.
_OPTX_NAMES = tuple(
    n
    for n in (
        "successful",
        "max_steps_reached",
        "nonlinear_max_steps_reached",
        "nonlinear_divergence",
        "singular",
        "breakdown",
        "stagnation",
        "nonfinite_input",
        "nonfinite",
    )
    if hasattr(optx.RESULTS, n)
)


def _message(code):
    code = int(code)
    return _OPTX_NAMES[code] if 0 <= code < len(_OPTX_NAMES) else "another optimistix outcome"


class Solution(eqx.Module):
    """What [`imrax.rheometry.engine.solve`][] returns (host arrays; a leading batch axis
    for a batch of starts).

    - `z`: the optimum, `(P,)`; `residuals`: `(K n,)`; `jacobian`: `(K n, P)`.
    - `n_steps`, `ok` (the solver stopped by its own test), `message`.
    - `wall_time`, `compile_time`: seconds (the whole solve; tracing and compiling or
      loading the program).
    - `evaluations`: `{"solves", "jacobians", "gradients"}` executed since the last
      [`imrax.rheometry.reset_counts`][].
    """

    z: np.ndarray
    residuals: np.ndarray
    jacobian: np.ndarray
    n_steps: np.ndarray
    ok: np.ndarray
    message: tuple
    wall_time: float
    compile_time: float
    evaluations: dict


def _prepare_solver(solver, progress):
    if solver is None:
        solver = LevenbergMarquardt()
    elif isinstance(solver, optax.GradientTransformation):
        solver = optx.OptaxMinimiser(solver, rtol=1e-9, atol=1e-12)
    if not isinstance(solver, (optx.AbstractLeastSquaresSolver, optx.AbstractMinimiser)):
        raise ValueError(
            "`solver` must be an optimistix least-squares solver or minimiser, "
            f"or an optax optimiser; got {solver!r}."
        )
    if progress is not None:
        wrap = (
            _ReportingLS if isinstance(solver, optx.AbstractLeastSquaresSolver) else _ReportingMin
        )
        solver = wrap(solver, progress)  # pyright: ignore[reportCallIssue] - equinox AbstractVars given as properties are no __init__ arguments
    return solver


def solve(
    problem: JointMisfit | Misfit | Subspace,
    z0: ArrayLike,
    *,
    solver: optx.AbstractLeastSquaresSolver
    | optx.AbstractMinimiser
    | optax.GradientTransformation
    | None = None,
    max_iterations: int = 40,
    scaled: bool | None = None,
    progress: Callable[[str], object] | None = None,
) -> Solution:
    r"""Minimise $\tfrac12\lVert r(z)\rVert^2$ of `problem` from `z0`.

    **Arguments:**

    - `problem`: a [`imrax.rheometry.problem.JointMisfit`][] (or a single
      [`imrax.rheometry.Misfit`][], made $K = 1$).
    - `z0`: the start in unconstrained coordinates, shape `(P,)`, or `(B, P)` for a batch
      of starts solved at once (`jax.vmap`).
    - `solver`: an optimistix least-squares solver (default
      [`imrax.rheometry.LevenbergMarquardt`][]), an optimistix minimiser, or an optax
      optimiser (wrapped in `optimistix.OptaxMinimiser`).
    - `max_iterations`: the optimiser's iteration budget.
    - `scaled`: Marquardt's scaling, fixed at the start (one more Jacobian): the solver
      works in coordinates in which every column of the start's Jacobian has unit norm,
      which speeds a Levenberg-Marquardt fit whose parameters differ widely in how well
      the data determine them. Default: the solver's own `scaled` (False for a solver
      without one).
    - `progress`: a callable taking one line of text, told when the program is built and
      after every iteration. The iteration reports are host callbacks, which a program
      in imrax's program cache cannot hold, so with `progress` the program is traced
      (seconds) instead of loaded; without it, it is served from the cache when that is
      on.

    **Returns:** a [`imrax.rheometry.engine.Solution`][].
    """
    if isinstance(problem, Misfit):
        problem = as_problem(problem)
    t0 = time.perf_counter()
    if scaled is None:
        scaled = bool(getattr(solver, "scaled", False))
    solver = _prepare_solver(solver, progress)
    z0 = jnp.asarray(z0, dtype=float)
    batched = z0.ndim == 2
    fn = _solve_batch if batched else _solve_one
    if isinstance(problem, Subspace) and jnp.ndim(problem.origin) == 2:
        if not batched or z0.shape[0] != problem.origin.shape[0]:
            raise ValueError(
                "a Subspace with a batch of origins takes one start per origin: "
                f"`z0` of shape ({problem.origin.shape[0]}, "
                f"{problem.n_params}), got {tuple(z0.shape)}."
            )
        fn = _solve_subspaces
    if progress is not None:
        # iteration reports are host callbacks, which an exported program cannot hold:
        # trace this program (JAX's compilation cache still serves its executable)
        fn = fn.jitted  # pyright: ignore[reportFunctionMemberAccess] - set by `_cache.cached`
    args = (z0, problem, solver, int(max_iterations), bool(scaled))
    served = _cache.stats["served"]
    if progress is not None:
        progress(
            f"building the fit program ({problem.n_records} record(s), "
            f"{problem.n_params} parameters" + (f", {z0.shape[0]} starts" if batched else "") + ")"
        )
    compile_time = _compile_seconds(fn, *args)
    if progress is not None:
        progress(f"program ready ({compile_time:.1f} s); iterating")
    z, r, J, n, code = jax.block_until_ready(fn(*args))
    ev = counts()
    if _cache.stats["served"] > served and ev["jacobians"] == 0:
        # a cached program counts nothing (no host callbacks): each iteration of a
        # least-squares solver is one forward-mode Jacobian of every record, which carries
        # its forward solve
        steps = int(np.sum(np.asarray(n)))
        ev = {
            **ev,
            "solves": ev["solves"] + steps * problem.n_records,
            "jacobians": steps * problem.n_records,
        }
    code = np.asarray(code)
    return Solution(
        z=np.asarray(z),
        residuals=np.asarray(r),
        jacobian=np.asarray(J),
        n_steps=np.asarray(n),
        ok=code == 0,
        message=tuple(_message(c) for c in np.atleast_1d(code)),
        wall_time=time.perf_counter() - t0,
        compile_time=float(compile_time),
        evaluations=ev,
    )


# --------------------------------------------------------------------------------------
# A fit of a problem with its default solver (the joint fits' Levenberg-Marquardt) and
# the one result assembly


def fit_joint(
    jm: JointMisfit,
    init_shared: dict,
    init_local: Sequence[dict],
    *,
    max_iterations: int = 100,
    solver: optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser | None = None,
    decrement_tol: float = 0.05,
    identified_se: float = 1e4,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    progress: Callable[[str], object] | None = None,
) -> FitResult:
    r"""Fit a [`imrax.rheometry.problem.JointMisfit`][]: the inversion engine
    ([`imrax.rheometry.engine.solve`][]) on all records at once.

    **Arguments:**

    - `jm`: the joint misfit.
    - `init_shared`: `{name: value}` of the shared parameters (aliases accepted).
    - `init_local`: a list (one per record) of `{name: value}` of the local ones; a
      missing `t_offset` starts at 0 (the frame of $R_\max$ at the simulation's start).
    - `max_iterations`: the optimiser's iteration budget (each iteration: one vmapped
      forward-mode Jacobian of every record).
    - `solver`: an optimistix solver or an optax optimiser (see the engine); default
      [`imrax.rheometry.LevenbergMarquardt`][] (Marquardt's scaling, the trust region
      widened after every step that gains half the predicted loss; the start's Jacobian
      columns normalised) with `rtol`, `atol` and the statistical stop
      at `decrement_tol` standard errors over the directions whose standard error (in z)
      is below `identified_se` (default 1e4: every direction but null ones, so that a
      joint fit follows a poorly identified valley, such as QLKV's G-alpha one, to its
      lowest loss; a single record's `fit_lm` stops at 1).
    - `progress`: a callable taking one line of text (e.g. one that writes to stderr),
      told when the program is built and after each iteration.

    **Returns:** a [`imrax.rheometry.FitResult`][].
    """
    t_start = time.perf_counter()
    init_shared = {canonical_name(k): v for k, v in init_shared.items()}
    init_local = list(init_local)
    if len(init_local) != jm.n_records:
        raise ValueError(
            f"`init_local` must hold {jm.n_records} dicts (one per record), got {len(init_local)}."
        )
    z0 = []
    for n in jm.shared:
        if n not in init_shared:
            raise ValueError(f"`init_shared` lacks {n!r}; shared parameters: {jm.shared}.")
        tr = jm.transform(n, None)
        tr.check(init_shared[n], n)
        z0.append(float(tr.inverse(jnp.asarray(init_shared[n], dtype=float))))
    for k, d in enumerate(init_local):
        d = {canonical_name(a): b for a, b in d.items()}
        for n in jm.local:
            if n == "t_offset" and n not in d:
                d[n] = 0.0
            if n not in d:
                raise ValueError(f"`init_local[{k}]` lacks {n!r}; local parameters: {jm.local}.")
            tr = jm.transform(n, k)
            tr.check(d[n], n)
            z0.append(float(tr.inverse(jnp.asarray(d[n], dtype=float))))
    if solver is None:
        solver = LevenbergMarquardt.joint(rtol, atol, decrement_tol, identified_se)
    # the records' names are static fields, so they would key the compilation cache: the
    # engine sees an anonymous copy, and fits of records of one shape (e.g. padded to one
    # length with `pad_to`) share one compiled program
    jm_c = dataclasses.replace(jm, names=("",) * jm.n_records)
    reset_counts()
    sol = solve(
        jm_c,
        np.asarray(z0),
        solver=solver,
        max_iterations=max_iterations,
        scaled=getattr(solver, "scaled", True),
        progress=progress,
    )
    K = jm.n_records
    r = sol.residuals.reshape(K, -1)
    J = sol.jacobian
    loss = 0.5 * float(np.sum(r**2))
    dof = max(jm.n_frames - jm.n_params, 1)
    dec = gn_decrement(r.ravel(), J, jm.n_frames, identified_se)
    message = f"{sol.message[0]}; Gauss-Newton step left {dec:.3g} s.e."
    bad = np.any(unreached_frames(r, jm.stacked.weights, jm.stacked.penalty), axis=1)
    if np.any(bad):
        message += "; the solve failed before its window's end at the optimum for " + ", ".join(
            jm.names[k] for k in np.flatnonzero(bad)
        )
    # a fit to solver precision (noise-free synthetic data) has no meaningful decrement
    exact = np.sqrt(2 * loss / dof) < 1e-6
    # converged: the Gauss-Newton step left is small (optimistix's Cauchy test alone also
    # passes when a heavily damped step stalls short of the optimum)
    converged = bool(
        (dec < max(decrement_tol, 0.5) or exact) and not np.any(bad) and np.isfinite(loss)
    )
    zk = np.asarray(jm.per_record(jnp.asarray(sol.z)))
    params = {}
    for k in range(K):
        x = jm.record(k).space.to_physical(jnp.asarray(zk[k]))
        params.update({n: float(x[n]) for n in jm.shared})
        params.update({f"{n}[{jm.names[k]}]": float(x[n]) for n in jm.local})
    return FitResult(
        misfit=jm,
        z=sol.z,
        params=params,
        residuals=r,
        jacobian=J,
        loss=loss,
        n_steps=int(sol.n_steps),
        converged=converged,
        gn_decrement=dec,
        method="lm" if isinstance(solver, LevenbergMarquardt) else "engine",
        wall_time=time.perf_counter() - t_start,
        compile_time=sol.compile_time,
        evaluations=sol.evaluations,
        history=None,
        message=message,
    )
