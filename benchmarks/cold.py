"""Cold start: what a user waits for when imrax is run as a command, one process each.

Paired in one run, alternating, each a fresh process timed from the outside (wall clock):

- `scipy`: `benchmarks/scipy_simulate.py`, the same scene written with SciPy (Radau,
  rtol 1e-6: R_max agrees with imrax's to the printed 4 decimals);
- `simulate_first`: `imrax simulate --preset agarose-0.3-qlkv --t-end 40e-6` with an empty
  program cache (traces, exports, compiles, solves);
- `simulate_second`: the same command again on that cache (loads, solves);
- `simulate_nocache`: the same command with `--no-cache` (what every run cost before);
- `fit_first`, `fit_second`: `imrax fit data/agarose-0.3-qlkv.csv --model qlkv` on an empty
  cache, then again (skipped by `--no-fit`).

Targets (issue 17): simulate_second <= 2x scipy; simulate_first <= 8 s; fit_second <= 20 s.
The printed numbers of every imrax run of a pair must be identical (checked).

    python benchmarks/cold.py --json out/cold.json [--repeats 3] [--no-fit]

Run it with nothing else on the machine (or say what ran beside it).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
PY = sys.executable
IMRAX = [PY, "-m", "imrax"]
SIM = ["simulate", "--preset", "agarose-0.3-qlkv", "--t-end", "40e-6"]
FIT = ["fit", os.path.join(ROOT, "data", "agarose-0.3-qlkv.csv"), "--model", "qlkv"]


def timed(cmd, env):
    t = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr[-2000:]}")
    return wall, p.stdout, p.stderr


_LOG = re.compile(
    r"Finished (tracing|jaxpr to MLIR module conversion|XLA compilation)"
    r" (?:of )?(.*?)(?: for jit)? in ([0-9.eE+-]+) sec"
)


def profile(cmd, env):
    """One untimed run with JAX_LOG_COMPILES=1: how many programs were traced, lowered and
    compiled by XLA, the seconds each phase took (nested traces counted once, at their
    outermost), and the costliest traces."""
    p = subprocess.run(
        cmd, env={**env, "JAX_LOG_COMPILES": "1"}, capture_output=True, text=True, cwd=ROOT
    )
    phases = {"tracing": [], "jaxpr to MLIR module conversion": [], "XLA compilation": []}
    for m in _LOG.finditer(p.stderr):
        phases[m.group(1)].append((m.group(2), float(m.group(3))))
    traces = sorted(phases["tracing"], key=lambda x: -x[1])
    return {
        "traced": len(traces),
        "lowered": len(phases["jaxpr to MLIR module conversion"]),
        "xla_compiled": len(phases["XLA compilation"]),
        "lowering_s": sum(t for _, t in phases["jaxpr to MLIR module conversion"]),
        "xla_compile_s": sum(t for _, t in phases["XLA compilation"]),
        "costliest_traces_s": [[n, round(t, 3)] for n, t in traces[:6]],
    }


def numbers(text, skip=("converged", "wrote")):
    """The lines of a command's report that carry results (not its timings)."""
    return [ln for ln in text.splitlines() if ln.strip() and not ln.startswith(skip)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-fit", action="store_true", help="skip the fit pair (~1 min each)")
    args = ap.parse_args(argv)

    base_env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("IMRAX_NO_CACHE", "IMRAX_CACHE_DIR", "EQX_ON_ERROR")
    }
    runs = {
        k: []
        for k in (
            "scipy",
            "simulate_first",
            "simulate_second",
            "simulate_nocache",
            "fit_first",
            "fit_second",
        )
    }
    checks = []
    tmp = tempfile.mkdtemp(prefix="imrax-cold-")
    try:
        for rep in range(args.repeats):
            cache = os.path.join(tmp, f"sim{rep}")
            env = {**base_env, "IMRAX_CACHE_DIR": cache}
            w, out_sp, _ = timed([PY, os.path.join(HERE, "scipy_simulate.py")], base_env)
            runs["scipy"].append(w)
            w, out1, err1 = timed(IMRAX + SIM, env)
            runs["simulate_first"].append(w)
            w, out2, err2 = timed(IMRAX + SIM, env)
            runs["simulate_second"].append(w)
            w, out0, _ = timed(IMRAX + ["--no-cache"] + SIM, env)
            runs["simulate_nocache"].append(w)
            same = numbers(out1) == numbers(out2) == numbers(out0)
            checks.append(
                {
                    "what": f"simulate rep {rep}: first, second and --no-cache print "
                    "the same numbers",
                    "ok": same,
                }
            )
            checks.append(
                {
                    "what": f"simulate rep {rep}: no cache warning",
                    "ok": "imrax.cache" not in err1 + err2,
                }
            )
            print(
                f"rep {rep}: scipy {runs['scipy'][-1]:.2f} s, simulate first "
                f"{runs['simulate_first'][-1]:.2f} s, second {runs['simulate_second'][-1]:.2f}"
                f" s, no cache {runs['simulate_nocache'][-1]:.2f} s",
                file=sys.stderr,
            )
            if rep == 0:
                print(out_sp + out2, file=sys.stderr)
        if not args.no_fit:
            for rep in range(max(1, args.repeats - 1)):
                env = {**base_env, "IMRAX_CACHE_DIR": os.path.join(tmp, f"fit{rep}")}
                w, f1, _ = timed(IMRAX + FIT, env)
                runs["fit_first"].append(w)
                w, f2, _ = timed(IMRAX + FIT, env)
                runs["fit_second"].append(w)
                checks.append(
                    {
                        "what": f"fit rep {rep}: first and second print the same estimates",
                        "ok": numbers(f1) == numbers(f2),
                    }
                )
                print(
                    f"fit rep {rep}: first {runs['fit_first'][-1]:.1f} s, second "
                    f"{runs['fit_second'][-1]:.1f} s",
                    file=sys.stderr,
                )
        # Where a command's time goes (untimed diagnostic runs): programs traced, lowered and
        # compiled, first process, second process, and without the cache.
        env = {**base_env, "IMRAX_CACHE_DIR": os.path.join(tmp, "profile")}
        programs = {
            "simulate_first": profile(IMRAX + SIM, env),
            "simulate_second": profile(IMRAX + SIM, env),
            "simulate_nocache": profile(IMRAX + ["--no-cache"] + SIM, env),
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    med = {k: statistics.median(v) for k, v in runs.items() if v}
    targets = [
        {
            "name": "simulate second process <= 2x SciPy script",
            "value": med["simulate_second"] / med["scipy"],
            "limit": 2.0,
        },
        {
            "name": "simulate first process (cache empty) <= 8 s",
            "value": med["simulate_first"],
            "limit": 8.0,
        },
    ]
    if "fit_second" in med:
        targets.append(
            {"name": "fit second process <= 20 s", "value": med["fit_second"], "limit": 20.0}
        )
    for t in targets:
        t["met"] = t["value"] <= t["limit"]
    report = {
        "benchmark": "cold",
        "runs_s": runs,
        "median_s": med,
        "ratios": {
            "simulate_second/scipy": med["simulate_second"] / med["scipy"],
            "simulate_first/scipy": med["simulate_first"] / med["scipy"],
            "simulate_nocache/simulate_second": med["simulate_nocache"] / med["simulate_second"],
        },
        "targets": targets,
        "checks": checks,
        "programs": programs,
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "python": sys.version.split()[0],
            "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
        },
    }
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            f.write(text)
    return 0 if all(c["ok"] for c in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
