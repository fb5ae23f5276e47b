"""The result of a simulation."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._results import RESULTS, code_of, describe


class Trajectory(eqx.Module):
    r"""Bubble history returned by [`imrax.simulate`][], SI units.

    **Fields:**

    - `t`: save times [s], shape `(n,)`.
    - `R`, `Rdot`, `p_b`: radius [m], wall speed [m/s], gas pressure [Pa], shape `(n,)`.
    - `T`: gas temperature [K] at the nodes `y` (centre to wall), shape `(n, N + 1)`, or `None`
      for gas models without a temperature field.
    - `y`: the nodes $r/R$ of `T`, or `None`.
    - `bubble`: the [`imrax.Bubble`][] that was solved (so fields can use its gel and $R_0$).
    - `result`: an [`imrax.RESULTS`][] item; samples after a failure are NaN.
    - `t_final`: the time the solver reached [s].
    - `stats`: solver statistics (`num_steps`, `num_accepted_steps`, `num_rejected_steps`).
    - `steps`: `(t, R, Rdot)` at every accepted solver step (NaN-padded to `max_steps`), or
      `None` when `simulate(..., save_steps=False)`. Used to locate extrema precisely.
    - `gel_state`: the gel's state [SI] at the save times, shape `(n, gel.n_state)`, or
      `None` for a gel without state (Kelvin-Voigt).
    - `gas_state`: the gas model's extra state at the save times, as the solver holds it
      (shape `(n, gas.n_extra)`), or `None` for a gas without one (polytropic).
    """

    t: jnp.ndarray
    R: jnp.ndarray
    Rdot: jnp.ndarray
    p_b: jnp.ndarray
    T: jnp.ndarray | None
    y: jnp.ndarray | None
    bubble: eqx.Module
    result: RESULTS
    t_final: jnp.ndarray
    stats: dict
    steps: tuple | None = None
    gel_state: jnp.ndarray | None = None
    gas_state: jnp.ndarray | None = None

    # ---- outcome -------------------------------------------------------------------------
    @property
    def ok(self):
        """True when the integration reached `t_end` (boolean array under `vmap`)."""
        return self.result == RESULTS.successful

    @property
    def message(self) -> str:
        """Human-readable outcome (host side, concrete trajectories only)."""
        return describe(int(np.asarray(code_of(self.result))))

    def raise_if_failed(self) -> Trajectory:
        """Raise `RuntimeError` with the failure message unless the run succeeded."""
        if not bool(np.all(np.asarray(self.ok))):
            raise RuntimeError(
                f"imrax.simulate failed at t = {float(np.max(self.t_final)):.6g} s: {self.message}"
            )
        return self

    # ---- derived scalars (jittable) ------------------------------------------------------
    def _series(self, xp=jnp):
        """`(t, R, Rdot)` to search, and how many leading entries can be valid: the initial
        state, then the steps buffer (`max_steps` long: the accepted steps first, then
        padding). `xp`: `jax.numpy`, or `numpy` (host arrays, no program dispatched)."""
        conv = (lambda x: x) if xp is jnp else (lambda x: np.asarray(x, dtype=float))
        t, R, Rd = conv(self.t), conv(self.R), conv(self.Rdot)
        if self.steps is None:
            return (t, R, Rd), t.shape[0]
        n_valid = self.stats.get("num_accepted_steps") if isinstance(self.stats, dict) else None
        n = self.steps[0].shape[0]
        if n_valid is None:
            bound = n
        elif xp is jnp:
            bound = jnp.minimum(jnp.asarray(n_valid) + 1, n)
        else:
            bound = min(int(np.asarray(n_valid)) + 1, n)
        # the buffer starts at the first accepted step: the first save (t = 0 by default)
        # goes in front, where a bubble released at rest has its maximum; a save grid that
        # starts later puts a non-finite entry there, which the searches skip
        st, sR, sRd = (conv(x) for x in self.steps)
        first = t[..., :1] <= st[..., :1]
        t = xp.concatenate([xp.where(first, t[..., :1], st[..., :1]), st], axis=-1)
        R = xp.concatenate([xp.where(first, R[..., :1], xp.nan), sR], axis=-1)
        Rd = xp.concatenate([xp.where(first, Rd[..., :1], xp.nan), sRd], axis=-1)
        return (t, R, Rd), bound + 1

    def max_radius(self):
        """`(R_max, t_Rmax)`: the largest radius, located on the solver steps (or the save
        times when steps were not recorded) and refined by a cubic Hermite interpolant of
        `(R, Rdot)` within the step."""
        return self._extrema()[:2]

    def first_collapse(self):
        """`(R_min, t_collapse)`: the first local minimum of R after R_max (NaN when there is
        none inside the run), located and refined like `max_radius`."""
        return self._extrema()[2:]

    def _extrema(self):
        """`(R_max, t_Rmax, R_min, t_collapse)`, with one search for the maximum."""
        (t, R, Rd), bound = self._series()
        i_max = _first_argmax(R, bound)
        found, j = _first_local_min_after(R, i_max, bound)
        R_max, t_max = _refine_extremum(t, R, Rd, i_max, 1)
        Rm, tm = _refine_extremum(t, R, Rd, j, -1)
        return R_max, t_max, jnp.where(found, Rm, jnp.nan), jnp.where(found, tm, jnp.nan)

    def summary(self) -> dict:
        """Host-side dict: R_max, t_Rmax, first-collapse time and radius, outcome, steps."""
        Rmax, tmax, Rmin, tc = self._extrema_host()
        return {
            "R_max_m": float(Rmax),
            "t_Rmax_s": float(tmax),
            "t_collapse_s": float(tc),
            "R_collapse_m": float(Rmin),
            "result": self.message,
            "num_steps": int(self.stats["num_steps"]),
        }

    def _extrema_host(self):
        """`_extrema` of a concrete, unbatched trajectory in NumPy: the same searches and
        refinement, without compiling a program for them (0.9 s of a first `imrax simulate`,
        eager JAX ~2 s)."""
        (t, R, Rd), bound = self._series(np)
        n = R.shape[0]
        size = min(n, _BLOCK)
        # the blocks the jittable searches visit: [0, bound) rounded up to whole blocks
        stop = min(n, -(-int(bound) // size) * size)
        with np.errstate(all="ignore"):
            head = R[:stop]
            i_max = int(np.argmax(np.where(np.isfinite(head), head, -np.inf))) if stop else 0
            Rf = np.where(np.isfinite(R), R, np.inf)
            j = np.arange(i_max + 1, min(stop, n - 1))
            hit = j[(Rf[j] <= Rf[j - 1]) & (Rf[j] < Rf[j + 1])]
            R_max, t_max = _refine_extremum(t, R, Rd, i_max, 1, np)
            if hit.size == 0:
                return float(R_max), float(t_max), np.nan, np.nan
            Rm, tm = _refine_extremum(t, R, Rd, int(hit[0]), -1, np)
        return float(R_max), float(t_max), float(Rm), float(tm)


# The steps buffer is `max_steps` long (1e5 by default) while a run takes ~1e3 steps: the
# searches below visit only the leading `bound` entries, in blocks, so that their cost follows
# the steps taken (a full-length search was ~5 ms per member of a sweep at max_steps = 2e5).
_BLOCK = 512


def _blocks(x, bound):
    """Entries `[b * _BLOCK, (b + 1) * _BLOCK)` of `x` as a function of `b`, and the number
    of blocks covering `[0, bound)`, and the block size; short arrays are one block."""
    n = x.shape[0]
    size = min(n, _BLOCK)
    n_blocks = (jnp.asarray(bound, jnp.int32) + size - 1) // size

    def block(b, fill=jnp.inf):
        idx = jnp.asarray(b, jnp.int32) * size + jnp.arange(size, dtype=jnp.int32)
        return idx, jnp.take(x, idx, mode="fill", fill_value=fill)

    return block, n_blocks, size


def _first_argmax(R, bound):
    """`argmax` of the finite entries of `R[:bound]` (first occurrence; 0 when none)."""
    R = jax.lax.stop_gradient(R)
    block, n_blocks, _ = _blocks(R, bound)

    def body(b, carry):
        best, i_best = carry
        idx, v = block(b, fill=-jnp.inf)
        v = jnp.where(jnp.isfinite(v), v, -jnp.inf)
        k = jnp.argmax(v)
        better = v[k] > best
        return jnp.where(better, v[k], best), jnp.where(better, idx[k], i_best)

    init = (jnp.asarray(-jnp.inf, R.dtype), jnp.asarray(0, jnp.int32))
    return jax.lax.fori_loop(0, n_blocks, body, init)[1]


def _first_local_min_after(R_raw, i_max, bound):
    """`(found, j)`: the first `j > i_max`, `j < len(R) - 1`, with `R[j] <= R[j-1]` and
    `R[j] < R[j+1]` (non-finite entries count as +inf), searched in `[0, bound)`."""
    R_raw = jax.lax.stop_gradient(R_raw)
    n = R_raw.shape[0]
    R = jnp.where(jnp.isfinite(R_raw), R_raw, jnp.inf)
    block, n_blocks, size = _blocks(R, bound)

    def is_min(b):
        idx, v = block(b)
        prev = jnp.take(R, jnp.maximum(idx - 1, 0), mode="fill", fill_value=jnp.inf)
        nxt = jnp.take(R, idx + 1, mode="fill", fill_value=jnp.inf)
        hit = (idx > i_max) & (idx < n - 1) & (v <= prev) & (v < nxt)
        return jnp.any(hit), idx[jnp.argmax(hit)]

    def cond(carry):
        b, found, _ = carry
        return (~found) & (b < n_blocks)

    def body(carry):
        b, _, _ = carry
        found, j = is_min(b)
        return b + 1, found, j

    b0 = (jnp.asarray(i_max, jnp.int32) + 1) // size
    init = (b0, jnp.asarray(False), jnp.asarray(0, jnp.int32))
    _, found, j = jax.lax.while_loop(cond, body, init)
    return found, j


def _hermite_stationary(t0, t1, R0, R1, v0, v1, kind=1, xp=jnp):
    """Stationary point of the cubic Hermite interpolant on [t0, t1]; returns (s in [0,1], R).
    Where both stationary points lie in the step (one of them at an end where the velocity
    vanishes, as for a bubble released at rest), the maximum (`kind` 1) or the minimum
    (`kind` -1) of the two. `xp`: `jax.numpy`, or `numpy` on the host."""
    h = t1 - t0
    m0, m1 = v0 * h, v1 * h
    # p(s) = a s^3 + b s^2 + m0 s + R0
    a = 2 * R0 - 2 * R1 + m0 + m1
    b = -3 * R0 + 3 * R1 - 2 * m0 - m1
    # p'(s) = 3a s^2 + 2b s + m0 = 0
    qa, qb, qc = 3 * a, 2 * b, m0
    disc = qb**2 - 4 * qa * qc
    pos = disc > 0
    sq = xp.where(pos, xp.sqrt(xp.where(pos, disc, 1.0)), 0.0)  # no inf derivative at 0
    # Numerically stable roots.
    q = -0.5 * (qb + xp.where(qb >= 0, sq, -sq))
    safe_q = xp.where(q == 0, 1.0, q)
    safe_qa = xp.where(qa == 0, 1.0, qa)
    r1 = xp.where(qa == 0, -qc / xp.where(qb == 0, 1.0, qb), q / safe_qa)
    r2 = xp.where(q == 0, r1, qc / safe_q)
    in1 = (r1 >= 0) & (r1 <= 1)
    in2 = (r2 >= 0) & (r2 <= 1)

    def cubic(x):
        # at a finite stand-in where there is no root: a NaN here, even in a branch the
        # caller discards with `where`, would make the derivative NaN (0 * NaN)
        x = xp.where(xp.isfinite(x), x, 0.0)
        return a * x**3 + b * x**2 + m0 * x + R0

    p1, p2 = cubic(r1), cubic(r2)
    first = in1 & (~in2 | (kind * p1 >= kind * p2))
    s = xp.where(first, r1, xp.where(in2, r2, xp.nan))
    return s, xp.where(first, p1, xp.where(in2, p2, R0))


def _refine_extremum(t, R, Rd, i, kind=1, xp=jnp):
    """Refine the sampled maximum (`kind` 1) or minimum (-1) at index `i` using the sign
    change of Rdot."""
    n = t.shape[0]
    i = xp.clip(i, 0, n - 1)
    # The zero of Rdot lies in [i-1, i] or [i, i+1].
    lo_l, lo_r = xp.clip(i - 1, 0, n - 1), i
    hi_l, hi_r = i, xp.clip(i + 1, 0, n - 1)
    sl, pl = _hermite_stationary(t[lo_l], t[lo_r], R[lo_l], R[lo_r], Rd[lo_l], Rd[lo_r], kind, xp)
    sr, pr = _hermite_stationary(t[hi_l], t[hi_r], R[hi_l], R[hi_r], Rd[hi_l], Rd[hi_r], kind, xp)
    use_left = (Rd[i] * Rd[lo_l] <= 0) & xp.isfinite(sl) & (lo_l < lo_r)
    use_right = (Rd[i] * Rd[hi_r] <= 0) & xp.isfinite(sr) & (hi_l < hi_r)
    sl, sr = (xp.where(xp.isfinite(x), x, 0.0) for x in (sl, sr))  # finite derivatives
    t_ref = xp.where(
        use_left,
        t[lo_l] + sl * (t[lo_r] - t[lo_l]),
        xp.where(use_right, t[hi_l] + sr * (t[hi_r] - t[hi_l]), t[i]),
    )
    R_ref = xp.where(use_left, pl, xp.where(use_right, pr, R[i]))
    return R_ref, t_ref
