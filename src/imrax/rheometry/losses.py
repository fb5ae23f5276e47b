r"""The differentiable misfit between a simulated and a measured radius record.

For fitted parameters $x = f(z)$ (see [`imrax.rheometry.transforms`][]) and a time offset
$t_0$ (the simulation time of the record's $t = 0$; a nuisance parameter, fitted by
default), the residual of frame $i$ is

$$r_i(z) = \sqrt{w_i}\,\frac{R_\text{sim}(t_i + t_0; x) - R_i}{R_\text{scale}},$$

with $w_i$ the frame weight times the window mask and $R_\text{scale}$ the record's maximum
radius. The simulation runs from the start of the pulse to the end of the window,
$t_\text{win} + t_0$, and is sampled at $\mathrm{clip}(t_i + t_0, 0, t_\text{win} + t_0)$:
the window and the offset change values, never shapes, so moving them does not recompile.

Two differentiable versions exist, with the same values:

- [`imrax.rheometry.residuals`][]: plain AD through diffrax (reverse mode by recursive
  checkpointing), for `jax.grad` of [`imrax.rheometry.loss`][] (the optax path).
- [`imrax.rheometry.residuals_fwd`][]: a `custom_jvp` whose Jacobian is computed once per
  point by forward mode (`diffrax.ForwardMode`, one solve carrying $p$ tangents), so that a
  Gauss-Newton linearisation costs one Jacobian, and applying it is a matrix product.

A solve that fails (see [`imrax.RESULTS`][]) gives NaN radii after the failure; those
frames get the residual `penalty` (in units of $R_\text{scale}$) and zero derivative, so an
optimiser sees a bad point instead of a NaN.

Every execution is counted (host callbacks): [`imrax.rheometry.counts`][] returns how many
forward solves, forward-mode Jacobians and reverse-mode gradients have run.
"""

from __future__ import annotations

import collections

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _cache, _components
from .._bubble import Bubble
from .._parameters import parameter_names, with_parameters
from .._solve import simulate
from ..gel import QuadraticKelvinVoigt
from ..presets import preset
from .events import _window_weights
from .records import RadiusData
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


def gel_class(model):
    """The gel class of a model name (`"qlkv"`, `"nh"`, `"zener"`, ...: `imrax._components.GELS`)
    or of an `imrax.Bubble` template."""
    if isinstance(model, Bubble):
        return type(model.gel)
    return _components.gel_class(model)


def unreached_frames(residuals, weights, penalty) -> np.ndarray:
    """Host-side: the weighted frames whose residual is the penalty a solve that failed
    before the window's end leaves (same shape as `residuals`)."""
    r = np.abs(np.asarray(residuals, dtype=np.float64))
    w = np.asarray(weights, dtype=np.float64)
    return (w > 0) & np.isclose(r, np.sqrt(w) * float(penalty)) & (r > 0)


def default_parameters(bubble: Bubble) -> tuple[str, ...]:
    """The parameters fitted by default: the gel's declared ones
    ([`imrax.rheometry.losses.gel_parameters`][]), $R_0$ and the time offset."""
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

    def replace(self, **changes) -> Misfit:
        """A copy with some fields replaced."""
        return Misfit(**{**_fields(self), **changes})

    def with_window(self, window) -> Misfit:
        """The same problem with another window (see [`imrax.rheometry.make_misfit`][]);
        the window is applied to the frame weights, so the compiled code is reused."""
        w, t_win = _window_weights(RadiusData(self.t, self.R, self.base_weights), window)[:2]
        return self.replace(weights=w, t_window=t_win)

    # ---- model evaluation (traceable) -------------------------------------------------
    def bubble_and_offset(self, z):
        """The [`imrax.Bubble`][] and time offset [s] at unconstrained parameters `z`."""
        x = self.space.to_physical(z)
        t0 = x.pop("t_offset", self.offset)
        return with_parameters(self.bubble, **x), t0

    def trajectory(self, z, *, adjoint=None):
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

    def residuals_of_radius(self, R):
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
    fit=None,
    transforms: dict | None = None,
    window: str | float | tuple[float | None, float | None] | None = "first_collapse",
    offset=None,
    offset_scale=None,
    rtol: float = 1e-5,
    atol: float = 1e-7,
    max_steps: int = 20_000,
    solver=None,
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
            _components.gel_of(model, g.shear_modulus, g.stiffening, g.viscosity),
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


def residuals(z, misfit: Misfit):
    """Residual vector at unconstrained parameters `z`, shape `(n_frames,)`; plain AD
    (reverse mode through diffrax by recursive checkpointing)."""
    z = _count_gradient(jnp.asarray(z, dtype=float))
    r = _raw_residuals(z, misfit)
    _count("solves", r)
    return r


def loss(z, misfit: Misfit):
    r"""Half the sum of squared residuals, $\tfrac12\sum_i r_i^2$ (reverse-mode
    differentiable)."""
    r = residuals(z, misfit)
    return 0.5 * jnp.sum(r**2)


def value_and_jacobian(z, misfit: Misfit):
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


@eqx.filter_custom_jvp
def residuals_fwd(z, misfit: Misfit):
    """Same values as [`imrax.rheometry.residuals`][]; under `jax.jvp`, `jax.linearize`
    or `jax.jacfwd` the Jacobian comes from [`imrax.rheometry.value_and_jacobian`][]
    (forward mode, computed once per point)."""
    r = _raw_residuals(z, misfit)
    _count("solves", r)
    return r


@residuals_fwd.def_jvp
def _residuals_fwd_jvp(primals, tangents):
    z, misfit = primals
    tz, tm = tangents
    if any(leaf is not None for leaf in jax.tree_util.tree_leaves(tm)):
        raise NotImplementedError(
            "residuals_fwd only differentiates with respect to `z`, not the Misfit's arrays."
        )
    r, J = value_and_jacobian(z, misfit)
    t_out = jnp.zeros_like(r) if tz is None else J @ tz
    return r, t_out


def simulate_record(
    bubble: Bubble,
    t,
    *,
    offset=0.0,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_steps: int = 20_000,
    solver=None,
):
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
