r"""The problem of a fit: $K \ge 1$ records of one material, one model, one residual
vector ([`imrax.rheometry.problem.JointMisfit`][]; a single record is $K = 1$).

Each record's block is a [`imrax.rheometry.Misfit`][] ([`imrax.rheometry.make_misfit`][]):
for fitted parameters $x = f(z)$ (see [`imrax.rheometry.transforms`][]) and a time offset
$t_0$ (the simulation time of the record's $t = 0$; a nuisance parameter, fitted by
default), the residual of frame $i$ is

$$r_i(z) = \sqrt{w_i}\,\frac{R_\text{sim}(t_i + t_0; x) - R_i}{R_\text{scale}},$$

with $w_i$ the frame weight times the window mask and $R_\text{scale}$ the record's maximum
radius. The simulation runs from the start of the pulse to the end of the window,
$t_\text{win} + t_0$, and is sampled at $\mathrm{clip}(t_i + t_0, 0, t_\text{win} + t_0)$:
the window and the offset change values, never shapes, so moving them does not recompile.
Several records ([`imrax.rheometry.problem.make_joint_misfit`][]) are the per-record
blocks stacked along a leading axis, with the parameters split into shared (the gel's) and
per-record ones; the engine ([`imrax.rheometry.engine`][]) evaluates them with `jax.vmap`.

[`imrax.rheometry.residuals`][] is plain AD through diffrax (reverse mode by recursive
checkpointing), for `jax.grad` of [`imrax.rheometry.loss`][];
[`imrax.rheometry.value_and_jacobian`][] the residuals and their forward-mode Jacobian (one
solve carrying $p$ tangents), which the engine's one public pair
(`engine.problem_residuals`, `engine.jacobian`) uses for Gauss-Newton.

A solve that fails (see [`imrax.RESULTS`][]) gives NaN radii after the failure; those
frames get the residual `penalty` (in units of $R_\text{scale}$) and zero derivative, so an
optimiser sees a bad point instead of a NaN.

Every execution is counted (host callbacks): [`imrax.rheometry.counts`][] returns how many
forward solves, forward-mode Jacobians and reverse-mode gradients have run.
"""

from __future__ import annotations

import collections
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .. import _cache, _components
from .._bubble import Bubble
from .._parameters import parameter_names, with_parameters
from .._solve import simulate
from ..gel import QuadraticKelvinVoigt
from ..presets import preset
from .events import _window_weights, pad_record
from .records import RadiusData

if TYPE_CHECKING:
    from .._trajectory import Trajectory
from .transforms import (
    AbstractTransform,
    AffineTransform,
    LogTransform,
    ParameterSpace,
    canonical_name,
)

# --------------------------------------------------------------------------------------
# Evaluation counters

_COUNTS = collections.Counter()


def _bump(kind):
    def cb(*_):
        _COUNTS[kind] += 1

    return cb


def _count(kind, x):
    """Count one execution of `kind` when `x` is computed (a host callback), except in a
    program traced for the program cache, which cannot hold callbacks (`imrax.cache`):
    the fit then derives its counts from the iterations."""
    if not _cache.exporting():
        jax.debug.callback(_bump(kind), x)


def counts() -> dict:
    """How many forward solves (`"solves"`), forward-mode Jacobians (`"jacobians"`, each
    one solve carrying one tangent per parameter) and reverse-mode gradients
    (`"gradients"`, each one forward solve plus one backward sweep; its forward solve is
    also counted in `"solves"`) have executed since the last [`imrax.rheometry.reset_counts`][]."""
    return {k: int(_COUNTS[k]) for k in ("solves", "jacobians", "gradients")}


def reset_counts() -> None:
    """Set the evaluation counters to zero."""
    _COUNTS.clear()


@jax.custom_vjp
def _count_gradient(z):
    return z


def _count_gradient_fwd(z):
    return z, None


def _count_gradient_bwd(_, ct):
    _count("gradients", ct)
    return (ct,)


_count_gradient.defvjp(_count_gradient_fwd, _count_gradient_bwd)


# --------------------------------------------------------------------------------------
# The misfit problem


def _model_of(bubble: Bubble) -> str:
    for name, cls in _components.GELS.items():
        if type(bubble.gel).__name__ == cls:
            return name
    return type(bubble.gel).__name__


def gel_parameters(bubble: Bubble) -> tuple[str, ...]:
    """The material parameters the bubble's gel declares for a fit (its class's
    `fitted`), e.g. $G$, $\\alpha$, $\\mu$ for QLKV."""
    names = getattr(type(bubble.gel), "fitted", None)
    if not names:
        raise ValueError(
            f"the gel {type(bubble.gel).__name__} does not declare its fitted parameters: "
            "give its class `fitted = (field names, ...)` and `initial = {name: value}`, or "
            "pass `fit=` naming them."
        )
    return tuple(names)


def gel_class(model: str | Bubble) -> type:
    """The gel class of a model name (`"qlkv"`, `"nh"`, `"zener"`, ...: `imrax._components.GELS`)
    or of an `imrax.Bubble` template."""
    if isinstance(model, Bubble):
        return type(model.gel)
    return _components.gel_class(model)


def unreached_frames(residuals: ArrayLike, weights: ArrayLike, penalty: float) -> np.ndarray:
    """Host-side: the weighted frames whose residual is the penalty a solve that failed
    before the window's end leaves (same shape as `residuals`)."""
    r = np.abs(np.asarray(residuals, dtype=np.float64))
    w = np.asarray(weights, dtype=np.float64)
    return (w > 0) & np.isclose(r, np.sqrt(w) * float(penalty)) & (r > 0)


def default_parameters(bubble: Bubble) -> tuple[str, ...]:
    """The parameters fitted by default: the gel's declared ones
    ([`imrax.rheometry.problem.gel_parameters`][]), $R_0$ and the time offset."""
    return gel_parameters(bubble) + ("R0", "t_offset")


class Misfit(eqx.Module):
    """Everything a residual evaluation needs: the model, the record and what is fitted.

    Build one with [`imrax.rheometry.make_misfit`][]. Array fields are pytree leaves, so a
    new record of the same length, window or offset scale reuses the compiled code.

    **Fields:**

    - `bubble`: the model template; the fitted parameters' values in it are ignored.
    - `t`, `R`: the record's frame times [s] and radii [m] (its name and source are kept
      out, so that records of the same length share the compiled code).
    - `space`: the [`imrax.rheometry.ParameterSpace`][] of fitted parameters.
    - `weights`: effective per-frame weights (record weights times the window mask).
    - `base_weights`: the record's own weights (before the window).
    - `t_window`: the end of the window on the record's clock [s].
    - `R_scale`: residual scale [m] (the record's maximum radius).
    - `offset`: the time offset used when `"t_offset"` is not fitted [s].
    - `rtol`, `atol`, `max_steps`, `solver`: passed to [`imrax.simulate`][].
    - `penalty`: residual of a frame the solver did not reach (units of `R_scale`).
    """

    bubble: Bubble
    t: jnp.ndarray
    R: jnp.ndarray
    space: ParameterSpace
    weights: jnp.ndarray
    base_weights: jnp.ndarray
    t_window: jnp.ndarray
    R_scale: jnp.ndarray
    offset: jnp.ndarray
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    solver: object = eqx.field(static=True)
    penalty: float = eqx.field(static=True)

    @property
    def model(self) -> str:
        """`"qlkv"`, `"nh"` or the gel class name."""
        return _model_of(self.bubble)

    @property
    def n_frames(self) -> int:
        """Frames with a positive weight inside the window (host side)."""
        return int(np.count_nonzero(np.asarray(self.weights) > 0))

    @property
    def data(self) -> RadiusData:
        """The record as a [`imrax.rheometry.RadiusData`][] (with the window's weights)."""
        return RadiusData(self.t, self.R, self.weights)

    def replace(self, **changes: Any) -> Misfit:
        """A copy with some fields replaced."""
        return Misfit(**{**_fields(self), **changes})

    def with_window(self, window: str | float | tuple[float | None, float | None] | None) -> Misfit:
        """The same problem with another window (see [`imrax.rheometry.make_misfit`][]);
        the window is applied to the frame weights, so the compiled code is reused."""
        w, t_win = _window_weights(RadiusData(self.t, self.R, self.base_weights), window)[:2]
        return self.replace(weights=w, t_window=t_win)

    # ---- model evaluation (traceable) -------------------------------------------------
    def bubble_and_offset(self, z: ArrayLike) -> tuple[Bubble, jax.Array]:
        """The [`imrax.Bubble`][] and time offset [s] at unconstrained parameters `z`."""
        x = self.space.to_physical(z)
        t0 = x.pop("t_offset", self.offset)
        return with_parameters(self.bubble, **x), t0

    def trajectory(
        self, z: ArrayLike, *, adjoint: diffrax.AbstractAdjoint | None = None
    ) -> Trajectory:
        """The [`imrax.Trajectory`][] sampled at the frames (simulation clock)."""
        bubble, t0 = self.bubble_and_offset(z)
        t_end = jnp.maximum(self.t_window + t0, 1e-9)
        ts = jnp.clip(self.t + t0, 0.0, t_end)
        return simulate(
            bubble,
            t_end,
            ts=ts,
            solver=self.solver,
            rtol=self.rtol,
            atol=self.atol,
            max_steps=self.max_steps,
            adjoint=adjoint,
        )

    def residuals_of_radius(self, R: jax.Array) -> jax.Array:
        """Residuals of simulated radii `R` at the frames (penalty where not finite)."""
        sw = jnp.sqrt(self.weights)
        r = sw * (R - self.R) / self.R_scale
        return jnp.where(jnp.isfinite(r), r, sw * self.penalty)


_FIELDS = (
    "bubble",
    "t",
    "R",
    "space",
    "weights",
    "base_weights",
    "t_window",
    "R_scale",
    "offset",
    "rtol",
    "atol",
    "max_steps",
    "solver",
    "penalty",
)


def _fields(m: Misfit) -> dict:
    return {f: getattr(m, f) for f in _FIELDS}


def make_misfit(
    data: RadiusData,
    model: str | Bubble = "qlkv",
    *,
    gas: str = "energy",
    n_points: int = 25,
    wall: str = "km",
    fit: Sequence[str] | None = None,
    transforms: dict | None = None,
    window: str | float | tuple[float | None, float | None] | None = "first_collapse",
    offset: float | None = None,
    offset_scale: float | None = None,
    rtol: float = 1e-5,
    atol: float = 1e-7,
    max_steps: int = 20_000,
    solver: str | object | None = None,
    penalty: float = 1.0,
    pad_to: int | None = None,
) -> Misfit:
    r"""Set up the misfit of a model to a record.

    **Arguments:**

    - `data`: the [`imrax.rheometry.RadiusData`][] record (SI units).
    - `model`: `"qlkv"`, `"nh"`, or an [`imrax.Bubble`][] template (its forcing, medium,
      gas and wall are used as they are; the fitted parameters' values are ignored).
    - `gas`, `n_points`, `wall`: the template's gas and wall when `model` is a name (see
      [`imrax.preset`][]; default energy equation with 25 points, Keller-Miksis).
    - `fit`: names of the fitted parameters (flat names or aliases `G`, `alpha`, `mu`,
      `R0`, `t_offset`); default all of $G$, $\alpha$ (QLKV), $\mu$, $R_0$ and the offset.
    - `transforms`: `{name: AbstractTransform}` overriding the defaults (log for positive
      parameters, affine for the offset).
    - `window`: which frames count: `"first_collapse"` (default: growth and first
      collapse, inclusive), `"second_collapse"`, `"all"` (or `None`), a time $t_\max$ [s]
      on the record's clock, or a pair `(t_min, t_max)`.
    - `offset`: the time offset [s] when `"t_offset"` is not fitted; otherwise ignored.
    - `offset_scale`: the offset's unit step in $z$ [s]; default the median frame interval.
    - `rtol`, `atol`, `max_steps`, `solver`: passed to [`imrax.simulate`][]. The default
      tolerances (1e-5, 1e-7 on the scaled state) keep the discretisation error near
      1e-5 of $R$, far below any camera's noise, at half the cost of 1e-6.
    - `penalty`: residual of a frame the solver did not reach, in units of $R_\max$.
    - `pad_to`: pad the record with zero-weight frames after its end to this many frames,
      so that records of different lengths share one compiled fit (e.g. 256).

    **Returns:** a [`imrax.rheometry.Misfit`][].
    """
    if not isinstance(data, RadiusData):
        raise ValueError(
            f"`data` must be an imrax.rheometry.RadiusData (use load_csv or from_arrays), got "
            f"{type(data).__name__}."
        )
    if isinstance(model, Bubble):
        bubble = model
    elif model in ("qlkv", "nh"):
        bubble = preset(f"agarose-0.3-{model}", gas=gas, n_points=n_points, wall=wall)
    elif isinstance(model, str) and model in _components.GELS:  # a gel of no Table I case
        bubble = preset("agarose-0.3-qlkv", gas=gas, n_points=n_points, wall=wall)
        g = bubble.gel
        assert isinstance(g, QuadraticKelvinVoigt)  # the preset's gel
        bubble = eqx.tree_at(
            lambda b: b.gel,
            bubble,
            _components.gel_of(
                model, shear_modulus=g.shear_modulus, stiffening=g.stiffening, viscosity=g.viscosity
            ),
        )
    else:
        raise ValueError(
            f"`model` must be one of {', '.join(map(repr, _components.GELS))} "
            f"or an imrax.Bubble, got {model!r}."
        )
    names = default_parameters(bubble) if fit is None else tuple(canonical_name(n) for n in fit)
    valid = set(parameter_names(bubble)) | {"t_offset"}
    bad = [n for n in names if n not in valid]
    if bad:
        raise ValueError(f"cannot fit {bad}: valid names for this model are {sorted(valid)}.")
    t = np.asarray(data.t, dtype=np.float64)
    dt = float(np.median(np.diff(t))) if offset_scale is None else float(offset_scale)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"`offset_scale` must be a positive time [s], got {dt!r}.")
    transforms = {canonical_name(k): v for k, v in (transforms or {}).items()}
    for k, v in transforms.items():
        if k not in names:
            raise ValueError(f"`transforms` names {k!r}, which is not fitted ({names}).")
        if not isinstance(v, AbstractTransform):
            raise ValueError(f"`transforms[{k!r}]` must be an AbstractTransform, got {v!r}.")
    trs = []
    for n in names:
        if n in transforms:
            trs.append(transforms[n])
        elif n == "t_offset":
            trs.append(AffineTransform(0.0, dt))
        else:
            trs.append(LogTransform())
    w, t_win, label = _window_weights(data, window)
    t_arr, R_arr, base_w = data.t, data.R, data.weights
    if pad_to is not None:
        n_pad = int(pad_to) - t.size
        if n_pad < 0:
            raise ValueError(f"`pad_to`={pad_to} is shorter than the record ({t.size} frames).")
        if n_pad:
            step = dt if np.isfinite(dt) and dt > 0 else 1e-9
            t_arr = jnp.concatenate([t_arr, t[-1] + step * jnp.arange(1, n_pad + 1, dtype=float)])
            R_arr = jnp.concatenate([R_arr, jnp.full(n_pad, float(data.R[-1]))])
            base_w = jnp.concatenate([base_w, jnp.zeros(n_pad)])
            w = jnp.concatenate([w, jnp.zeros(n_pad)])
    from .._solve import _solver_spec

    return Misfit(
        bubble=bubble,
        t=t_arr,
        R=R_arr,
        space=ParameterSpace(names, tuple(trs)),
        weights=w,
        base_weights=base_w,
        t_window=t_win,
        R_scale=jnp.asarray(float(data.R_max)),
        offset=jnp.asarray(0.0 if offset is None else float(offset)),
        rtol=float(rtol),
        atol=float(atol),
        max_steps=int(max_steps),
        solver=_solver_spec(solver),  # a name stays a name (built at trace, `simulate`)
        penalty=float(penalty),
    )


# --------------------------------------------------------------------------------------
# Residuals, loss and the forward-mode Jacobian


def _raw_residuals(z, misfit: Misfit, adjoint=None):
    tr = misfit.trajectory(z, adjoint=adjoint)
    return misfit.residuals_of_radius(tr.R)


def residuals(z: ArrayLike, misfit: Misfit) -> jax.Array:
    """Residual vector at unconstrained parameters `z`, shape `(n_frames,)`; plain AD
    (reverse mode through diffrax by recursive checkpointing)."""
    z = _count_gradient(jnp.asarray(z, dtype=float))
    r = _raw_residuals(z, misfit)
    _count("solves", r)
    return r


def loss(z: ArrayLike, misfit: Misfit) -> jax.Array:
    r"""Half the sum of squared residuals, $\tfrac12\sum_i r_i^2$ (reverse-mode
    differentiable)."""
    r = residuals(z, misfit)
    return 0.5 * jnp.sum(r**2)


def value_and_jacobian(z: ArrayLike, misfit: Misfit) -> tuple[jax.Array, jax.Array]:
    r"""Residuals and their Jacobian $\partial r/\partial z$ (shape `(n, p)`) from one
    forward-mode solve carrying $p$ tangents."""
    z = jnp.asarray(z, dtype=float)
    p = z.shape[-1]

    def f(zz):
        return _raw_residuals(zz, misfit, adjoint=diffrax.ForwardMode())

    r, cols = jax.vmap(lambda v: jax.jvp(f, (z,), (v,)), out_axes=(0, 1))(jnp.eye(p))
    # A tangent that is not finite where the value is (a solve that failed part-way):
    # drop that frame from the linearisation rather than poison the optimiser.
    bad_row = ~jnp.all(jnp.isfinite(cols), axis=1)
    cols = jnp.where(bad_row[:, None], 0.0, cols)
    _count("jacobians", r[0])
    _count("solves", r[0])
    return r[0], cols


def simulate_record(
    bubble: Bubble,
    t: ArrayLike,
    *,
    offset: float = 0.0,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_steps: int = 20_000,
    solver: str | object | None = None,
) -> np.ndarray:
    """Noise-free radii [m] of `bubble` at record times `t` [s] (record clock), with the
    simulation time of the record's $t = 0$ equal to `offset` [s]: the same sampling as the
    misfit, for synthetic records. Times before the pulse give $R_0$."""
    t = np.asarray(t, dtype=np.float64)
    ts = np.clip(t + float(offset), 0.0, None)
    t_end = max(float(ts[-1]), 1e-9)
    tr = simulate(
        bubble, t_end, ts=ts, rtol=rtol, atol=atol, max_steps=max_steps, solver=solver, throw=True
    )
    return np.asarray(tr.R)


# --------------------------------------------------------------------------------------
# Several records: the problem


class JointMisfit(eqx.Module):
    """Several records, one model: the stacked per-record misfits and the parameter split.

    Build one with [`imrax.rheometry.problem.make_joint_misfit`][].

    **Fields:**

    - `stacked`: the per-record [`imrax.rheometry.Misfit`][]s stacked along a leading axis
      of length `n_records` (each fits `shared + local`, in that order).
    - `shared`: names of the parameters common to all records.
    - `local`: names of the per-record parameters.
    - `names`: the records' names (static).
    - `n_records`: $K$.
    """

    stacked: Misfit
    shared: tuple[str, ...] = eqx.field(static=True)
    local: tuple[str, ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)
    n_records: int = eqx.field(static=True)

    @property
    def n_params(self) -> int:
        """$P = s + K l$."""
        return len(self.shared) + self.n_records * len(self.local)

    @property
    def n_frames(self) -> int:
        """Frames with a positive weight, all records together."""
        return int(np.count_nonzero(np.asarray(self.stacked.weights) > 0))

    def record(self, k: int) -> Misfit:
        """The misfit of record `k` alone (fits `shared + local`)."""
        return jax.tree_util.tree_map(lambda x: x[k], self.stacked)

    def split(self, z: jax.Array) -> tuple[jax.Array, jax.Array]:
        """`(z_shared (s,), z_local (K, l))` of a full vector `z` of shape `(P,)`."""
        s = len(self.shared)
        return z[:s], jnp.reshape(z[s:], (self.n_records, len(self.local)))

    def per_record(self, z: jax.Array) -> jax.Array:
        """The per-record unconstrained vectors, shape `(K, s + l)`."""
        zs, zl = self.split(z)
        return jnp.concatenate([jnp.broadcast_to(zs, (self.n_records, zs.shape[0])), zl], axis=1)

    def full_names(self) -> list[tuple[str, int | None]]:
        """`(name, record index or None)` for each entry of the full vector `z`."""
        out: list[tuple[str, int | None]] = [(n, None) for n in self.shared]
        for k in range(self.n_records):
            out += [(n, k) for n in self.local]
        return out

    def transform(self, name: str, k: int | None) -> AbstractTransform:
        """The transform of parameter `name` (of record `k`; for a shared one any)."""
        m = self.record(0 if k is None else k)
        return m.space.transforms[m.space.index(name)]


#: Per-record parameters of the laser scene.
LOCAL_DEFAULT = ("R0", "start_radius", "t_offset")


def make_joint_misfit(
    records: Iterable[RadiusData],
    model: Bubble | list[Bubble] | tuple[Bubble, ...],
    *,
    shared: Sequence[str] = ("shear_modulus", "viscosity"),
    local: Sequence[str] = LOCAL_DEFAULT,
    noise: Any = None,
    transforms: dict | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_steps: int = 20_000,
    solver: str | object | None = None,
    penalty: float = 1.0,
    pad_to: int | None = None,
) -> JointMisfit:
    r"""Set up a joint fit of `records` (already windowed, e.g. by
    [`imrax.rheometry.events.free_oscillation_record`][]) with the model template `model`.

    **Arguments:**

    - `records`: a sequence of [`imrax.rheometry.RadiusData`][] (every frame counts; 0
      weights mask frames).
    - `model`: the [`imrax.Bubble`][] template, e.g. an [`imrax.scenes.laser_bubble`][];
      the values of the fitted parameters in it are ignored. Or one template per record (of
      the same structure), for records whose known conditions differ: a histotripsy series,
      each record with its own pulse amplitude.
    - `shared`: flat names (or aliases `G`, `alpha`, `mu`) of the shared parameters.
    - `local`: flat names of the per-record ones (default `R0`, `start_radius`,
      `t_offset`).
    - `noise`: optional per-record radius noise [m] (a number or one per record): the
      residuals of record $k$ are then in units of its noise (weights
      $(R_{\max,k}/\sigma_k)^2$); default: in units of each record's $R_\max$.
    - `transforms`: `{name: AbstractTransform}` (defaults: log, affine for the offset).
    - `rtol`, `atol`, `max_steps`, `solver`, `penalty`: see
      [`imrax.rheometry.make_misfit`][].
    - `pad_to`: pad every record to this many frames (so that fits of records of
      different lengths share one compiled function); default the longest record.

    **Returns:** a [`imrax.rheometry.problem.JointMisfit`][].
    """
    records = list(records)
    if not records:
        raise ValueError("`records` must hold at least one RadiusData.")
    for i, d in enumerate(records):
        if not isinstance(d, RadiusData):
            raise ValueError(f"`records[{i}]` must be a RadiusData, got {type(d).__name__}.")
    models = list(model) if isinstance(model, (list, tuple)) else [model] * len(records)
    if len(models) != len(records):
        raise ValueError(
            f"`model` holds {len(models)} templates for {len(records)} records: "
            "give one template, or one per record."
        )
    for i, m in enumerate(models):
        if not isinstance(m, Bubble):
            raise ValueError(
                f"`model` must be an imrax.Bubble template (or one per record), "
                f"got {m!r}" + (f" at {i}." if len(models) > 1 else ".")
            )
    shared = tuple(canonical_name(n) for n in shared)
    local = tuple(canonical_name(n) for n in local)
    overlap = set(shared) & set(local)
    if overlap:
        raise ValueError(f"{sorted(overlap)} cannot be both shared and local.")
    if noise is not None:
        noise = np.broadcast_to(np.asarray(noise, dtype=np.float64), (len(records),))
        if not np.all(np.isfinite(noise) & (noise > 0)):
            raise ValueError(f"`noise` must be positive radii [m], got {noise!r}.")
    n = max(len(d) for d in records)
    if pad_to is not None:
        if pad_to < n:
            raise ValueError(f"`pad_to`={pad_to} is shorter than the longest record ({n}).")
        n = int(pad_to)
    dts = [float(np.median(np.diff(np.asarray(d.t)))) for d in records]
    misfits = []
    for i, d in enumerate(records):
        t_last = float(d.t[-1])
        p = pad_record(d, n)
        if noise is not None:
            scale = (float(d.R_max) / noise[i]) ** 2
            p = RadiusData(p.t, p.R, p.weights * scale, name=p.name, source=p.source)
        misfits.append(
            make_misfit(
                p,
                models[i],
                fit=shared + local,
                transforms=transforms,
                window=(None, t_last),
                offset_scale=float(np.median(dts)),
                rtol=rtol,
                atol=atol,
                max_steps=max_steps,
                solver=solver,
                penalty=penalty,
            )
        )
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *misfits)
    names = tuple(d.name or f"record {i}" for i, d in enumerate(records))
    return JointMisfit(
        stacked=stacked, shared=shared, local=local, names=names, n_records=len(records)
    )
