r"""Model comparison on one record (neo-Hookean vs QLKV), and plots of a fit.

For Gaussian residuals of unknown variance, with $n$ frames, $k$ fitted parameters (the
time offset included) plus the variance, and residual sum of squares $\mathrm{RSS}$:

$$\mathrm{AIC} = n\ln(\mathrm{RSS}/n) + 2(k+1), \qquad
  \mathrm{BIC} = n\ln(\mathrm{RSS}/n) + (k+1)\ln n,$$

up to a constant common to all models fitted to the same frames. Lower is better; a
difference above about 10 is decisive. The residuals are also summarised by their RMS, the
largest one and the lag-1 autocorrelation (near 0 for white measurement noise, near 1
when the model misses a systematic feature).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from .._extras import require_matplotlib


def information_criteria(fit: Any) -> dict:
    """AIC, BIC and residual diagnostics of one [`imrax.rheometry.FitResult`][]."""
    w = np.asarray(fit.misfit.weights)
    mask = w > 0
    r = np.asarray(fit.residuals)[mask]
    n = int(mask.sum())
    k = len(fit.names)
    rss = float(r @ r)
    scale = float(fit.misfit.R_scale)
    ll = -0.5 * n * (math.log(2 * math.pi * rss / n) + 1)
    rc = r - r.mean()
    lag1 = float(rc[1:] @ rc[:-1] / (rc @ rc)) if n > 2 and rc @ rc > 0 else 0.0
    return {
        "model": fit.misfit.model,
        "n": n,
        "k": k,
        "rss_m2": rss * scale**2,
        "rms_m": math.sqrt(rss / n) * scale,
        "max_abs_residual_m": float(np.max(np.abs(r))) * scale,
        "lag1_autocorrelation": lag1,
        "log_likelihood": ll,
        "aic": n * math.log(rss / n) + 2 * (k + 1),
        "bic": n * math.log(rss / n) + (k + 1) * math.log(n),
    }


def compare_models(fits: dict) -> dict:
    """Compare fits of several models to the same frames.

    **Arguments:**

    - `fits`: `{label: FitResult}`, all fitted to the same record and window.

    **Returns:** `{"models": {label: criteria}, "preferred_aic", "preferred_bic",
    "delta_aic": {label: AIC - min AIC}, "delta_bic": {...}}`.

    **Raises:** `ValueError` if the fits do not share their frames (same times, radii and
    weights): criteria of different data are not comparable.
    """
    if len(fits) < 2:
        raise ValueError("`fits` must hold at least two fits to compare.")
    ref = None
    for label, f in fits.items():
        key = (np.asarray(f.misfit.t), np.asarray(f.misfit.R), np.asarray(f.misfit.weights))
        if ref is None:
            ref = key
        elif not (
            key[0].shape == ref[0].shape and all(np.array_equal(a, b) for a, b in zip(key, ref))
        ):
            raise ValueError(
                f"fit {label!r} was made on other frames (record or window) than the first: "
                "refit both models on the same record with the same window."
            )
    crit = {label: information_criteria(f) for label, f in fits.items()}
    aic_min = min(c["aic"] for c in crit.values())
    bic_min = min(c["bic"] for c in crit.values())
    return {
        "models": crit,
        "delta_aic": {k: c["aic"] - aic_min for k, c in crit.items()},
        "delta_bic": {k: c["bic"] - bic_min for k, c in crit.items()},
        "preferred_aic": min(crit, key=lambda k: crit[k]["aic"]),
        "preferred_bic": min(crit, key=lambda k: crit[k]["bic"]),
    }


def format_comparison(cmp: dict) -> str:
    """A plain-text table of [`imrax.rheometry.compare_models`][]'s result."""
    lines = [
        f"{'model':<8} {'n':>4} {'k':>3} {'rms [um]':>9} {'lag-1':>7} {'AIC':>10} "
        f"{'dAIC':>8} {'BIC':>10} {'dBIC':>8}"
    ]
    for label, c in cmp["models"].items():
        lines.append(
            f"{label:<8} {c['n']:4d} {c['k']:3d} {c['rms_m'] * 1e6:9.3f} "
            f"{c['lag1_autocorrelation']:7.3f} {c['aic']:10.2f} {cmp['delta_aic'][label]:8.2f} "
            f"{c['bic']:10.2f} {cmp['delta_bic'][label]:8.2f}"
        )
    lines.append(f"preferred: {cmp['preferred_aic']} (AIC), {cmp['preferred_bic']} (BIC)")
    return "\n".join(lines)


def model_curve(fit: Any, *, n: int = 1500, margin: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """The fitted model's radius on a dense grid of the record's clock: `(t, R)` [s, m],
    from the record's first frame to shortly after the window's end (one forward solve)."""
    from .._solve import simulate

    m = fit.misfit
    bubble, t0 = m.bubble_and_offset(np.asarray(fit.z))
    t0 = float(t0)
    t = np.asarray(m.t)
    valid = np.asarray(m.base_weights) > 0
    t_lo = float(t[valid][0])
    t_hi = float(m.t_window)
    t_hi += margin * (t_hi - t_lo)
    t_rec = np.linspace(t_lo, t_hi, n)
    ts = np.clip(t_rec + t0, 0.0, None)
    tr = simulate(
        bubble,
        max(float(ts[-1]), 1e-9),
        ts=ts,
        rtol=m.rtol,
        atol=m.atol,
        max_steps=m.max_steps,
        solver=m.solver,
    )
    return t_rec, np.asarray(tr.R)


def plot_fit(
    fit: Any,
    path: str | os.PathLike | None = None,
    *,
    others: dict | None = None,
    title: str | None = None,
) -> Any:
    """Draw the record, the fitted model and the residuals (and optionally other fits).

    **Arguments:**

    - `fit`: the [`imrax.rheometry.FitResult`][].
    - `path`: image file to write (e.g. `fit.png`); `None` to only return the figure.
    - `others`: `{label: FitResult}` drawn as well (e.g. the other model).
    - `title`: figure title.

    **Returns:** the matplotlib figure.
    """
    matplotlib = require_matplotlib("imrax.rheometry.compare.plot_fit")

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fits = {fit.misfit.model: fit}
    fits.update(others or {})
    m = fit.misfit
    t = np.asarray(m.t)
    R = np.asarray(m.R)
    w_in = np.asarray(m.weights) > 0
    w_all = np.asarray(m.base_weights) > 0
    scale = float(m.R_scale)
    fig, (ax, axr) = plt.subplots(
        2, 1, figsize=(7, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1.3]}
    )
    ax.plot(t[w_in] * 1e6, R[w_in] * 1e6, "o", ms=3, color="k", label="data (fitted)")
    out = w_all & ~w_in
    if out.any():
        ax.plot(
            t[out] * 1e6,
            R[out] * 1e6,
            "o",
            ms=3,
            mfc="none",
            color="0.5",
            label="data (outside window)",
        )
    for label, f in fits.items():
        tc, Rc = model_curve(f)
        (line,) = ax.plot(tc * 1e6, Rc * 1e6, "-", lw=1.3, label=f"{label} fit")
        fw = np.asarray(f.misfit.weights) > 0
        axr.plot(
            np.asarray(f.misfit.t)[fw] * 1e6,
            np.asarray(f.residuals)[fw] * float(f.misfit.R_scale) * 1e6,
            ".-",
            lw=0.6,
            color=line.get_color(),
            label=label,
        )
    sig = fit.sigma * scale * 1e6
    axr.axhspan(-2 * sig, 2 * sig, color="0.9", zorder=0)
    axr.axhline(0, color="k", lw=0.6)
    ax.set_ylabel("R [um]")
    axr.set_ylabel("residual [um]")
    axr.set_xlabel("t [us] (record clock)")
    ax.legend(fontsize=8)
    ax.set_title(title or f"{fit.misfit.model} fit, {fit.n_frames} frames")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=130)
        plt.close(fig)
    return fig
