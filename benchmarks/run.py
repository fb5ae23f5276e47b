"""imrax speed-accuracy benchmark (issue 8): one run, one scene, every peer in the same process.

Scene: the histotripsy pulse of Mancia et al. (2021) on the 0.3 % and 1 % agarose gels (QLKV,
Table I), Keller-Miksis wall, 0..40 us. For each gel the run measures

- imrax warm-solve and first-call times per gas model (energy equation at several N,
  polytropic, isothermal, the reduced-order `ReducedHeatTransfer`) and per solver (Rodas5P,
  Kvaerno3/4/5, and explicit Tsit5 where it can work) and tolerance;
- the error of each against a tight reference (R(t) on a common 2001-point grid, R_max, the
  first-collapse time): the solver error (against the same model solved tightly) and the
  total error (against the energy equation, the most resolved model run);
- the same equations solved by SciPy (BDF and Radau, `tests/scipy_reference.py`) in the
  same run, as the baseline; and PyIMR when an interpreter with it is given (`--pyimr`);
- reverse-mode gradient and forward-mode Jacobian (G, alpha, mu, R0) cost relative to a solve;
- vmap throughput per solve at batch 1, 16, 64, 256 (and `imrax.sweep.run` at 256);
- the first call in a fresh process and a recompilation check (a new parameter value must
  not retrace `imrax.simulate`);

then writes the JSON, a work-precision diagram (PNG), and prints the targets of issue 8 as
measured ratios.

Times: each warm time is the best of `--repeats` runs, as process CPU time (the primary
number: the machine is shared and CPU time is what the solve consumed) and as wall time.
SciPy's times are its integration CPU/wall times, measured the same way.

Usage:

    python benchmarks/run.py [--quick] --json OUT.json [--png OUT.png] [--pyimr PYTHON]

`--quick` (< 10 minutes on 2 shared cores) runs fewer tolerances and configurations.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import imrax  # noqa: E402
import imrax._solve as solve_mod  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

T_END = 40e-6
N_GRID = 2001
TS = np.linspace(0.0, T_END, N_GRID)
GELS = ("agarose-0.3-qlkv", "agarose-1.0-qlkv")
TARGET_ERR = 1e-4  # R error at which the solve-time target is compared
REF_TOL = dict(rtol=1e-10, atol=1e-12)
ATOL_FACTOR = 1e-2  # default atol = rtol * ATOL_FACTOR (the scans also try atol = rtol)
MAX_STEPS = 200_000


def log(*a):
    print(*a, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------
# Timing and errors
# --------------------------------------------------------------------------------------


def timed(fn, repeats):
    """(result, first_wall, first_cpu, best_wall, best_cpu) of `fn()` (blocks on outputs)."""
    w, c = time.perf_counter(), time.process_time()
    out = jax.block_until_ready(fn())
    first_w, first_c = time.perf_counter() - w, time.process_time() - c
    best_w = best_c = math.inf
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(fn())
        best_w = min(best_w, time.perf_counter() - w)
        best_c = min(best_c, time.process_time() - c)
    return out, first_w, first_c, best_w, best_c


def errors(R, R_max, t_c, ref):
    """R error on the grid (max |R - R_ref| / R_max_ref), R_max and collapse-time errors."""
    R = np.asarray(R, dtype=float)
    if not np.all(np.isfinite(R)):
        return dict(err_R=math.inf, err_Rmax=math.inf, err_tc=math.inf)
    return dict(
        err_R=float(np.max(np.abs(R - ref["R"])) / ref["R_max"]),
        err_Rmax=float(abs(R_max / ref["R_max"] - 1.0)),
        err_tc=float(abs(t_c - ref["t_collapse"]) / ref["t_collapse"]),
    )


def traj_summary(tr):
    R_max = float(tr.max_radius()[0])
    t_c = float(tr.first_collapse()[1])
    return np.asarray(tr.R), R_max, t_c


# --------------------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------------------


def gas_model(label):
    if label.startswith("energy-N"):
        return imrax.EnergyEquation(n_points=int(label.split("N")[1]))
    return {
        "polytropic": imrax.Polytropic(),
        "isothermal": imrax.Isothermal(),
        "reduced": imrax.ReducedHeatTransfer(),
    }[label]


def bubble(gel, gas_label, wall="km"):
    b = imrax.preset(gel, wall=wall)
    return eqx.tree_at(lambda x: x.gas, b, gas_model(gas_label))


def solver_of(name):
    if name == "Rodas5P-frozenJ":  # step Jacobian constant under autodiff (see Rodas5P)
        return imrax.Rodas5P(differentiate_jacobian=False)
    if name == "Rodas5P-denseJ":  # the step Jacobian from n products, not the coloured 8
        return imrax.Rodas5P(sparsity="dense")
    return imrax.Rodas5P() if name == "Rodas5P" else name


def simulate(b, solver, rtol, atol=None, **kw):
    atol = rtol * ATOL_FACTOR if atol is None else atol
    return imrax.simulate(
        b,
        T_END,
        ts=TS,
        solver=solver_of(solver),
        rtol=rtol,
        atol=atol,
        max_steps=kw.pop("max_steps", MAX_STEPS),
        **kw,
    )


def reference(gel, gas_label, wall="km"):
    tr = imrax.simulate(
        bubble(gel, gas_label, wall),
        T_END,
        ts=TS,
        solver=imrax.Rodas5P(),
        max_steps=MAX_STEPS,
        **REF_TOL,
    )
    assert bool(tr.ok), (gel, gas_label, tr.message)
    R, R_max, t_c = traj_summary(tr)
    out = dict(
        R=R,
        R_max=R_max,
        t_collapse=t_c,
        steps=int(tr.stats["num_steps"]),
        R_collapse=float(tr.first_collapse()[0]),
    )
    if tr.T is not None:
        # Gas temperature at the first collapse: a sub-nanosecond event, resolved by a second
        # tight solve saved densely (+-3 ns) around it (same save count: no new compile).
        near = imrax.simulate(
            tr.bubble,
            T_END,
            ts=np.linspace(t_c - 3e-9, t_c + 3e-9, N_GRID),
            solver=imrax.Rodas5P(),
            max_steps=MAX_STEPS,
            **REF_TOL,
        )
        T = np.asarray(near.T)
        out["T_peak"] = float(np.nanmax(T))  # hottest node (the centre) at collapse
        out["T_peak_kind"] = "bubble mean" if T.shape[-1] == 1 else "hottest node (centre)"
    return out


# --------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------


def plan(quick):
    # Tolerances are traced in imrax.simulate: a scan costs one compilation per
    # (model, solver), whatever its length.
    if quick:
        energy_N = [25]
        grid = {
            "Rodas5P": [1e-6, 3e-7, 2e-7, 1e-7],
            "Kvaerno5": [3e-5, 1e-5, 3e-6],
        }
        cheap_grid = {"Rodas5P": [1e-5, 1e-6, 1e-7], "Kvaerno5": [1e-5, 1e-6], "Tsit5": [1e-6]}
        scipy = {"Radau": [3e-5, 2e-5, 1e-5], "BDF": [3e-7, 1e-7]}
        scipy_atol = [1.0]
        scipy_poly = {"Radau": [1e-6], "BDF": [1e-7]}
    else:
        energy_N = [12, 25, 50]
        grid = {
            "Rodas5P": [1e-5, 1e-6, 3e-7, 1e-7, 1e-8],
            "Kvaerno5": [1e-4, 3e-5, 1e-5, 1e-6],
            "Kvaerno4": [1e-4, 1e-5, 1e-6],  # these two at N = 25 only (run time)
            "Kvaerno3": [1e-4, 1e-5, 1e-6],
        }
        cheap_grid = dict(grid, Rodas5P=[1e-5, 1e-6, 1e-7, 1e-8], Tsit5=[1e-5, 1e-7])
        scipy = {"Radau": [1e-4, 3e-5, 2e-5, 1e-5, 1e-6], "BDF": [1e-6, 3e-7, 1e-7, 3e-8]}
        scipy_atol = [1e-2, 1.0]
        scipy_poly = {"Radau": [1e-5, 1e-6, 1e-7], "BDF": [1e-6, 1e-7, 1e-8]}
    configs = []
    for N in energy_N:
        for s, rtols in grid.items():
            if s in ("Kvaerno3", "Kvaerno4") and N != 25:
                continue
            configs += [(f"energy-N{N}", s, r, af) for r in rtols for af in (ATOL_FACTOR, 1.0)]
    for gas in ("polytropic", "isothermal", "reduced"):
        for s, rtols in cheap_grid.items():
            if s == "Tsit5" and gas == "reduced":
                continue
            afs = (ATOL_FACTOR,) if quick else (ATOL_FACTOR, 1.0)
            configs += [(gas, s, r, af) for r in rtols for af in afs]
    return dict(
        energy_N=energy_N,
        configs=configs,
        scipy=scipy,
        scipy_atol=scipy_atol,
        scipy_poly=scipy_poly,
    )


def run_references(p):
    """Tight imrax references for every model (solver error), the physical reference (the
    most resolved energy equation), and the SciPy Radau cross-check of the energy equation."""
    from scipy_reference import solve_reference

    refs, rows = {}, []
    models = [f"energy-N{N}" for N in p["energy_N"]] + ["polytropic", "isothermal", "reduced"]
    for gel in GELS:
        for m in models:
            t = time.perf_counter()
            refs[(gel, m)] = reference(gel, m)
            log(
                f"  reference {gel} {m}: {refs[(gel, m)]['steps']} steps, "
                f"{time.perf_counter() - t:.1f} s"
            )
        phys = refs[(gel, f"energy-N{max(p['energy_N'])}")]
        for m in models:
            r = refs[(gel, m)]
            e = errors(r["R"], r["R_max"], r["t_collapse"], phys)
            extra = dict(
                R_max=r["R_max"],
                t_collapse=r["t_collapse"],
                R_collapse=r["R_collapse"],
                err_R_collapse=abs(r["R_collapse"] / phys["R_collapse"] - 1),
            )
            if "T_peak" in r:
                extra.update(
                    T_peak=r["T_peak"],
                    T_peak_kind=r["T_peak_kind"],
                    err_T_peak=abs(r["T_peak"] / phys["T_peak"] - 1),
                )
            rows.append(dict(gel=gel, model=m, vs=f"energy-N{max(p['energy_N'])}", **e, **extra))
        G, a, mu, R0 = imrax.presets.TABLE_I[(gel.rsplit("-", 1)[0], "qlkv")]
        sp = solve_reference(
            T_END,
            gas="energy",
            n_points=25,
            method="Radau",
            rtol=1e-9,
            atol=1e-11,
            t_eval=TS,
            G=G,
            alpha=a,
            mu=mu,
            R0=R0,
        )
        e = errors(sp["R"], sp["R_max"], sp["t_collapse"], refs[(gel, "energy-N25")])
        rows.append(dict(gel=gel, model="scipy-Radau-1e-9 vs imrax energy-N25 reference", **e))
        log(f"  scipy Radau 1e-9 vs imrax reference ({gel}): err_R {e['err_R']:.2e}")
    return refs, rows


def key_of(gas, solver):
    return (gas, solver)


def run_imrax(p, refs, repeats):
    rows = []
    compiled = set()
    for gel in GELS:
        phys = refs[(gel, f"energy-N{max(p['energy_N'])}")]
        for gas, solver, rtol, af in p["configs"]:
            b = bubble(gel, gas)
            if key_of(gas, solver) not in compiled:
                # First call = trace + compile + solve: drop the programs the references (or
                # an earlier configuration) compiled, so that it is measured, not reused.
                jax.clear_caches()
            tr, fw, fc, bw, bc = timed(lambda: simulate(b, solver, rtol, rtol * af), repeats)
            R, R_max, t_c = traj_summary(tr)
            key = key_of(gas, solver)  # tolerances are traced: one compile per model x solver
            row = dict(
                gel=gel,
                gas=gas,
                solver=solver,
                rtol=rtol,
                atol=rtol * af,
                ok=bool(tr.ok),
                result=tr.message,
                steps=int(tr.stats["num_steps"]),
                rejected=int(tr.stats["num_rejected_steps"]),
                warm_cpu=bc,
                warm_wall=bw,
                first_call_wall=fw if key not in compiled else None,
                first_call_cpu=fc if key not in compiled else None,
                solver_error=errors(R, R_max, t_c, refs[(gel, gas)]),
                total_error=errors(R, R_max, t_c, phys),
            )
            compiled.add(key)
            rows.append(row)
            log(
                f"  {gel} {gas:11s} {solver:8s} rtol={rtol:.0e} atol={rtol * af:.0e}: "
                f"cpu {bc * 1e3:7.1f} ms "
                f"(wall {bw * 1e3:7.1f}) steps {row['steps']:5d} err_R "
                f"{row['solver_error']['err_R']:.1e} / total {row['total_error']['err_R']:.1e}"
                + (f" first {fw:.1f} s" if row["first_call_wall"] is not None else "")
            )
    return rows


def run_scipy(p, refs):
    from scipy_reference import solve_reference

    rows = []
    for gel in GELS:
        G, a, mu, R0 = imrax.presets.TABLE_I[(gel.rsplit("-", 1)[0], "qlkv")]
        for gas, grid, ref_key in (
            ("energy", p["scipy"], "energy-N25"),
            ("polytropic", p["scipy_poly"], "polytropic"),
        ):
            for method, rtols in grid.items():
                for rtol in rtols:
                    for af in p["scipy_atol"] if gas == "energy" else [1.0]:
                        best_w = best_c = math.inf
                        try:
                            for _ in range(2):
                                sp = solve_reference(
                                    T_END,
                                    gas=gas,
                                    n_points=25,
                                    method=method,
                                    rtol=rtol,
                                    atol=rtol * af,
                                    t_eval=TS,
                                    G=G,
                                    alpha=a,
                                    mu=mu,
                                    R0=R0,
                                )
                                best_w = min(best_w, sp["wall_time"])
                                best_c = min(best_c, sp["cpu_time"])
                        except Exception as exc:  # a failed baseline run is data, not a crash
                            rows.append(
                                dict(
                                    gel=gel,
                                    gas=gas,
                                    method=method,
                                    rtol=rtol,
                                    atol=rtol * af,
                                    ok=False,
                                    error=repr(exc)[:200],
                                    warm_cpu=math.inf,
                                    warm_wall=math.inf,
                                    solver_error=dict(err_R=math.inf),
                                )
                            )
                            log(f"  scipy {gel} {gas} {method} rtol={rtol:.0e}: failed {exc!r}")
                            continue
                        e = errors(sp["R"], sp["R_max"], sp["t_collapse"], refs[(gel, ref_key)])
                        rows.append(
                            dict(
                                gel=gel,
                                gas=gas,
                                method=method,
                                rtol=rtol,
                                atol=rtol * af,
                                ok=sp["success"],
                                steps=sp["nsteps"],
                                warm_cpu=best_c,
                                warm_wall=best_w,
                                solver_error=e,
                            )
                        )
                        log(
                            f"  scipy {gel} {gas} {method} rtol={rtol:.0e} atol={rtol * af:.0e}:"
                            f" cpu {best_c * 1e3:7.1f} ms (wall {best_w * 1e3:7.1f}) "
                            f"steps {sp['nsteps']} err_R {e['err_R']:.1e}"
                        )
    return rows


_PYIMR_DRIVER = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    import pyimr
    cfg_in = json.loads(sys.argv[1])
    tv = np.linspace(0.0, cfg_in["t_end"], cfg_in["n_save"])
    phys = pyimr.PhysicalParameters(far_field_pressure_pa=101325.0, medium_density_kg_m3=998.2,
                                    surface_tension_n_m=0.056, sound_speed_m_s=1484.0,
                                    polytropic_exponent=1.4)
    om = 2 * np.pi * 1e6
    out = {}
    for gel in cfg_in["gels"]:
        for gas in cfg_in["gases"]:
            for rtol in cfg_in["rtols"]:
                key = f"{gel['name']}|{gas}|{rtol:g}"
                try:
                    cfg = pyimr.SimulationConfig(
                        R0=gel["R0"], Req=gel["R0"],
                        material=pyimr.QuadraticKelvinVoigt(gel["G"], gel["mu"], gel["alpha"]),
                        radial=2, pA=-24e6, omega=om, DT=np.pi / om, mn=3.7, wave_type=2,
                        bubtherm=1 if gas == "energy" else 0, Nt=25, rtol=rtol,
                        atol=rtol * 1e-2, physics=phys)
                    w, c = time.perf_counter(), time.process_time()
                    r = pyimr.simulate(tv, cfg)
                    fw, fc = time.perf_counter() - w, time.process_time() - c
                    bw = bc = 1e9
                    for _ in range(cfg_in["repeats"]):
                        w, c = time.perf_counter(), time.process_time()
                        r = pyimr.simulate(tv, cfg)
                        bw = min(bw, time.perf_counter() - w)
                        bc = min(bc, time.process_time() - c)
                    out[key] = dict(first_wall=fw, first_cpu=fc, warm_wall=bw, warm_cpu=bc,
                                    R=np.asarray(r.radius_m).tolist())
                except Exception as e:
                    out[key] = dict(error=repr(e)[:300])
    json.dump(dict(version=pyimr.__version__, runs=out), open(cfg_in["out"], "w"))
""")


def run_pyimr(python, p, repeats, workdir):
    """PyIMR in its own interpreter (it needs Python >= 3.12), on its closest configuration:
    Keller-Miksis in the IMR convention (radial=2), the same QKV law, pulse and medium;
    spectral thermal model with 25 points for the energy equation. Errors are against imrax
    references in the same convention (`wall="km-imr"`)."""
    gels = []
    for gel in GELS[:1]:
        G, a, mu, R0 = imrax.presets.TABLE_I[(gel.rsplit("-", 1)[0], "qlkv")]
        gels.append(dict(name=gel, G=G, alpha=a, mu=mu, R0=R0))
    rtols = [1e-5, 1e-6, 1e-7] if not p.get("quick") else [1e-7]
    out_file = Path(workdir) / "pyimr_out.json"
    drv = Path(workdir) / "pyimr_driver.py"
    drv.write_text(_PYIMR_DRIVER)
    cfg = dict(
        t_end=T_END,
        n_save=N_GRID,
        gels=gels,
        gases=["polytropic", "energy"],
        rtols=rtols,
        repeats=repeats,
        out=str(out_file),
    )
    try:
        subprocess.run(
            [python, str(drv), json.dumps(cfg)],
            check=True,
            timeout=3000,
            env={**os.environ, "JAX_ENABLE_X64": "1"},
        )
    except Exception as e:  # the peer is optional: report why it is missing
        return dict(available=False, reason=repr(e)[:300])
    data = json.loads(out_file.read_text())
    rows = []
    for gel in GELS[:1]:
        refs = {
            gas: reference(gel, g, wall="km-imr")
            for gas, g in (("polytropic", "polytropic"), ("energy", "energy-N25"))
        }
        for key, v in data["runs"].items():
            g, gas, rtol = key.split("|")
            if g != gel:
                continue
            row = dict(gel=gel, gas=gas, rtol=float(rtol), **{k: v[k] for k in v if k != "R"})
            if "R" in v:
                R = np.asarray(v["R"])
                row["solver_error"] = dict(
                    err_R=float(np.max(np.abs(R - refs[gas]["R"])) / refs[gas]["R_max"])
                )
            rows.append(row)
            log(f"  pyimr {key}: {row}")
    return dict(available=True, version=data["version"], rows=rows)


def _loss_factory(gel, solver, rtol, atol, n_save=201):
    b = bubble(gel, "energy-N25")
    th0 = jnp.array(
        [float(b.gel.shear_modulus), float(b.gel.stiffening), float(b.gel.viscosity), float(b.R0)]
    )

    def R_of(u, adjoint=None, max_steps=16_384):
        th = u * th0
        bb = imrax.with_parameters(
            b, shear_modulus=th[0], stiffening=th[1], viscosity=th[2], R0=th[3]
        )
        tr = imrax.simulate(
            bb,
            T_END,
            n_save=n_save,
            solver=solver_of(solver),
            rtol=rtol,
            atol=atol,
            adjoint=adjoint,
            max_steps=max_steps,
        )
        return tr.R / th0[3]

    return R_of


def run_gradients(rtols, repeats, quick):
    """Reverse-mode gradient of a least-squares loss and forward-mode Jacobian of R(t) with
    respect to (G, alpha, mu, R0), relative to a warm solve of the same configuration."""
    rows = []
    gel = GELS[0]
    # (solver, adjoint): "rodas" = imrax.RodasAdjoint (simulate's default for Rodas5P: the
    # stored steps transposed by hand), "checkpoints" = diffrax's automatic derivative with
    # every step stored, "recompute" = diffrax's default binomial checkpointing.
    # (The quick plan keeps the two rows of the default adjoint: it ran 9 min on a clean
    # clone with a third, against its 10-minute budget.)
    variants = [("Rodas5P", "rodas"), ("Rodas5P-frozenJ", "rodas")]
    if not quick:
        variants += [
            ("Rodas5P", "checkpoints"),
            ("Rodas5P-denseJ", "rodas"),
            ("Rodas5P-frozenJ", "checkpoints"),
            ("Rodas5P", "recompute"),
            ("Kvaerno5", "recompute"),
            ("Kvaerno5", "checkpoints"),
        ]
    u0 = jnp.ones(4)
    # The exact gradient of the loss (tight tolerances), to measure each variant's error.
    R_tight = _loss_factory(gel, "Rodas5P", 1e-10, 1e-12)
    target = jax.lax.stop_gradient(R_tight(u0 * 1.05))
    g_true = np.asarray(
        jax.jit(
            jax.grad(lambda u: jnp.mean((R_tight(u, adjoint=imrax.RodasAdjoint()) - target) ** 2))
        )(u0)
    )
    adjoints = dict(
        rodas=imrax.RodasAdjoint(),
        checkpoints=diffrax.RecursiveCheckpointAdjoint(checkpoints=16_384),
        recompute=diffrax.RecursiveCheckpointAdjoint(),
    )
    names = dict(
        rodas="imrax.RodasAdjoint()",
        checkpoints="RecursiveCheckpointAdjoint(checkpoints=16384)",
        recompute="default RecursiveCheckpointAdjoint() (recomputing checkpoints)",
    )
    for solver, variant in variants:
        rtol, atol = rtols[solver.split("-")[0]]
        R_of = _loss_factory(gel, solver, rtol, atol)
        adj = adjoints[variant]
        solve = jax.jit(lambda u: R_of(u))
        loss = jax.jit(jax.grad(lambda u: jnp.mean((R_of(u, adjoint=adj) - target) ** 2)))
        jac = jax.jit(jax.jacfwd(lambda u: R_of(u, adjoint=diffrax.ForwardMode())))
        _, fs, fsc, ws, wsc = timed(lambda: solve(u0), repeats)
        g, fg, fgc, wg, wgc = timed(lambda: loss(u0), repeats)
        J, fj, fjc, wj, wjc = timed(lambda: jac(u0), repeats)
        g_err = float(np.max(np.abs(np.asarray(g) - g_true)) / np.max(np.abs(g_true)))
        row = dict(
            gel=gel,
            solver=solver,
            rtol=rtol,
            atol=atol,
            grad_rel_error_vs_tight=g_err,
            gradient_tight=g_true.tolist(),
            adjoint=names[variant],
            adjoint_kind=variant,
            solve_cpu=wsc,
            solve_wall=ws,
            grad_cpu=wgc,
            grad_wall=wg,
            jacfwd_cpu=wjc,
            jacfwd_wall=wj,
            grad_ratio_cpu=wgc / wsc,
            jacfwd_ratio_cpu=wjc / wsc,
            grad_ratio_wall=wg / ws,
            jacfwd_ratio_wall=wj / ws,
            grad_first_call_wall=fg,
            jacfwd_first_call_wall=fj,
            gradient=np.asarray(g).tolist(),
            grad_from_jacfwd=np.asarray(
                jnp.mean(2 * (R_of(u0) - target)[:, None] * J, axis=0)
            ).tolist(),
        )
        rows.append(row)
        row["jacfwd_grad_rel_error_vs_tight"] = float(
            np.max(np.abs(np.asarray(row["grad_from_jacfwd"]) - g_true)) / np.max(np.abs(g_true))
        )
        log(
            f"  gradients {solver} {row['adjoint']}: solve {wsc * 1e3:.0f} ms, grad x"
            f"{row['grad_ratio_cpu']:.2f}, jacfwd x{row['jacfwd_ratio_cpu']:.2f}, grad error "
            f"vs tight {g_err:.1e}"
        )
    return rows


def run_vmap(configs, batches, repeats, sweep_full=True):
    """Batched solves over a spread of shear moduli (+-20 % around Table I): per-solve time."""
    rows = []
    for gel, gas, solver, (rtol, atol) in configs:
        b = bubble(gel, gas)
        G0 = float(b.gel.shear_modulus)

        def one(G):
            return simulate(imrax.with_parameters(b, shear_modulus=G), solver, rtol, atol).R

        single = jax.jit(one)
        _, _, _, sw, sc = timed(lambda: single(G0), repeats)
        batched = jax.jit(jax.vmap(one))
        for n in batches:
            Gs = jnp.asarray(G0 * np.linspace(0.8, 1.2, n))
            R, fw, fc, bw, bc = timed(
                lambda: batched(Gs), max(1, repeats - 1) if n > 64 else repeats
            )
            ok = int(np.sum(np.all(np.isfinite(np.asarray(R)), axis=1)))
            rows.append(
                dict(
                    gel=gel,
                    gas=gas,
                    solver=solver,
                    rtol=rtol,
                    atol=atol,
                    batch=n,
                    single_cpu=sc,
                    single_wall=sw,
                    batch_cpu=bc,
                    batch_wall=bw,
                    per_solve_cpu=bc / n,
                    per_solve_wall=bw / n,
                    per_solve_over_single_cpu=bc / n / sc,
                    per_solve_over_single_wall=bw / n / sw,
                    ok=ok,
                    first_call_wall=fw,
                )
            )
            log(
                f"  vmap {gas} {solver} batch {n:5d}: per solve cpu {bc / n * 1e3:7.2f} ms "
                f"(x{bc / n / sc:.3f} of single {sc * 1e3:.1f} ms), wall {bw / n * 1e3:7.2f} ms"
            )
        # The public ensemble API on the same batch (chunked, on every device), at the
        # benchmark's step budget and at 16384: its steps buffer (for R_max and the collapse)
        # is `max_steps` long per member, and costs ~20 ns per slot per member.
        n = max(batches) if sweep_full else min(max(batches), 64)
        Gs = G0 * np.linspace(0.8, 1.2, n)
        for ms in (MAX_STEPS, 16_384):
            kw = dict(solver=solver_of(solver), rtol=rtol, atol=atol, ts=TS, max_steps=ms)
            imrax.sweep.run(b, T_END, parameters={"shear_modulus": Gs}, chunk_size=min(n, 64), **kw)
            w, c = time.perf_counter(), time.process_time()
            out = imrax.sweep.run(
                b, T_END, parameters={"shear_modulus": Gs}, chunk_size=min(n, 64), **kw
            )
            sw_, sc_ = time.perf_counter() - w, time.process_time() - c
            rows.append(
                dict(
                    gel=gel,
                    gas=gas,
                    solver=solver,
                    rtol=rtol,
                    batch=n,
                    api="imrax.sweep.run",
                    max_steps=ms,
                    chunk_size=min(n, 64),
                    n_devices=out.n_devices,
                    batch_cpu=sc_,
                    batch_wall=sw_,
                    per_solve_cpu=sc_ / n,
                    per_solve_wall=sw_ / n,
                    per_solve_over_single_cpu=sc_ / n / sc,
                    ok=int(out.ok.sum()),
                )
            )
            log(
                f"  imrax.sweep.run {gas} batch {n} (chunks of 64, max_steps {ms}): per solve "
                f"cpu {sc_ / n * 1e3:.2f} ms (x{sc_ / n / sc:.3f})"
            )
    return rows


_FRESH = textwrap.dedent("""
    import time, json, sys
    t0w, t0c = time.perf_counter(), time.process_time()
    import jax
    jax.config.update("jax_enable_x64", True)
    import imrax
    t1w, t1c = time.perf_counter(), time.process_time()
    b = imrax.preset("agarose-0.3-qlkv")
    kw = json.loads(sys.argv[1])
    tr = imrax.simulate(b, 40e-6, **kw); tr.R.block_until_ready()
    t2w, t2c = time.perf_counter(), time.process_time()
    tr = imrax.simulate(b, 40e-6, **kw); tr.R.block_until_ready()
    t3w, t3c = time.perf_counter(), time.process_time()
    print(json.dumps(dict(import_wall=t1w - t0w, import_cpu=t1c - t0c,
                          first_call_wall=t2w - t1w, first_call_cpu=t2c - t1c,
                          second_call_wall=t3w - t2w, second_call_cpu=t3c - t2c)))
""")


def run_first_call(rtols):
    """First call in a fresh process: import, first `simulate` (trace + compile + solve)."""
    rows = []
    r, a = rtols["Rodas5P"]
    for label, kw in (
        ("default (Kvaerno5, rtol=1e-6)", {}),
        (f"Rodas5P rtol={r:g} atol={a:g}", dict(solver="Rodas5P", rtol=r, atol=a)),
    ):
        out = subprocess.run(
            [sys.executable, "-c", _FRESH, json.dumps(kw)],
            check=True,
            capture_output=True,
            text=True,
            timeout=1200,
        )
        row = dict(config=label, **json.loads(out.stdout.strip().splitlines()[-1]))
        rows.append(row)
        log(
            f"  fresh process {label}: import {row['import_wall']:.1f} s, first call "
            f"{row['first_call_wall']:.1f} s wall ({row['first_call_cpu']:.1f} s cpu), second "
            f"{row['second_call_wall']:.2f} s"
        )
    return rows


def run_recompile_check(tol):
    b = bubble(GELS[0], "energy-N25")
    simulate(b, "Rodas5P", *tol).R.block_until_ready()
    before = solve_mod.trace_count()
    for kw in (
        dict(shear_modulus=900.0),
        dict(R0=0.3e-6),
        dict(amplitude=-20e6),
        dict(viscosity=0.05, stiffening=0.03),
    ):
        simulate(imrax.with_parameters(b, **kw), "Rodas5P", *tol).R.block_until_ready()
    simulate(b, "Rodas5P", tol[0] * 0.5, tol[1] * 0.5).R.block_until_ready()  # new tolerance
    return dict(new_values_tried=5, traces_added=solve_mod.trace_count() - before)


# --------------------------------------------------------------------------------------
# Targets, figure
# --------------------------------------------------------------------------------------


def best_under(rows, err, **match):
    ok = [
        r
        for r in rows
        if all(r.get(k) == v for k, v in match.items())
        and r["solver_error"]["err_R"] <= err
        and r.get("ok", True)
    ]
    return min(ok, key=lambda r: r["warm_cpu"]) if ok else None


def fastest_tol(rows, solver, gel, gas, err):
    """(rtol, atol) of the fastest run of `solver` meeting `err` (else its tightest run)."""
    mine = [r for r in rows if r["solver"] == solver and r["gel"] == gel and r["gas"] == gas]
    ok = [r for r in mine if r["solver_error"]["err_R"] <= err and r["ok"]]
    pick = min(ok, key=lambda r: r["warm_cpu"]) if ok else min(mine, key=lambda r: r["rtol"])
    return pick["rtol"], pick["atol"]


def targets(report):
    t = {}
    im, sp = report["imrax"], report["scipy"]
    gel = GELS[0]
    for g in GELS:
        b_im = best_under(im, TARGET_ERR, gel=g, gas="energy-N25")
        b_def = best_under(im, TARGET_ERR, gel=g, gas="energy-N25", solver="Kvaerno5")
        b_sp = best_under(sp, TARGET_ERR, gel=g, gas="energy")
        if b_im and b_sp:
            t[f"energy_solve_vs_scipy_{g}"] = dict(
                target="<= 0.25",
                imrax_config=f"{b_im['solver']} rtol={b_im['rtol']:g} atol={b_im['atol']:g}",
                imrax_cpu=b_im["warm_cpu"],
                imrax_wall=b_im["warm_wall"],
                imrax_err_R=b_im["solver_error"]["err_R"],
                scipy_config=f"{b_sp['method']} rtol={b_sp['rtol']:g} atol={b_sp['atol']:g}",
                scipy_cpu=b_sp["warm_cpu"],
                scipy_wall=b_sp["warm_wall"],
                scipy_err_R=b_sp["solver_error"]["err_R"],
                ratio_cpu=b_im["warm_cpu"] / b_sp["warm_cpu"],
                ratio_wall=b_im["warm_wall"] / b_sp["warm_wall"],
                default_solver_ratio_cpu=(b_def["warm_cpu"] / b_sp["warm_cpu"]) if b_def else None,
            )
    pyimr = report.get("pyimr", {})
    b_poly = best_under(im, TARGET_ERR, gel=gel, gas="polytropic")
    b_poly_sp = best_under(sp, TARGET_ERR, gel=gel, gas="polytropic")
    entry = dict(
        target="faster than PyIMR (~47 ms warm, explicit solver)",
        imrax_config=(
            f"{b_poly['solver']} rtol={b_poly['rtol']:g} atol={b_poly['atol']:g}"
            if b_poly
            else None
        ),
        imrax_cpu=b_poly["warm_cpu"] if b_poly else None,
        imrax_wall=b_poly["warm_wall"] if b_poly else None,
        ratio_to_47ms_wall=b_poly["warm_wall"] / 0.047 if b_poly else None,
        scipy_best_cpu=b_poly_sp["warm_cpu"] if b_poly_sp else None,
    )
    if pyimr.get("available"):
        py = [r for r in pyimr["rows"] if r["gas"] == "polytropic" and "warm_cpu" in r]
        py_ok = [r for r in py if r.get("solver_error", {}).get("err_R", 1) <= TARGET_ERR]
        pick = min(py_ok or py, key=lambda r: r["warm_cpu"]) if py else None
        if pick and b_poly:
            entry.update(
                pyimr_rtol=pick["rtol"],
                pyimr_cpu=pick["warm_cpu"],
                pyimr_wall=pick["warm_wall"],
                pyimr_err_R=pick.get("solver_error", {}).get("err_R"),
                ratio_to_pyimr_cpu=b_poly["warm_cpu"] / pick["warm_cpu"],
                ratio_to_pyimr_wall=b_poly["warm_wall"] / pick["warm_wall"],
            )
        pe = [r for r in pyimr["rows"] if r["gas"] == "energy" and "warm_cpu" in r]
        b_en = best_under(im, TARGET_ERR, gel=gel, gas="energy-N25")
        if pe and b_en:
            pk = min(pe, key=lambda r: r.get("solver_error", {}).get("err_R", 1))
            t["energy_solve_vs_pyimr"] = dict(
                target="faster than PyIMR",
                pyimr_rtol=pk["rtol"],
                pyimr_cpu=pk["warm_cpu"],
                pyimr_wall=pk["warm_wall"],
                pyimr_err_R=pk.get("solver_error", {}).get("err_R"),
                imrax_cpu=b_en["warm_cpu"],
                ratio_cpu=b_en["warm_cpu"] / pk["warm_cpu"],
            )
    t["polytropic_vs_pyimr"] = entry
    if not pyimr.get("available"):
        b_en = best_under(im, TARGET_ERR, gel=gel, gas="energy-N25")
        if b_en:
            t["energy_solve_vs_pyimr"] = dict(
                target="faster than PyIMR",
                pyimr_quoted_warm_wall=1.8,
                imrax_wall=b_en["warm_wall"],
                imrax_cpu=b_en["warm_cpu"],
                ratio_cpu=b_en["warm_wall"] / 1.8,
                note="PyIMR not run: ratio of imrax wall time to the issue's quoted ~1.8 s "
                "(quoted, not measured)",
            )
    for r in report["gradients"]:
        tag = f"{r['solver']}_{r['adjoint_kind']}"
        t[f"reverse_gradient_{tag}"] = dict(
            target="<= 3x a warm solve",
            ratio_cpu=r["grad_ratio_cpu"],
            ratio_wall=r["grad_ratio_wall"],
            grad_cpu=r["grad_cpu"],
            solve_cpu=r["solve_cpu"],
            grad_rel_error_vs_tight=r["grad_rel_error_vs_tight"],
        )
        t[f"forward_jacobian_{tag}"] = dict(
            target="<= 2x a warm solve",
            ratio_cpu=r["jacfwd_ratio_cpu"],
            ratio_wall=r["jacfwd_ratio_wall"],
            jacfwd_cpu=r["jacfwd_cpu"],
            grad_rel_error_vs_tight=r["jacfwd_grad_rel_error_vs_tight"],
        )
    for r in report["vmap"]:
        if r["batch"] == 256 and "api" not in r:
            t[f"batch256_{r['gas']}_{r['solver']}"] = dict(
                target="<= 0.2 of a single warm solve",
                ratio_cpu=r["per_solve_over_single_cpu"],
                ratio_wall=r["per_solve_over_single_wall"],
                per_solve_cpu=r["per_solve_cpu"],
                single_cpu=r["single_cpu"],
            )
    for r in report["first_call"]:
        t[f"first_call_{r['config'].split()[0]}"] = dict(
            target="<= 10 s",
            first_call_wall=r["first_call_wall"],
            first_call_cpu=r["first_call_cpu"],
            import_wall=r["import_wall"],
        )
    t["no_recompile"] = dict(target="0 new traces", **report["recompile"])
    return {k: _verdict(v) for k, v in t.items()}


def _verdict(entry):
    """Add `measured`, `limit`, `met` and `margin` (measured / limit: < 1 is met, and by how
    much) to a target entry. The measured value is the CPU-time ratio (wall in `*_wall`)."""
    e = dict(entry)
    tgt = e["target"]
    if tgt.startswith("<= 10 s"):
        measured, limit = e["first_call_wall"], 10.0
    elif tgt.startswith("0 new traces"):
        measured, limit = e["traces_added"], 0
    elif tgt.startswith("faster than PyIMR") and "ratio_to_pyimr_cpu" in e:
        measured, limit = e["ratio_to_pyimr_cpu"], 1.0
    elif tgt.startswith("faster than PyIMR") and "ratio_cpu" in e:
        measured, limit = e["ratio_cpu"], 1.0
    elif tgt.startswith("faster than PyIMR") and e.get("ratio_to_47ms_wall") is not None:
        # PyIMR not run: against the issue's quoted 47 ms (quoted, not measured).
        measured, limit = e["ratio_to_47ms_wall"], 1.0
        e["note"] = "PyIMR not run: ratio to the issue's quoted ~47 ms (quoted, not measured)"
    elif tgt.startswith("<= ") and e.get("ratio_cpu") is not None:
        measured = e["ratio_cpu"]
        limit = float(tgt.split()[1].rstrip("x"))
    else:
        e.update(measured=None, met=None)
        return e
    met = measured <= limit if limit else measured == 0
    e.update(
        measured=measured,
        limit=limit,
        met=bool(met),
        margin=(measured / limit) if limit else None,
        verdict=("met" if met else "MISSED")
        + (f" ({measured / limit:.2f} of the limit)" if limit else ""),
    )
    return e


def _front(rows, key):
    """Work-precision front: points sorted by time, keeping those that lower the error."""
    pts = sorted(
        (r["warm_cpu"], max(key(r), 1e-12))
        for r in rows
        if math.isfinite(r["warm_cpu"]) and math.isfinite(key(r))
    )
    front, best = [], math.inf
    for x, y in pts:
        if y < best:
            front.append((x, y))
            best = y
    return pts, front


def figure(report, png):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(2, 2, figsize=(13, 10))
    markers = {"Rodas5P": "o", "Kvaerno5": "s", "Kvaerno4": "^", "Kvaerno3": "v", "Tsit5": "x"}
    gases = sorted(
        {r["gas"] for r in report["imrax"]}, key=lambda g: (not g.startswith("energy"), g)
    )
    colors = dict(zip(gases, plt.cm.tab10.colors))

    def draw(ax, rows, key, label, **style):
        pts, front = _front(rows, key)
        if not pts:
            return
        ax.loglog(
            *zip(*pts),
            ls="none",
            marker=style.get("marker"),
            color=style["color"],
            ms=3,
            alpha=0.35,
        )
        ax.loglog(*zip(*front), label=label, ms=5, lw=1.2, **style)

    for i, gel in enumerate(GELS):
        for j, kind in enumerate(("solver_error", "total_error")):
            ax = axes[i, j]
            for gas in gases:
                for solver, mk in markers.items():
                    rows = [
                        r
                        for r in report["imrax"]
                        if r["gel"] == gel and r["gas"] == gas and r["solver"] == solver and r["ok"]
                    ]
                    draw(
                        ax,
                        rows,
                        lambda r: r[kind]["err_R"],
                        f"imrax {solver} / {gas}",
                        marker=mk,
                        color=colors[gas],
                        ls="-" if solver == "Rodas5P" else "--",
                    )
            if kind == "solver_error":
                for method, mk in (("Radau", "P"), ("BDF", "D")):
                    for gas, col in (("energy", "k"), ("polytropic", "0.55")):
                        rows = [
                            r
                            for r in report["scipy"]
                            if r["gel"] == gel
                            and r["method"] == method
                            and r["gas"] == gas
                            and r["ok"]
                        ]
                        draw(
                            ax,
                            rows,
                            lambda r: r["solver_error"]["err_R"],
                            f"scipy {method} / {'energy-N25' if gas == 'energy' else gas}",
                            marker=mk,
                            color=col,
                            ls=":",
                        )
                py = report.get("pyimr", {})
                if py.get("available") and gel == GELS[0]:
                    for gas, mk in (("polytropic", "*"), ("energy", "X")):
                        rows = [r for r in py["rows"] if r["gas"] == gas and "solver_error" in r]
                        if rows:
                            ax.loglog(
                                [r["warm_cpu"] for r in rows],
                                [r["solver_error"]["err_R"] for r in rows],
                                mk,
                                color="m",
                                ms=10,
                                label=f"PyIMR {py['version']} / {gas}",
                            )
            ax.axhline(TARGET_ERR, color="r", lw=0.8, ls=":")
            ax.set_title(
                f"{gel}: "
                + (
                    "solver error (vs the same model, tight)"
                    if kind == "solver_error"
                    else "total error (vs the energy equation, "
                    f"N={report['plan']['energy_N'][-1]}, tight)"
                ),
                fontsize=10,
            )
            ax.set_ylabel("max |R - R_ref| / R_max  on 0..40 us")
            ax.set_xlabel("warm solve, CPU time [s]")
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.grid(True, which="both", alpha=0.3)
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=4, fontsize=7, frameon=False)
    fig.suptitle(
        "imrax work-precision: histotripsy pulse, QLKV gels, Keller-Miksis, 0..40 us "
        "(lines: best error reached at each cost; faint: every run)",
        fontsize=11,
    )
    fig.tight_layout(rect=(0, 0.11, 1, 0.97))
    fig.savefig(png, dpi=110)
    plt.close(fig)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer tolerances and models (< 10 min)")
    ap.add_argument("--json", required=True, help="output JSON path")
    ap.add_argument("--png", default=None, help="work-precision PNG (default: next to --json)")
    ap.add_argument(
        "--pyimr",
        default=os.environ.get("IMRAX_PYIMR_PYTHON"),
        help="a Python (>= 3.12) with pyimr installed; skipped when not given",
    )
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats per solve")
    ap.add_argument(
        "--batches",
        type=int,
        nargs="*",
        default=[1, 16, 64, 256],
        help="vmap batch sizes (add 1000 10000 on a GPU)",
    )
    args = ap.parse_args(argv)
    quick = args.quick
    repeats = args.repeats or (2 if quick else 3)
    png = args.png or str(Path(args.json).with_suffix("")) + "_work_precision.png"
    t_start = time.perf_counter()
    p = plan(quick)
    report = dict(
        issue=8,
        quick=quick,
        scene=dict(
            gels=GELS,
            t_end=T_END,
            grid_points=N_GRID,
            wall="Keller-Miksis (advanced time)",
            forcing="histotripsy",
            target_R_error=TARGET_ERR,
        ),
        environment=dict(
            python=platform.python_version(),
            jax=jax.__version__,
            diffrax=diffrax.__version__,
            imrax=imrax.__version__,
            devices=[str(d) for d in jax.devices()],
            cpu_count=os.cpu_count(),
            load_average_start=os.getloadavg(),
            platform=platform.platform(),
            xla_flags=os.environ.get("XLA_FLAGS", ""),
            cpu_affinity=sorted(os.sched_getaffinity(0)),
        ),
        timing=f"best of {repeats} repeats; cpu = process time, wall = perf_counter",
        plan=dict(energy_N=p["energy_N"], n_configs=len(p["configs"])),
    )
    log("references ...")
    refs, report["model_errors"] = run_references(p)
    log("imrax work-precision ...")
    report["imrax"] = run_imrax(p, refs, repeats)
    log("scipy ...")
    report["scipy"] = run_scipy(p, refs)
    rt = {
        s: fastest_tol(report["imrax"], s, GELS[0], "energy-N25", TARGET_ERR)
        for s in ("Rodas5P", "Kvaerno5")
    }
    report["tolerance_at_target"] = rt
    log(f"gradients (rtol at the target error: {rt}) ...")
    report["gradients"] = run_gradients(rt, repeats, quick)
    log("vmap ...")
    vm = [(GELS[0], "energy-N25", "Rodas5P", rt["Rodas5P"])]
    if not quick:
        vm += [
            (GELS[0], "energy-N25", "Kvaerno5", rt["Kvaerno5"]),
            (
                GELS[0],
                "polytropic",
                "Rodas5P",
                fastest_tol(report["imrax"], "Rodas5P", GELS[0], "polytropic", TARGET_ERR),
            ),
        ]
    report["vmap"] = run_vmap(vm, args.batches, repeats, sweep_full=not quick)
    log("first call in a fresh process ...")
    report["first_call"] = run_first_call(rt)
    report["recompile"] = run_recompile_check(rt["Rodas5P"])
    if args.pyimr:
        log(f"PyIMR via {args.pyimr} ...")
        p["quick"] = quick
        report["pyimr"] = run_pyimr(args.pyimr, p, repeats, Path(args.json).resolve().parent)
    else:
        report["pyimr"] = dict(
            available=False, reason="no --pyimr interpreter given (see benchmarks/README.md)"
        )
    report["targets"] = targets(report)
    report["environment"]["load_average_end"] = os.getloadavg()
    report["total_time_s"] = time.perf_counter() - t_start
    Path(args.json).write_text(json.dumps(_jsonable(report), indent=1))
    figure(report, png)
    log(f"\nwrote {args.json} and {png} in {report['total_time_s']:.0f} s\n")
    print("targets (ratios measured in this run; measured = CPU-time ratio unless noted):")
    for k, v in report["targets"].items():
        print(
            f"  {k}: {v.get('verdict', 'n/a')}: "
            + ", ".join(
                f"{a}={b:.3g}" if isinstance(b, float) else f"{a}={b}"
                for a, b in v.items()
                if a != "verdict"
            )
        )


if __name__ == "__main__":
    main()
