"""`imrax.simulate`: the one jitted entry point of the forward model."""

from __future__ import annotations

import dataclasses
import functools
from typing import TYPE_CHECKING, Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._bubble import Bubble
from ._cache import cached
from ._checks import _concrete, check_positive
from ._results import RESULTS
from ._trajectory import Trajectory

if TYPE_CHECKING:  # annotations only: diffrax is imported when a solve is traced (below)
    import diffrax

    from ._adjoint import RodasAdjoint

# diffrax (and imrax's Rodas5P, built on it) are imported where a solve is traced, not here:
# a program loaded from the cache (`imrax.cache`) runs without them, which saves ~0.45 s of
# every `imrax simulate`. A solver named by string stays a string until the trace.

#: Solver names accepted by `simulate(solver=...)`; the KenCarp (IMEX) names are rejected.
_SOLVER_NAMES = (
    "Kvaerno3",
    "Kvaerno4",
    "Kvaerno5",
    "KenCarp3",
    "KenCarp4",
    "KenCarp5",
    "ImplicitEuler",
    "Tsit5",
    "Dopri5",
    "Dopri8",
    "Rodas5P",
)

#: Smallest step, in units of the float64 spacing at `t_end` (see `_simulate`).
_DTMIN_ULPS = 1.0


def _solver_spec(solver):
    """Validate `solver` (None, a name or a diffrax solver) without building it: a name
    comes back as the name (None as "Kvaerno5"), a solver object as itself."""
    if solver is None:
        return "Kvaerno5"
    if isinstance(solver, str):
        if solver not in _SOLVER_NAMES:
            raise ValueError(
                f"`solver` must be one of {sorted(_SOLVER_NAMES)} or a diffrax "
                f"solver, got {solver!r}."
            )
        if solver.startswith("KenCarp"):
            raise ValueError(
                "`solver`: IMEX KenCarp solvers need a split term; use a Kvaerno solver."
            )
        return solver
    return _as_solver(solver)


def _as_solver(solver):
    """The diffrax solver object of `solver` (None, a name or a diffrax solver)."""
    import diffrax

    from ._rosenbrock import Rodas5P

    if solver is None:
        return diffrax.Kvaerno5()
    if isinstance(solver, str):
        _solver_spec(solver)
        return Rodas5P() if solver == "Rodas5P" else getattr(diffrax, solver)()
    if not isinstance(solver, diffrax.AbstractSolver):
        raise ValueError(f"`solver` must be a diffrax solver or its name, got {solver!r}.")
    if isinstance(solver, (diffrax.KenCarp3, diffrax.KenCarp4, diffrax.KenCarp5)):
        raise ValueError("`solver`: IMEX KenCarp solvers need a split term; use a Kvaerno solver.")
    return solver


def _is_rodas(solver) -> bool:
    if isinstance(solver, str):
        return solver == "Rodas5P"
    from ._rosenbrock import Rodas5P

    return isinstance(solver, Rodas5P)


def _resolve(solver, adjoint, bubble):
    """The solver and adjoint objects of a solve (at trace time): names built, Rodas5P given
    the bubble's Jacobian pattern, the default adjoint chosen."""
    import diffrax

    from ._adjoint import RodasAdjoint
    from ._rosenbrock import Rodas5P

    by_name = isinstance(solver, str)
    solver = _as_solver(solver)
    if by_name and hasattr(solver, "root_finder"):
        # A named implicit solver (the default Kvaerno5 included) gets its stage Jacobian as
        # a matrix from the bubble's pattern: 2.4x less to trace, 12 % faster (`_chord`).
        from . import _chord

        finder = _chord.root_finder(bubble.jacobian_sparsity())
        if finder is not None:
            solver = dataclasses.replace(solver, root_finder=finder)
    if isinstance(solver, Rodas5P) and solver.sparsity is None:  # `_is_rodas` of an object
        sparsity = bubble.jacobian_sparsity()
        if sparsity is not None:
            solver = dataclasses.replace(solver, sparsity=sparsity)
    if adjoint is None:
        # Rodas5P: its own adjoint, over the stored accepted steps. (Its recomputed steps
        # are not bit-identical to the first pass, so the binomial checkpointing of diffrax's
        # default adjoint can replay a different accept/reject sequence and return a wrong
        # gradient: 0.28 relative error on the 0.3 % energy scene, docs/performance.md.)
        adjoint = RodasAdjoint() if _is_rodas(solver) else diffrax.RecursiveCheckpointAdjoint()
    return solver, adjoint


def _check_x64():
    if not jax.config.jax_enable_x64:  # pyright: ignore[reportAttributeAccessIssue] - a config flag, not in jax's stubs
        raise ValueError(
            "imrax needs float64 (R spans five decades and p_b twelve; float32 gives wrong "
            "answers). Call `jax.config.update('jax_enable_x64', True)` before creating arrays."
        )


def _validate_leaves(bubble):
    """NaN anywhere in the model is an error naming the field path."""
    leaves = jax.tree_util.tree_leaves_with_path(bubble)
    for path, leaf in leaves:
        arr = _concrete(leaf)
        if arr is not None and arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            name = jax.tree_util.keystr(path)
            raise ValueError(f"`bubble{name}` is not finite ({leaf!r}): pass a finite number.")


def simulate(
    bubble: Bubble,
    t_end,
    *,
    ts=None,
    n_save: int = 2001,
    solver=None,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_steps: int = 100_000,
    dt0=None,
    pcoeff: float = 0.3,
    icoeff: float = 0.3,
    adjoint=None,
    save_steps: bool = True,
    throw: bool = False,
) -> Trajectory:
    r"""Integrate the bubble from $t = 0$ to `t_end` and return its [`imrax.Trajectory`][].

    **Arguments:**

    - `bubble`: the [`imrax.Bubble`][] (every parameter a differentiable leaf).
    - `t_end`: end time [s] (> 0). May be traced: a new value does not recompile.
    - `ts`: save times [s] (sorted, within `[0, t_end]`); default `n_save` evenly spaced.
    - `n_save`: number of evenly spaced save times when `ts` is not given (static).
    - `solver`: a diffrax solver or its name; default `Kvaerno5()` (L-stable ESDIRK). A
      named implicit solver builds its stage Jacobian from the bubble's pattern
      (`imrax._chord.MatrixChord`); a solver object is used as given.
      `"Rodas5P"` ([`imrax.Rodas5P`][], Rosenbrock) is 3-5x faster at the same error
      (`docs/performance.md`); given `sparsity=None` it gets the bubble's Jacobian pattern
      (`Bubble.jacobian_sparsity()`, a coloured step Jacobian).
    - `rtol`, `atol`: tolerances of the adaptive PID controller, applied to the scaled state
      `[ln(R/R0), Rdot/sqrt(P0/rho), ln(p_b/P0), tau/(K(T_inf) T_inf)]` in time units of
      `R0/sqrt(P0/rho)`: `atol` on a logarithm is a relative error of R and p_b.
    - `max_steps`: step budget; hitting it returns `RESULTS.max_steps_reached`. A step that
      would fall below the float64 spacing of `t_end` returns `RESULTS.step_size_collapse`.
    - `dt0`: first step [s]; default 1e-4 of the shortest forcing feature (or of `t_end`).
    - `pcoeff`, `icoeff`: PID controller coefficients.
    - `adjoint`: diffrax adjoint; default `RecursiveCheckpointAdjoint()` (reverse mode), and
      [`imrax.RodasAdjoint`][] for `Rodas5P` (its accepted steps stored and transposed by
      hand: memory `9 n max_steps` numbers under `jax.grad`; the same gradient as diffrax's
      automatic derivative with every step stored, 1.8x faster; Rodas5P's gradient is
      wrong with diffrax's recomputing checkpoints). Use `diffrax.ForwardMode()` for
      `jax.jacfwd`.
    - `save_steps`: also record `(t, R, Rdot)` at every accepted step (a buffer of
      `max_steps`), so that R_max and the collapse times are located to the solver's own
      resolution rather than the save grid's. Turn off in large sweeps to save memory.
    - `throw`: raise on failure instead of returning a failed `result`.

    **Returns:** an [`imrax.Trajectory`][]. On failure `result` names the reason and the
    samples after the failure time are NaN; nothing fails silently.
    """
    args, options = _arguments(
        bubble,
        t_end,
        ts=ts,
        n_save=n_save,
        solver=solver,
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        dt0=dt0,
        pcoeff=pcoeff,
        icoeff=icoeff,
        adjoint=adjoint,
        save_steps=save_steps,
    )
    out = _simulate(*args, **options)
    if throw:
        out.raise_if_failed()
    return out


def _f64(x):
    """`x` as a float64 array: a NumPy array when concrete (no eager jax dispatch, ~25 ms
    of a cached command each), else a jax array."""
    if isinstance(x, jax.Array):  # tracers included
        return jnp.asarray(x, dtype=float)
    try:
        return np.asarray(x, dtype=np.float64)
    except jax.errors.TracerArrayConversionError:  # e.g. a list holding tracers
        return jnp.asarray(x, dtype=float)


def _arguments(
    bubble,
    t_end,
    *,
    ts,
    n_save,
    solver,
    rtol,
    atol,
    max_steps,
    dt0,
    pcoeff,
    icoeff,
    adjoint,
    save_steps,
):
    """Validate `simulate`'s arguments; returns the positional arguments and the options of
    the jitted solve `_simulate` (the program cache keys on both, `imrax._cache`)."""
    _check_x64()
    if not isinstance(bubble, Bubble):
        raise ValueError(f"`bubble` must be an imrax.Bubble, got {type(bubble).__name__}.")
    _validate_leaves(bubble)
    check_positive(t_end, "t_end", " s")
    for name, val in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(val, (int, float)) and np.isfinite(val) and 0 < val < 1):
            raise ValueError(f"`{name}` must be a number in (0, 1), got {val!r}.")
    if rtol < 1e-14:
        raise ValueError(f"`rtol`={rtol:g} is below float64 resolution: use rtol >= 1e-14.")
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
    if ts is None:
        if not isinstance(n_save, int) or n_save < 2:
            raise ValueError(f"`n_save` must be an integer >= 2, got {n_save!r}.")
    else:
        ts_c = _concrete(ts)
        if ts_c is not None:
            te = _concrete(t_end)
            if ts_c.ndim != 1 or ts_c.size < 1 or not np.all(np.isfinite(ts_c)):
                raise ValueError("`ts` must be a 1-D array of finite save times.")
            if np.any(np.diff(ts_c) < 0):
                raise ValueError("`ts` must be sorted (non-decreasing): sort the save times.")
            if ts_c[0] < 0 or (te is not None and te.ndim == 0 and ts_c[-1] > te * (1 + 1e-12)):
                raise ValueError("`ts` must lie within [0, t_end].")
    if dt0 is not None:
        check_positive(dt0, "dt0", " s")
    solver = _solver_spec(solver)
    if adjoint is not None:
        from ._adjoint import RodasAdjoint

        if isinstance(adjoint, RodasAdjoint) and not _is_rodas(solver):
            raise ValueError(
                "`adjoint=imrax.RodasAdjoint()` needs `solver=imrax.Rodas5P()`; "
                "for other solvers use a diffrax adjoint (the default)."
            )
    breaks = bubble.forcing.breakpoints()
    args = (
        bubble,
        _f64(t_end),
        None if ts is None else _f64(ts),
        None if dt0 is None else _f64(dt0),
        None if breaks is None or len(breaks) == 0 else _f64(breaks),
    )
    options = dict(
        n_save=n_save,
        solver=solver,
        # Traced, not static: a new tolerance reuses the compiled solve.
        rtol=_f64(rtol),
        atol=_f64(atol),
        max_steps=max_steps,
        pcoeff=float(pcoeff),
        icoeff=float(icoeff),
        adjoint=adjoint,
        save_steps=bool(save_steps),
    )
    return args, options


class _Run(eqx.Module):
    """One diffrax solve of a bubble (the solver loop of `_simulate`)."""

    solver: diffrax.AbstractSolver
    controller: diffrax.AbstractStepSizeController
    t1: jax.Array
    dt0: jax.Array
    max_steps: int = eqx.field(static=True)
    adjoint: diffrax.AbstractAdjoint | RodasAdjoint = eqx.field(static=True)
    save_steps: bool = eqx.field(static=True)

    def __call__(self, bubble, ts, y0, dense) -> tuple[diffrax.Solution, dict[str, Any]]:
        import diffrax

        from ._adjoint import RodasAdjoint

        def event_fn(t, y, args, **kwargs):
            return _stop(bubble, y)

        subs = [diffrax.SubSaveAt(ts=ts), diffrax.SubSaveAt(t1=True)]
        if self.save_steps:
            subs.append(diffrax.SubSaveAt(steps=True, fn=lambda t, y, args: y[:2]))
        adjoint = self.adjoint
        if isinstance(adjoint, RodasAdjoint):  # differentiated by hand, see `_adjoint`
            adjoint = diffrax.RecursiveCheckpointAdjoint(checkpoints=1)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(bubble.vector_field),
            _step_traced_once(self.solver),
            t0=0.0,
            t1=self.t1,
            dt0=self.dt0,
            y0=y0,
            saveat=diffrax.SaveAt(subs=subs, dense=dense),
            stepsize_controller=self.controller,
            max_steps=self.max_steps,
            adjoint=adjoint,
            event=diffrax.Event(event_fn),
            throw=False,
        )
        assert sol.ys is not None and sol.ts is not None  # `saveat` saves both
        out = dict(
            ys=sol.ys[0],
            y_last=sol.ys[1][-1],
            t_last=sol.ts[1][-1],
            result=sol.result,
            steps_t=sol.ts[2] if self.save_steps else None,
            steps_y=sol.ys[2] if self.save_steps else None,
            stats={
                k: sol.stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps")
            },
        )
        return sol, out


@jax.jit
def _stop(bubble, y):
    """Whether a state ends the solve (any of `Bubble.guards`); jitted, so that the loop's
    several traces of the event reuse one."""
    g = bubble.guards(y)
    return g["nonphysical_state"] | g["supersonic_wall"] | g["temperature_invalid"]


@functools.cache
def _step_jitted_class(cls):
    """`cls` whose `step` is one jitted function (see `_step_traced_once`)."""

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        return _jitted_step(cls, self, terms, t0, t1, y0, args, solver_state, made_jump)

    return type(
        cls.__name__,
        (cls,),
        {"step": step, "__module__": cls.__module__, "__qualname__": cls.__qualname__},
    )


@eqx.filter_jit
def _jitted_step(cls, solver, *args):
    return cls.step(solver, *args)


def _step_traced_once(solver):
    """`solver` with its step traced once per solve. diffrax traces a solver's step four
    times while building the loop (twice to find which loop state is static, once for the
    loop, once for the event's output structure); as one jitted function, JAX reuses the
    step's trace where the arguments' structure repeats (0.5 s of the trace of a stiff
    solve). Only for diffrax's own solvers (a plain dataclass copy)."""
    import diffrax

    cls = type(solver)
    if not (isinstance(solver, diffrax.AbstractSolver) and cls.__module__.startswith("diffrax")):
        return solver
    sub = _step_jitted_class(cls)
    return sub(**{f.name: getattr(solver, f.name) for f in dataclasses.fields(solver) if f.init})


def _simulate(bubble, t_end, ts, dt0, breaks, **static):
    """The jitted solve (cached between processes, `imrax.cache`) and its `Trajectory`."""
    out = _simulate_arrays(bubble, t_end, ts, dt0, breaks, **static)
    # The result code travels as its integer; put it back into the enumeration item.
    result = jax.tree_util.tree_map(lambda _: out.pop("result"), RESULTS.successful)
    return Trajectory(bubble=bubble, result=result, **out)


def trace_count() -> int:
    """How many times `simulate`'s program has been traced in this process (equinox's trace
    counter, `eqx.debug.get_num_traces`): a recompilation counter for tests and benchmarks.
    A program loaded from the cache adds nothing."""
    return eqx.debug.get_num_traces(_simulate_arrays.__wrapped__)  # pyright: ignore[reportFunctionMemberAccess] - set by `_cache.cached`


@cached(name="imrax.simulate")
@eqx.debug.assert_max_traces(max_traces=None)
def _simulate_arrays(
    bubble,
    t_end,
    ts,
    dt0,
    breaks,
    *,
    n_save,
    solver,
    rtol,
    atol,
    max_steps,
    pcoeff,
    icoeff,
    adjoint,
    save_steps,
) -> dict[str, Any]:
    """Arrays of the `Trajectory` in plain containers (a dict, tuples), so that an exported
    program carries its own output structure."""
    import diffrax

    from ._adjoint import RodasAdjoint
    from ._adjoint import solve as rodas_adjoint_solve

    solver, adjoint = _resolve(solver, adjoint, bubble)
    T = bubble.scales.time
    if ts is None:
        ts = jnp.linspace(0.0, t_end, n_save)
    t1 = t_end / T
    if dt0 is None:
        if breaks is None:
            dt0 = 1e-4 * t_end
        else:
            dt0 = 1e-4 * jnp.min(jnp.where(jnp.diff(breaks) > 0, jnp.diff(breaks), t_end))
    # A step shorter than `_DTMIN_ULPS` float64 spacings of t_end cannot advance time (the
    # collapse of an ideal gas without a hard core can ask for that): stop at once with
    # `RESULTS.step_size_collapse` instead of spending `max_steps` on zero-length steps.
    dtmin = jax.lax.stop_gradient(_DTMIN_ULPS * jnp.finfo(jnp.result_type(t1)).eps * t1)
    controller = diffrax.PIDController(
        rtol=rtol, atol=atol, pcoeff=pcoeff, icoeff=icoeff, dtmin=dtmin, force_dtmin=False
    )
    if breaks is not None:
        step_ts = breaks / T
        step_ts = jnp.where((step_ts > 0) & (step_ts < t1), step_ts, t1)
        controller = diffrax.ClipStepSizeController(controller, step_ts=step_ts)

    # Clip to [0, t1]: `ts[-1] == t_end` can land one ulp above `t_end / T` once XLA
    # rewrites one of the two divisions (seen under vmap), which diffrax rejects.
    ts_s = jnp.clip(ts / T, 0.0, t1)
    run = _Run(
        solver=solver,
        controller=controller,
        t1=t1,
        dt0=dt0 / T,
        max_steps=max_steps,
        adjoint=adjoint,
        save_steps=save_steps,
    )
    if isinstance(adjoint, RodasAdjoint):
        dyn, static = eqx.partition(bubble, eqx.is_inexact_array)
        # The loop's own settings (end time, first step, step clips) are constants of the
        # derivative, as diffrax's step sizes are.
        run = jax.tree_util.tree_map(
            lambda x: jax.lax.stop_gradient(x) if eqx.is_array(x) else x, run
        )
        out = rodas_adjoint_solve((dyn, ts_s, bubble.initial_state()), static, run)
    else:
        _, out = run(bubble, ts_s, bubble.initial_state(), False)
    ys, y_last = out["ys"], out["y_last"]
    result = out["result"]
    t_final = out["t_last"] * T
    g = bubble.guards(y_last)
    dr = diffrax.RESULTS
    res = RESULTS.where(
        result == dr.max_steps_reached, RESULTS.max_steps_reached, RESULTS.other_failure
    )
    res = RESULTS.where(
        (result == dr.dt_min_reached)
        | (result == dr.nonlinear_divergence)
        | (result == dr.nonlinear_max_steps_reached)
        | (result == dr.singular),
        RESULTS.step_size_collapse,
        res,
    )
    ev = result == dr.event_occurred
    res = RESULTS.where(
        ev & g["nonphysical_state"],
        RESULTS.nonphysical_state,
        RESULTS.where(
            ev & g["supersonic_wall"],
            RESULTS.supersonic_wall,
            RESULTS.where(ev, RESULTS.temperature_invalid, res),
        ),
    )
    res = RESULTS.where(result == dr.successful, RESULTS.successful, res)
    valid = (ts <= t_final * (1 + 1e-12)) & jnp.all(jnp.isfinite(ys), axis=-1)
    ys = jnp.where(valid[:, None], ys, jnp.nan)
    R, Rd, p, extra = bubble.unpack(ys)
    T_field = bubble.gas.temperature(extra, bubble.medium, p) if bubble.gas.n_extra else None
    if T_field is not None:  # the wall node is not state: NaN it after a failure as well
        T_field = jnp.where(valid[:, None], T_field, jnp.nan)
    y_nodes = getattr(bubble.gas, "grid", None) if T_field is not None else None
    if save_steps:
        st, sy = out["steps_t"] * T, out["steps_y"]
        good = jnp.isfinite(st) & (st <= t_final * (1 + 1e-12)) & jnp.all(jnp.isfinite(sy), -1)
        # The unused tail of the buffer is inf: zero it before scaling, or its (masked)
        # entries would give NaN gradients (inf * 0) with respect to R0 and the scales.
        sy = jnp.where(good[:, None], sy, 0.0)
        steps = (
            jnp.where(good, st, jnp.nan),
            jnp.where(good, bubble.R0 * jnp.exp(sy[:, 0]), jnp.nan),
            jnp.where(good, bubble.scales.velocity * sy[:, 1], jnp.nan),
        )
    else:
        steps = None
    gel_state = bubble.unpack_gel(ys) if bubble.gel.n_state else None
    gas_state = extra if bubble.gas.n_extra else None
    (code,) = jax.tree_util.tree_leaves(res)
    return dict(
        t=ts,
        R=R,
        Rdot=Rd,
        p_b=p,
        T=T_field,
        y=y_nodes,
        result=code,
        t_final=t_final,
        stats=dict(out["stats"]),
        steps=steps,
        gel_state=gel_state,
        gas_state=gas_state,
    )
