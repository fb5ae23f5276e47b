r"""The laser strategy: a laser-cavitation record (or several of one material) fitted by
the laser scene ([`imrax.scenes.laser_bubble`][], `model.md` section 9) from its maximum
radius through its collapses, through the one fit path
([`imrax.rheometry.engine.fit_joint`][] on a [`imrax.rheometry.problem.JointMisfit`][]).

Several records of one material share the gel's parameters and differ in the experiment's
own ones: per record $k$, $R_{eq,k}$ (`R0`), $R_{\max,k}$ (`start_radius`) and the time
offset $t_{0,k}$ (`t_offset`). The misfit of an oscillating record has a local minimum for
every mismatched collapse, so a fit starts from the best point of a coarse grid
([`imrax.rheometry.laser.grid_start`][]) whose axes each gel declares
(`imrax.Parameter.grid`). The window rule is
[`imrax.rheometry.events.free_oscillation_record`][]: from the frame of $R_\max$ through the
`n_collapses`-th collapse, with the time origin moved to the frame of $R_\max$.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any, overload

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._bubble import Bubble
from .._medium import Medium
from ..gas import AbstractGas
from ..wall import AbstractWall
from . import engine
from .engine import fit_joint
from .events import free_oscillation_record, guess_equilibrium_radius, tail_radius
from .problem import LOCAL_DEFAULT, JointMisfit, gel_parameters, make_joint_misfit
from .records import RadiusData
from .result import FitResult
from .transforms import AffineTransform, canonical_name

__all__ = [
    "LOCAL_DEFAULT",
    "fit_laser",
    "fit_laser_qlkv",
    "grid_axes",
    "grid_losses",
    "grid_start",
    "laser_start",
    "laser_template",
]

# --------------------------------------------------------------------------------------
# Grid start: the misfit of an oscillating record has many local minima (one per
# mismatch of a collapse), so the fit starts from the best point of a coarse grid.

#: The factors of the tail-median guess of R_eq on the coarse grid (the gel's axes are
#: declared by the gel: `imrax.Parameter.grid`).
R_EQ_FACTORS = (0.7, 0.85, 1.0, 1.2, 1.45, 1.75)
_GRID_SAMPLES = 1601


@eqx.filter_jit
def _grid_radii(bubbles, t_end, ts, rtol, atol):
    from .._solve import simulate

    def one(b):
        tr = simulate(b, t_end, ts=ts, rtol=rtol, atol=atol, max_steps=20_000, save_steps=False)
        return tr.R

    return jax.vmap(one)(bubbles)


def grid_losses(
    records: Sequence[RadiusData],
    template: Bubble,
    points: list[dict],
    *,
    R_eq_guess: Any,
    R_eq_factors: Sequence[float] = R_EQ_FACTORS,
    offsets: Sequence[float] | np.ndarray | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-8,
) -> tuple[np.ndarray, np.ndarray]:
    r"""The misfit of each grid point, each record, each $R_{eq}$ factor, best offset.

    For every gel point `points[i]` and every $R_{eq}$ = `R_eq_guess[k]` $\times$
    `R_eq_factors[j]`, the model (with $R_\max$ the record's largest radius) is solved once
    (all solves batched with `jax.vmap`) on a fine time grid, and the RMS misfit to record
    $k$ (windowed; relative to its $R_\max$) is minimised over the time offsets `offsets`
    (default $-1.5$ to $+1.5$ frame intervals in 13 steps) by interpolation.

    **Returns:** `(loss, best_offset)`, arrays of shape `(n_points, K, n_factors)`.
    """
    from .._parameters import with_parameters

    records = list(records)
    K = len(records)
    R_eq_guess = np.broadcast_to(np.asarray(R_eq_guess, dtype=float), (K,))
    bubbles = []
    for p in points:
        for k, d in enumerate(records):
            for f in R_eq_factors:
                bubbles.append(
                    with_parameters(
                        template, **p, R0=float(R_eq_guess[k] * f), start_radius=float(d.R_max)
                    )
                )
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *bubbles)
    dts = [float(np.median(np.diff(np.asarray(d.t)))) for d in records]
    dt = min(dts)
    if offsets is None:
        offsets = np.linspace(-1.5, 1.5, 13) * float(np.median(dts))
    offsets = np.asarray(offsets, dtype=float)
    t_end = max(float(d.t[-1]) for d in records) + max(offsets.max(), 0.0) + dt
    # a fixed number of samples (finer than 1/8 frame for records up to 200 frames), so
    # that records of any length share one compiled batch solve
    ts = np.linspace(0.0, t_end, max(_GRID_SAMPLES, int(np.ceil(t_end / (dt / 8))) + 1))
    Rs = np.asarray(_grid_radii(stacked, jnp.asarray(t_end), jnp.asarray(ts), rtol, atol))
    Rs = Rs.reshape(len(points), K, len(R_eq_factors), ts.size)
    loss = np.full(Rs.shape[:3], np.inf)
    best = np.zeros(Rs.shape[:3])
    for k, d in enumerate(records):
        w = np.asarray(d.weights) > 0
        t, R = np.asarray(d.t)[w], np.asarray(d.R)[w]
        for o in offsets:
            tq = np.clip(t + o, 0.0, ts[-1])
            for i in range(len(points)):
                for j in range(len(R_eq_factors)):
                    Ri = Rs[i, k, j]
                    if not np.all(np.isfinite(Ri)):
                        continue
                    rms = np.sqrt(np.mean((np.interp(tq, ts, Ri) - R) ** 2)) / float(d.R_max)
                    if rms < loss[i, k, j]:
                        loss[i, k, j], best[i, k, j] = rms, o
    return loss, best


@overload
def grid_start(
    records: Sequence[RadiusData],
    template: Bubble,
    shared: Sequence[str],
    *,
    R_eq_guess: Any,
    grid: dict | None = ...,
    R_eq_factors: Sequence[float] = ...,
    rank: int = ...,
    **kwargs: Any,
) -> tuple[dict, list[dict], tuple[list[dict], np.ndarray]]: ...


@overload
def grid_start(
    records: Sequence[RadiusData],
    template: Bubble,
    shared: Sequence[str],
    *,
    R_eq_guess: Any,
    grid: dict | None = ...,
    R_eq_factors: Sequence[float] = ...,
    rank: Sequence[int],
    **kwargs: Any,
) -> tuple[list[tuple[dict, list[dict]]], tuple[list[dict], np.ndarray]]: ...


def grid_start(
    records: Sequence[RadiusData],
    template: Bubble,
    shared: Sequence[str],
    *,
    R_eq_guess: Any,
    grid: dict | None = None,
    R_eq_factors: Sequence[float] = R_EQ_FACTORS,
    rank: Any = 0,
    **kwargs: Any,
) -> Any:
    r"""The best starting point on a coarse grid, for a single or a joint fit.

    The shared gel parameters are chosen to minimise the sum over records of each
    record's best misfit (over its $R_{eq}$ factor and offset); the per-record $R_{eq}$
    and offset are then that record's best at the chosen gel point.

    **Arguments:**

    - `records`: windowed records (see [`imrax.rheometry.events.free_oscillation_record`][]).
    - `template`: the model template.
    - `shared`: the shared parameter names (the gel's).
    - `R_eq_guess`: per-record guesses [m] (scaled by `R_eq_factors`).
    - `grid`: `{name: values}` per shared parameter (default: the axes the gel declares,
      [`imrax.rheometry.laser.grid_axes`][]).
    - `rank`: 0 for the best grid point, 1 for the second best, ... (a list of ranks
      returns a list of starts).
    - `**kwargs`: passed to [`imrax.rheometry.laser.grid_losses`][].

    **Returns:** `(init_shared, init_local, table)`: the start, and the grid's losses as
    `(points, losses)` for inspection (with a list of ranks, a list of
    `(init_shared, init_local)` and the table).
    """
    import itertools

    grid = {**grid_axes(template.gel), **{canonical_name(k): v for k, v in (grid or {}).items()}}
    shared = tuple(canonical_name(n) for n in shared)
    missing = [n for n in shared if not grid.get(n)]
    if missing:
        raise ValueError(
            f"the coarse grid has no axis for {missing}: give `grid={{{missing[0]!r}: "
            "(values, ...)}}`, or declare the parameter's `grid` (imrax.Parameter)."
        )
    axes = [tuple(grid[n]) for n in shared]
    points = [dict(zip(shared, vals)) for vals in itertools.product(*axes)]
    loss, off = grid_losses(
        records, template, points, R_eq_guess=R_eq_guess, R_eq_factors=R_eq_factors, **kwargs
    )
    per_rec = loss.min(axis=2)  # (n_points, K)
    order = np.argsort(per_rec.sum(axis=1))
    R_eq_guess = np.broadcast_to(np.asarray(R_eq_guess, dtype=float), (len(records),))

    def start(i):
        local = []
        for k, d in enumerate(records):
            j = int(np.argmin(loss[i, k]))
            local.append(
                {
                    "R0": float(R_eq_guess[k] * R_eq_factors[j]),
                    "start_radius": float(d.R_max),
                    "t_offset": float(off[i, k, j]),
                }
            )
        return dict(points[i]), local

    if np.ndim(rank) == 0:
        return (*start(int(order[int(rank)])), (points, per_rec))
    return [start(int(order[int(r)])) for r in rank], (points, per_rec)


# --------------------------------------------------------------------------------------
# One call: laser records in, joint (or single) fit out


def laser_start(gel: Any) -> dict[str, float]:
    """The start of a laser fit given no grid: each declared parameter of `gel` (a gel or
    its class) at its `laser_start`, or its `start` (SI units)."""
    return {p.name: p.start if p.laser_start is None else p.laser_start for p in gel.parameters}


def grid_axes(gel: Any) -> dict[str, tuple[float, ...]]:
    """The coarse grid of a laser fit: the axis each declared parameter of `gel` (a gel
    or its class) declares (`imrax.Parameter.grid`)."""
    return {p.name: tuple(p.grid) for p in gel.parameters if p.grid}


def laser_template(
    model: str = "nh",
    *,
    gas: str | AbstractGas = "energy",
    n_points: int = 12,
    vapor: bool | float | str = False,
    medium: Medium | None = None,
    wall: str | AbstractWall = "km",
) -> Bubble:
    r"""The laser-scene template of a fit: `model` is a gel name of `imrax._components.GELS`
    (`"nh"`, `"qlkv"`, `"zener"`, `"nh-zener"`, `"newtonian"`; the values in it are
    placeholders; see [`imrax.scenes.laser_bubble`][])."""
    from .. import _components
    from .._medium import Medium
    from ..scenes import laser_bubble

    cls = _components.gel_class(model)
    gel = _components.gel_of(model, **laser_start(cls))
    return laser_bubble(
        300e-6,
        30e-6,
        gel,
        vapor=vapor,
        medium=Medium() if medium is None else medium,
        gas=gas,
        n_points=n_points,
        wall=wall,
    )


def _grid_template(tmpl, model, vapor, medium, wall, R_eq_fitted=True):
    """The template of the coarse grid start: the fit's own, except that with R_eq fitted
    vapour diffusion is replaced by its cheap limit, saturated vapour over an
    energy-equation gas of 8 points (the grid only picks where Levenberg-Marquardt starts;
    its 6 R_eq factors make the diffusion gas's grid 7x as costly on the stiff-PA record).
    With R_eq held the grid is 6x smaller and keeps the fit's gas: there the vapour limits
    and diffusion differ most (docs/real_data.md), and a limit's grid point misleads."""
    if vapor != "diffusion" or not R_eq_fitted:
        return tmpl
    return laser_template(model, gas="energy", n_points=8, vapor=True, medium=medium, wall=wall)


#: Levenberg-Marquardt iterations of one chunk: with several starts, each start runs one
#: chunk and only the lowest (loss) goes on, a chunk at a time, to the iteration budget
START_CHUNK = 25


def _best_start(jm, starts, lm_options):
    """The fit of lowest loss over `starts` (`[(shared, local), ...]`), and the wall and
    compile seconds of all of them.

    With several starts, each runs `START_CHUNK` iterations; the lowest then goes on from
    where it stopped, `START_CHUNK` at a time (one compiled program for every chunk), until
    it converges or the budget (`max_iterations`, default 100) is spent. Running every start
    to the budget spent most of a fit's time on the starts that lose: on one Brown trace
    3 x 100 iterations, 321 s; on a PEG trial 238 s for a best start that needed 20."""
    budget = int(lm_options.get("max_iterations", 100))
    chunked = len(starts) > 1 and budget > START_CHUNK
    opts = {**lm_options, "max_iterations": START_CHUNK} if chunked else lm_options
    best, total, compile_total = None, 0.0, 0.0
    for shared0, local0 in starts:
        res = fit_joint(jm, shared0, local0, **opts)
        total += res.wall_time
        compile_total += res.compile_time
        if best is None or (res.loss < best.loss and np.isfinite(res.loss)):
            best = res
    assert best is not None  # at least one start
    steps, last = best.n_steps, best.n_steps
    while chunked and last >= START_CHUNK and steps < budget:  # the chunk's budget stopped it
        sec = best.sections()
        more = fit_joint(jm, sec["shared"], sec["records"], **opts)
        total += more.wall_time
        compile_total += more.compile_time
        last = more.n_steps
        steps += last
        if not (np.isfinite(more.loss) and more.loss <= best.loss):
            break
        best = dataclasses.replace(more, n_steps=steps)
    return best, total, compile_total


def fit_laser(
    records: RadiusData | Sequence[RadiusData],
    model: str = "nh",
    *,
    n_collapses: int = 3,
    gas: str | AbstractGas = "energy",
    n_points: int = 12,
    vapor: bool | float | str = False,
    medium: Medium | None = None,
    wall: str | AbstractWall = "km",
    init: dict | None = None,
    R_eq_init: float | Sequence[float] | None = None,
    noise: float | Sequence[float] | None = None,
    transforms: dict | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_steps: int = 20_000,
    windowed: bool = False,
    grid: dict | bool | None = None,
    R_eq_factors: Sequence[float] = R_EQ_FACTORS,
    n_starts: int = 3,
    local_init: Sequence[dict] | None = None,
    pad_to: int | None = None,
    start: str = "free",
    R_eq: str | float | Sequence[float] | None = None,
    initial_gas: str = "imrax",
    **lm_options: Any,
) -> FitResult:
    r"""Fit the laser scene to one or several LIC records of one material.

    The records are cropped by the window rule of
    [`imrax.rheometry.events.free_oscillation_record`][] (`n_collapses` collapses). The gel
    parameters are shared; `R0` ($R_{eq}$), `start_radius` ($R_\max$) and `t_offset` are
    per record. Starting values: by default the best point of a coarse grid
    ([`imrax.rheometry.laser.grid_start`][]: the gel on its declared axes, $R_{eq}$ = `R_eq_factors`
    times the guess, offsets within 1.5 frames), since the misfit of an oscillating record
    has a local minimum for every mismatched collapse; $R_\max$ = the record's largest
    radius; the $R_{eq}$ guess is `R_eq_init` or
    [`imrax.rheometry.events.guess_equilibrium_radius`][] of the whole record. With `init`
    (or `grid=False`) the fit starts at `init` (default [`imrax.rheometry.laser.laser_start`][]), the guessed $R_{eq}$
    and $t_0 = 0$ instead.

    **Arguments:**

    - `records`: a [`imrax.rheometry.RadiusData`][] or a list of them (whole records).
    - `model`: a gel name of [`imrax.rheometry.laser.laser_template`][] (`"nh"`,
      `"qlkv"`, `"zener"`, `"nh-zener"`, `"newtonian"`).
    - `n_collapses`: the window (see above).
    - `gas`, `n_points`, `vapor`, `medium`, `wall`: the scene (see
      [`imrax.scenes.laser_bubble`][]); default the energy equation with 12 points.
    - `init`: starting gel values `{name: value}` (aliases accepted).
    - `R_eq_init`: starting $R_{eq}$ per record [m] (a number or a list).
    - `noise`, `transforms`: see [`imrax.rheometry.problem.make_joint_misfit`][].
    - `rtol`, `atol`, `max_steps`: the forward solves' tolerances and step budget (the
      optimiser's is `max_iterations`, one of `**lm_options`).
    - `windowed`: the records are already windowed (skip the window rule).
    - `grid`: `None` (default: the gel's declared axes), `{name: values}` overriding
      grid axes, or `False`.
    - `R_eq_factors`: the grid's factors of the $R_{eq}$ guess.
    - `n_starts`: run the fit from the `n_starts` best grid points and keep the lowest
      loss (the misfit can have local minima within a frame of each other).
    - `local_init`: per-record starting values `[{"R0": ..., "start_radius": ...,
      "t_offset": ...}, ...]` (with `init`, e.g. from single fits, for a joint fit).
    - `pad_to`: see [`imrax.rheometry.problem.make_joint_misfit`][].
    - `start`: how the model's start (its $t = 0$, at rest at $R_\max$) is placed on the
      record's clock (`docs/real_data.md`):
        - `"free"` (default): $R_\max$ and the offset are fitted (the offset can move the
          peak by more than a frame, where the frames do not put it);
        - `"frames"`: the peak from the frames around it
          ([`imrax.rheometry.events.peak_from_frames`][]: the parabola through the frame of
          largest radius and its neighbours) fixes $R_\max$ and the offset; their standard
          errors are propagated into the intervals (`FitResult.extra_cov_z`) and the
          quartic-minus-parabola shift is reported as the start's systematic error
          (`start_systematic` in the summary's parameter rows);
        - `"frame"`: IMR's codes' convention, $t = 0$ and $R_\max$ at the frame of largest
          radius; the parabola's peak minus that frame is reported as the systematic error.
    - `R_eq`: `None` (fitted, default), `"tail"` (held at the record's tail radius,
      [`imrax.rheometry.events.guess_equilibrium_radius`][]: the median of the last 20 %
      of the frames after $R_\max$; its standard error, the tail's scatter over the
      square root of its frame count, propagated as above), or a radius [m] (one or one
      per record).
    - `initial_gas`: `"imrax"` (default: the gas of a bubble at rest at $R_{eq}$,
      $P_0 + 2S/R_{eq}$, expanded isothermally to $R_\max$, plus the vapour) or `"imr"`
      (IMRv2's: at $R_{eq}$ gas and vapour together hold $P_0 + 2S/R_{eq}$, so the gas
      part is $p_v$ less; needs $R_{eq}$ and the start held and a scene with vapour).
    - `**lm_options`: passed to [`imrax.rheometry.engine.fit_joint`][].

    **Returns:** a [`imrax.rheometry.FitResult`][].
    """
    if start not in ("free", "frames", "frame"):
        raise ValueError(f"`start` must be 'free', 'frames' or 'frame', got {start!r}.")
    if initial_gas not in ("imrax", "imr"):
        raise ValueError(f"`initial_gas` must be 'imrax' or 'imr', got {initial_gas!r}.")
    if initial_gas == "imr" and (start == "free" or R_eq is None or vapor in (False, None)):
        raise ValueError(
            "`initial_gas='imr'` needs R_eq and the start held (R_eq='tail' and start="
            "'frame' or 'frames') and vapour in the scene (vapor='diffusion' or True)."
        )
    if start != "free" or R_eq is not None:
        return _fit_laser_pinned(
            records, model, n_collapses=n_collapses, gas=gas, n_points=n_points, vapor=vapor,
            medium=medium, wall=wall, init=init, R_eq_init=R_eq_init, noise=noise,
            transforms=transforms, rtol=rtol, atol=atol, max_steps=max_steps, grid=grid,
            R_eq_factors=R_eq_factors, n_starts=n_starts, pad_to=pad_to, start=start,
            R_eq=R_eq, initial_gas=initial_gas, **lm_options,
        )  # fmt: skip
    if isinstance(records, RadiusData):
        records = [records]
    records = list(records)
    tmpl = laser_template(model, gas=gas, n_points=n_points, vapor=vapor, medium=medium, wall=wall)
    wins = records if windowed else [free_oscillation_record(d, n_collapses) for d in records]
    shared = gel_parameters(tmpl)
    jm = make_joint_misfit(
        wins,
        tmpl,
        shared=shared,
        noise=noise,
        transforms=transforms,
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        pad_to=pad_to,
    )
    if R_eq_init is None:
        R_eq_init = [guess_equilibrium_radius(d) for d in records]
    R_eq_init = list(np.broadcast_to(np.asarray(R_eq_init, dtype=float), (len(records),)))
    t_start = time.perf_counter()
    if init is None and grid is not False:
        starts, _ = grid_start(
            wins,
            _grid_template(tmpl, model, vapor, medium, wall),
            shared,
            R_eq_guess=R_eq_init,
            grid=grid if isinstance(grid, dict) else None,
            R_eq_factors=R_eq_factors,
            rank=list(range(n_starts)),
            rtol=rtol,
            atol=atol,
        )
    else:
        g0 = laser_start(tmpl.gel)
        g0.update({canonical_name(k): v for k, v in (init or {}).items()})
        shared0 = {n: g0[n] for n in shared}
        local0 = [
            {"R0": float(r), "start_radius": float(w.R_max), "t_offset": 0.0}
            for r, w in zip(R_eq_init, wins)
        ]
        if local_init is not None:
            local0 = [{**a, **b} for a, b in zip(local0, local_init)]
        starts = [(shared0, local0)]
    t_grid = time.perf_counter() - t_start
    best, total, compile_total = _best_start(jm, starts, lm_options)
    note = f" (grid start {t_grid:.1f} s" if t_grid > 0.5 else ""
    if len(starts) > 1:
        note += f"; best of {len(starts)} starts" if note else f" (best of {len(starts)} starts"
    note += ")" if note else ""
    return eqx.tree_at(
        lambda r: (r.wall_time, r.compile_time, r.message),
        best,
        (total + t_grid, compile_total, best.message + note),
    )


def fit_laser_qlkv(
    records: RadiusData | Sequence[RadiusData],
    *,
    nh: FitResult | None = None,
    transforms: dict | None = None,
    grid_G: Sequence[float] | None = None,
    **kwargs: Any,
) -> FitResult:
    r"""A QLKV laser fit started from the neo-Hookean optimum: the better (lower loss) of a
    fit from the NH optimum itself ($\alpha = 0$, or $10^{-4}$ where $\alpha$ is fitted
    through a log: NH is nested in QLKV, so the QLKV loss can
    be no worse than NH's) and one from a small grid about it ($G$ in $\{G_{NH}/3,
    G_{NH}\}$, $\alpha \in \{0, 0.03, 0.3\}$, $\mu \times \{1/1.5, 1, 1.5\}$). QLKV's
    coarse grid alone can miss the NH valley (on the stiff-PA record it stopped at a residual
    twice the NH fit's).

    **Arguments:**

    - `records`: as [`imrax.rheometry.laser.fit_laser`][].
    - `nh`: the NH fit of the same records with the same settings (default: fitted here).
    - `transforms`: as `fit_laser`; those of parameters NH lacks are dropped for its fit.
    - `grid_G`: the grid's values of $G$ [Pa] (default $\{G/3, G\}$, $G$ = the NH
      optimum's, at least 300 Pa).
    - `kwargs`: every other argument of `fit_laser` (protocol, vapour, gas points...).

    **Returns:** the better [`imrax.rheometry.FitResult`][]; its `wall_time` is the sum of
    the fits run here and its `message` says which start won.
    """
    if nh is None:
        nh_names = gel_parameters(laser_template("nh"))
        nh_tf = {k: v for k, v in (transforms or {}).items() if canonical_name(k) in nh_names}
        nh = fit_laser(records, "nh", transforms=nh_tf or None, **kwargs)
        t_nh = float(nh.wall_time)
    else:
        t_nh = 0.0
    p = nh.sections()
    G, mu = float(p["shared"]["shear_modulus"]), float(p["shared"]["viscosity"])
    R_eq0 = [float(r.get("R0", np.nan)) for r in p["records"]]
    R_eq_init = None if not np.all(np.isfinite(R_eq0)) else R_eq0
    kw = {k: v for k, v in kwargs.items() if k not in ("init", "grid", "R_eq_init")}
    # alpha = 0 itself where alpha is fitted on a linear scale; just above it through a log
    linear = {canonical_name(k) for k, v in (transforms or {}).items()
              if isinstance(v, AffineTransform)}  # fmt: skip
    a0 = 0.0 if "stiffening" in linear else 1e-4
    nested = fit_laser(
        records, "qlkv", init={"shear_modulus": G, "stiffening": a0, "viscosity": mu},
        grid=False, R_eq_init=R_eq_init, transforms=transforms, **kw,
    )  # fmt: skip
    if grid_G is None:
        grid_G = (max(G, 300.0) / 3, max(G, 300.0))
    gridded = fit_laser(
        records, "qlkv", transforms=transforms, R_eq_init=R_eq_init,
        grid={"shear_modulus": tuple(grid_G), "stiffening": (a0, 0.03, 0.3),
              "viscosity": (mu / 1.5, mu, 1.5 * mu)},
        **kw,
    )  # fmt: skip
    best, other = (nested, gridded) if nested.loss <= gridded.loss else (gridded, nested)
    which = "the NH optimum (alpha = 0)" if best is nested else "the grid about the NH optimum"
    return dataclasses.replace(
        best,
        wall_time=t_nh + float(nested.wall_time) + float(gridded.wall_time),
        message=best.message + f"; best start: {which} (the other's loss "
        f"{other.loss / best.loss:.4f} x; NH loss {nh.loss / best.loss:.4f} x)",
    )


# --------------------------------------------------------------------------------------
# Laser fits whose start (and R_eq) are held at values the record gives


def _pinned_sensitivity(res: FitResult, jm: JointMisfit, pins):
    """dz/d(pin) of the optimum for each pinned value, by the implicit function theorem:
    -J^+ dr/d(pin), with dr/d(pin) by central differences of the residuals (the pinned
    values are leaves of the misfit, so no recompilation)."""
    z = jnp.asarray(res.z)
    jm_c = dataclasses.replace(jm, names=("",) * jm.n_records)
    cols = []
    for k, kind, _value, _se, _sys in pins:
        dt_k = float(np.median(np.diff(np.asarray(jm.stacked.t[k]))))
        h = 1e-4 * jm.stacked.R_scale[k] if kind != "t" else 1e-3 * dt_k
        h = float(h)
        r = []
        for sign in (1.0, -1.0):
            if kind == "t":
                leaf = lambda m: m.stacked.offset  # noqa: E731
            elif kind == "start_radius":
                leaf = lambda m: m.stacked.bubble.initial.start_radius  # noqa: E731
            else:
                leaf = lambda m: m.stacked.bubble.R0  # noqa: E731
            jm_p = eqx.tree_at(leaf, jm_c, leaf(jm_c).at[k].add(sign * h))
            r.append(np.asarray(engine.record_residuals(z, jm_p)).ravel())
        cols.append((r[0] - r[1]) / (2 * h))
    J_pin = np.stack(cols, axis=1)
    J = np.asarray(res.jacobian, dtype=np.float64)
    S = -np.linalg.lstsq(J, J_pin, rcond=None)[0]
    return S


def _fit_laser_pinned(records, model, *, n_collapses, gas, n_points, vapor, medium, wall,
                      init, R_eq_init, noise, transforms, rtol, atol, max_steps, grid,
                      R_eq_factors, n_starts, pad_to, start, R_eq, initial_gas,
                      **lm_options):  # fmt: skip
    from .._parameters import with_parameters
    from .events import peak_from_frames, peak_window

    if isinstance(records, RadiusData):
        records = [records]
    records = list(records)
    K = len(records)
    tmpl = laser_template(model, gas=gas, n_points=n_points, vapor=vapor, medium=medium, wall=wall)
    shared = gel_parameters(tmpl)
    wins, peaks, pins, templates, local_rows = [], [], [], [], []
    if isinstance(R_eq, str) and R_eq != "tail":
        raise ValueError(f"`R_eq` must be None, 'tail' or a radius [m], got {R_eq!r}.")
    if R_eq is not None and not isinstance(R_eq, str):
        R_eq_fixed = list(np.broadcast_to(np.asarray(R_eq, dtype=float), (K,)))
    else:
        R_eq_fixed = None
    for k, d in enumerate(records):
        pk = peak_from_frames(d)
        if start == "frames":
            win, _ = peak_window(d, n_collapses, pk)
            R_start, t_sys, R_sys = pk.R_peak, pk.t_systematic, pk.R_systematic
            t_se, R_se = pk.t_se, pk.R_se
        elif start == "frame":
            win = free_oscillation_record(d, n_collapses)
            # the frame's clock against the parabola's peak: model t = 0 at the frame
            R_start, t_sys, R_sys = pk.R_frame, pk.t_frame - pk.t_peak, pk.R_peak - pk.R_frame
            t_se, R_se = 0.0, pk.noise
        else:  # R_eq pinned, start free
            win = free_oscillation_record(d, n_collapses)
            R_start, t_sys, R_sys, t_se, R_se = None, 0.0, 0.0, 0.0, 0.0
        row = {"peak": pk.as_dict(), "start_radius_m": R_start}
        b = tmpl
        if R_start is not None:
            b = with_parameters(b, start_radius=R_start)
            pins.append((k, "t", 0.0, t_se, t_sys))
            pins.append((k, "start_radius", R_start, R_se, R_sys))
        if R_eq == "tail" or R_eq_fixed is not None:
            if R_eq_fixed is not None:
                r_eq, r_se = float(R_eq_fixed[k]), 0.0
            else:
                r_eq, r_se = tail_radius(d)
            b = with_parameters(b, R0=r_eq)
            pins.append((k, "R0", r_eq, r_se, 0.0))
            row.update(R_eq_m=r_eq, R_eq_se_m=r_se)
            if initial_gas == "imr" and R_start is not None:
                # IMRv2: the gas at R_eq is P0 + 2S/R_eq - p_v; expanded isothermally
                from .._initial import FreeOscillation

                initial = b.initial
                assert isinstance(initial, FreeOscillation)  # the laser scene's
                v = float(initial.vapor_pressure) * (1.0 - (r_eq / R_start) ** 3)
                b = eqx.tree_at(lambda x: x.initial.vapor_pressure, b, jnp.asarray(v))
        wins.append(win)
        peaks.append(pk)
        templates.append(b)
        local_rows.append(row)
    local = tuple(
        n
        for n, held in (
            ("R0", R_eq is not None),
            ("start_radius", start != "free"),
            ("t_offset", start != "free"),
        )
        if not held
    )
    jm = make_joint_misfit(
        wins, templates, shared=shared, local=local, noise=noise, transforms=transforms,
        rtol=rtol, atol=atol, max_steps=max_steps, pad_to=pad_to,
    )  # fmt: skip
    if R_eq_init is None:
        R_eq_init = [guess_equilibrium_radius(d) for d in records]
    R_eq_init = list(np.broadcast_to(np.asarray(R_eq_init, dtype=float), (K,)))
    t_start = time.perf_counter()
    if init is None and grid is not False:
        grid_kwargs = {"offsets": np.zeros(1)} if start != "free" else {}
        factors = R_eq_factors if "R0" in local else (1.0,)
        guess = [float(t.R0) if "R0" not in local else g for t, g in zip(templates, R_eq_init)]
        starts, _ = grid_start(
            wins, _grid_template(tmpl, model, vapor, medium, wall, "R0" in local), shared,
            R_eq_guess=guess,
            grid=grid if isinstance(grid, dict) else None, R_eq_factors=factors,
            rank=list(range(n_starts)), rtol=rtol, atol=atol, **grid_kwargs,
        )  # fmt: skip
    else:
        g0 = laser_start(tmpl.gel)
        g0.update({canonical_name(a): v for a, v in (init or {}).items()})
        starts = [
            (
                {n: g0[n] for n in shared},
                [{"R0": float(r), "start_radius": float(w.R_max)} for r, w in zip(R_eq_init, wins)],
            )
        ]  # fmt: skip
    t_grid = time.perf_counter() - t_start
    best, total, compile_total = _best_start(jm, starts, lm_options)
    tic = time.perf_counter()
    S = _pinned_sensitivity(best, jm, pins) if pins else np.zeros((len(best.z), 0))
    se = np.array([p[3] for p in pins], dtype=float)
    sys = np.array([p[4] for p in pins], dtype=float)
    extra = (S * se**2) @ S.T
    sys_z = S @ sys
    rule = {
        "frames": "peak from the frames (parabola through the frame of largest radius and "
        "its neighbours); R_max and t = 0 held there",
        "frame": "t = 0 and R_max at the frame of largest radius (IMR's convention)",
        "free": "R_max and the offset fitted",
    }[start]
    start_info = {
        "rule": start,
        "initial_gas": initial_gas,
        "description": rule,
        "R_eq": "fitted" if R_eq is None else ("tail" if R_eq == "tail" else "given"),
        "records": local_rows,
        "held": [
            {
                "record": jm.names[k],
                "name": kind,
                "value": float(v),
                "se": float(e),
                "systematic": float(y),
            }
            for k, kind, v, e, y in pins
        ],  # fmt: skip
    }
    t_prop = time.perf_counter() - tic
    note = f" (grid start {t_grid:.1f} s; best of {len(starts)} starts)" if len(starts) > 1 else ""
    return dataclasses.replace(
        best,
        wall_time=total + t_grid + t_prop,
        compile_time=compile_total,
        message=best.message + note,
        start=start_info,
        extra_cov_z=extra if pins else None,
        systematic_z=sys_z if pins else None,
    )
