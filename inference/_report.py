"""Shared printing and plotting for the real-data studies in `inference/` (not a package).

Each study prints a table (value, standard error, 95 % interval) and writes a figure of the
data against the fit, with the residuals, under `out/` (git-ignored) or `$IMRAX_OUT`.
"""

from __future__ import annotations

import json
import os
import pathlib
import sys

import numpy as np

#: Display units for the table.
_SCALE = {
    "Pa": (1e-3, "kPa"),
    "Pa s": (1.0, "Pa s"),
    "m": (1e6, "um"),
    "s": (1e6, "us"),
    "-": (1.0, "-"),
}


def out_dir() -> pathlib.Path:
    """The output folder: `$IMRAX_OUT`, else `out/` at the repository root."""
    env = os.environ.get("IMRAX_OUT")
    p = pathlib.Path(env) if env else pathlib.Path(__file__).resolve().parents[1] / "out"
    p.mkdir(parents=True, exist_ok=True)
    return p


def real_dir_or_exit():
    """`real_data_dir()`, or exit with a clear message when `../shared/data/real` is absent."""
    from imrax.rheometry import real_data_dir

    d = real_data_dir()
    if d is None:
        sys.exit(
            "real data not found: put `shared/data/real/` beside the repository (or set "
            "IMRAX_REAL_DATA); these studies read the files in place."
        )
    return d


def fmt_row(row) -> str:
    f, unit = _SCALE.get(row["unit"], (1.0, row["unit"]))
    rec = "" if row["record"] is None else f" [{row['record']}]"
    name = f"{row['label']}{rec}"
    return (
        f"  {name:<34s} {row['value'] * f:>11.4g} {row['se'] * f:>10.3g}   "
        f"[{row['lower'] * f:.4g}, {row['upper'] * f:.4g}] {unit}"
    )


def print_table(title: str, res, *, extra: str = "") -> None:
    """Print a fit's table: every parameter with its standard error and 95 % interval."""
    print(f"\n== {title}")
    print(f"  {'parameter':<34s} {'value':>11s} {'std.err':>10s}   95 % interval")
    for row in res.table():
        print(fmt_row(row))
    print(
        f"  frames {res.n_frames}, parameters {res.misfit.n_params}, residual sigma "
        f"{res.sigma:.4g}, iterations {res.n_steps}, wall {res.wall_time:.1f} s "
        f"(compile {res.compile_time:.1f} s); {res.message}"
    )
    if extra:
        print("  " + extra)


def save_json(name: str, payload) -> pathlib.Path:
    p = out_dir() / name
    p.write_text(json.dumps(payload, indent=1, default=float))
    return p


def plot_fit(res, path, *, title="", units_of_sigma=None):
    """Data (dots) and fitted model (line) per record, with residuals below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    K = res.misfit.n_records
    fig, axes = plt.subplots(
        2,
        K,
        figsize=(4.2 * K + 0.8, 5.6),
        squeeze=False,
        gridspec_kw={"height_ratios": [3, 1.3]},
        sharex="col",
    )
    for k in range(K):
        m = res.misfit.record(k)
        w = np.asarray(m.weights) > 0
        t = np.asarray(m.t)[w]
        R = np.asarray(m.R)[w]
        ts, Rs = res.simulated(k)
        ax = axes[0, k]
        ax.plot(t * 1e6, R * 1e6, "o", ms=3.5, color="k", label="data")
        ax.plot(ts * 1e6, Rs * 1e6, "-", color="C3", lw=1.2, label="fit")
        ax.set_title(res.misfit.names[k], fontsize=9)
        ax.set_ylabel("R [um]")
        r = np.asarray(res.residuals[k])[w]
        # residual in um: r * R_scale / sqrt(weight)
        sw = np.sqrt(np.asarray(m.weights)[w])
        r_um = r / sw * float(m.R_scale) * 1e6
        axes[1, k].axhline(0, color="0.6", lw=0.8)
        axes[1, k].plot(t * 1e6, r_um, "o-", ms=3, lw=0.6, color="C0")
        if units_of_sigma is not None:
            s = np.atleast_1d(units_of_sigma)[min(k, np.size(units_of_sigma) - 1)] * 1e6
            axes[1, k].fill_between(t * 1e6, -2 * s, 2 * s, color="C2", alpha=0.2, label="±2 noise")
            axes[1, k].legend(fontsize=7, loc="upper right")
        axes[1, k].set_xlabel("t - t(R_max frame) [us]")
        axes[1, k].set_ylabel("model - data [um]")
    axes[0, 0].legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def qlkv_from_nh(data, nh, *, transforms, grid_G, **kwargs):
    """The QLKV fit of a record whose NH fit is `nh`: the better (lower loss) of two fits,
    one from the NH optimum itself (alpha = 0, the NH model nested in QLKV, so the QLKV loss
    can be no worse than NH's) and one from a small grid about it (G in `grid_G`, alpha in
    {0, 0.03, 0.3}, mu x {1/1.5, 1, 1.5}). The wall time is the sum of both."""
    import equinox as eqx

    from imrax.rheometry.joint import fit_laser

    p = nh.sections()
    G, mu = p["shared"]["shear_modulus"], p["shared"]["viscosity"]
    nested = fit_laser(
        data,
        "qlkv",
        init={"shear_modulus": G, "stiffening": 0.0, "viscosity": mu},
        local_init=p["records"],
        grid=False,
        transforms=transforms,
        **kwargs,
    )
    gridded = fit_laser(
        data,
        "qlkv",
        transforms=transforms,
        grid={
            "shear_modulus": tuple(grid_G),
            "stiffening": (0.0, 0.03, 0.3),
            "viscosity": (mu / 1.5, mu, 1.5 * mu),
        },
        R_eq_init=p["records"][0]["R0"],
        **kwargs,
    )
    best, other = (nested, gridded) if nested.loss <= gridded.loss else (gridded, nested)
    which = "the NH optimum" if best is nested else "the grid about it"
    return eqx.tree_at(
        lambda r: (r.wall_time, r.message),
        best,
        (
            nested.wall_time + gridded.wall_time,
            best.message + f"; best start: {which} (other start's loss "
            f"{other.loss / best.loss:.4f} x)",
        ),
    )


def markdown_table(summary: dict) -> str:
    """A Markdown table (parameter, value, standard error, 95 % interval, unit) of a fit's
    `summary()` as saved by `save_json`, in the display units of `print_table`."""
    lines = ["| parameter | value | std. err. | 95 % interval | unit |", "|---|---|---|---|---|"]
    for row in summary["parameters"]:
        f, unit = _SCALE.get(row["unit"], (1.0, row["unit"]))
        rec = "" if row["record"] is None else f" [{row['record'].split('/')[-1]}]"
        lines.append(
            f"| {row['label']}{rec} | {row['value'] * f:.4g} | {row['se'] * f:.3g} | "
            f"[{row['lower'] * f:.4g}, {row['upper'] * f:.4g}] | {unit} |"
        )
    return "\n".join(lines)


def publish(names=None, *, colors: int = 64, max_bytes: int = 150_000) -> list:
    """Copy the studies' figures `out/real_*.png` to `docs/figs/` for `docs/real_data.md`,
    reduced to a `colors`-colour palette (the plots are line art) and, if still above
    `max_bytes`, downscaled until below. Returns the paths written."""
    from PIL import Image

    src = out_dir()
    dst = pathlib.Path(__file__).resolve().parents[1] / "docs" / "figs"
    dst.mkdir(parents=True, exist_ok=True)
    paths = sorted(src.glob("real_*.png")) if names is None else [src / n for n in names]
    written = []
    for p in paths:
        im = Image.open(p).convert("RGB")
        target = dst / p.name
        scale = 1.0
        while True:
            w, h = int(im.width * scale), int(im.height * scale)
            q = (im if scale == 1.0 else im.resize((w, h), Image.LANCZOS)).quantize(
                colors=colors, method=Image.Quantize.MEDIANCUT
            )
            q.save(target, optimize=True)
            if target.stat().st_size <= max_bytes or scale < 0.4:
                break
            scale *= 0.85
        written.append(target)
        print(f"{p.name}: {target.stat().st_size / 1e3:.0f} kB -> {target}")
    return written


if __name__ == "__main__":
    # `python inference/_report.py [name.png ...]`: copy figures to docs/figs
    publish(sys.argv[1:] or None)
