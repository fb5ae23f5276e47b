"""Stability map of `imrax.simulate` at the extremes of its parameter space (issue 5).

Every cell is one scene (gas model, gel, nucleus radius R0, pulse amplitude p_A) run for
`t_end` = 200 us with the default solver settings. For each cell it records the outcome
(success, or the typed failure with the physical state where it happened), the steps, the
warm wall time and R_max, and checks the answer against

- a tighter-tolerance imrax run (`rtol=1e-9`, `atol=1e-11`), and
- the independent SciPy reference `tests/scipy_reference.py` (Radau, `rtol=1e-9`,
  `atol=1e-11`).

Usage:

    python benchmarks/stability.py --json OUT.json [--quick] [--png OUT.png]
        [--cache CACHE.json] [--no-reference]

`--quick` runs a 20-cell subset (3 to 6 minutes on 2 shared CPU cores, half of it
compilation); the full map is 224 cells (36 minutes cold, 10 with the reference cache). `--cache` stores the SciPy reference results (which do not depend on imrax), so
a rerun after changing imrax only repeats the imrax solves. The outcome classes, the
targets and what to do for each failure mode are described in `docs/stability.md`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import imrax  # noqa: E402

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(_HERE, "..", "tests"))

#: Gels as (G [Pa], alpha [-], mu [Pa s]). All run through the quadratic-law Kelvin-Voigt
#: class: neo-Hookean is its alpha = 0 case and a Newtonian liquid its G = 0 case (the same
#: J_E formula), so one compiled solver serves every gel.
GELS = {
    "water": (0.0, 0.0, 1e-3),
    "0.3%-NH": (9.1e3, 0.0, 0.077),
    "0.3%-QLKV": (0.44e3, 0.015, 0.079),
    "1.0%-NH": (31e3, 0.0, 0.15),
    "1.0%-QLKV": (7.5e3, 0.028, 0.15),
    "stiff": (100e3, 1.0, 0.15),
    "viscous": (0.0, 0.0, 1.0),
}
GASES = ("energy", "polytropic")
R0S = (0.05e-6, 0.5e-6, 5e-6, 50e-6)
AMPLITUDES = (-1e6, -6e6, -24e6, -60e6)
#: The quick subset: (gel, R0, amplitude), each run with both gases.
QUICK = (
    ("water", 0.05e-6, -60e6),
    ("water", 0.05e-6, -1e6),
    ("water", 50e-6, -60e6),
    ("0.3%-QLKV", 0.5e-6, -24e6),
    ("0.3%-NH", 0.05e-6, -24e6),
    ("1.0%-QLKV", 5e-6, -60e6),
    ("1.0%-NH", 0.5e-6, -1e6),
    ("stiff", 0.05e-6, -60e6),
    ("stiff", 50e-6, -1e6),
    ("viscous", 0.5e-6, -60e6),
)

T_END = 200e-6
N_SAVE = 20001  # 10 ns sampling over 200 us
N_POINTS = 25
DEFAULT = dict(rtol=1e-6, atol=1e-8, max_steps=100_000)  # what a user gets
TIGHT = dict(rtol=1e-9, atol=1e-11, max_steps=400_000)
REF_TOL = dict(rtol=1e-9, atol=1e-11)
REF_BUDGET_S = 300.0  # wall-clock budget of one SciPy reference solve
AGREE = 1e-3  # target: relative R_max difference


# ---------------------------------------------------------------------------------------
# Scenes and runs
# ---------------------------------------------------------------------------------------


def make_bubble(gas, gel, R0, amplitude):
    """The Table-I-style bubble of one cell (paper medium and pulse shape)."""
    G, alpha, mu = GELS[gel]
    b = imrax.preset("agarose-0.3-qlkv", gas=gas, n_points=N_POINTS)
    return imrax.with_parameters(
        b, R0=R0, amplitude=amplitude, shear_modulus=G, stiffening=alpha, viscosity=mu
    )


def _first_collapse_index(t, R):
    """Index of the first sampled local minimum of R after the global maximum, or None."""
    ok = np.isfinite(R)
    if ok.sum() < 3:
        return None
    i_max = int(np.nanargmax(R))
    for j in range(i_max + 1, len(R) - 1):
        if ok[j - 1] and ok[j] and ok[j + 1] and R[j] <= R[j - 1] and R[j] < R[j + 1]:
            return j
    return None


def _rebound_max(t, R, j):
    """Largest sampled radius after the first collapse (index `j`), NaN when none."""
    if j is None or j + 1 >= len(R) or not np.any(np.isfinite(R[j:])):
        return math.nan
    return float(np.nanmax(R[j:]))


def _rebound_after(R, j):
    """Relative rebound after the first sampled collapse: max R after it / R there - 1.

    An overdamped bubble (stiff or very viscous gel) creeps back to R0 with no rebound, and
    its "first local minimum" is a round-off wiggle whose time means nothing; a collapse
    is only called well defined when the bubble rebounds by more than 1 %.
    """
    if j is None or not np.any(np.isfinite(R[j:])):
        return math.nan
    return float(np.nanmax(R[j:]) / R[j] - 1.0)


def _count_collapses(R):
    """Number of sampled local minima of R below 1/2 of the preceding maximum."""
    R = R[np.isfinite(R)]
    n, run_max = 0, -np.inf
    for j in range(1, len(R) - 1):
        run_max = max(run_max, R[j])
        if R[j] <= R[j - 1] and R[j] < R[j + 1] and R[j] < 0.5 * run_max:
            n, run_max = n + 1, R[j]
    return n


def run_imrax(bubble, tol):
    """One `imrax.simulate` call: outcome, statistics, derived scalars, NaN checks."""
    tic = time.perf_counter()
    tr = imrax.simulate(bubble, T_END, n_save=N_SAVE, **tol)
    jax.block_until_ready(tr.R)
    wall = time.perf_counter() - tic
    t, R, p = np.asarray(tr.t), np.asarray(tr.R), np.asarray(tr.p_b)
    Rdot = np.asarray(tr.Rdot)
    T = None if tr.T is None else np.asarray(tr.T)
    ok = bool(tr.ok)
    code = list(imrax.RESULTS._name_to_item)[int(np.asarray(tr.result._value))]
    t_final = float(tr.t_final)
    valid = t <= t_final * (1 + 1e-12)
    finite = np.isfinite(R) & np.isfinite(Rdot) & np.isfinite(p)
    if T is not None:
        finite &= np.all(np.isfinite(T), axis=-1)
    positive = (R > 0) & (p > 0)
    if T is not None:
        positive &= np.all(T > 0, axis=-1)
    # Success must mean every sample finite and positive; a failure NaNs only what follows.
    bad_success = ok and not bool(np.all(finite & positive))
    bad_failure = (not ok) and not bool(np.all((finite & positive)[valid][:-1]))
    Rmax, tmax = (float(x) for x in tr.max_radius())
    Rmin, tc = (float(x) for x in tr.first_collapse())
    j = _first_collapse_index(t, R)
    out = dict(
        result=code,
        ok=ok,
        message=tr.message,
        t_final=t_final,
        num_steps=int(tr.stats["num_steps"]),
        num_accepted=int(tr.stats["num_accepted_steps"]),
        num_rejected=int(tr.stats["num_rejected_steps"]),
        wall_s=wall,
        R_max=Rmax,
        t_Rmax=tmax,
        t_collapse=tc,
        R_rebound_max=_rebound_max(t, R, j),
        rebound=_rebound_after(R, j),
        n_collapses=_count_collapses(R),
        T_max_sampled=None if T is None else float(np.nanmax(T)) if np.any(finite) else None,
        nan_with_success=bad_success,
        nan_before_failure=bad_failure,
    )
    return out, tr


def failure_state(bubble, t_final):
    """State (R, Rdot, p_b, T_max) at the failure time, from a rerun ending at `t_final`.

    The step sequence of the rerun is that of the failed run (only the saving changes), so
    its last sample is the state where the solver stopped; the last finite sample is used
    if the rerun stops a hair earlier.
    """
    tr = imrax.simulate(bubble, t_final, n_save=N_SAVE, **DEFAULT)
    R, Rd, p = np.asarray(tr.R), np.asarray(tr.Rdot), np.asarray(tr.p_b)
    good = np.where(np.isfinite(R) & np.isfinite(Rd) & np.isfinite(p))[0]
    if good.size == 0:
        return None
    i = int(good[-1])
    T = None if tr.T is None else np.asarray(tr.T)[i]
    return dict(
        t=float(np.asarray(tr.t)[i]),
        R=float(R[i]),
        Rdot=float(Rd[i]),
        p_b=float(p[i]),
        T_max=None if T is None else float(np.max(T)),
    )


def explain(cell, run, state):
    """One-line physical reason for a failed cell."""
    c = float(imrax.Medium().sound_speed)
    code = run["result"]
    if state is None:
        return f"{code} at t = {run['t_final'] * 1e6:.4g} us (no finite state to report)"
    R0 = cell["R0"]
    mach = state["Rdot"] / c
    where = (
        f"t = {state['t'] * 1e6:.5g} us, R = {state['R'] / R0:.3g} R0 "
        f"({state['R'] * 1e9:.3g} nm), Rdot = {mach:+.3g} c, p_b = {state['p_b']:.3g} Pa"
    )
    if state.get("T_max") is not None:
        where += f", T_max = {state['T_max']:.3g} K"
    after = f"after {run['n_collapses']} collapse(s)"
    violent = abs(mach) > 1 or state["R"] < 1e-2 * run["R_max"]
    if code == "step_size_collapse":
        what = "in a violent collapse" if violent else "away from a collapse"
        return (
            f"step size collapsed (below the float64 spacing of time, or Newton failure) "
            f"{what} ({where}); R_max before it = {run['R_max'] * 1e6:.4g} um"
        )
    if code == "max_steps_reached":
        kind = "during a violent collapse" if violent else "step budget spent"
        return f"max_steps {kind} {after} ({where})"
    if code == "supersonic_wall":
        return f"expanding wall reached the sound speed ({where})"
    if code == "temperature_invalid":
        return f"gas temperature out of range at a collapse ({where})"
    if code == "nonphysical_state":
        return f"non-finite state or R < 1e-4 R0 ({where})"
    return f"{code} ({where})"


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout()


def run_reference(cell, t_eval, cache):
    """SciPy reference at tight tolerance (cached by scene), within `REF_BUDGET_S`."""
    key = json.dumps(
        [
            cell["gas"],
            cell["gel"],
            cell["R0"],
            cell["amplitude"],
            T_END,
            N_POINTS,
            REF_TOL["rtol"],
            REF_TOL["atol"],
            len(t_eval),
        ]
    )
    if cache is not None and key in cache:
        return cache[key]
    from scipy_reference import solve_reference

    G, alpha, mu = GELS[cell["gel"]]
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, REF_BUDGET_S)
    tic = time.perf_counter()
    try:
        r = solve_reference(
            T_END,
            gas=cell["gas"],
            n_points=N_POINTS,
            G=G,
            alpha=alpha,
            mu=mu,
            R0=cell["R0"],
            p_A=cell["amplitude"],
            t_eval=t_eval,
            **REF_TOL,
        )
        R = np.asarray(r["R"])
        j = _first_collapse_index(t_eval, R)
        out = dict(
            success=bool(r["success"]),
            message=str(r["message"]),
            R_max=float(r["R_max"]),
            t_Rmax=float(r["t_Rmax"]),
            t_collapse=float(r["t_collapse"]),
            R_rebound_max=_rebound_max(t_eval, R, j),
            n_collapses=_count_collapses(R),
            nsteps=int(r["nsteps"]),
            wall_s=float(r["wall_time"]),
        )
    except _Timeout:
        out = dict(
            success=False,
            message=f"reference exceeded its {REF_BUDGET_S:g} s budget",
            R_max=math.nan,
            t_Rmax=math.nan,
            t_collapse=math.nan,
            R_rebound_max=math.nan,
            n_collapses=0,
            nsteps=0,
            wall_s=time.perf_counter() - tic,
        )
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    if cache is not None:
        cache[key] = out
    return out


def _rel(a, b):
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return math.nan
    return abs(a - b) / abs(b)


def run_cell(cell, cache, reference=True):
    bubble = make_bubble(cell["gas"], cell["gel"], cell["R0"], cell["amplitude"])
    run, tr = run_imrax(bubble, DEFAULT)
    if not run["ok"]:
        run["state_at_failure"] = failure_state(bubble, run["t_final"])
        run["reason"] = explain(cell, run, run["state_at_failure"])
    tight, _ = run_imrax(bubble, TIGHT)
    if not tight["ok"]:
        tight["reason"] = explain(cell, tight, None)
    out = dict(cell, imrax=run, tight=tight)
    out["vs_tight"] = dict(
        R_max=_rel(run["R_max"], tight["R_max"]),
        t_collapse=_rel(run["t_collapse"], tight["t_collapse"]),
        R_rebound_max=_rel(run["R_rebound_max"], tight["R_rebound_max"]),
    )
    if reference:
        ref = run_reference(cell, np.asarray(tr.t), cache)
        out["reference"] = ref
        out["vs_reference"] = dict(
            R_max=_rel(run["R_max"], ref["R_max"]),
            t_collapse=_rel(run["t_collapse"], ref["t_collapse"]),
            R_rebound_max=_rel(run["R_rebound_max"], ref["R_rebound_max"]),
            tight_R_max=_rel(tight["R_max"], ref["R_max"]),
        )
    # Inertial cavitation (R_max > 2 R0): only then is "the first collapse" well defined;
    # a sub-threshold bubble rings at ns periods that the 10 ns sampling cannot time.
    out["inertial"] = bool(run["R_max"] > 2 * cell["R0"])
    out["collapse_defined"] = bool(
        out["inertial"] and run["rebound"] > 1e-2 and tight["rebound"] > 1e-2
    )
    out["category"] = categorise(out)
    return out


def categorise(cell):
    """Outcome class used by the heat map and the summary (see docs/stability.md)."""
    run = cell["imrax"]
    if run["nan_with_success"] or run["nan_before_failure"]:
        return "NaN"
    if not run["ok"]:
        return run["result"]
    err = cell.get("vs_reference", {}).get("R_max", math.nan)
    ref_ok = cell.get("reference", {}).get("success", False)
    if ref_ok and not (err <= AGREE):
        return "success, R_max off"
    if not ref_ok and not (cell["vs_tight"]["R_max"] <= AGREE):
        return "success, R_max off"
    return "success"


# ---------------------------------------------------------------------------------------
# Summary and picture
# ---------------------------------------------------------------------------------------


def summarise(cells):
    n = len(cells)
    solved_ref = [c for c in cells if c.get("reference", {}).get("success")]
    passed = [c for c in solved_ref if c["imrax"]["ok"] and c["vs_reference"]["R_max"] <= AGREE]
    outcomes = {}
    for c in cells:
        outcomes[c["category"]] = outcomes.get(c["category"], 0) + 1
    failed = [c for c in cells if not c["imrax"]["ok"]]
    worst = sorted(
        (
            c
            for c in cells
            if c["imrax"]["ok"]
            and "vs_reference" in c
            and math.isfinite(c["vs_reference"]["R_max"])
        ),
        key=lambda c: -c["vs_reference"]["R_max"],
    )[:5]
    return dict(
        n_cells=n,
        outcomes=outcomes,
        nan_with_success=sum(c["imrax"]["nan_with_success"] for c in cells),
        failed_without_reason=sum(1 for c in failed if not c["imrax"].get("reason")),
        reference_solved=len(solved_ref),
        reference_solved_and_imrax_agrees=len(passed),
        target_fraction=(len(passed) / len(solved_ref)) if solved_ref else math.nan,
        target_met=bool(solved_ref) and len(passed) >= 0.95 * len(solved_ref),
        imrax_success_fraction=sum(c["imrax"]["ok"] for c in cells) / n if n else math.nan,
        failed_cells=[
            dict(
                label=label(c),
                result=c["imrax"]["result"],
                reason=c["imrax"].get("reason"),
                reference=c.get("reference", {}).get("message", "")[:120],
                R_max_err_vs_reference=c.get("vs_reference", {}).get("R_max"),
            )
            for c in failed
        ],
        worst_agreement=[
            dict(
                label=label(c),
                R_max_err=c["vs_reference"]["R_max"],
                t_collapse_err=c["vs_reference"]["t_collapse"],
                inertial=c["inertial"],
                R_max_err_vs_tight=c["vs_tight"]["R_max"],
            )
            for c in worst
        ],
        t_collapse_agreement=_worst(cells, "t_collapse"),
        rebound_agreement=_worst(cells, "R_rebound_max"),
        max_wall_s=max((c["imrax"]["wall_s"] for c in cells), default=math.nan),
        max_steps=max((c["imrax"]["num_steps"] for c in cells), default=0),
    )


def _worst(cells, key):
    """Median and worst relative difference of `key` against the reference, over the
    successful cells whose first collapse is well defined (see `_rebound_after`)."""
    rows = [
        (c["vs_reference"][key], c)
        for c in cells
        if c["imrax"]["ok"]
        and c.get("collapse_defined")
        and "vs_reference" in c
        and c["vs_reference"][key] is not None
        and math.isfinite(c["vs_reference"][key])
    ]
    if not rows:
        return None
    errs = np.array([e for e, _ in rows])
    e, c = max(rows, key=lambda r: r[0])
    return dict(n=len(rows), median=float(np.median(errs)), max=float(e), worst=label(c))


def label(c):
    return f"{c['gas']}/{c['gel']}/R0={c['R0'] * 1e6:g}um/pA={c['amplitude'] / 1e6:g}MPa"


COLOURS = {
    "success": "#4daf4a",
    "success, R_max off": "#ffd92f",
    "step_size_collapse": "#984ea3",
    "max_steps_reached": "#ff7f00",
    "supersonic_wall": "#377eb8",
    "temperature_invalid": "#e41a1c",
    "nonphysical_state": "#a65628",
    "other_failure": "#999999",
    "NaN": "#000000",
}


def plot(cells, path):
    """Heat map: rows (gel, R0), columns (gas, amplitude); colour = outcome, text =
    log10 of the relative R_max error against the SciPy reference (or the reason code)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    rows = [(g, r) for g in GELS for r in R0S if any(c["gel"] == g and c["R0"] == r for c in cells)]
    cols = [
        (s, a)
        for s in GASES
        for a in AMPLITUDES
        if any(c["gas"] == s and c["amplitude"] == a for c in cells)
    ]
    fig, ax = plt.subplots(figsize=(2.0 + 1.25 * len(cols), 1.2 + 0.36 * len(rows)))
    ax.set_xlim(0, len(cols))
    ax.set_ylim(len(rows), 0)
    short = {
        "step_size_collapse": "dt",
        "max_steps_reached": "steps",
        "supersonic_wall": "Mach1",
        "temperature_invalid": "T",
        "nonphysical_state": "state",
        "other_failure": "other",
        "NaN": "NaN",
    }
    for c in cells:
        i = rows.index((c["gel"], c["R0"]))
        j = cols.index((c["gas"], c["amplitude"]))
        cat = c["category"]
        ax.add_patch(plt.Rectangle((j, i), 1, 1, color=COLOURS.get(cat, "#cccccc"), ec="white"))
        err = c.get("vs_reference", {}).get("R_max", math.nan)
        ref_ok = c.get("reference", {}).get("success", False)
        if cat in short:
            txt = short[cat] + ("" if ref_ok else "*")
        elif math.isfinite(err):
            txt = f"{math.log10(max(err, 1e-16)):.0f}" + ("" if ref_ok else "*")
        else:
            txt = "-"
        ax.text(
            j + 0.5,
            i + 0.5,
            txt,
            ha="center",
            va="center",
            fontsize=7,
            color="white" if cat in ("NaN", "step_size_collapse") else "black",
        )
    ax.set_xticks(np.arange(len(cols)) + 0.5)
    ax.set_xticklabels([f"{s[:4]}\n{a / 1e6:g} MPa" for s, a in cols], fontsize=7)
    ax.set_yticks(np.arange(len(rows)) + 0.5)
    ax.set_yticklabels([f"{g} {r * 1e6:g} um" for g, r in rows], fontsize=7)
    for k in range(1, len(rows)):
        if rows[k][0] != rows[k - 1][0]:
            ax.axhline(k, color="k", lw=0.8)
    for k in range(1, len(cols)):
        if cols[k][0] != cols[k - 1][0]:
            ax.axvline(k, color="k", lw=0.8)
    present = sorted({c["category"] for c in cells}, key=list(COLOURS).index)
    ax.legend(
        handles=[Patch(color=COLOURS[k], label=k) for k in present],
        fontsize=7,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
    )
    ax.set_title(
        "imrax stability map (200 us, rtol 1e-6): colour = outcome,\n"
        "number = log10 |R_max - R_max,scipy| / R_max,scipy (* reference failed)",
        fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


# ---------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------


def cells_for(quick):
    if quick:
        spec = [(gas, g, r, a) for gas in GASES for (g, r, a) in QUICK]
    else:
        spec = [(gas, g, r, a) for gas in GASES for g in GELS for r in R0S for a in AMPLITUDES]
    return [dict(gas=gas, gel=g, R0=r, amplitude=a, t_end=T_END) for gas, g, r, a in spec]


def paper_case():
    """The 0.3 % QLKV case of the paper (Table I): R_max ~ 149.59 um, t_collapse ~ 25.62 us."""
    tr = imrax.simulate(imrax.preset("agarose-0.3-qlkv"), 40e-6)
    s = tr.summary()
    return dict(
        R_max_um=s["R_max_m"] * 1e6,
        t_collapse_us=s["t_collapse_s"] * 1e6,
        result=s["result"],
        num_steps=s["num_steps"],
    )


def warm_up():
    """Compile every (gas, tolerance) variant once, so the per-cell wall times are warm."""
    times = {}
    for gas in GASES:
        b = make_bubble(gas, "water", 1e-6, -1e6)
        for name, tol in (("default", DEFAULT), ("tight", TIGHT)):
            tic = time.perf_counter()
            tr = imrax.simulate(b, 1e-8, n_save=N_SAVE, **tol)
            jax.block_until_ready(tr.R)
            times[f"{gas}/{name}"] = time.perf_counter() - tic
    return times


def _clean(obj):
    """JSON-safe copy: NaN/inf become null, numpy scalars plain numbers."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", required=True, help="output JSON file")
    ap.add_argument("--quick", action="store_true", help="20-cell subset (3-6 min)")
    ap.add_argument("--png", help="heat-map PNG of the outcomes")
    ap.add_argument("--cache", help="JSON cache of the SciPy reference solves")
    ap.add_argument("--no-reference", action="store_true", help="skip the SciPy reference")
    ap.add_argument("--limit", type=int, help="run only the first LIMIT cells (development)")
    args = ap.parse_args(argv)

    cache = None
    if args.cache and os.path.exists(args.cache):
        with open(args.cache) as f:
            cache = json.load(f)
    elif args.cache:
        cache = {}
    tic = time.perf_counter()
    compile_s = warm_up()
    paper = paper_case()
    print(f"compile: {compile_s}\npaper case: {paper}", flush=True)
    cells = []
    for k, cell in enumerate(cells_for(args.quick)[: args.limit]):
        out = run_cell(cell, cache, reference=not args.no_reference)
        cells.append(out)
        r = out["imrax"]
        err = out.get("vs_reference", {}).get("R_max", math.nan)
        print(
            f"[{k + 1:3d}] {label(out):48s} {out['category']:20s} steps={r['num_steps']:6d} "
            f"wall={r['wall_s']:6.2f}s R_max={r['R_max'] * 1e6:9.4g}um "
            f"err_tight={out['vs_tight']['R_max']:.1e} err_ref={err:.1e}"
            + (f"\n      {r['reason']}" if not r["ok"] else ""),
            flush=True,
        )
        if cache is not None:
            with open(args.cache, "w") as f:
                json.dump(cache, f)
    summary = summarise(cells)
    summary["total_wall_s"] = time.perf_counter() - tic
    result = dict(
        settings=dict(
            t_end=T_END,
            n_save=N_SAVE,
            n_points=N_POINTS,
            default=DEFAULT,
            tight=TIGHT,
            reference=REF_TOL,
            agree=AGREE,
            quick=args.quick,
            gels=GELS,
            jax=jax.__version__,
            imrax=imrax.__version__,
        ),
        compile_s=compile_s,
        paper_case=paper,
        summary=summary,
        cells=cells,
    )
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as f:
        json.dump(_clean(result), f, indent=1)
    if args.png:
        plot(cells, args.png)
    print(json.dumps({k: v for k, v in summary.items() if k not in ("failed_cells",)}, indent=1))
    for fc in summary["failed_cells"]:
        print(" FAILED", fc["label"], fc["result"], "-", fc["reason"])
    return 0 if (summary["nan_with_success"] == 0 and summary["failed_without_reason"] == 0) else 1


if __name__ == "__main__":
    sys.exit(main())
