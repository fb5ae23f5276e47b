"""Every MATLAB file of `shared/data/real/mat_formats_prime/` through imrax's readers, and
(with `--fit`) a short `imrax fit` of chosen ones (docs/formats.md).

    python benchmarks/mat_formats.py                      # the reading table (seconds)
    python benchmarks/mat_formats.py --fit FILE [FILE...] [-- FIT OPTIONS]

The reading table lists, per file: its MATLAB version, its layout, the records read and
their frames, R_max and frame spacing, or the reason it was refused. `--fit` runs `imrax
fit` once per file (a fresh process each, the program cache as the command uses it) with the
options after `--` and prints its exit status, wall time and verdict line.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np

from imrax.rheometry import matfiles
from imrax.rheometry.datasets import real_data_dir
from imrax.rheometry.inputs import load_records


def reading_table(folder) -> list[str]:
    rows = [
        "| file | MATLAB | layout | records | frames | R_max [um] | frame spacing [us] | outcome |"
    ]
    rows.append("|---|---|---|---|---|---|---|---|")
    for f in sorted(folder.rglob("*.mat")):
        name = f.relative_to(folder).as_posix()
        head = open(f, "rb").read(520)
        version = "v7.3" if matfiles._is_v73(head) else "v5"
        layout = matfiles.mat_layout(matfiles.read_mat(f)) or "none"
        try:
            recs = load_records(f)
        except ValueError as e:
            rows.append(f"| `{name}` | {version} | {layout} | 0 | | | | refused: {e} |")
            continue
        frames = [len(r) for r in recs]
        rmax = [float(r.R_max) * 1e6 for r in recs]
        dt = [float(np.median(np.diff(np.asarray(r.t)))) * 1e6 for r in recs]
        span = lambda v, p: f"{min(v):.{p}f}" if len(v) == 1 else f"{min(v):.{p}f}-{max(v):.{p}f}"
        rows.append(
            f"| `{name}` | {version} | {layout} | {len(recs)} | {span(frames, 0)} | "
            f"{span(rmax, 1)} | {span(dt, 4)} | read |"
        )
    return rows


def fit(files, options) -> None:
    for f in files:
        cmd = [sys.executable, "-m", "imrax", "fit", f, *options]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        verdict = next((ln for ln in p.stdout.splitlines() if ln.startswith("converged")), "")
        rows = [ln for ln in p.stdout.splitlines() if ln.strip().startswith(("G ", "mu ", "R0 "))]
        err = p.stderr.strip().splitlines()[-1] if p.returncode == 2 else ""
        print(f"{f}: rc {p.returncode}, {wall:.0f} s; {verdict} {err}")
        for r in rows:
            print("    " + r.strip())
        sys.stdout.flush()


def main() -> None:
    argv = sys.argv[1:]
    fit_options = []
    if "--" in argv:
        i = argv.index("--")
        argv, fit_options = argv[:i], argv[i + 1 :]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fit", nargs="+", metavar="FILE")
    args = p.parse_args(argv)
    base = real_data_dir()
    folder = None if base is None else base / "mat_formats_prime"
    if args.fit:
        fit(args.fit, fit_options)
        return
    if folder is None or not folder.is_dir():
        sys.exit("shared/data/real/mat_formats_prime is absent (set IMRAX_REAL_DATA)")
    print(f"load average {os.getloadavg()[0]:.1f}")
    print("\n".join(reading_table(folder)))


if __name__ == "__main__":
    main()
