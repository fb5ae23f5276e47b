"""Shared printing and plotting for the real-data studies in `inference/` (not a package).

Each study prints a table (value, standard error, 95 % interval) and writes a figure of the
data against the fit, with the residuals, under `out/` (git-ignored) or `$IMRAX_OUT`.
"""

from __future__ import annotations

import json
import os
import pathlib
import sys

from imrax.rheometry.laser_report import SCALE as _SCALE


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
    """Data (dots) and fitted model (line) per record, with residuals below
    ([`imrax.rheometry.laser_report.plot_laser_fit`][])."""
    from imrax.rheometry.laser_report import plot_laser_fit

    return plot_laser_fit(res, path, title=title, noise=units_of_sigma)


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
