"""The tables of docs/performance.md, from one JSON of `benchmarks/run.py`.

    python benchmarks/perf_tables.py out/full.json > out/tables.md

Every number on that page comes from one run; this prints them as Markdown, so that the page
is regenerated, not retyped, after a new run.
"""

from __future__ import annotations

import argparse
import json
import sys

TARGET = 1e-4


def _g(x, digits=2):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if x == 0:
        return "0"
    return f"{x:.{digits}g}" if abs(x) < 1e-3 or abs(x) >= 1e4 else f"{x:.{digits + 1}g}"


def _table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def model_errors(rep):
    rows = []
    for r in rep["model_errors"]:
        T = r.get("T_peak")
        rows.append(
            [
                r["gel"],
                r["model"],
                _g(r["err_R"]),
                _g(r.get("err_Rmax")),
                _g(r.get("err_tc")),
                _g(r.get("err_R_collapse")),
                f"{T:.4g} ({r['T_peak_kind']})" if T else "-",
                _g(r.get("err_T_peak")),
            ]
        )
    return _table(
        "gel|model|err R(t)|err R_max|err t_collapse|err R_collapse|T_peak [K]|err T_peak".split(
            "|"
        ),
        rows,
    )


def _fastest(rows, key):
    """Per `key(row)`: the fastest successful row whose solver error meets the target (None
    when none does), and the successful row of smallest error."""
    best, closest = {}, {}
    for r in rows:
        k = key(r)
        best.setdefault(k, None)
        closest.setdefault(k, None)
        if not r["ok"]:
            continue
        err = r["solver_error"]["err_R"]
        if err <= TARGET and (best[k] is None or r["warm_cpu"] < best[k]["warm_cpu"]):
            best[k] = r
        if closest[k] is None or err < closest[k]["solver_error"]["err_R"]:
            closest[k] = r
    return best, closest


def best_configurations(rep):
    """Per gel x gas x solver: the fastest warm run whose solver error meets the target."""
    best, closest = _fastest(rep["imrax"], lambda r: (r["gel"], r["gas"], r["solver"]))
    first = {}
    for r in rep["imrax"]:
        if r["first_call_wall"] is not None:
            first[(r["gas"], r["solver"])] = r["first_call_wall"]
    rows = []
    for (gel, gas, solver), r in sorted(best.items()):
        if r is None:
            cl = closest[(gel, gas, solver)]
            note = (
                f"(none <= {TARGET:g}; best {_g(cl['solver_error']['err_R'])} at rtol "
                f"{cl['rtol']:g}, {cl['warm_cpu'] * 1e3:.1f} ms)"
                if cl
                else "(failed)"
            )
            rows.append([gel, gas, solver, note, "", "", "", "", "", "", ""])
            continue
        rows.append(
            [
                gel,
                gas,
                solver,
                f"{r['rtol']:g}",
                f"{r['atol']:g}",
                f"{r['warm_cpu'] * 1e3:.1f}",
                f"{r['warm_wall'] * 1e3:.1f}",
                r["steps"],
                _g(r["solver_error"]["err_R"]),
                _g(r["total_error"]["err_R"]),
                _g(first.get((gas, solver)), 2),
            ]
        )
    return _table(
        "gel|gas|solver|rtol|atol|warm CPU [ms]|warm wall [ms]|steps|solver err R(t)|total err R(t)|first call [s]".split(
            "|"
        ),
        rows,
    )


def scipy_best(rep):
    best, _ = _fastest(rep["scipy"], lambda r: (r["gel"], r["gas"], r["method"]))
    rows = []
    for (gel, gas, method), r in sorted(best.items()):
        if r is None:
            rows.append([gel, gas, method, f"none <= {TARGET:g}", "", "", "", "", ""])
            continue
        rows.append(
            [
                gel,
                gas,
                method,
                f"{r['rtol']:g}",
                f"{r['atol']:g}",
                f"{r['warm_cpu'] * 1e3:.1f}",
                f"{r['warm_wall'] * 1e3:.1f}",
                r["steps"],
                _g(r["solver_error"]["err_R"]),
            ]
        )
    return _table(
        ["gel", "gas", "method", "rtol", "atol", "CPU [ms]", "wall [ms]", "steps", "err R(t)"],
        rows,
    )


def gradients(rep):
    rows = []
    for r in rep["gradients"]:
        rows.append(
            [
                r["solver"],
                r["adjoint"],
                f"{r['solve_cpu'] * 1e3:.1f}",
                f"{r['grad_cpu'] * 1e3:.1f} ({r['grad_ratio_cpu']:.2f}x)",
                f"{r['jacfwd_cpu'] * 1e3:.1f} ({r['jacfwd_ratio_cpu']:.2f}x)",
                _g(r["grad_rel_error_vs_tight"]),
                _g(r["jacfwd_grad_rel_error_vs_tight"]),
            ]
        )
    return _table(
        "solver|reverse-mode adjoint|solve [ms]|gradient [ms] (/ solve)|forward Jacobian [ms] (/ solve)|gradient error|forward-Jacobian gradient error".split(
            "|"
        ),
        rows,
    )


def batches(rep):
    rows = []
    for r in rep["vmap"]:
        api = r.get("api")
        label = f"{r['gas']}, {r['solver']}" + (
            f", `imrax.sweep.run` (max_steps {r['max_steps']})" if api else ", `jax.vmap`"
        )
        rows.append(
            [
                label,
                r["batch"],
                f"{r['per_solve_cpu'] * 1e3:.2f}",
                f"{r['per_solve_over_single_cpu']:.3f}",
            ]
        )
    return _table(["gas, solver, API", "batch", "per solve CPU [ms]", "/ single solve"], rows)


def first_call(rep):
    rows = [
        [
            r["config"],
            f"{r['import_wall']:.2f}",
            f"{r['first_call_wall']:.2f}",
            f"{r['second_call_wall'] * 1e3:.0f}",
        ]
        for r in rep["first_call"]
    ]
    return _table(["configuration", "import [s]", "first simulate [s]", "second [ms]"], rows)


def targets(rep):
    rows = []
    for k, v in rep["targets"].items():
        m = v.get("measured")
        verdict = v.get("verdict", "")
        if v.get("note"):
            verdict += f"; {v['note']}"
        rows.append([k, _g(m, 3) if isinstance(m, float) else m, v.get("limit", "-"), verdict])
    return _table(["target", "measured", "limit", "verdict"], rows)


SECTIONS = {
    "model errors (each gas model against the energy equation at the largest N)": model_errors,
    "fastest warm solve at solver error <= 1e-4, per gel x gas x solver": best_configurations,
    "SciPy (tests/scipy_reference.py), fastest at error <= 1e-4": scipy_best,
    "gradients (0.3 % gel, energy gas N = 25, loss in G, alpha, mu, R0)": gradients,
    "batches": batches,
    "first call in a fresh process": first_call,
    "targets (benchmarks/README.md)": targets,
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json")
    args = ap.parse_args(argv)
    rep = json.load(open(args.json))
    env = rep["environment"]
    print(
        f"<!-- {args.json}: imrax {env['imrax']}, jax {env['jax']}, diffrax "
        f"{env['diffrax']}, XLA_FLAGS={env['xla_flags']!r}, cores {env['cpu_affinity']}, "
        f"load {env['load_average_start']} -> {env['load_average_end']}, "
        f"{rep['total_time_s']:.0f} s -->\n"
    )
    for title, fn in SECTIONS.items():
        try:
            body = fn(rep)
        except (KeyError, TypeError) as e:  # a section the run did not measure
            body = f"(not in this run: {type(e).__name__} {e})"
        print(f"### {title}\n\n{body}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
