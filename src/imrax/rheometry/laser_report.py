r"""Tables, numbers and figures of laser-cavitation fits (the `imrax fit --scene laser`
command and the real-record studies of `inference/`).

- [`laser_rows`][]: the parameter rows of a fit's JSON (value, se, rel_se, lower, upper, the
  start's systematic error where the start is held by the frames).
- [`format_laser_table`][]: the same as text, in display units.
- [`first_rebound`][]: the height of the first rebound in the data and in the fitted model.
- [`plot_laser_fit`][]: data and fit per record, with the residuals (matplotlib).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .events import find_collapses
from .records import RadiusData

if TYPE_CHECKING:
    from .result import FitResult

#: Display units of the table.
SCALE = {
    "Pa": (1e-3, "kPa"),
    "Pa s": (1.0, "Pa s"),
    "m": (1e6, "um"),
    "s": (1e6, "us"),
    "-": (1.0, "-"),
}


def laser_rows(summary: dict) -> list[dict]:
    """The parameter rows of a laser fit's `summary()`, each with `rel_se` = se/|value|
    (the histotripsy fit's JSON shape: name, label, value, se, rel_se, lower, upper)."""
    rows = []
    for row in summary["parameters"]:
        v = row["value"]
        rows.append({**row, "rel_se": abs(row["se"] / v) if v else None})
    return rows


def format_laser_table(summary: dict) -> str:
    """A text table of a laser fit's `summary()`: value, standard error (with, in brackets,
    the Laplace one alone where the start's uncertainty is added), 95 % interval and the
    start's systematic error."""
    held = summary.get("start") is not None and any(
        "start_systematic" in r for r in summary["parameters"]
    )
    head = f"  {'parameter':<24s} {'value':>10s} {'std.err':>10s}   95 % interval"
    if held:
        head += "            start syst."
    lines = [head]
    for row in summary["parameters"]:
        f, unit = SCALE.get(row["unit"], (1.0, row["unit"]))
        rec = "" if row["record"] is None or summary.get("n_records", 2) == 1 else row["record"]
        name = f"{row['label']}{f' [{rec}]' if rec else ''}"
        line = (
            f"  {name:<24s} {row['value'] * f:>10.4g} {row['se'] * f:>10.3g}   "
            f"[{row['lower'] * f:.4g}, {row['upper'] * f:.4g}] {unit}"
        )
        if held and "start_systematic" in row:
            line += f"   {row['start_systematic'] * f:+.3g} {unit}"
        lines.append(line)
    if held:
        rule = summary["start"].get("rule")
        what = (
            "a quartic peak instead of the parabola's would cause"
            if rule == "frames"
            else "starting at the parabola's peak instead of the frame would cause"
        )
        lines.append(
            f"  (std.err includes the held values' uncertainty; 'start syst.' is the shift {what})"
        )
    return "\n".join(lines)


def _first_rebound(t, R, depth=0.5):
    d = RadiusData(np.asarray(t), np.asarray(R))
    c = find_collapses(d, depth=depth)
    if c.size == 0:
        return None, None
    i0 = int(c[0])
    stop = int(c[1]) if c.size > 1 else len(R)
    j = i0 + int(np.argmax(np.asarray(R)[i0:stop]))
    return float(np.asarray(R)[j]), float(np.asarray(t)[j])


def first_rebound(res: FitResult, k: int = 0) -> dict:
    """The first rebound's height [m] (the largest radius between the first and second
    collapses) in record `k`'s frames and in the fitted model, on the record's clock."""
    m = res.record(k)
    w = np.asarray(m.weights) > 0
    R_d, t_d = _first_rebound(np.asarray(m.t)[w], np.asarray(m.R)[w])
    ts, Rs = res.simulated(k, n=4001)
    R_m, t_m = _first_rebound(ts, Rs)
    return {"data_m": R_d, "model_m": R_m, "data_t_s": t_d, "model_t_s": t_m}


def plot_laser_fit(res: FitResult, path: Any, *, title: str = "", noise: Any = None) -> Any:
    """Data (dots) and fitted model (line) per record, with the residuals below; writes
    `path` and returns it."""
    from .._extras import require_matplotlib

    require_matplotlib("plot_laser_fit")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    K = res.n_records
    fig, axes = plt.subplots(
        2, K, figsize=(4.2 * K + 0.8, 5.6), squeeze=False,
        gridspec_kw={"height_ratios": [3, 1.3]}, sharex="col",
    )  # fmt: skip
    start = getattr(res, "start", None)
    xlabel = "t - t(peak) [us]" if start and start.get("rule") == "frames" else (
        "t - t(R_max frame) [us]"
    )  # fmt: skip
    for k in range(K):
        m = res.record(k)
        w = np.asarray(m.weights) > 0
        t, R = np.asarray(m.t)[w], np.asarray(m.R)[w]
        ts, Rs = res.simulated(k)
        ax = axes[0, k]
        ax.plot(t * 1e6, R * 1e6, "o", ms=3.5, color="k", label="data")
        ax.plot(ts * 1e6, Rs * 1e6, "-", color="C3", lw=1.2, label="fit")
        ax.set_title(res.record_names[k], fontsize=9)
        ax.set_ylabel("R [um]")
        r = np.atleast_2d(np.asarray(res.residuals))[k][w]
        r_um = r / np.sqrt(np.asarray(m.weights)[w]) * float(m.R_scale) * 1e6
        axes[1, k].axhline(0, color="0.6", lw=0.8)
        axes[1, k].plot(t * 1e6, r_um, "o-", ms=3, lw=0.6, color="C0")
        if noise is not None:
            s = float(np.atleast_1d(noise)[min(k, np.size(noise) - 1)]) * 1e6
            axes[1, k].fill_between(t * 1e6, -2 * s, 2 * s, color="C2", alpha=0.2,
                                    label="±2 noise")  # fmt: skip
            axes[1, k].legend(fontsize=7, loc="upper right")
        axes[1, k].set_xlabel(xlabel)
        axes[1, k].set_ylabel("model - data [um]")
    axes[0, 0].legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
