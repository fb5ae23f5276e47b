r"""Events of a record: collapses, the peak, windows and padding.

Host-side (NumPy) functions of a [`imrax.rheometry.RadiusData`][] that find where things
happen in a record (its collapses, the time of its maximum radius) and cut or pad it
accordingly (the windows a misfit fits, the free-oscillation window of laser records,
zero-weight padding for records stacked in one program).
"""

import dataclasses
from typing import Any

import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .records import RadiusData, _positive_scalar

__all__ = [
    "collapse_times",
    "crop_free_oscillation",
    "data_peak_time",
    "FramePeak",
    "find_collapses",
    "frame_noise",
    "free_oscillation_record",
    "guess_equilibrium_radius",
    "pad_record",
    "peak_from_frames",
    "peak_window",
    "tail_radius",
    "window_label",
]


def find_collapses(data: RadiusData, *, depth: float = 0.5, prominence: float = 0.02) -> np.ndarray:
    r"""Find the collapses (local minima of $R$) after the maximum radius.

    Host-side, on the frames with a positive weight. A frame $i$ after the frame of
    $R_\max$ is a collapse when

    1. it is a local minimum: lower than the frame before and than the next frame that
       differs from it (a flat bottom counts once, at its first frame);
    2. it is deep: $R_i <$ `depth` $\cdot R_\max$ (rejects wiggles near the peak);
    3. it is separated from the previous collapse by a rebound: between the two, $R$
       rises at least `prominence` $\cdot R_\max$ above the higher of the two minima;
       otherwise the two are one collapse, placed at the lower one (rejects a noisy
       double bottom);
    4. it is followed by a rebound of at least `prominence` $\cdot R_\max$ (rejects a
       dip cut off by the end of the record).

    On the soft-PA record `A_E2_002` this gives rows 60, 84, 97, 110, 123, 134 as the
    first six collapses, the `tloc1..6` of its metadata.

    **Arguments:**

    - `data`: the record.
    - `depth`: the largest collapse radius, as a fraction of $R_\max$.
    - `prominence`: the smallest rebound between collapses, as a fraction of $R_\max$.

    **Returns:**

    The collapse frame indices into `data` (0-based, increasing), as a numpy int array.
    """
    depth = _positive_scalar(depth, "depth", "-")
    prominence = _positive_scalar(prominence, "prominence", "-")
    frames = np.flatnonzero(np.asarray(data.weights) > 0)
    R = np.asarray(data.R, dtype=np.float64)[frames]
    n = R.size
    i_max = int(np.argmax(R))
    R_max = R[i_max]
    rise = prominence * R_max

    candidates = []
    i = i_max + 1
    while i < n - 1:
        if R[i] < R[i - 1]:
            j = i
            while j + 1 < n and R[j + 1] == R[i]:
                j += 1
            if j + 1 < n and R[j + 1] > R[i] and R[i] < depth * R_max:
                candidates.append(i)
            i = j + 1
        else:
            i += 1

    kept: list[int] = []
    for c in candidates:
        if kept:
            k = kept[-1]
            rebound = R[k : c + 1].max() - max(R[k], R[c])
            if rebound < rise:
                if R[c] < R[k]:
                    kept[-1] = c
                continue
        kept.append(c)
    if kept and R[kept[-1] :].max() - R[kept[-1]] < rise:
        kept.pop()
    return frames[np.asarray(kept, dtype=np.int64)]


def crop_free_oscillation(
    data: RadiusData,
    n_collapses: int | None = None,
    t_after_max: float | None = None,
    *,
    depth: float = 0.5,
    prominence: float = 0.02,
) -> RadiusData:
    r"""Crop a laser-induced cavitation record to its free oscillation.

    The window rule: a laser-induced bubble is driven (by the plasma) while it grows, and
    oscillates freely from its maximum radius on. So the window starts at the frame of
    $R_\max$ (inclusive; frames before it are removed), and ends at the last frame, or

    - at the `n_collapses`-th collapse after $R_\max$ (inclusive), the collapses being
      found by [`imrax.rheometry.find_collapses`][] (local minima deeper than
      `depth`$\cdot R_\max$ and separated by rebounds of at least
      `prominence`$\cdot R_\max$); and/or
    - at time $t_{R_\max}$ + `t_after_max`,

    whichever comes first. Times are not shifted: use `.shift(-data.t_Rmax)` for that.

    **Arguments:**

    - `data`: the record.
    - `n_collapses`: how many collapses to keep (`1` fits the first collapse only);
        `None` for no limit.
    - `t_after_max`: the longest time kept after $R_\max$ [s]; `None` for no limit.
    - `depth`, `prominence`: passed to [`imrax.rheometry.find_collapses`][].

    **Returns:**

    The cropped [`imrax.rheometry.RadiusData`][].

    **Raises:**

    `ValueError` if `n_collapses` is not a positive integer or exceeds the number of
    collapses found, if `t_after_max` is not a positive finite number, or if fewer than 5
    valid frames remain.
    """
    t = np.asarray(data.t, dtype=np.float64)
    R_masked = np.where(np.asarray(data.weights) > 0, np.asarray(data.R), -np.inf)
    i_max = int(np.argmax(R_masked))
    keep = np.zeros(t.shape, dtype=bool)
    keep[i_max:] = True
    if n_collapses is not None:
        if (
            isinstance(n_collapses, bool)
            or not isinstance(n_collapses, (int, np.integer))
            or n_collapses < 1
        ):
            raise ValueError(
                f"`n_collapses` must be a positive integer or None, got {n_collapses!r}."
            )
        collapses = find_collapses(data, depth=depth, prominence=prominence)
        if n_collapses > collapses.size:
            raise ValueError(
                f"`n_collapses`={n_collapses} but only {collapses.size} collapse(s) were "
                f"found after R_max in {data._label()}: pass n_collapses <= "
                f"{collapses.size}, or loosen `depth` / `prominence`."
            )
        keep[int(collapses[n_collapses - 1]) + 1 :] = False
    if t_after_max is not None:
        dt = _positive_scalar(t_after_max, "t_after_max", "s")
        keep &= t <= t[i_max] + dt
    return data._subset(
        keep,
        f"crop_free_oscillation(n_collapses={n_collapses!r}, t_after_max={t_after_max!r})",
    )


# --------------------------------------------------------------------------------------
# Windows of a misfit


_COLLAPSE_WINDOWS = {"first_collapse": 1, "second_collapse": 2, "third_collapse": 3}


def collapse_times(data: RadiusData, *, depth: float = 0.5) -> np.ndarray:
    r"""Record times [s] of the collapses after $R_\max$.

    The collapses found by [`imrax.rheometry.find_collapses`][] (local minima followed by
    a rebound). When none is found but the radius falls below `depth` $\cdot R_\max$
    after the maximum, the record ends during the first collapse (a histotripsy bubble
    collapses to below the camera's resolution and is lost from view): the first
    collapse is then the frame of smallest radius after the maximum.
    """
    t = np.asarray(data.t, dtype=np.float64)
    coll = find_collapses(data, depth=depth)
    if coll.size:
        return t[coll]
    valid = np.flatnonzero(np.asarray(data.weights) > 0)
    R = np.asarray(data.R, dtype=np.float64)[valid]
    i_max = int(np.argmax(R))
    if i_max < R.size - 1:
        j = i_max + 1 + int(np.argmin(R[i_max + 1 :]))
        if R[j] < depth * R[i_max]:
            return t[valid[j]][None]
    return np.zeros(0)


def _named_window(data: RadiusData, window: str):
    t = np.asarray(data.t, dtype=np.float64)
    if window == "max_radius":
        t_max = float(data.t_Rmax)
        return t_max, f"growth up to R_max (t <= {t_max:.6g} s)"
    if window not in _COLLAPSE_WINDOWS:
        raise ValueError(
            f"`window`={window!r} is not known: use 'max_radius', 'first_collapse', "
            "'second_collapse', 'third_collapse', 'all', a time t_max [s] or a pair "
            "(t_min, t_max)."
        )
    k = _COLLAPSE_WINDOWS[window]
    tc = collapse_times(data)
    if tc.size < k:
        raise ValueError(
            f"`window`={window!r}: only {tc.size} collapse(s) found in {data._label()} "
            f"(frames span t = {t[0]:g} .. {t[-1]:g} s); pass window='all' or an explicit "
            "(t_min, t_max)."
        )
    t_max = float(tc[k - 1])
    return t_max, f"up to collapse {k} (t <= {t_max:.6g} s)"


def window_label(misfit: Any) -> str:
    """A short description of the misfit's window, e.g. `'t <= 2.53e-05 s (49 frames)'`."""
    return f"t <= {float(misfit.t_window):.6g} s ({misfit.n_frames} frames)"


def _window_weights(data: RadiusData, window):
    """Window mask times the record's weights, the window end, and a label."""
    t = np.asarray(data.t, dtype=np.float64)
    w = np.asarray(data.weights, dtype=np.float64)
    t_min, t_max = -np.inf, np.inf
    if window is None or window == "all":
        label = "all frames"
    elif isinstance(window, str):
        t_max, label = _named_window(data, window)
    elif np.ndim(window) == 0:
        t_max = float(window)
        label = f"t <= {t_max:.6g} s"
    else:
        if len(window) != 2:
            raise ValueError(f"`window` must be a pair (t_min, t_max), got {window!r}.")
        t_min = -np.inf if window[0] is None else float(window[0])
        t_max = np.inf if window[1] is None else float(window[1])
        label = f"{t_min:.6g} <= t <= {t_max:.6g} s"
    mask = (t >= t_min) & (t <= t_max)
    n = int(np.count_nonzero(mask & (w > 0)))
    if n < 5:
        raise ValueError(
            f"the window ({label}) holds {n} frame(s) with a positive weight; at least 5 "
            "are needed: widen the window."
        )
    t_win = float(np.max(t[mask]))
    return jnp.asarray(np.where(mask, w, 0.0)), jnp.asarray(t_win), label


# --------------------------------------------------------------------------------------
# The free-oscillation window of laser records, and padding


def free_oscillation_record(
    data: RadiusData, n_collapses: int = 3, *, depth: float = 0.5, prominence: float = 0.02
) -> RadiusData:
    r"""Crop a LIC record to its free oscillation and put $t = 0$ at the frame of $R_\max$.

    The rule: keep the frames from the frame of $R_\max$ (inclusive) through the
    `n_collapses`-th collapse after it (inclusive), the collapses being those of
    [`imrax.rheometry.find_collapses`][] with `depth` and `prominence`; when fewer
    collapses are found, through the last one found; when none is found, the whole record
    after $R_\max$. See [`imrax.rheometry.crop_free_oscillation`][].

    **Arguments:**

    - `data`: the record (SI units).
    - `n_collapses`: the largest number of collapses kept (default 3).
    - `depth`, `prominence`: passed to the collapse finder.

    **Returns:** the cropped, shifted [`imrax.rheometry.RadiusData`][].
    """
    if (
        isinstance(n_collapses, bool)
        or not isinstance(n_collapses, (int, np.integer))
        or n_collapses < 1
    ):
        raise ValueError(f"`n_collapses` must be a positive integer, got {n_collapses!r}.")
    found = find_collapses(data, depth=depth, prominence=prominence).size
    k = min(int(n_collapses), found) if found else None
    out = crop_free_oscillation(data, n_collapses=k, depth=depth, prominence=prominence)
    return out.shift(-float(out.t_Rmax))


def tail_frames(data: RadiusData, fraction: float = 0.2) -> np.ndarray:
    r"""The radii [m] of the last `fraction` of the valid frames after $R_\max$ (at least
    3; empty when fewer than 3 frames follow $R_\max$)."""
    R = np.asarray(data.R, dtype=np.float64)
    w = np.asarray(data.weights) > 0
    i_max = int(np.argmax(np.where(w, R, -np.inf)))
    idx = np.flatnonzero(w & (np.arange(R.size) > i_max))
    if idx.size < 3:
        return np.zeros(0)
    return R[idx[-max(3, int(round(fraction * idx.size))) :]]


def guess_equilibrium_radius(data: RadiusData, fraction: float = 0.2) -> float:
    r"""A starting value for $R_{eq}$ [m]: the median radius over the last `fraction` of
    the frames after $R_\max$ (pass the whole record: its tail is closest to rest)."""
    tail = tail_frames(data, fraction)
    if tail.size == 0:
        R = np.asarray(data.R)
        return float(np.max(np.where(np.asarray(data.weights) > 0, R, -np.inf))) / 8.0
    return float(np.median(tail))


def pad_record(data: RadiusData, n: int) -> RadiusData:
    """Append zero-weight frames (at the last radius, one frame interval apart) up to `n`
    frames, so that records of different lengths can be stacked. Padded frames never
    count: they have zero weight and lie after the window's end."""
    m = len(data)
    if n < m:
        raise ValueError(f"cannot pad a record of {m} frames to {n}.")
    if n == m:
        return data
    t = np.asarray(data.t, dtype=np.float64)
    dt = float(np.median(np.diff(t)))
    t_pad = t[-1] + dt * np.arange(1, n - m + 1)
    return RadiusData(
        np.concatenate([t, t_pad]),
        np.concatenate([np.asarray(data.R), np.full(n - m, float(data.R[-1]))]),
        np.concatenate([np.asarray(data.weights), np.zeros(n - m)]),
        name=data.name,
        source=data.source,
    )


# --------------------------------------------------------------------------------------
# The peak from the frames around it


@dataclasses.dataclass(frozen=True)
class FramePeak:
    r"""The maximum radius of a record and its time, from the frames around the peak.

    **Fields:**

    - `t_peak`, `R_peak`: the vertex of the parabola through the frame of largest radius
      and its two neighbours [s], [m].
    - `t_se`, `R_se`: their standard errors, the frame noise `noise` propagated through
      the vertex (a parametric bootstrap, so that a peak whose curvature is barely above
      the noise gets the wide spread it has); `t_se` at most that of a uniform spread
      over `bracket` (a flat, noisy peak).
    - `t_systematic`, `R_systematic`: the quartic through the five frames around the peak
      minus the parabola (signed; 0 when fewer than five frames are there): how much the
      local model of the peak moves it.
    - `bracket`: `(t_before, t_after)`, the times of the frames either side of the frame
      of largest radius: the peak lies between them.
    - `t_frame`, `R_frame`: the frame of largest radius.
    - `noise`: the frame noise used [m] (given, or estimated from the record).
    """

    t_peak: float
    R_peak: float
    t_se: float
    R_se: float
    t_systematic: float
    R_systematic: float
    bracket: tuple[float, float]
    t_frame: float
    R_frame: float
    noise: float

    def as_dict(self) -> dict:
        return {
            "t_peak_s": self.t_peak,
            "t_peak_se_s": self.t_se,
            "R_peak_m": self.R_peak,
            "R_peak_se_m": self.R_se,
            "t_systematic_s": self.t_systematic,
            "R_systematic_m": self.R_systematic,
            "bracket_s": list(self.bracket),
            "t_frame_s": self.t_frame,
            "R_frame_m": self.R_frame,
            "noise_m": self.noise,
        }


def frame_noise(data: RadiusData) -> float:
    r"""A robust estimate of the radius noise of a record [m]: the median absolute third
    difference of the valid frames, scaled to a standard deviation for white noise
    ($\mathrm{Var}\,\Delta^3 R = 20\sigma^2$; the median ignores the collapses, where the
    signal's own third difference is large)."""
    R = np.asarray(data.R, dtype=np.float64)[np.asarray(data.weights) > 0]
    if R.size < 8:
        return 0.0
    d3 = np.diff(R, 3)
    return float(1.4826 * np.median(np.abs(d3)) / np.sqrt(20.0))


def _vertex(t, R):
    """Vertex (time, value) of the parabola through three points."""
    c2, c1, c0 = np.polyfit(t, R, 2)
    if c2 >= 0:  # not a maximum: the middle frame
        return float(t[1]), float(R[1])
    tv = -c1 / (2 * c2)
    return float(tv), float(c0 + c1 * tv + c2 * tv * tv)


def _vertex_spread(ts, Rs, sigma, n_draws=4000):
    """Standard deviations of the vertex (time, radius) of the parabola through three
    frames whose radii carry independent noise `sigma`, by a parametric bootstrap about
    the observed radii; a draw without a maximum between the outer frames is put at the
    nearer end of that bracket."""
    if sigma <= 0:
        return 0.0, 0.0
    rng = np.random.default_rng(20261223)
    R = Rs[None, :] + sigma * rng.standard_normal((n_draws, 3))
    t = ts - ts[1]
    # coefficients of R = c0 + c1 t + c2 t^2 through the three points (Lagrange)
    d0, d1, d2 = (t[0] - t[1]) * (t[0] - t[2]), (t[1] - t[0]) * (t[1] - t[2]), (
        t[2] - t[0]) * (t[2] - t[1])  # fmt: skip
    c2 = R[:, 0] / d0 + R[:, 1] / d1 + R[:, 2] / d2
    c1 = -(R[:, 0] * (t[1] + t[2]) / d0 + R[:, 1] * (t[0] + t[2]) / d1
           + R[:, 2] * (t[0] + t[1]) / d2)  # fmt: skip
    c0 = R[:, 0] * t[1] * t[2] / d0 + R[:, 1] * t[0] * t[2] / d1 + R[:, 2] * t[0] * t[1] / d2
    with np.errstate(divide="ignore", invalid="ignore"):
        tv = np.where(c2 < 0, -c1 / (2 * c2), np.where(c1 > 0, t[2], t[0]))
    tv = np.clip(tv, t[0], t[2])
    Rv = c0 + c1 * tv + c2 * tv * tv
    return float(np.std(tv)), float(np.std(Rv))


def peak_from_frames(data: RadiusData, noise: float | None = None) -> FramePeak:
    r"""The peak of a record from the frames around its largest radius ([`FramePeak`][]).

    The parabola through the frame of largest radius and its two neighbours gives the
    peak's time and radius; its standard errors propagate `noise` (default
    [`imrax.rheometry.events.frame_noise`][] of the record) through the vertex formula;
    the quartic through five frames gives the systematic error of the local model. A
    peak in the first or last frame keeps that frame (its standard error half a frame
    interval over $\sqrt 3$).
    """
    t_all = np.asarray(data.t, dtype=np.float64)
    valid = np.flatnonzero(np.asarray(data.weights) > 0)
    t, R = t_all[valid], np.asarray(data.R, dtype=np.float64)[valid]
    i = int(np.argmax(R))
    sigma = frame_noise(data) if noise is None else float(noise)
    if i == 0 or i == R.size - 1:
        dt = float(np.median(np.diff(t)))
        lo = t[i - 1] if i > 0 else t[i]
        hi = t[i + 1] if i < R.size - 1 else t[i]
        return FramePeak(
            float(t[i]), float(R[i]), dt / (2 * np.sqrt(3)), sigma, 0.0, 0.0,
            (float(lo), float(hi)), float(t[i]), float(R[i]), sigma,
        )  # fmt: skip
    ts, Rs = t[i - 1 : i + 2], R[i - 1 : i + 2]
    tv, Rv = _vertex(ts, Rs)
    # the frame noise propagated through the vertex by a parametric bootstrap (fixed
    # seed): where the peak's curvature is not much above the noise, the first-order
    # propagation at the noisy curvature understates the spread several-fold
    t_se, R_se = _vertex_spread(ts, Rs, sigma)
    t_sys = R_sys = 0.0
    if 2 <= i <= R.size - 3:
        t5, R5 = t[i - 2 : i + 3], R[i - 2 : i + 3]
        c = np.polyfit(t5 - t[i], R5, 4)
        roots = np.roots(np.polyder(c))
        real = roots[np.abs(roots.imag) < 1e-12].real + t[i]
        inside = real[(real > t[i - 1]) & (real < t[i + 1])]
        if inside.size:
            tq = float(inside[np.argmax(np.polyval(c, inside - t[i]))])
            t_sys, R_sys = tq - tv, float(np.polyval(c, tq - t[i])) - Rv
    return FramePeak(
        tv, Rv, t_se, R_se, t_sys, R_sys, (float(t[i - 1]), float(t[i + 1])),
        float(t[i]), float(R[i]), sigma,
    )  # fmt: skip


def peak_window(data: RadiusData, n_collapses: int = 3, peak: FramePeak | None = None,
                *, depth: float=0.5, prominence: float=0.02) -> tuple[RadiusData, FramePeak]:  # fmt: skip
    r"""The free-oscillation window with $t = 0$ at the peak from the frames.

    As [`imrax.rheometry.events.free_oscillation_record`][], but the time origin is the
    peak's time `peak.t_peak` ([`peak_from_frames`][]) instead of the frame of largest
    radius, and a frame before the peak (the frame of largest radius, when the peak comes
    after it) is dropped: the model starts at rest at the peak.

    **Returns:** `(window, peak)`.
    """
    pk = peak_from_frames(data) if peak is None else peak
    win = free_oscillation_record(data, n_collapses, depth=depth, prominence=prominence)
    # free_oscillation_record puts t = 0 at the frame of largest radius
    moved = win.shift(pk.t_frame - pk.t_peak)
    keep = np.asarray(moved.t) >= -1e-15 * max(abs(pk.t_peak), 1.0)
    out = moved._subset(keep, "peak_window")
    t = np.array(out.t, dtype=np.float64)
    t[0] = max(t[0], 0.0)
    return RadiusData(t, out.R, out.weights, name=out.name, source=out.source), pk


def data_peak_time(t: ArrayLike, R: ArrayLike, w: ArrayLike) -> float:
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
    sel = sel[lo : hi + 1]
    if sel.size >= 5:
        tc = t[sel] - t[i]
        a, b, _ = np.polyfit(tc, R[sel], 2)
        if a < 0:
            tp = -b / (2 * a)
            if tc[0] <= tp <= tc[-1]:
                return float(t[i] + tp)
    return float(t[i])


def tail_radius(data: RadiusData, fraction: float = 0.2) -> tuple[float, float]:
    r"""$R_{eq}$ from a record's tail [m] and its standard error: the median of the last
    `fraction` of the frames after $R_\max$ ([`guess_equilibrium_radius`][]), and
    $1.2533\,s/\sqrt n$ with $s$ the tail's standard deviation (the median's standard
    error for normal scatter)."""
    tail = tail_frames(data, fraction)
    if tail.size == 0:
        raise ValueError(
            f"R_eq='tail' needs at least 3 frames after R_max in {data._label()}; pass R_eq=None "
            "(fitted) or a radius."
        )
    return float(np.median(tail)), float(1.2533 * np.std(tail, ddof=1) / np.sqrt(tail.size))
