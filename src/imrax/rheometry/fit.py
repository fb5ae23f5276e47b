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
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
from jax.typing import ArrayLike

from .. import _cache
from .._declared import EXPERIMENT
from . import engine
from .engine import LevenbergMarquardt, _compile_seconds
from .engine import gn_decrement as _gn_decrement
from .events import data_peak_time
from .problem import Misfit, gel_class, make_misfit, reset_counts, unreached_frames
from .records import RadiusData
from .result import FitResult
from .transforms import AffineTransform, ParameterSpace, canonical_name

if TYPE_CHECKING:
    from .._bubble import Bubble

# --------------------------------------------------------------------------------------
# Initial guesses


@_cache.cached(name="imrax.rheometry.evaluate")
def _evaluate(z, misfit):
    tr = misfit.trajectory(z)
    r = misfit.residuals_of_radius(tr.R)
    _, t_max = tr.max_radius()
    return r, tr.t, tr.R, tr.Rdot, t_max, tr.ok


def evaluate(misfit: Misfit, z: ArrayLike) -> dict:
    """Host-side evaluation at `z` (one forward solve): `residuals`, the sample times `ts`
    (simulation clock), the simulated radius `R` and wall speed `Rdot` there, the simulated
    time of the maximum radius `t_Rmax` and whether the solve succeeded (`ok`)."""
    r, ts, R, Rd, t_max, ok = _evaluate(jnp.asarray(z, dtype=float), misfit)
    return {
        "residuals": np.asarray(r),
        "ts": np.asarray(ts),
        "R": np.asarray(R),
        "Rdot": np.asarray(Rd),
        "t_Rmax": float(t_max),
        "ok": bool(ok),
    }


def _hermite(ts, R, Rd, tq):
    """Cubic Hermite interpolation of samples `(ts, R, Rdot)` at `tq` (numpy)."""
    ts, idx = np.unique(ts, return_index=True)
    R, Rd = R[idx], Rd[idx]
    k = np.clip(np.searchsorted(ts, tq) - 1, 0, ts.size - 2)
    h = ts[k + 1] - ts[k]
    u = (tq - ts[k]) / h
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    out = h00 * R[k] + h10 * h * Rd[k] + h01 * R[k + 1] + h11 * h * Rd[k + 1]
    return np.where((tq >= ts[0]) & (tq <= ts[-1]), out, np.nan)


def guess_offset(misfit: Misfit, params: dict) -> float:
    """Time offset [s] that best aligns the record with the model at `params` (one solve).

    The model is solved with the record's first frame at the start of the simulation. When
    the record shows the growth (at least 3 frames between 5 % and 60 % of the maximum
    radius before it), the offset minimises the misfit of those early-growth frames against
    a cubic Hermite interpolant of the simulated growth (before the simulated maximum): the
    early, pulse-driven growth hardly depends on the gel, so this works from a poor initial
    guess. Otherwise (e.g. a record
    that starts at its maximum) the simulated and measured times of the maximum are
    aligned.
    """
    base = {canonical_name(k): v for k, v in params.items() if canonical_name(k) != "t_offset"}
    t = np.asarray(misfit.t, dtype=np.float64)
    Rd = np.asarray(misfit.R, dtype=np.float64)
    valid = np.asarray(misfit.weights) > 0
    tv, Rv = t[valid], Rd[valid]
    t_first = float(tv[0])
    t0_eval = -t_first
    ev = evaluate(misfit, _z_of(misfit, {**base, "t_offset": t0_eval}))
    if not ev["ok"]:
        ev_ok = np.isfinite(ev["R"])
    else:
        ev_ok = np.ones(ev["R"].shape, dtype=bool)
    i_peak = int(np.argmax(Rv))
    grow = np.flatnonzero(
        (np.arange(Rv.size) < i_peak) & (Rv > 0.05 * Rv[i_peak]) & (Rv < 0.6 * Rv[i_peak])
    )
    if grow.size >= 3 and ev_ok.sum() > 4 and np.isfinite(ev["t_Rmax"]):
        ts, R, Rdot = ev["ts"][ev_ok], ev["R"][ev_ok], ev["Rdot"][ev_ok]
        tg, Rg = tv[grow], Rv[grow]
        # the growth frames must land on the simulated growth, not on the collapse
        lo = -float(tg[0])
        hi = min(float(ts[-1]), float(ev["t_Rmax"])) - float(tg[-1])
        if hi > lo:
            step = float(np.median(np.diff(tv))) / 20
            cand = np.arange(lo, hi + step, step)
            sse = np.array([np.sum((_hermite(ts, R, Rdot, tg + c) - Rg) ** 2) for c in cand])
            sse = np.where(np.isfinite(sse), sse, np.inf)
            j = int(np.argmin(sse))
            if np.isfinite(sse[j]):
                if 0 < j < cand.size - 1 and np.all(np.isfinite(sse[j - 1 : j + 2])):
                    a2 = sse[j - 1] - 2 * sse[j] + sse[j + 1]
                    if a2 > 0:
                        return float(cand[j] + 0.5 * step * (sse[j - 1] - sse[j + 1]) / a2)
                return float(cand[j])
    data_peak = data_peak_time(t, Rd, valid.astype(float))
    if np.isfinite(ev["t_Rmax"]):
        return float(ev["t_Rmax"] - data_peak)
    return t0_eval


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


def default_initial(model: str | Bubble) -> dict:
    """A generic starting point (SI units) for soft hydrogels: the gel's declared `initial`
    values ($G$ = 2 kPa, $\\alpha$ = 0.02 for QLKV, $\\mu$ = 0.1 Pa s) and $R_0$ = 0.5 um.
    `model` is `"qlkv"`, `"nh"` or an [`imrax.Bubble`][] template. The time offset is then
    set by [`imrax.rheometry.guess_offset`][]."""

    return {**gel_class(model).initial, "R0": EXPERIMENT["R0"].start}


def _prepare(misfit: Misfit, init):
    """Initial guesses -> (misfit with the offset origin set, z0 array of shape (k, p))."""
    if init is None:
        init = default_initial(misfit.bubble)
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
                f"initial guess lacks {sorted(missing)}; fitted parameters: {misfit.space.names}."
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
    z0 = jnp.stack(
        [
            _z_of(misfit, {**{canonical_name(k): v for k, v in b.items()}, "t_offset": t0})
            for b, t0 in zip(batch, t0s)
        ]
    )
    return misfit, z0


# --------------------------------------------------------------------------------------
# The engine's two solver families on one record


def _precompile_evaluate(misfit, init):
    """Compile the single forward solve used by `guess_offset` (when it will be needed)."""
    inits = [init] if isinstance(init, (dict, type(None))) else list(init)
    needs = "t_offset" in misfit.space.names and any(
        b is None or not ({"t_offset", "t0"} & set(b)) for b in inits
    )
    if not needs:
        return 0.0
    return _compile_seconds(_evaluate, jnp.zeros(misfit.space.size), misfit)


def fit_lm(
    misfit: Misfit,
    init: dict | None = None,
    *,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    max_iterations: int = 40,
    decrement_tol: float = 0.1,
    identified_se: float = 1.0,
    progress: Callable[[str], object] | None = None,
) -> FitResult:
    r"""Levenberg-Marquardt fit of one record: the inversion engine
    ([`imrax.rheometry.engine.solve`][]) with $K = 1$ and
    [`imrax.rheometry.LevenbergMarquardt`][] (forward-mode Jacobians).

    **Arguments:**

    - `misfit`: the [`imrax.rheometry.Misfit`][].
    - `init`: initial physical values `{name: value}` (aliases accepted); without
      `t_offset` the offset comes from [`imrax.rheometry.guess_offset`][]. Default
      [`imrax.rheometry.default_initial`][].
    - `rtol`, `atol`: optimistix's Cauchy termination tolerances, on $z$ and on the
      residuals.
    - `max_iterations`: the optimiser's iteration budget (each iteration: one forward-mode
      Jacobian). The forward solves' step budget is the misfit's `max_steps`.
    - `decrement_tol`, `identified_se`: the statistical stopping rule of
      [`imrax.rheometry.LevenbergMarquardt`][].
    - `progress`: a callable taking one line of text (see the engine).

    **Returns:** a [`imrax.rheometry.FitResult`][].
    """
    if not isinstance(init, (dict, type(None))):
        raise ValueError(
            "`fit_lm` takes one initial guess (a dict); use fit_multistart for several."
        )
    return _fit_impl(
        misfit,
        init,
        LevenbergMarquardt(rtol, atol, decrement_tol, identified_se),
        max_iterations,
        "lm",
        decrement_tol,
        False,
        progress,
    )[0]


def _fit_impl(misfit, init, solver, max_iterations, method, decrement_tol, batched, progress=None):
    t_start = time.perf_counter()
    reset_counts()
    compile_time = _precompile_evaluate(misfit, init)
    misfit, z0 = _prepare(misfit, init)
    sol = engine.solve(
        misfit,
        z0 if batched else z0[0],
        solver=solver,
        max_iterations=max_iterations,
        progress=progress,
    )
    wall = time.perf_counter() - t_start
    least_squares = isinstance(solver, optx.AbstractLeastSquaresSolver)
    z, r = np.atleast_2d(sol.z), np.atleast_2d(sol.residuals)
    J = sol.jacobian if batched else sol.jacobian[None]
    n, ok = np.atleast_1d(sol.n_steps), np.atleast_1d(sol.ok)
    results = []
    for k in range(z.shape[0]):
        if least_squares:
            opt_ok, message = bool(ok[k]), sol.message[k]
        else:  # a minimiser: converged when the Gauss-Newton step left is small
            opt_ok = _gn_decrement(r[k], J[k], misfit.n_frames) < decrement_tol
            message = f"{sol.message[k]} after {int(n[k])} iterations"
        results.append(
            _make_result(
                misfit,
                z[k],
                r[k],
                J[k],
                int(n[k]),
                opt_ok,
                method,
                wall,
                compile_time + sol.compile_time,
                sol.evaluations,
                None,
                message,
            )
        )
    return results


def _make_result(
    misfit, z, r, J, n_steps, opt_ok, method, wall, compile_time, ev, history, message
):
    z = np.asarray(z, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    J = np.asarray(J, dtype=np.float64)
    params = {k: float(v) for k, v in misfit.space.to_physical(jnp.asarray(z)).items()}
    loss_val = 0.5 * float(r @ r)
    dec = _gn_decrement(r, J, misfit.n_frames)
    failed_frames = bool(np.any(unreached_frames(r, misfit.weights, misfit.penalty)))
    converged = bool(opt_ok and not failed_frames and np.isfinite(loss_val))
    if failed_frames:
        message = f"{message}; the solve at the optimum failed before the window's end"
    return FitResult(
        misfit=misfit,
        z=z,
        params=params,
        residuals=r,
        jacobian=J,
        loss=loss_val,
        n_steps=int(n_steps),
        converged=converged,
        gn_decrement=dec,
        method=method,
        wall_time=float(wall),
        compile_time=float(compile_time),
        evaluations=dict(ev),
        history=history,
        message=message,
    )


#: The default optimiser of [`imrax.rheometry.fit_optax`][]: `optax.lbfgs` (memory 10,
#: zoom line search). One immutable object, so that every default fit reuses one program.
DEFAULT_OPTIMIZER = optax.lbfgs(memory_size=10)


def fit_optax(
    misfit: Misfit,
    init: dict | None = None,
    *,
    optimizer: optax.GradientTransformation | None = None,
    max_iterations: int = 100,
    rtol: float = 1e-9,
    atol: float = 1e-12,
    decrement_tol: float = 0.1,
    progress: Callable[[str], object] | None = None,
) -> FitResult:
    r"""Gradient-based fit of one record with an optax optimiser and reverse-mode
    gradients: the inversion engine with `optimistix.OptaxMinimiser`.

    **Arguments:**

    - `misfit`, `init`: as for [`imrax.rheometry.fit_lm`][].
    - `optimizer`: an optax optimiser; default `DEFAULT_OPTIMIZER` (L-BFGS with a
      zoom line search, which needs loss values as well as gradients). First-order
      optimisers such as `optax.adam(1e-2)` also work, slowly.
    - `max_iterations`: the optimiser's iteration budget.
    - `rtol`, `atol`: optimistix's Cauchy termination (the step and the loss change both
      below `atol + rtol * |value|`).
    - `decrement_tol`: after stopping, the Jacobian at the optimum (one forward-mode
      solve, for the uncertainty) gives the remaining Gauss-Newton step in standard errors;
      the fit counts as converged when it is below this.
    - `progress`: a callable taking one line of text.

    **Returns:** a [`imrax.rheometry.FitResult`][].
    """
    if not isinstance(init, (dict, type(None))):
        raise ValueError(
            "`fit_optax` takes one initial guess (a dict); use fit_multistart for several."
        )
    return _fit_impl(
        misfit,
        init,
        _optax_solver(optimizer, rtol, atol),
        max_iterations,
        _optax_name(optimizer),
        decrement_tol,
        False,
        progress,
    )[0]


def _optax_solver(optimizer, rtol, atol):
    optimizer = DEFAULT_OPTIMIZER if optimizer is None else optimizer
    return optx.OptaxMinimiser(optimizer, rtol=float(rtol), atol=float(atol))


def _optax_name(optimizer):
    return "optax-lbfgs" if optimizer is None else "optax-optimizer"


# --------------------------------------------------------------------------------------
# Multi-start, schedule, one-call fit


def fit_multistart(
    misfit: Misfit, inits: Sequence[dict], *, method: str = "lm", **kwargs: Any
) -> tuple[FitResult, list[FitResult]]:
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
        dec = kwargs.pop("decrement_tol", 0.1)
        solver = LevenbergMarquardt(
            kwargs.pop("rtol", 1e-8),
            kwargs.pop("atol", 1e-8),
            dec,
            kwargs.pop("identified_se", 1.0),
        )
        steps = kwargs.pop("max_iterations", 40)
    elif method == "optax":
        dec = kwargs.pop("decrement_tol", 0.1)
        opt = kwargs.pop("optimizer", None)
        solver = _optax_solver(opt, kwargs.pop("rtol", 1e-9), kwargs.pop("atol", 1e-12))
        steps = kwargs.pop("max_iterations", 100)
        method = _optax_name(opt)
    else:
        raise ValueError(f"`method` must be 'lm' or 'optax', got {method!r}.")
    progress = kwargs.pop("progress", None)
    if kwargs:
        raise ValueError(f"unknown option(s) {sorted(kwargs)} for method {method!r}.")
    results = _fit_impl(misfit, inits, solver, steps, method, dec, True, progress)
    pool = [r for r in results if r.converged] or results
    best = min(pool, key=lambda r: r.loss if np.isfinite(r.loss) else np.inf)
    return best, results


def fit_schedule(
    misfit: Misfit,
    init: dict | None = None,
    *,
    windows: Sequence[str | float | None] = (
        "max_radius",
        "first_collapse",
        "second_collapse",
        "all",
    ),
    method: str = "lm",
    tolerance: float = 1.5,
    floor: float = 1e-3,
    **kwargs: Any,
) -> tuple[FitResult, list[tuple]]:
    r"""Fit a short window first, then lengthen it while the model keeps fitting.

    Each stage starts from the previous optimum. A stage that adds no frame (e.g. a
    histotripsy record that ends at the first collapse) is skipped; a stage is kept only if
    it converged and its residual standard deviation is at most `tolerance` times that of
    the previous stage, or below `floor` (the model "allows" the longer window); otherwise
    the schedule stops and returns the previous stage.

    **Arguments:**

    - `misfit`, `init`: as for [`imrax.rheometry.fit_lm`][].
    - `windows`: the stages (see `window` of [`imrax.rheometry.make_misfit`][]).
    - `method`: `"lm"` or `"optax"`.
    - `tolerance`: the largest accepted growth of the residual standard deviation.
    - `floor`: a residual standard deviation (units of $R_\max$) that is always accepted
      (far below camera noise; matters for noise-free records).
    - `**kwargs`: passed to the method.

    **Returns:** `(result, stages)`: the last accepted [`imrax.rheometry.FitResult`][] and
    a list of `(window, n_frames, sigma, accepted, message)` per stage tried. The result's
    `wall_time`, `compile_time`, `evaluations` and `n_steps` are totals over the stages.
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
        accepted = current is None or (
            res.converged and res.sigma <= max(tolerance * current.sigma, floor)
        )
        stages.append((w, m.n_frames, res.sigma, accepted, res.message))
        if not accepted:
            break
        current, n_prev = res, m.n_frames
        guess = dict(res.params)
    if current is None:
        raise RuntimeError(f"fit_schedule: no stage could be fitted: {stages}")
    current = eqx.tree_at(
        lambda r: (r.wall_time, r.compile_time, r.evaluations, r.n_steps, r.method),
        current,
        (time.perf_counter() - t_start, total_compile, total_ev, steps, f"schedule-{method}"),
    )
    return current, stages


def fit(
    data: RadiusData,
    model: str | Bubble = "qlkv",
    *,
    method: str = "lm",
    init: dict | None = None,
    window: str | float | tuple[float | None, float | None] | None = "first_collapse",
    gas: str = "energy",
    n_points: int = 25,
    prefit_gas: str | None = None,
    multistart: int = 1,
    seed: int = 0,
    **options: Any,
) -> FitResult:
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
    - `**options`: passed to [`imrax.rheometry.make_misfit`][] (`rtol`, `fit`, the forward
      solves' step budget `max_steps`, ...) or to the method (`max_iterations`, `optimizer`,
      ...).

    **Returns:** a [`imrax.rheometry.FitResult`][] (call `.uncertainty()` for intervals).
    """
    misfit_keys = {
        "fit",
        "transforms",
        "offset",
        "offset_scale",
        "rtol",
        "atol",
        "max_steps",
        "solver",
        "penalty",
        "wall",
        "pad_to",
    }
    mk = {k: options.pop(k) for k in list(options) if k in misfit_keys}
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
        res = eqx.tree_at(
            lambda r: (r.wall_time, r.compile_time, r.evaluations, r.method),
            res,
            (
                time.perf_counter() - t_start,
                res.compile_time + stages[0].compile_time,
                ev,
                f"{res.method} (prefit {prefit_gas})",
            ),
        )
    return res


def _fit_once(misfit, init, method, multistart, seed, options):
    if init is None:
        init = default_initial(misfit.bubble)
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
