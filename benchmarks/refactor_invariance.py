"""Before/after check of a refactor: the user-visible fits of one checkout, as JSON, and a
field-by-field comparison of two such folders.

`run` calls the `imrax fit` command of the checkout whose `src/` is given (as
`python -m imrax`, with `PYTHONPATH` at that `src/`, so that the checkout's own code runs) on:

- the Table I single-record fits (`data/agarose-*.csv`, the model each record was made with);
- the four synthetic series of `data/series/` (their manifests);
- the stiff-PA laser record of Estrada et al. (2018), `--scene laser --model nh` (skipped when
  the real-data folder is absent);
- the profile intervals of the 0.3 % QLKV record (`--uncertainty profile`).

Each writes `NAME.json` into the output folder (and `NAME.log`, its stdout and stderr).
`compare A B` reads the JSON files both folders have and reports, per file, the largest
relative difference of any number (`|a - b| / max(|a|, |b|)`), and every field whose strings,
structure or numbers differ by more than `--rtol` (default 1e-8). Timing fields and absolute
file paths are not compared.

```bash
python benchmarks/refactor_invariance.py run --src /work/wt-baseline/src --out out/before
python benchmarks/refactor_invariance.py run --src src --out out/after
python benchmarks/refactor_invariance.py compare out/before out/after
```
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
REAL = pathlib.Path(os.environ.get("IMRAX_REAL_DATA", "/work/shared/data/real"))

#: keys whose values depend on the machine's load or the checkout's location
IGNORED = {"wall_time_s", "compile_time_s", "wall_time", "compile_time", "data", "file"}


def cases(data: pathlib.Path) -> dict[str, list[str]]:
    """`{name: imrax fit arguments}` of every check."""
    out: dict[str, list[str]] = {}
    for conc in ("0.3", "1.0"):
        for model in ("nh", "qlkv"):
            out[f"single-{conc}-{model}"] = [
                str(data / f"agarose-{conc}-{model}.csv"),
                "--model",
                model,
            ]
    for conc in ("0.3", "1.0"):
        for model in ("nh", "qlkv"):
            name = f"agarose-{conc}-{model}"
            out[f"series-{conc}-{model}"] = [
                str(data / "series" / name / "manifest.csv"),
                "--model",
                model,
            ]
    stiff = REAL / "pa_estrada_2018" / "PAstiff_xy002_RofT.csv"
    if stiff.exists():
        out["laser-stiffpa-nh"] = [str(stiff), "--scene", "laser", "--model", "nh"]
    out["profile-0.3-qlkv"] = [
        str(data / "agarose-0.3-qlkv.csv"),
        "--model",
        "qlkv",
        "--uncertainty",
        "profile",
    ]
    return out


def run(src: pathlib.Path, out: pathlib.Path, only: list[str] | None) -> int:
    """Run every check with the code of `src`; returns the number that failed to run."""
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONPATH": str(src.resolve())}
    check = subprocess.run(
        [sys.executable, "-c", "import imrax; print(imrax.__file__)"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    where = pathlib.Path(check.stdout.strip()).resolve()
    if src.resolve() not in where.parents:
        raise SystemExit(f"imrax imports from {where}, not from {src}")
    print(f"imrax from {where}", flush=True)
    failed = 0
    for name, args in cases(ROOT / "data").items():
        if only and name not in only:
            continue
        target = out / f"{name}.json"
        cmd = [sys.executable, "-m", "imrax", "fit", *args, "--out", str(target), "--force"]
        t0 = time.perf_counter()
        with open(out / f"{name}.log", "w") as log:
            rc = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
        print(f"{name}: exit {rc}, {time.perf_counter() - t0:.0f} s", flush=True)
        if not target.exists():
            failed += 1
    return failed


def _walk(a, b, path, rtol, worst, diffs):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in IGNORED:
                continue
            if k not in a or k not in b:
                diffs.append(f"{path}.{k}: only in {'after' if k not in a else 'before'}")
                continue
            _walk(a[k], b[k], f"{path}.{k}", rtol, worst, diffs)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            diffs.append(f"{path}: length {len(a)} != {len(b)}")
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            _walk(x, y, f"{path}[{i}]", rtol, worst, diffs)
    elif isinstance(a, bool) or isinstance(b, bool):
        if a != b:
            diffs.append(f"{path}: {a!r} != {b!r}")
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)):
        scale = max(abs(a), abs(b))
        rel = 0.0 if a == b else (abs(a - b) / scale if math.isfinite(scale) else math.inf)
        worst[0] = max(worst[0], rel)
        if rel > rtol:
            diffs.append(f"{path}: {a!r} != {b!r} (rel {rel:.2e})")
    elif a != b:
        diffs.append(f"{path}: {a!r} != {b!r}")


def compare(before: pathlib.Path, after: pathlib.Path, rtol: float) -> int:
    """Print the largest relative difference per file; returns the number of files that
    differ beyond `rtol` (or are missing from one folder)."""
    bad = 0
    names = sorted({p.stem for p in before.glob("*.json")} | {p.stem for p in after.glob("*.json")})
    for name in names:
        pa, pb = before / f"{name}.json", after / f"{name}.json"
        if not (pa.exists() and pb.exists()):
            print(f"{name:<20} missing from {'before' if not pa.exists() else 'after'}")
            bad += 1
            continue
        worst = [0.0]
        diffs: list[str] = []
        _walk(json.loads(pa.read_text()), json.loads(pb.read_text()), "", rtol, worst, diffs)
        print(f"{name:<20} max rel diff {worst[0]:.3e}  {'OK' if not diffs else 'DIFFERS'}")
        for d in diffs[:40]:
            print(f"    {d}")
        bad += bool(diffs)
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the fits of one checkout")
    r.add_argument("--src", type=pathlib.Path, default=ROOT / "src", help="the checkout's src/")
    r.add_argument("--out", type=pathlib.Path, required=True, help="folder for the JSON files")
    r.add_argument("--only", help="comma-separated names of the checks to run")
    c = sub.add_parser("compare", help="compare two output folders")
    c.add_argument("before", type=pathlib.Path)
    c.add_argument("after", type=pathlib.Path)
    c.add_argument("--rtol", type=float, default=1e-8)
    args = ap.parse_args(argv)
    if args.command == "run":
        return int(run(args.src, args.out, args.only.split(",") if args.only else None) > 0)
    return int(compare(args.before, args.after, args.rtol) > 0)


if __name__ == "__main__":
    sys.exit(main())
