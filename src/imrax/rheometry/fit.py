r"""Fitting a model to a radius record: Levenberg-Marquardt and optax, multi-start, schedule.

Two optimisers minimise the same misfit $\tfrac12\sum_i r_i(z)^2$ (see
[`imrax.rheometry.make_misfit`][]):

- [`imrax.rheometry.fit_lm`][]: `optimistix.LevenbergMarquardt`, a damped Gauss-Newton
  method. Each iteration linearises the residuals with one forward-mode Jacobian
  ([`imrax.rheometry.residuals_fwd`][]: one solve carrying one tangent per parameter).
- [`imrax.rheometry.fit_optax`][]: an optax loop (L-BFGS by default, any
  `optax.GradientTransformation` such as `optax.adam(1e-2)` works) on reverse-mode
  gradients through diffrax ([`imrax.rheometry.loss`][]).

[`imrax.rheometry.fit_multistart`][] runs either from a batch of initial guesses at once
(`jax.vmap`), [`imrax.rheometry.fit_schedule`][] fits a short window first and lengthens it
while the model keeps fitting, and [`imrax.rheometry.fit`][] is the one-call entry point
(record in, [`imrax.rheometry.FitResult`][] with uncertainty out).

The time offset is set, before any fit, by aligning the simulated and the measured time
of the maximum radius ([`imrax.rheometry.guess_offset`][]).
"""

from __future__ import annotations

import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx

from .data import RadiusData
from .losses import (
    Misfit,
    counts,
    loss,
    make_misfit,
    reset_counts,
    residuals,
    residuals_fwd,
    value_and_jacobian,
    window_label,
)
from .transforms import LABELS, AffineTransform, ParameterSpace, canonical_name


# --------------------------------------------------------------------------------------
# Result


class FitResult(eqx.Module):
    """The outcome of a fit (host-side values, SI units).

    **Fields:**

    - `misfit`: the [`imrax.rheometry.Misfit`][] that was minimised.
    - `z`: the optimum in unconstrained coordinates, shape `(p,)`.
    - `params`: `{name: value}` at the optimum (physical units; includes `t_offset`).
    - `residuals`: residual vector at the optimum (units of `misfit.R_scale`).
    - `jacobian`: $\\partial r/\\partial z$ at the optimum, shape `(n, p)` (for the
      uncertainty; see [`imrax.rheometry.laplace`][]).
    - `loss`: $\\tfrac12\\sum r_i^2$ at the optimum.
    - `n_steps`: optimiser iterations.
    - `converged`: whether the stopping test was met (see `gn_decrement`) and the solve at
      the optimum succeeded.
    - `gn_decrement`: the Gauss-Newton step still left at the optimum, measured in standard
      errors, $\\sqrt{\\delta^T J^T J \\delta}/\\hat\\sigma$: below 0.1 the remaining step is
      far inside the uncertainty.
    - `method`: `"lm"`, `"optax"` (with the optimiser name) or a schedule description.
    - `wall_time`, `compile_time`: seconds for the whole fit, and the part spent tracing and
      compiling (first calls).
    - `evaluations`: `{"solves", "jacobians", "gradients"}` counted during the fit.
    - `history`: the loss after each iteration (optax), or `None`.
    - `message`: outcome in words.
    """

    misfit: Misfit
    z: np.ndarray
    params: dict
    residuals: np.ndarray
    jacobian: np.ndarray
    loss: float
    n_steps: int
    converged: bool
    gn_decrement: float
    method: str
    wall_time: float
    compile_time: float
    evaluations: dict
    history: list | None
    message: str

    @property
    def names(self) -> tuple[str, ...]:
        return self.misfit.space.names

    @property
    def n_frames(self) -> int:
        return self.misfit.n_frames

    @property
    def sigma(self) -> float:
        """Residual standard deviation, $\\sqrt{\\sum w r^2/(n - p)}$, in units of R_scale."""
        dof = max(self.n_frames - len(self.names), 1)
        return float(np.sqrt(2 * self.loss / dof))

    def uncertainty(self, level: float = 0.95):
        """The Laplace / Gauss-Newton [`imrax.rheometry.Uncertainty`][] at the optimum."""
        from .uncertainty import laplace

        return laplace(self, level=level)

    def bubble(self):
        """The fitted [`imrax.Bubble`][]."""
        return self.misfit.bubble_and_offset(jnp.asarray(self.z))[0]

    def summary(self, level: float = 0.95) -> dict:
        """A JSON-ready dict: every parameter's value, standard error and interval, the
        time offset, the loss, iterations, wall time and the converged flag."""
        unc = self.uncertainty(level)
        out = {
            "model": self.misfit.model,
            "method": self.method,
            "window": window_label(self.misfit),
            "n_frames": self.n_frames,
            "parameters": unc.table(),
            "t_offset_s": float(self.params.get("t_offset", float(self.misfit.offset))),
            "loss": float(self.loss),
            "sigma_rel": self.sigma,
            "sigma_m": self.sigma * float(self.misfit.R_scale),
            "iterations": int(self.n_steps),
            "converged": bool(self.converged),
            "gn_decrement": float(self.gn_decrement),
            "wall_time_s": float(self.wall_time),
            "compile_time_s": float(self.compile_time),
            "evaluations": dict(self.evaluations),
            "message": self.message,
            "correlation": {"names": [LABELS.get(n, n) for n in self.names],
                            "matrix": np.round(unc.corr, 6).tolist()},
            "best_elastic_combination": unc.best_elastic_combination(),
        }
        return out


def _gn_decrement(r, J, n_frames):
    """Remaining Gauss-Newton step in standard errors (pseudo-inverse, so unidentified
    directions do not count)."""
    r = np.asarray(r, dtype=np.float64)
    J = np.asarray(J, dtype=np.float64)
    p = J.shape[1]
    s2 = float(r @ r) / max(n_frames - p, 1)
    if not np.all(np.isfinite(J)) or s2 == 0:
        return 0.0 if s2 == 0 else math.inf
    # delta^T J^T J delta with delta the GN step = |projection of r on range(J)|^2.
    U, sv, _ = np.linalg.svd(J, full_matrices=False)
    keep = sv > sv[0] * 1e-10
    proj = U[:, keep].T @ r
    return float(np.sqrt(proj @ proj / s2))


# --------------------------------------------------------------------------------------
# Initial guesses


def _data_peak_time(t, R, w):
    """Time of the maximum radius of a noisy record: least-squares parabola through the
    frames above 85 % of the peak around it (falls back to the frame of the maximum)."""
    t = np.asarray(t, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    ok = np.asarray(w) > 0
    idx = np.flatnonzero(ok)
    i = idx[int(np.argmax(R[idx]))]
    sel = idx[R[idx] >= 0.85 * R[i]]
    # the contiguous run of high frames containing i
    lo = hi = int(np.searchsorted(sel, i))
    while lo > 0 and sel[lo - 1] == sel[lo] - 1:
        lo -= 1
    while hi < sel.size - 1 and sel[hi + 1] == sel[hi] + 1:
        hi += 1
    sel = sel[lo:hi + 1]
    if sel.size >= 5:
        tc = t[sel] - t[i]
        a, b, _ = np.polyfit(tc, R[sel], 2)
        if a < 0:
            tp = -b / (2 * a)
            if tc[0] <= tp <= tc[-1]:
                return float(t[i] + tp)
    return float(t[i])


@eqx.filter_jit
def _evaluate(z, misfit):
    tr = misfit.trajectory(z)
    r = misfit.residuals_of_radius(tr.R)
    _, t_max = tr.max_radius()
    return r, tr.R, t_max, tr.ok


def evaluate(misfit: Misfit, z):
    """Host-side evaluation at `z`: residuals, simulated radii at the frames, the simulated
    time of $R_\\max$ (simulation clock) and whether the solve succeeded."""
    r, R, t_max, ok = _evaluate(jnp.asarray(z, dtype=float), misfit)
    return np.asarray(r), np.asarray(R), float(t_max), bool(ok)


def guess_offset(misfit: Misfit, params: dict) -> float:
    """Time offset [s] aligning the simulated maximum radius at `params` with the record's.

    One forward solve. The record's peak time comes from a parabola through the frames
    near the maximum, the simulated one from a cubic Hermite refinement of the samples.
    """
    base = dict(params)
    data_peak = _data_peak_time(misfit.t, misfit.R, misfit.base_weights)
    t0 = float(base.pop("t_offset", 0.0))
    for _ in range(2):
        z = _z_of(misfit, {**base, "t_offset": t0})
        _, _, t_sim_peak, ok = evaluate(misfit, z)
        if not ok or not np.isfinite(t_sim_peak):
            break
        new = t_sim_peak - data_peak
        if abs(new - t0) < 1e-3 * float(misfit.space.transforms[-1].scale):
            t0 = new
            break
        t0 = new
    return t0


def _z_of(misfit: Misfit, params: dict):
    space = misfit.space
    vals = {canonical_name(k): v for k, v in params.items()}
    if "t_offset" not in space.names:
        vals.pop("t_offset", None)
    return space.to_unconstrained(vals)


def _recentre_offset(misfit: Misfit, t0: float) -> Misfit:
    """Put the offset transform's origin at `t0` (z = 0 there); same compiled code."""
    space = misfit.space
    if "t_offset" not in space.names:
        return misfit
    i = space.index("t_offset")
    tr = space.transforms[i]
    if not isinstance(tr, AffineTransform):
        return misfit
    trs = list(space.transforms)
    trs[i] = AffineTransform(float(t0), tr.scale)
    return misfit.replace(space=ParameterSpace(space.names, tuple(trs)))


def default_initial(model: str) -> dict:
    """A generic starting point (SI units) for soft hydrogels: $G$ = 2 kPa, $\\alpha$ =
    0.02 (QLKV), $\\mu$ = 0.1 Pa s, $R_0$ = 0.5 um. The time offset is then set by
    [`imrax.rheometry.guess_offset`][]."""
    out = {"shear_modulus": 2e3, "viscosity": 0.1, "R0": 0.5e-6}
    if model == "qlkv":
        out["stiffening"] = 0.02
    return out


def _prepare(misfit: Misfit, init):
    """Initial guesses -> (misfit with the offset origin set, z0 array of shape (k, p))."""
    if init is None:
        init = default_initial(misfit.model)
    batch = [init] if isinstance(init, dict) else list(init)
    if not batch:
        raise ValueError("`init` must be a dict of initial values or a non-empty list of them.")
    fitted = set(misfit.space.names) - {"t_offset"}
    t0s = []
    for b in batch:
        keys = {canonical_name(k) for k in b}
        missing = fitted - keys
        if missing:
            raise ValueError(
                f"initial guess lacks {sorted(missing)}; fitted parameters: "
                f"{misfit.space.names}."
            )
        if "t_offset" in misfit.space.names and "t_offset" not in keys:
            t0s.append(None)
        else:
            t0s.append(float(b.get("t_offset", b.get("t0", 0.0))))
    if "t_offset" in misfit.space.names:
        if any(t is None for t in t0s):
            known = [i for i, t in enumerate(t0s) if t is None]
            for i in known:
                t0s[i] = guess_offset(misfit, {k: v for k, v in batch[i].items()})
        misfit = _recentre_offset(misfit, t0s[0])
    z0 = jnp.stack([_z_of(misfit, {**{canonical_name(k): v for k, v in b.items()},
                                   "t_offset": t0})
                    for b, t0 in zip(batch, t0s)])
    return misfit, z0


# --------------------------------------------------------------------------------------
# Levenberg-Marquardt (optimistix, forward-mode Jacobians)


def _lm_core(z0, misfit, rtol, atol, max_steps):
    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
    sol = optx.least_squares(residuals_fwd, solver, z0, args=misfit, max_steps=max_steps,
                             throw=False)
    f_info = sol.state.f_info
    J = f_info.jac.as_matrix()
    return sol.value, f_info.residual, J, sol.stats["num_steps"], sol.result._value


@eqx.filter_jit
def _lm_single(z0, misfit, rtol, atol, max_steps):
    return _lm_core(z0, misfit, rtol, atol, max_steps)


@eqx.filter_jit
def _lm_batch(z0, misfit, rtol, atol, max_steps):
    return jax.vmap(_lm_core, in_axes=(0, None, None, None, None))(z0, misfit, rtol, atol,
                                                                   max_steps)


def _lm_message(code):
    names = list(optx.RESULTS._name_to_item)
    return names[int(code)] if 0 <= int(code) < len(names) else f"code {int(code)}"


def _compile_seconds(fn, *args):
    """Trace + compile `fn` for these arguments ahead of time; returns seconds (0 when the
    executable is already cached in this process)."""
    dynamic, static = eqx.partition(args, eqx.is_array)
    s_leaves, s_def = jax.tree_util.tree_flatten(static)
    try:
        hash(tuple(s_leaves))
    except TypeError:
        s_leaves = [repr(x) for x in s_leaves]
    key = (id(fn), s_def, tuple(s_leaves), jax.tree_util.tree_structure(dynamic),
           tuple((a.shape, str(a.dtype)) for a in jax.tree_util.tree_leaves(dynamic)))
    if key in _COMPILED:
        return 0.0
    t = time.perf_counter()
    fn.lower(*args).compile()
    _COMPILED.add(key)
    return time.perf_counter() - t


_COMPILED: set = set()


def fit_lm(misfit: Misfit, init=None, *, rtol: float = 1e-6, atol: float = 1e-6,
           max_steps: int = 40) -> FitResult:
    r"""Levenberg-Marquardt fit (`optimistix.LevenbergMarquardt`, forward-mode Jacobians).

    **Arguments:**

    - `misfit`: the [`imrax.rheometry.Misfit`][].
    - `init`: initial physical values `{name: value}` (aliases accepted); without
      `t_offset` the offset comes from [`imrax.rheometry.guess_offset`][]. Default
      [`imrax.rheometry.default_initial`][].
    - `rtol`, `atol`: optimistix's Cauchy termination tolerances, on $z$ and on the
      residuals.
    - `max_steps`: iteration budget (each iteration: one forward-mode Jacobian).

    **Returns:** a [`imrax.rheometry.FitResult`][].
    """
    if not isinstance(init, (dict, type(None))):
        raise ValueError("`fit_lm` takes one initial guess (a dict); use fit_multistart for "
                         "several.")
    return _fit_lm_impl(misfit, init, rtol=rtol, atol=atol, max_steps=max_steps,
                        batched=False)[0]


def _fit_lm_impl(misfit, init, *, rtol, atol, max_steps, batched):
    t_start = time.perf_counter()
    reset_counts()
    c0 = time.perf_counter()
    misfit, z0 = _prepare(misfit, init)
    prep_time = time.perf_counter() - c0
    fn = _lm_batch if batched else _lm_single
    z_in = z0 if batched else z0[0]
    args = (z_in, misfit, float(rtol), float(atol), int(max_steps))
    compile_time = _compile_seconds(fn, *args)
    z, r, J, n, code = jax.block_until_ready(fn(*args))
    wall = time.perf_counter() - t_start
    ev = counts()
    z, r, J, n, code = (np.atleast_2d(np.asarray(z)), np.atleast_2d(np.asarray(r)),
                        np.asarray(J), np.atleast_1d(np.asarray(n)),
                        np.atleast_1d(np.asarray(code)))
    if J.ndim == 2:
        J = J[None]
    results = []
    for k in range(z.shape[0]):
        results.append(_make_result(misfit, z[k], r[k], J[k], int(n[k]),
                                    int(code[k]) == 0, "lm", wall, compile_time, ev, None,
                                    _lm_message(code[k])))
    del prep_time
    return results


def _make_result(misfit, z, r, J, n_steps, opt_ok, method, wall, compile_time, ev, history,
                 message):
    z = np.asarray(z, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    J = np.asarray(J, dtype=np.float64)
    params = {k: float(v) for k, v in misfit.space.to_physical(jnp.asarray(z)).items()}
    loss_val = 0.5 * float(r @ r)
    dec = _gn_decrement(r, J, misfit.n_frames)
    failed_frames = bool(np.any(np.isclose(np.abs(r), np.sqrt(np.asarray(misfit.weights))
                                           * misfit.penalty) & (np.asarray(misfit.weights) > 0)
                                & (np.abs(r) > 0)))
    converged = bool((opt_ok or dec < 0.1) and dec < 1.0 and not failed_frames
                     and np.isfinite(loss_val))
    if failed_frames:
        message = f"{message}; the solve at the optimum failed before the window's end"
    return FitResult(misfit=misfit, z=z, params=params, residuals=r, jacobian=J,
                     loss=loss_val, n_steps=int(n_steps), converged=converged,
                     gn_decrement=dec, method=method, wall_time=float(wall),
                     compile_time=float(compile_time), evaluations=dict(ev), history=history,
                     message=message)


# --------------------------------------------------------------------------------------
# optax (reverse-mode gradients)


def _make_optax_step(optimizer):
    value_and_grad = optax.value_and_grad_from_state(loss) if _is_lbfgs(optimizer) else None

    def step(z, state, misfit):
        if value_and_grad is not None:
            value, grad = value_and_grad(z, misfit, state=state)
            updates, state = optimizer.update(grad, state, z, value=value, grad=grad,
                                              value_fn=loss, misfit=misfit)
        else:
            value, grad = jax.value_and_grad(loss)(z, misfit)
            updates, state = optimizer.update(grad, state, z)
        return optax.apply_updates(z, updates), state, value, grad

    return step


def _is_lbfgs(optimizer):
    return getattr(optimizer, "_imrax_lbfgs", False)


def lbfgs(memory_size: int = 10):
    """`optax.lbfgs` with a zoom line search (the default optax optimiser here)."""
    opt = optax.lbfgs(memory_size=memory_size)
    # tag it so that the step passes value/grad/value_fn to the line search
    return _Tagged(opt)


class _Tagged:
    _imrax_lbfgs = True

    def __init__(self, opt):
        self.opt = opt
        self.init = opt.init
        self.update = opt.update


_STEP_CACHE: dict = {}


def _optax_fns(optimizer, batched):
    key = (id(optimizer), batched)
    if key not in _STEP_CACHE:
        step = _make_optax_step(optimizer)
        if batched:
            step = jax.vmap(step, in_axes=(0, 0, None))
            init = jax.vmap(optimizer.init)
        else:
            init = optimizer.init
        _STEP_CACHE[key] = (eqx.filter_jit(step), eqx.filter_jit(init), optimizer)
    return _STEP_CACHE[key][:2]


_DEFAULT_OPTAX = {}


def fit_optax(misfit: Misfit, init=None, *, optimizer=None, max_steps: int = 100,
              ftol: float = 1e-9, decrement_tol: float = 0.1) -> FitResult:
    r"""Gradient-based fit with an optax optimiser and reverse-mode gradients.

    **Arguments:**

    - `misfit`, `init`: as for [`imrax.rheometry.fit_lm`][].
    - `optimizer`: an optax optimiser; default [`imrax.rheometry.lbfgs`][] (L-BFGS with a
      zoom line search, which needs loss values as well as gradients). First-order
      optimisers such as `optax.adam(1e-2)` also work, slowly.
    - `max_steps`: iteration budget.
    - `ftol`: stop when the loss decreases by less than `ftol` (relative) over 3
      iterations.
    - `decrement_tol`: after stopping, the Jacobian at the optimum (one forward-mode
      solve, for the uncertainty) gives the remaining Gauss-Newton step in standard errors;
      the fit counts as converged when it is below this.

    **Returns:** a [`imrax.rheometry.FitResult`][].
    """
    if not isinstance(init, (dict, type(None))):
        raise ValueError("`fit_optax` takes one initial guess (a dict); use fit_multistart "
                         "for several.")
    return _fit_optax_impl(misfit, init, optimizer=optimizer, max_steps=max_steps, ftol=ftol,
                           decrement_tol=decrement_tol, batched=False)[0]


def _default_optimizer():
    if "lbfgs" not in _DEFAULT_OPTAX:
        _DEFAULT_OPTAX["lbfgs"] = lbfgs()
    return _DEFAULT_OPTAX["lbfgs"]


@eqx.filter_jit
def _jac_single(z, misfit):
    return value_and_jacobian(z, misfit)


@eqx.filter_jit
def _jac_batch(z, misfit):
    return jax.vmap(value_and_jacobian, in_axes=(0, None))(z, misfit)


def _fit_optax_impl(misfit, init, *, optimizer, max_steps, ftol, decrement_tol, batched):
    t_start = time.perf_counter()
    reset_counts()
    optimizer = _default_optimizer() if optimizer is None else optimizer
    name = "lbfgs" if _is_lbfgs(optimizer) else type(optimizer).__name__
    misfit, z0 = _prepare(misfit, init)
    step, init_fn = _optax_fns(optimizer, batched)
    z = z0 if batched else z0[0]
    state = init_fn(z)
    compile_time = _compile_seconds(step, z, state, misfit)
    history = []
    best = None
    stall = 0
    n = 0
    for n in range(1, max_steps + 1):
        z_new, state, value, _ = step(z, state, misfit)
        value = np.asarray(value)
        v = float(np.max(value))
        history.append(value.tolist() if batched else float(value))
        z = z_new
        if best is not None and best - v <= ftol * max(abs(best), 1e-300):
            stall += 1
        else:
            stall = 0
        best = v if best is None else min(best, v)
        if stall >= 3:
            break
    ct = _compile_seconds(_jac_batch if batched else _jac_single, z, misfit)
    compile_time += ct
    r, J = (_jac_batch if batched else _jac_single)(z, misfit)
    wall = time.perf_counter() - t_start
    ev = counts()
    z, r, J = np.atleast_2d(np.asarray(z)), np.atleast_2d(np.asarray(r)), np.asarray(J)
    if J.ndim == 2:
        J = J[None]
    out = []
    for k in range(z.shape[0]):
        dec = _gn_decrement(r[k], J[k], misfit.n_frames)
        out.append(_make_result(misfit, z[k], r[k], J[k], n, dec < decrement_tol,
                                f"optax-{name}", wall, compile_time, ev,
                                [h[k] for h in history] if batched else history,
                                f"stopped after {n} iterations"))
    return out


# --------------------------------------------------------------------------------------
# Multi-start, schedule, one-call fit


def fit_multistart(misfit: Misfit, inits, *, method: str = "lm", **kwargs):
    """Fit from several initial guesses at once (`jax.vmap` over the batch).

    **Arguments:**

    - `misfit`: the [`imrax.rheometry.Misfit`][].
    - `inits`: a list of initial-value dicts (see [`imrax.rheometry.fit_lm`][]).
    - `method`: `"lm"` or `"optax"`.
    - `**kwargs`: passed to the method.

    **Returns:** `(best, results)`: the [`imrax.rheometry.FitResult`][] of lowest loss
    among the converged fits (or among all when none converged), and the list of all.
    """
    inits = list(inits)
    if method == "lm":
        results = _fit_lm_impl(misfit, inits, batched=True, **{
            "rtol": kwargs.pop("rtol", 1e-6), "atol": kwargs.pop("atol", 1e-6),
            "max_steps": kwargs.pop("max_steps", 40)})
    elif method == "optax":
        results = _fit_optax_impl(misfit, inits, batched=True, **{
            "optimizer": kwargs.pop("optimizer", None),
            "max_steps": kwargs.pop("max_steps", 100), "ftol": kwargs.pop("ftol", 1e-9),
            "decrement_tol": kwargs.pop("decrement_tol", 0.1)})
    else:
        raise ValueError(f"`method` must be 'lm' or 'optax', got {method!r}.")
    if kwargs:
        raise ValueError(f"unknown option(s) {sorted(kwargs)} for method {method!r}.")
    pool = [r for r in results if r.converged] or results
    best = min(pool, key=lambda r: r.loss if np.isfinite(r.loss) else np.inf)
    return best, results


def fit_schedule(misfit: Misfit, init=None, *,
                 windows=("max_radius", "first_collapse", "second_collapse", "all"),
                 method: str = "lm", tolerance: float = 1.5, **kwargs):
    r"""Fit a short window first, then lengthen it while the model keeps fitting.

    Each stage starts from the previous optimum. A stage that adds no frame (e.g. a
    histotripsy record that ends at the first collapse) is skipped; a stage is kept only if
    its residual standard deviation is at most `tolerance` times that of the previous
    stage (the model "allows" the longer window); otherwise the schedule stops and returns
    the previous stage.

    **Arguments:**

    - `misfit`, `init`: as for [`imrax.rheometry.fit_lm`][].
    - `windows`: the stages (see `window` of [`imrax.rheometry.make_misfit`][]).
    - `method`: `"lm"` or `"optax"`.
    - `tolerance`: the largest accepted growth of the residual standard deviation.
    - `**kwargs`: passed to the method.

    **Returns:** `(result, stages)`: the last accepted [`imrax.rheometry.FitResult`][] and
    a list of `(window, n_frames, sigma, accepted)` per stage tried.
    """
    fitter = {"lm": fit_lm, "optax": fit_optax}.get(method)
    if fitter is None:
        raise ValueError(f"`method` must be 'lm' or 'optax', got {method!r}.")
    t_start = time.perf_counter()
    current = None
    stages = []
    n_prev = -1
    guess = init
    total_ev = {"solves": 0, "jacobians": 0, "gradients": 0}
    total_compile = 0.0
    steps = 0
    for w in windows:
        try:
            m = misfit.with_window(w)
        except ValueError as e:
            stages.append((w, 0, math.nan, False, str(e)))
            continue
        if m.n_frames <= n_prev:
            stages.append((w, m.n_frames, math.nan, False, "adds no frame"))
            continue
        res = fitter(m, guess, **kwargs)
        for k, v in res.evaluations.items():
            total_ev[k] += v
        total_compile += res.compile_time
        steps += res.n_steps
        accepted = current is None or (res.converged and res.sigma <= tolerance * current.sigma)
        stages.append((w, m.n_frames, res.sigma, accepted, res.message))
        if not accepted:
            break
        current, n_prev = res, m.n_frames
        guess = dict(res.params)
    if current is None:
        raise RuntimeError(f"fit_schedule: no stage could be fitted: {stages}")
    current = eqx.tree_at(lambda r: (r.wall_time, r.compile_time, r.evaluations, r.n_steps,
                                     r.method),
                          current, (time.perf_counter() - t_start, total_compile, total_ev,
                                    steps, f"schedule-{method}"))
    return current, stages


def fit(data: RadiusData, model="qlkv", *, method: str = "lm", init=None,
        window="first_collapse", gas: str = "energy", n_points: int = 25,
        prefit_gas: str | None = None, multistart: int = 1, seed: int = 0,
        **options) -> FitResult:
    r"""Fit a model to a record in one call.

    **Arguments:**

    - `data`: the [`imrax.rheometry.RadiusData`][] record.
    - `model`: `"qlkv"`, `"nh"` or an [`imrax.Bubble`][] template.
    - `method`: `"lm"` (default) or `"optax"`.
    - `init`: initial values (default [`imrax.rheometry.default_initial`][]).
    - `window`: see [`imrax.rheometry.make_misfit`][] (default up to the first collapse).
    - `gas`, `n_points`: the gas model of the fit.
    - `prefit_gas`: fit first with this (cheaper) gas model, e.g. `"polytropic"`, then
      refine with `gas` from that optimum.
    - `multistart`: number of starts; more than 1 adds log-uniform perturbations (factor
      up to 3 in each parameter, fixed `seed`) of `init` and keeps the best.
    - `**options`: passed to [`imrax.rheometry.make_misfit`][] (`rtol`, `fit`, ...) or to
      the method (`max_steps`, `optimizer`, ...).

    **Returns:** a [`imrax.rheometry.FitResult`][] (call `.uncertainty()` for intervals).
    """
    misfit_keys = {"fit", "transforms", "offset", "offset_scale", "rtol", "atol",
                   "max_steps_solver", "solver", "penalty", "wall"}
    mk = {k: options.pop(k) for k in list(options) if k in misfit_keys}
    if "max_steps_solver" in mk:
        mk["max_steps"] = mk.pop("max_steps_solver")
    t_start = time.perf_counter()
    stages = []
    if prefit_gas is not None:
        pre = make_misfit(data, model, gas=prefit_gas, n_points=n_points, window=window, **mk)
        res0 = _fit_once(pre, init, method, multistart, seed, options)
        stages.append(res0)
        init = {k: v for k, v in res0.params.items()}
    m = make_misfit(data, model, gas=gas, n_points=n_points, window=window, **mk)
    res = _fit_once(m, init, method, multistart if prefit_gas is None else 1, seed, options)
    if stages:
        ev = {k: res.evaluations[k] + stages[0].evaluations[k] for k in res.evaluations}
        res = eqx.tree_at(lambda r: (r.wall_time, r.compile_time, r.evaluations, r.method),
                          res, (time.perf_counter() - t_start,
                                res.compile_time + stages[0].compile_time, ev,
                                f"{res.method} (prefit {prefit_gas})"))
    return res


def _fit_once(misfit, init, method, multistart, seed, options):
    if init is None:
        init = default_initial(misfit.model)
    if multistart > 1:
        rng = np.random.default_rng(seed)
        inits = [dict(init)]
        for _ in range(multistart - 1):
            g = {}
            for k, v in init.items():
                if canonical_name(k) == "t_offset":
                    continue
                g[k] = float(v) * float(np.exp(rng.uniform(-np.log(3), np.log(3))))
            inits.append(g)
        best, _ = fit_multistart(misfit, inits, method=method, **options)
        return best
    if method == "lm":
        return fit_lm(misfit, init, **options)
    if method == "optax":
        return fit_optax(misfit, init, **options)
    raise ValueError(f"`method` must be 'lm' or 'optax', got {method!r}.")
