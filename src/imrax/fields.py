r"""Stress, strain and strain-rate fields in the gel around the bubble.

Pure post-processing of a [`imrax.Trajectory`][] (model.md section 6): nothing here re-solves
the bubble, and every function is a differentiable `jax.numpy` function of the trajectory's
`R(t)`, `Rdot(t)` and of its bubble's gel and stress-free radius $R_0$.

**Conventions.** The medium is incompressible, so the material point now at $r \ge R(t)$
started (when the bubble had its stress-free radius $R_0$) at

$$r_0(r, t) = \left(r^3 - R^3 + R_0^3\right)^{1/3}, \qquad
  r(r_0, t) = \left(r_0^3 + R^3 - R_0^3\right)^{1/3},$$

with hoop stretch $\lambda = r/r_0$. Stresses are the *radial deviatoric* stresses in Pa,
**positive in tension, negative in compression**:

- elastic $\tau^E_{rr}(\lambda)$ from the gel model (QLKV:
  $\tfrac{2G}{3}[1 + \alpha(\lambda^{-4} + 2\lambda^2 - 3)](\lambda^{-4} - \lambda^2)$),
- viscous $\tau^V_{rr} = -4\mu R^2\dot R/r^3$,
- total $\tau_{rr} = \tau^E_{rr} + \tau^V_{rr}$, hoop $\tau_{\theta\theta} = -\tau_{rr}/2$,
- Hencky radial strain $E_{rr} = -2\ln(r/r_0)$ and radial strain rate
  $\dot E_{rr} = -2R^2\dot R/r^3$ (the material derivative of $E_{rr}$ along a particle path).

"Compressive stress" below means $\max(-\tau_{rr}, 0)$ and "tensile stress"
$\max(\tau_{rr}, 0)$, both reported as positive numbers in Pa. Maxima over "the run" are
maxima over the trajectory's *saved samples* (so save densely where the peaks are, see
`imrax.paper.paper_times`); they are continuous, piecewise-smooth functions of the
parameters whose gradient is that of the sample that attains the maximum.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._checks import _concrete
from ._medium import PAPER_RAYLEIGH_CONSTANT
from ._medium import rayleigh_collapse_time as rayleigh_collapse_time

__all__ = [
    "PAPER_DISTANCES",
    "Fields",
    "PhaseDurations",
    "current_radius",
    "elastic_stress",
    "eulerian",
    "growth_onset",
    "hoop_stress",
    "lagrangian",
    "max_compressive_stress",
    "max_compressive_stress_by_origin",
    "max_tensile_stress",
    "path",
    "phase_durations",
    "radial_strain",
    "radial_strain_rate",
    "radial_stress",
    "rayleigh_collapse_time",
    "reference_radius",
    "stress_asymmetry",
    "time_of_max_compressive_stress",
    "time_of_max_tensile_stress",
    "transition_distance",
    "viscous_stress",
]

#: Starting distances of the Lagrangian particles shown in the paper [m].
PAPER_DISTANCES = (8e-6, 10e-6, 20e-6, 50e-6, 100e-6)


# ---------------------------------------------------------------------------------------
# Kinematics: the incompressible mapping between r and r0
# ---------------------------------------------------------------------------------------
def reference_radius(r: Any, R: Any, R0: Any) -> Any:
    r"""Reference (Lagrangian) radius $r_0 = (r^3 - R^3 + R_0^3)^{1/3}$ [m] of the material
    point now at `r` >= `R`.

    Evaluated as $R_0\,[1 + (r - R)(r^2 + rR + R^2)/R_0^3]^{1/3}$, which has no cancellation
    near the wall (where $r^3 - R^3 \ll R^3$) and gives $r_0 = R_0$ exactly at $r = R$.

    **Arguments:** `r` [m], `R` bubble radius [m], `R0` stress-free radius [m]; broadcastable.

    **Returns:** $r_0$ [m].
    """
    return R0 * jnp.cbrt(1.0 + (r - R) * (r * r + r * R + R * R) / R0**3)


def current_radius(r0: Any, R: Any, R0: Any) -> Any:
    r"""Current (Eulerian) radius $r = (r_0^3 + R^3 - R_0^3)^{1/3}$ [m] of the material point
    that started at `r0` >= `R0`: the inverse of [`imrax.fields.reference_radius`][].

    Evaluated as $R\,[1 + (r_0 - R_0)(r_0^2 + r_0R_0 + R_0^2)/R^3]^{1/3}$, so $r = R$ exactly
    at $r_0 = R_0$.

    **Arguments:** `r0` [m], `R` bubble radius [m], `R0` stress-free radius [m].

    **Returns:** $r$ [m].
    """
    return R * jnp.cbrt(1.0 + (r0 - R0) * (r0 * r0 + r0 * R0 + R0 * R0) / R**3)


# ---------------------------------------------------------------------------------------
# Pointwise fields
# ---------------------------------------------------------------------------------------
def elastic_stress(gel: Any, R0: Any, R: Any, r: Any) -> Any:
    r"""Elastic radial deviatoric stress $\tau^E_{rr}(\lambda)$ [Pa] at `r` >= `R`, with
    $\lambda = r/r_0(r)$ and the gel's own `elastic_stress`."""
    return gel.elastic_stress(r / reference_radius(r, R, R0))


def viscous_stress(gel: Any, R: Any, Rdot: Any, r: Any) -> Any:
    r"""Viscous radial deviatoric stress $\tau^V_{rr} = -4\mu R^2\dot R/r^3$ [Pa]."""
    return gel.viscous_stress(R, Rdot, r)


def radial_stress(gel: Any, R0: Any, R: Any, Rdot: Any, r: Any) -> Any:
    r"""Total radial deviatoric stress $\tau_{rr} = \tau^E_{rr} + \tau^V_{rr}$ [Pa]."""
    return elastic_stress(gel, R0, R, r) + viscous_stress(gel, R, Rdot, r)


def hoop_stress(gel: Any, R0: Any, R: Any, Rdot: Any, r: Any) -> Any:
    r"""Hoop deviatoric stress $\tau_{\theta\theta} = \tau_{\phi\phi} = -\tau_{rr}/2$ [Pa]
    (the deviator is traceless)."""
    return -0.5 * radial_stress(gel, R0, R, Rdot, r)


def radial_strain(R0: Any, R: Any, r: Any) -> Any:
    r"""Hencky (logarithmic) radial strain $E_{rr} = -2\ln(r/r_0)$ [-]: negative (radial
    compression) while the bubble is larger than $R_0$."""
    return -2.0 * jnp.log(r / reference_radius(r, R, R0))


def radial_strain_rate(R: Any, Rdot: Any, r: Any) -> Any:
    r"""Radial strain rate $\dot E_{rr} = -2R^2\dot R/r^3$ [1/s]."""
    return -2.0 * R**2 * Rdot / r**3


# ---------------------------------------------------------------------------------------
# Fields on grids
# ---------------------------------------------------------------------------------------
class Fields(eqx.Module):
    r"""Fields in the gel sampled on a `(time, position)` grid, SI units, shape `(n_t, n)`.

    **Fields:**

    - `t`: times [s], shape `(n_t,)`.
    - `r`: current radius $r$ [m] of each sample (a Lagrangian path for
      [`imrax.fields.lagrangian`][]).
    - `r0`: reference radius $r_0$ [m] of each sample.
    - `elastic_stress`, `viscous_stress`, `radial_stress` (total), `hoop_stress`: radial
      deviatoric stresses $\tau^E_{rr}$, $\tau^V_{rr}$, $\tau_{rr}$ and
      $\tau_{\theta\theta} = -\tau_{rr}/2$ [Pa], positive in tension.
    - `radial_strain`: Hencky radial strain $E_{rr} = -2\ln(r/r_0)$ [-].
    - `radial_strain_rate`: $\dot E_{rr} = -2R^2\dot R/r^3$ [1/s].
    - `valid`: `True` where the sample is in the gel ($r \ge R(t)$, finite trajectory);
      every other entry is NaN.
    """

    t: jnp.ndarray
    r: jnp.ndarray
    r0: jnp.ndarray
    elastic_stress: jnp.ndarray
    viscous_stress: jnp.ndarray
    radial_stress: jnp.ndarray
    hoop_stress: jnp.ndarray
    radial_strain: jnp.ndarray
    radial_strain_rate: jnp.ndarray
    valid: jnp.ndarray


def _gel_state(trajectory, finite):
    """The gel's state at the save times as `(n_t, 1, n_state)` (zeros where the trajectory
    is not finite; an empty last axis for a gel without state)."""
    gel = trajectory.bubble.gel
    n_t = trajectory.R.shape[0]
    if trajectory.gel_state is None:
        return jnp.zeros((n_t, 1, gel.n_state))
    s = trajectory.gel_state[:, None, :]
    return jnp.where(finite[..., None] & jnp.isfinite(s), s, 0.0)


def _fields(t, gel, R, Rdot, R0, state, r, r0, valid):
    lam = r / r0
    # each gel computes its own: local for Kelvin-Voigt, from its state for a memory gel
    tau_e, tau_v = gel.radial_stresses(R, Rdot, R0, state, r, lam)
    tau = tau_e + tau_v
    strain = -2.0 * jnp.log(lam)
    rate = radial_strain_rate(R, Rdot, r)
    nan = jnp.nan

    def m(x):
        return jnp.where(valid, x, nan)

    return Fields(
        t=t,
        r=m(r),
        r0=m(r0),
        elastic_stress=m(tau_e),
        viscous_stress=m(tau_v),
        radial_stress=m(tau),
        hoop_stress=m(-0.5 * tau),
        radial_strain=m(strain),
        radial_strain_rate=m(rate),
        valid=valid,
    )


def _broadcast(trajectory, x):
    x = jnp.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"positions must be a 1-D array, got shape {x.shape}.")
    R = trajectory.R[:, None]
    Rdot = trajectory.Rdot[:, None]
    return R, Rdot, x[None, :]


def eulerian(trajectory: Any, r: Any, *, from_wall: bool = False) -> Fields:
    r"""Fields on an Eulerian grid.

    **Arguments:**

    - `trajectory`: an [`imrax.Trajectory`][].
    - `r`: 1-D array of radii [m]. With `from_wall=False` (default) a fixed grid: samples
      inside the bubble ($r < R(t)$) are NaN and `valid` is `False` there (use it for
      $(r, t)$ maps). With `from_wall=True`, offsets $d \ge 0$ from the wall: the grid is
      $r = R(t) + d$, always in the gel.

    **Returns:** [`imrax.fields.Fields`][] of shape `(n_t, len(r))`.
    """
    bubble = trajectory.bubble
    R, Rdot, x = _broadcast(trajectory, r)
    rr = R + x if from_wall else x
    finite = jnp.isfinite(R) & jnp.isfinite(Rdot)
    valid = finite & (rr >= R)
    R_s = jnp.where(finite, R, bubble.R0)
    Rd_s = jnp.where(finite, Rdot, 0.0)
    r_s = jnp.where(valid, rr, R_s)  # keeps NaN/inf out of the gradients of masked entries
    r0 = reference_radius(r_s, R_s, bubble.R0)
    return _fields(
        trajectory.t,
        bubble.gel,
        R_s,
        Rd_s,
        bubble.R0,
        _gel_state(trajectory, finite),
        r_s,
        r0,
        valid,
    )


def path(trajectory: Any, r0: Any) -> Any:
    r"""Lagrangian paths $r(t) = (r_0^3 + R(t)^3 - R_0^3)^{1/3}$ [m], shape `(n_t, len(r0))`,
    of the particles that start at `r0` [m] (each >= $R_0$)."""
    bubble = trajectory.bubble
    R, _, x = _broadcast(trajectory, r0)
    _check_r0(x, bubble.R0)
    return current_radius(x, R, bubble.R0)


def _check_r0(r0, R0):
    c, cR = _concrete(r0), _concrete(R0)
    if c is not None and cR is not None and np.any(c < cR * (1 - 1e-12)):
        raise ValueError(
            f"starting distances r0 must be >= R0 = {float(cR):.4g} m (the bubble wall), "
            f"got min {float(np.min(c)):.4g} m."
        )


def lagrangian(trajectory: Any, r0: Any) -> Fields:
    r"""Fields along the Lagrangian paths of the particles that start at `r0`.

    **Arguments:**

    - `trajectory`: an [`imrax.Trajectory`][].
    - `r0`: 1-D array of starting (reference) distances from the bubble centre [m], each
      >= $R_0$ (the paper uses 8, 10, 20, 50 and 100 um, `PAPER_DISTANCES`).

    **Returns:** [`imrax.fields.Fields`][] of shape `(n_t, len(r0))`; `r` holds the paths
    $r(t) = (r_0^3 + R^3 - R_0^3)^{1/3}$.
    """
    bubble = trajectory.bubble
    R, Rdot, x = _broadcast(trajectory, r0)
    _check_r0(x, bubble.R0)
    finite = jnp.isfinite(R) & jnp.isfinite(Rdot)
    valid = jnp.broadcast_to(finite, (R.shape[0], x.shape[1]))
    R_s = jnp.where(finite, R, bubble.R0)
    Rd_s = jnp.where(finite, Rdot, 0.0)
    x_b = jnp.broadcast_to(x, valid.shape)
    r = current_radius(x_b, R_s, bubble.R0)
    return _fields(
        trajectory.t,
        bubble.gel,
        R_s,
        Rd_s,
        bubble.R0,
        _gel_state(trajectory, finite),
        r,
        x_b,
        valid,
    )


# ---------------------------------------------------------------------------------------
# Derived quantities along paths
# ---------------------------------------------------------------------------------------
_COMPONENTS = {"total": "radial_stress", "elastic": "elastic_stress", "viscous": "viscous_stress"}


def _component(fields, component):
    if component not in _COMPONENTS:
        raise ValueError(f"`component` must be one of {sorted(_COMPONENTS)}, got {component!r}.")
    return getattr(fields, _COMPONENTS[component])


def _masked(x, fill):
    return jnp.where(jnp.isfinite(x), x, fill)


def max_compressive_stress(trajectory: Any, r0: Any, *, component: str = "total") -> Any:
    r"""Largest compressive stress over the run felt by the particles starting at `r0`.

    $\sigma_c(r_0) = \max_k \max(-\tau(r(t_k; r_0), t_k), 0)$ over the saved samples $t_k$,
    where $\tau$ is the total $\tau_{rr}$ (`component="total"`), its elastic part
    $\tau^E_{rr}$ (`"elastic"`) or its viscous part $\tau^V_{rr}$ (`"viscous"`).

    **Arguments:** `trajectory`; `r0` 1-D starting distances [m]; `component`.

    **Returns:** $\sigma_c$ [Pa] (positive), shape `(len(r0),)`.
    """
    tau = _component(lagrangian(trajectory, r0), component)
    return jnp.maximum(jnp.max(_masked(-tau, -jnp.inf), axis=0), 0.0)


def max_tensile_stress(trajectory: Any, r0: Any, *, component: str = "total") -> Any:
    r"""Largest tensile stress over the run, $\max_k \max(\tau(t_k), 0)$ [Pa], along the
    paths starting at `r0` (see [`imrax.fields.max_compressive_stress`][])."""
    tau = _component(lagrangian(trajectory, r0), component)
    return jnp.maximum(jnp.max(_masked(tau, -jnp.inf), axis=0), 0.0)


def time_of_max_compressive_stress(trajectory: Any, r0: Any, *, component: str = "total") -> Any:
    """Saved time [s] at which [`imrax.fields.max_compressive_stress`][] is attained,
    shape `(len(r0),)`."""
    tau = _component(lagrangian(trajectory, r0), component)
    return trajectory.t[jnp.argmax(_masked(-tau, -jnp.inf), axis=0)]


def time_of_max_tensile_stress(trajectory: Any, r0: Any, *, component: str = "total") -> Any:
    """Saved time [s] at which [`imrax.fields.max_tensile_stress`][] is attained."""
    tau = _component(lagrangian(trajectory, r0), component)
    return trajectory.t[jnp.argmax(_masked(tau, -jnp.inf), axis=0)]


def max_compressive_stress_by_origin(trajectory: Any, r0: Any) -> Any:
    r"""Maximum compressive stress split by its origin: `(elastic, viscous)` [Pa].

    **Definition.** The elastic-origin maximum is the largest compressive *elastic* stress over
    the run, $\sigma^E_c(r_0) = \max_t[-\tau^E_{rr}]_+$, and the viscous-origin maximum the
    largest compressive *viscous* stress, $\sigma^V_c(r_0) = \max_t[-\tau^V_{rr}]_+$.

    Why this is the paper's split: $\tau^E_{rr}$ depends on the stretch alone, so (for a bubble
    larger than $R_0$) its compressive peak is at the maximum radius, where $\dot R = 0$ and the
    viscous part vanishes; $\tau^V_{rr} \propto -R^2\dot R$ is compressive only while the
    bubble grows, so its peak is at growth onset (or at the rebound right after a collapse),
    when the stretch, and with it $\tau^E_{rr}$, is still small. The maximum of the total
    compressive stress is therefore very nearly $\max(\sigma^E_c, \sigma^V_c)$, and the
    distance where the two cross is where the total curve changes slope. Unlike
    time-windowed maxima of the total stress this split is a continuous function of $r_0$
    and of the parameters, so its crossing can be found by bisection and differentiated.

    **Arguments:** `trajectory`; `r0` 1-D starting distances [m].

    **Returns:** `(sigma_E, sigma_V)`, each of shape `(len(r0),)`.
    """
    f = lagrangian(trajectory, r0)
    e = jnp.maximum(jnp.max(_masked(-f.elastic_stress, -jnp.inf), axis=0), 0.0)
    v = jnp.maximum(jnp.max(_masked(-f.viscous_stress, -jnp.inf), axis=0), 0.0)
    return e, v


def transition_distance(
    trajectory: Any,
    *,
    r0_min: float | None = None,
    r0_max: float = 1e-3,
    n_grid: int = 128,
    n_sub: int = 32,
    n_refine: int = 10,
) -> Any:
    r"""Elastic-to-viscous transition distance [m].

    **Definition.** The smallest starting distance $r_0^*$ in `[r0_min, r0_max]` at which the
    compressive stress of viscous origin first exceeds that of elastic origin, i.e. the first
    root, going outward, where $\ln\sigma^V_c(r_0) - \ln\sigma^E_c(r_0)$ (see
    [`imrax.fields.max_compressive_stress_by_origin`][]) changes sign from negative to
    non-negative.

    **Method.** The difference is evaluated on a geometric grid of `n_grid` distances to
    bracket the first sign change; the bracket is then refined `n_refine` times by
    multisection (the difference on `n_sub` points across the bracket, keep the first
    sub-interval with a sign change), shrinking it by a factor `n_sub - 1` each time. The
    function is continuous in $r_0$, so the result is a root of the difference to float64
    precision, not the nearest grid point. Pure `jax.numpy` with a fixed number of steps,
    so it works eagerly, under `jax.jit` and under `jax.vmap`.

    **Arguments:**

    - `trajectory`: an [`imrax.Trajectory`][].
    - `r0_min`: smallest distance searched [m]; default $2R_0$.
    - `r0_max`: largest distance searched [m]; default 1 mm.
    - `n_grid`, `n_sub`, `n_refine`: bracketing grid size, multisection points and rounds.

    **Returns:** $r_0^*$ [m], or NaN when there is no such crossing in the interval (viscous
    already dominant at `r0_min`, or elastic dominant throughout).
    """
    R0 = trajectory.bubble.R0
    lo = 2.0 * R0 if r0_min is None else jnp.asarray(r0_min, dtype=float)
    hi = jnp.asarray(r0_max, dtype=float)
    tiny = jnp.finfo(float).tiny

    def diff(log_r0):
        e, v = max_compressive_stress_by_origin(trajectory, jnp.exp(log_r0))
        return jnp.log(jnp.maximum(v, tiny)) - jnp.log(jnp.maximum(e, tiny))

    x = jnp.linspace(jnp.log(lo), jnp.log(hi), n_grid)
    d = diff(x)
    change = (d[:-1] < 0) & (d[1:] >= 0)
    found = jnp.any(change)
    i = jnp.argmax(change)
    a, b = x[i], x[i + 1]
    for _ in range(n_refine):
        xs = jnp.linspace(a, b, n_sub)
        ds = diff(xs)
        # First point at or above zero; ds[0] < 0 holds at the left end of every bracket.
        j = jnp.maximum(jnp.argmax(ds >= 0), 1)
        j = jnp.where(jnp.any(ds >= 0), j, n_sub - 1)
        a, b = xs[j - 1], xs[j]
    return jnp.where(found, jnp.exp(0.5 * (a + b)), jnp.nan)


# ---------------------------------------------------------------------------------------
# Growth and collapse
# ---------------------------------------------------------------------------------------


class PhaseDurations(eqx.Module):
    r"""Growth and collapse of the first cycle, SI units (see
    [`imrax.fields.phase_durations`][]).

    **Fields:** `R_max` [m]; `t_onset`, `t_max`, `t_collapse` [s]; `growth`
    $= t_{max} - t_{onset}$ and `collapse` $= t_{collapse} - t_{max}$ [s]; `ratio`
    $=$ collapse/growth; `rayleigh_time` $t_{Rc}$ [s]; `growth_scaled`, `collapse_scaled`
    (durations divided by $t_{Rc}$).
    """

    R_max: jnp.ndarray
    t_onset: jnp.ndarray
    t_max: jnp.ndarray
    t_collapse: jnp.ndarray
    growth: jnp.ndarray
    collapse: jnp.ndarray
    ratio: jnp.ndarray
    rayleigh_time: jnp.ndarray
    growth_scaled: jnp.ndarray
    collapse_scaled: jnp.ndarray


def growth_onset(trajectory: Any, *, onset_factor: float = 2.0) -> Any:
    r"""Growth-onset time [s]: the first time $R$ reaches `onset_factor` $\times R_0$,
    interpolated linearly in $\ln R$ between the saved samples (NaN if never reached)."""
    R0 = trajectory.bubble.R0
    lnR = jnp.log(_masked(trajectory.R, R0) / R0)
    target = jnp.log(onset_factor)
    above = lnR >= target
    j = jnp.argmax(above)
    jm = jnp.maximum(j - 1, 0)
    t, y = trajectory.t, lnR
    den = jnp.where(y[j] == y[jm], 1.0, y[j] - y[jm])
    s = jnp.clip((target - y[jm]) / den, 0.0, 1.0)
    tj = jnp.where(j == 0, t[0], t[jm] + s * (t[j] - t[jm]))
    return jnp.where(jnp.any(above), tj, jnp.nan)


def phase_durations(trajectory: Any, *, onset_factor: float = 2.0) -> PhaseDurations:
    r"""Growth and collapse durations of the first cycle and their ratio.

    **Definitions.** $t_{max}$, $R_{max}$: the maximum radius (`Trajectory.max_radius`,
    Hermite-refined); $t_{collapse}$: the first minimum of $R$ after it
    (`Trajectory.first_collapse`); $t_{onset}$: the first time $R \ge$
    `onset_factor` $R_0$ (see [`imrax.fields.growth_onset`][]). Growth lasts
    $t_{max} - t_{onset}$, collapse $t_{collapse} - t_{max}$, and both are also given in
    units of the Rayleigh collapse time $t_{Rc} = 0.915R_{max}\sqrt{\rho/P_0}$ (the paper's
    scaling, with radii scaled by $R_{max}$).

    **Returns:** a [`imrax.fields.PhaseDurations`][].
    """
    R_max, t_max, _, t_c = trajectory._extrema()
    t_on = growth_onset(trajectory, onset_factor=onset_factor)
    tr = rayleigh_collapse_time(R_max, trajectory.bubble.medium, constant=PAPER_RAYLEIGH_CONSTANT)
    growth = t_max - t_on
    collapse = t_c - t_max
    return PhaseDurations(
        R_max=R_max,
        t_onset=t_on,
        t_max=t_max,
        t_collapse=t_c,
        growth=growth,
        collapse=collapse,
        ratio=collapse / growth,
        rayleigh_time=tr,
        growth_scaled=growth / tr,
        collapse_scaled=collapse / tr,
    )


def stress_asymmetry(
    trajectory: Any,
    r0: Any = 10e-6,
    *,
    component: str = "total",
    n: int = 2001,
    onset_factor: float = 2.0,
) -> Any:
    r"""Growth/collapse asymmetry of the stress felt by the particle starting at `r0`.

    **Definition.** With $t_m$ the time of maximum radius and $S = \min(t_m - t_{onset},
    t_{collapse} - t_m)$ (see [`imrax.fields.phase_durations`][]), the mirror asymmetry of the
    stress $\tau(t)$ along the path about $t_m$ is

    $$A = \frac{\int_0^S |\tau(t_m + s) - \tau(t_m - s)|\,ds}
               {\int_0^S \left(|\tau(t_m + s)| + |\tau(t_m - s)|\right) ds} \in [0, 1],$$

    0 when the stress history is the mirror image of itself about $R_{max}$ (growth and
    collapse alike) and 1 when the two phases never overlap. $\tau$ is the total, elastic or
    viscous radial stress (`component`), linearly interpolated between saved samples and
    integrated with the trapezoid rule on `n` points.

    **Returns:** $A$ (scalar, dimensionless).
    """
    f = lagrangian(trajectory, jnp.asarray([r0], dtype=float))
    tau = _masked(_component(f, component)[:, 0], 0.0)
    ph = phase_durations(trajectory, onset_factor=onset_factor)
    S = jnp.minimum(ph.growth, ph.collapse)
    s = jnp.linspace(0.0, 1.0, n) * S
    up = jnp.interp(ph.t_max + s, trajectory.t, tau)
    down = jnp.interp(ph.t_max - s, trajectory.t, tau)
    num = jnp.trapezoid(jnp.abs(up - down), s)
    den = jnp.trapezoid(jnp.abs(up) + jnp.abs(down), s)
    return num / den
