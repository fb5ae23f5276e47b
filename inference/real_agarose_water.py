"""Why the histotripsy water bubbles do not fit, and the pulse calibrated on them (issue 35,
items 2 and 3).

    python inference/real_agarose_water.py noise       # the frames' own noise level
    python inference/real_agarose_water.py sweep       # item 2: each candidate, forward
    python inference/real_agarose_water.py calibrate [--traces 12] [--free-mu]
                                                       # item 3: the pulse fitted on water
    python inference/real_agarose_water.py gel03 --scale S [--offset T0]
                                                       # item 3: that pulse on the 0.3 % gel

Reads `agarose_michigan_prime/absTime/histotripsy_gelConc00.csv` (87 water bubbles, one
camera clock) with [`imrax.rheometry.lab_ensembles.load_lab_ensemble`][] and writes JSON
under `out/` (or `$IMRAX_OUT`). Water: G = 0, mu = 0.00089 Pa s (Newtonian), the medium of
`model.md` (rho 998.2, c 1484, S 0.056) unless a candidate changes it.

**The measures** (each candidate is one simulated curve R(t) on the pulse's clock):
R_max and t(R_max) of the model; the ensemble's residual: every frame of every trace
against the curve, in units of the trace's R_max, with one time offset shared by the set
(the camera clock is the set's: `README.md`), chosen on a 10 ns grid to minimise the rms;
and the per-bubble residual: each trace against the curve of the amplitude grid that fits
it best (its own offset), the rms over all frames.

**The frame noise** (`noise`): model-free, from each frame's deviation from the straight
line through its two neighbours, on frames above half the trace's R_max (where the
curvature bias is below ~0.4 % of R_max, measured on the model's curve): for white noise of
s.d. sigma the deviation has variance sigma^2 (1 + a^2 + b^2), a, b the interpolation
weights.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "inference"))

import _report  # noqa: E402

WATER = "agarose_michigan_prime/absTime/histotripsy_gelConc00.csv"
GEL03 = "agarose_michigan_prime/absTime/histotripsy_gelConc03.csv"
MU_WATER = 0.00089


def load(rel: str):
    from imrax.rheometry.lab_ensembles import load_lab_ensemble

    return load_lab_ensemble(_report.real_dir_or_exit() / rel)


def frames(ens):
    """`[(t [s], R [m]), ...]` per trace."""
    return [(np.asarray(r.data.t), np.asarray(r.data.R)) for r in ens.records]


def _lagrange_weights(x, nodes):
    """Weights w_j with p(x) = sum_j w_j y_j for the interpolating polynomial."""
    w = np.ones(len(nodes))
    for j, xj in enumerate(nodes):
        for m, xm in enumerate(nodes):
            if m != j:
                w[j] *= (x - xm) / (xj - xm)
    return w


def frame_noise(traces, order: int = 1) -> dict:
    """The neighbour-interpolation noise estimate (module docstring), relative to each
    trace's R_max and in m: each frame against the interpolant through its neighbours
    (`order` 1: the line through one neighbour each side; 3: the cubic through two each
    side, which cancels the curvature), on frames above half the trace's R_max."""
    dev, var, rel = [], [], []
    h = 1 if order == 1 else 2
    for t, R in traces:
        Rm = R.max()
        for i in range(h, t.size - h):
            idx = [j for j in range(i - h, i + h + 1) if j != i]
            if np.any(R[[i, *idx]] < 0.5 * Rm):
                continue
            w = _lagrange_weights(t[i], t[idx])
            fit = float(w @ R[idx])
            dev.append(R[i] - fit)
            var.append(1 + float(np.sum(w**2)))
            rel.append((R[i] - fit) / Rm)
    dev, var, rel = map(np.asarray, (dev, var, rel))
    sigma = math.sqrt(np.mean(dev**2 / var))
    sigma_rel = math.sqrt(np.mean(rel**2 / var))
    # a robust version (median absolute deviation), against outlying frames
    mad = 1.4826 * np.median(np.abs(rel / np.sqrt(var)))
    return {
        "n_frames": int(dev.size),
        "sigma_m": sigma,
        "sigma_rel": sigma_rel,
        "sigma_rel_mad": float(mad),
    }


def measured(traces) -> dict:
    Rm = np.array([R.max() for _, R in traces])
    tm = np.array([t[np.argmax(R)] for t, R in traces])
    last = np.array([t[-1] for t, _ in traces])
    return {
        "n_traces": len(traces),
        "R_max_mean_um": float(Rm.mean() * 1e6),
        "R_max_sd_um": float(Rm.std() * 1e6),
        "t_Rmax_mean_us": float(tm.mean() * 1e6),
        "t_Rmax_sd_us": float(tm.std() * 1e6),
        "t_last_mean_us": float(last.mean() * 1e6),
    }


def water_bubble(amplitude=-24e6, R0=0.5e-6, **over):
    import imrax
    from imrax._components import gas_of, wall_of

    wall = over.pop("wall", "km")
    gas = over.pop("gas", "polytropic")
    forcing = over.pop("forcing", None)
    b = imrax.Bubble(
        R0=R0,
        medium=imrax.Medium(),
        gel=imrax.Newtonian(viscosity=MU_WATER),
        gas=gas_of(gas),
        forcing=forcing if forcing is not None else imrax.HistotripsyPulse(amplitude=amplitude),
        wall=wall_of(wall),
    )
    return imrax.with_parameters(b, **over) if over else b


TS = np.linspace(0.0, 45e-6, 9001)  # 5 ns


def curves(bubble, parameters=None, nuclei=None):
    """Sweep: R on `TS` per member, and the members' R_max, t(R_max)."""
    from imrax import sweep

    out = sweep.run(
        bubble,
        float(TS[-1]),
        parameters=parameters,
        nuclei=nuclei,
        ts=TS,
        rtol=1e-7,
        atol=1e-9,
        max_steps=50_000,
        save_steps=False,
        progress=False,
    )
    return np.asarray(out.R), np.asarray(out.R_max), np.asarray(out.t_Rmax), np.asarray(out.ok)


OFFSETS = np.arange(-4e-6, 4e-6 + 1e-12, 10e-9)


def _interp_R(Rc, t):
    """The curve at sim times `t` (R0-side clamp before 0; NaN after TS's end)."""
    return np.interp(t, TS, Rc, right=np.nan)


#: The largest fraction of frames past a failed model solve that a residual may leave out.
_MOST_UNREACHED = 0.05


def ensemble_residual(Rc, traces):
    """Best shared offset and the rms of all frames (units of each trace's R_max)."""
    t_all = np.concatenate([t for t, _ in traces])
    R_all = np.concatenate([R for _, R in traces])
    s_all = np.concatenate([np.full(t.size, R.max()) for t, R in traces])
    best = (np.inf, 0.0)
    for t0 in OFFSETS:
        r = (_interp_R(Rc, t_all + t0) - R_all) / s_all
        # frames past a model solve that failed (in a collapse) do not count, as long as
        # they are few (`_MOST_UNREACHED`)
        ok = np.isfinite(r)
        v = float(np.sqrt(np.mean(r[ok] ** 2))) if ok.mean() >= 1 - _MOST_UNREACHED else np.inf
        if v < best[0]:
            best = (v, float(t0))
    return best


def per_trace_best(Rcs, traces):
    """Each trace's best member of `Rcs` (and its own offset); rms over all frames."""
    sq, n, choice, offs = 0.0, 0, [], []
    for t, R in traces:
        b = (np.inf, -1, 0.0)
        for j, Rc in enumerate(Rcs):
            for t0 in OFFSETS[::5]:
                r = (_interp_R(Rc, t + t0) - R) / R.max()
                ok = np.isfinite(r)
                if np.sum(~ok) > 1:  # at most the last frame past a failed collapse
                    continue
                v = float(np.sum(r[ok] ** 2) * t.size / max(ok.sum(), 1))
                if v < b[0]:
                    b = (v, j, float(t0))
        sq += b[0]
        n += t.size
        choice.append(b[1])
        offs.append(b[2])
    return math.sqrt(sq / n), choice, offs


def cmd_noise(args):
    out = {}
    for label, rel in (("water", WATER), ("gel03", GEL03)):
        tr = frames(load(rel))
        out[label] = {
            **measured(tr),
            "line": frame_noise(tr, 1),
            "cubic": frame_noise(tr, 3),
        }
    print(json.dumps(out, indent=2))
    _report.out_dir().joinpath("agarose_noise.json").write_text(json.dumps(out, indent=2))


def _row(label, R, Rm, tm, traces):
    # R_max and its time from the saved curve (a member whose solve fails later, in a
    # collapse after the frames, reports no R_max of its own)
    if not np.isfinite(Rm):
        j = int(np.nanargmax(R))
        Rm, tm = float(R[j]), float(TS[j])
    rms, t0 = ensemble_residual(R, traces)
    row = {
        "candidate": label,
        "R_max_um": float(Rm * 1e6),
        "t_Rmax_us": float(tm * 1e6),
        "t_Rmax_camera_us": float((tm - t0) * 1e6),
        "offset_us": t0 * 1e6,
        "rms_rel": rms,
    }
    print(
        f"  {label:<42s} R_max {Rm * 1e6:7.1f} um  t(R_max) {tm * 1e6:6.2f} us  "
        f"offset {t0 * 1e6:+6.2f} us  rms {100 * rms:5.2f} %",
        flush=True,
    )
    return row


def cmd_sweep(args):
    import imrax

    ens = load(WATER)
    traces = frames(ens)
    meas = measured(traces)
    print("measured:", json.dumps(meas))
    rows = []
    t_start = time.perf_counter()

    # (a) amplitude, at R0 = 0.5 um
    amps = np.array([-12, -13, -14, -15, -16, -17, -18, -20, -22, -24, -27, -30]) * 1e6
    R, Rm, tm, ok = curves(water_bubble(), {"amplitude": amps})
    print("(a) amplitude (R0 0.5 um, KM, polytropic):")
    for k, a in enumerate(amps):
        rows.append(
            {"group": "amplitude", **_row(f"p_A = {a / 1e6:.0f} MPa", R[k], Rm[k], tm[k], traces)}
        )
    # the noise estimate's curvature bias: the -16 MPa curve sampled at every trace's
    # frame times (its best shared offset), no noise
    j16 = int(np.flatnonzero(amps == -16e6)[0])
    _, t16 = ensemble_residual(R[j16], traces)
    clean = [(t, _interp_R(R[j16], t + t16)) for t, _ in traces]
    for order in (1, 3):
        bias = frame_noise(clean, order)
        print(
            f"  noise estimate (order {order}) on noise-free model frames (its bias): "
            f"{100 * bias['sigma_rel']:.2f} %"
        )
        rows.append({"group": "noise bias", "order": order, "sigma_rel": bias["sigma_rel"]})
    rms_pb, choice, offs = per_trace_best(list(R), traces)
    pb = {
        "group": "per-bubble amplitude",
        "rms_rel": rms_pb,
        "amplitudes_MPa": [float(amps[j] / 1e6) for j in choice],
        "offsets_us": [o * 1e6 for o in offs],
    }
    chosen = np.array(pb["amplitudes_MPa"])
    print(
        f"  per-bubble best amplitude: rms {100 * rms_pb:.2f} %, amplitude "
        f"{chosen.mean():.2f} +- {chosen.std():.2f} MPa, offset "
        f"{np.mean(offs) * 1e6:+.2f} +- {np.std(offs) * 1e6:.2f} us"
    )
    rows.append(pb)

    # (b) nucleus size and gas content, at -24 and -16 MPa
    print("(b) nucleus and gas (KM):")
    for a in (-24e6, -16e6):
        nuclei = np.array([0.05e-6, 0.2e-6, 1e-6, 5e-6])
        R, Rm, tm, ok = curves(water_bubble(amplitude=a), nuclei=nuclei)
        for k, r0 in enumerate(nuclei):
            rows.append(
                {
                    "group": "R0",
                    **_row(f"{a / 1e6:.0f} MPa, R0 = {r0 * 1e6:g} um", R[k], Rm[k], tm[k], traces),
                }
            )
        for gas, label in (
            ("isothermal", "isothermal gas"),
            (
                imrax.gas.WithVapor(gas=imrax.Polytropic(), vapor_partial_pressure=3110.0),
                "gas + vapour 3.11 kPa",
            ),
            (
                imrax.gas.WithVapor(gas=imrax.Isothermal(), vapor_partial_pressure=3110.0),
                "isothermal + vapour",
            ),
        ):
            R, Rm, tm, ok = curves(water_bubble(amplitude=a, gas=gas), {"R0": np.array([0.5e-6])})
            rows.append(
                {"group": "gas", **_row(f"{a / 1e6:.0f} MPa, {label}", R[0], Rm[0], tm[0], traces)}
            )
        R, Rm, tm, ok = curves(water_bubble(amplitude=a, gas="energy"), {"R0": np.array([0.5e-6])})
        rows.append(
            {
                "group": "gas",
                **_row(f"{a / 1e6:.0f} MPa, energy equation", R[0], Rm[0], tm[0], traces),
            }
        )

    # (c) wall equation and medium
    print("(c) wall equation, medium:")
    for a in (-24e6, -16e6):
        for wall in ("km", "km-imr", "rp"):
            R, Rm, tm, ok = curves(water_bubble(amplitude=a, wall=wall), {"R0": np.array([0.5e-6])})
            rows.append(
                {
                    "group": "wall",
                    **_row(f"{a / 1e6:.0f} MPa, wall {wall}", R[0], Rm[0], tm[0], traces),
                }
            )
        for over, label in (
            ({"surface_tension": 0.072}, "S = 0.072 N/m (water)"),
            ({"density": 1060.0, "sound_speed": 1430.0}, "rho 1060, c 1430 (gel)"),
        ):
            R, Rm, tm, ok = curves(water_bubble(amplitude=a, **over), {"R0": np.array([0.5e-6])})
            rows.append(
                {
                    "group": "medium",
                    **_row(f"{a / 1e6:.0f} MPa, {label}", R[0], Rm[0], tm[0], traces),
                }
            )

    # (d) pulse duration and shape at -24 MPa
    print("(d) pulse duration and shape at -24 MPa:")
    freqs = np.array([0.5e6, 0.75e6, 1e6, 1.5e6, 2e6, 3e6])
    R, Rm, tm, ok = curves(water_bubble(), {"frequency": freqs})
    for k, f in enumerate(freqs):
        rows.append(
            {
                "group": "frequency",
                **_row(f"f = {f / 1e6:g} MHz (lobe {1e6 / f:.2g} us)", R[k], Rm[k], tm[k], traces),
            }
        )
    expos = np.array([1.0, 2.0, 3.7, 8.0, 16.0])
    R, Rm, tm, ok = curves(water_bubble(), {"exponent": expos})
    for k, n in enumerate(expos):
        rows.append({"group": "exponent", **_row(f"n = {n:g}", R[k], Rm[k], tm[k], traces)})
    # a tabulated 1.5-cycle pulse: compressive, rarefactional (-24 MPa), compressive
    # half-cycles of a 1 MHz sine (the array's "1.5 cycles with one rarefactional
    # half-cycle"), the compressive ones at +24 MPa
    tt = np.linspace(0.0, 1.5e-6, 601)
    pp = 24e6 * np.sin(2 * np.pi * 1e6 * tt)
    for label, p in (
        ("1.5-cycle sine, +-24 MPa", pp),
        ("negative half-sine only, -24 MPa", np.where(pp < 0, pp, 0.0)),
    ):
        forcing = imrax.TabulatedForcing(times=tt, pressures=p)
        R, Rm, tm, ok = curves(water_bubble(forcing=forcing), {"R0": np.array([0.5e-6])})
        rows.append({"group": "shape", **_row(label, R[0], Rm[0], tm[0], traces)})

    out = {"measured": meas, "rows": rows, "wall_time_s": time.perf_counter() - t_start}
    path = _report.out_dir() / "agarose_water_sweep.json"
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path} ({out['wall_time_s']:.0f} s)")


def subset(ens, n: int | None):
    """`n` traces evenly spread over the ensemble's R_max ranks (all with `None`)."""
    recs = list(ens.records)
    if n is None or n >= len(recs):
        return recs
    order = np.argsort([float(r.data.R_max) for r in recs])
    pick = sorted(int(order[int(round(i))]) for i in np.linspace(0, len(recs) - 1, n))
    return [recs[i] for i in pick]


def calibrate(recs, *, shared, local, init_shared, init_local, template, max_iterations=40):
    """The engine's joint fit of `recs` (RadiusData via SeriesRecord) with `template`."""
    from imrax.rheometry import AffineTransform, engine, problem

    data = [r.data for r in recs]
    fitted = shared + local
    tr = {"amplitude": AffineTransform(0.0, 1e6)} if "amplitude" in fitted else {}
    if "frequency" in fitted:
        tr["frequency"] = AffineTransform(0.0, 1e5)
    jm = problem.make_joint_misfit(
        data,
        template,
        shared=shared,
        local=local,
        transforms=tr,
        rtol=1e-6,
        atol=1e-8,
        max_steps=50_000,
        pad_to=32,
    )
    say = lambda line: print(f"  {line}", file=sys.stderr, flush=True)  # noqa: E731
    return engine.fit_joint(
        jm, init_shared, init_local, max_iterations=max_iterations, progress=say
    )


def _summary(res, noise_rel):
    rows = res.table(0.95)
    shared = {r["name"]: r for r in rows if r["record"] is None}
    local = {}
    for r in rows:
        if r["record"] is not None:
            local.setdefault(r["name"], []).append(r["value"])
    out = {
        "converged": bool(res.converged),
        "message": res.message,
        "iterations": int(res.n_steps),
        "wall_time_s": float(res.wall_time),
        "sigma_rel": float(res.sigma),
        "sigma_over_noise": float(res.sigma / noise_rel),
        "record_sigma_rel": [float(x) for x in res.record_sigma()],
        "shared": {
            k: {q: v[q] for q in ("value", "se", "lower", "upper")} for k, v in shared.items()
        },
        "local_mean_sd": {
            k: [float(np.mean(v)), float(np.std(v)), float(np.min(v)), float(np.max(v))]
            for k, v in local.items()
        },
        "local": local,
    }
    for k, v in out["shared"].items():
        print(
            f"  {k:<12s} {v['value']:.6g}  se {v['se']:.3g}  [{v['lower']:.6g}, {v['upper']:.6g}]"
        )
    for k, v in out["local_mean_sd"].items():
        print(f"  {k:<12s} per trace: mean {v[0]:.6g} sd {v[1]:.3g} range [{v[2]:.4g}, {v[3]:.4g}]")
    print(
        f"  residual {100 * res.sigma:.2f} % of R_max = {res.sigma / noise_rel:.2f} x the frame "
        f"noise ({100 * noise_rel:.2f} %); converged {res.converged}, {res.n_steps} "
        f"iterations, {res.wall_time:.0f} s",
        flush=True,
    )
    return out


PROTOCOLS = {
    # name: (shared, local)
    "shared": (("amplitude", "t_offset"), ()),
    "shared-amplitude": (("amplitude",), ("t_offset",)),
    "per-bubble": (("t_offset",), ("amplitude",)),
    "per-bubble-both": ((), ("amplitude", "t_offset")),
    # the nominal pulse (--amplitude), each bubble its own nucleus
    "nuclei": ((), ("R0", "t_offset")),
    "nuclei-shared-offset": (("t_offset",), ("R0",)),
}


def trimmed(rec, fraction: float):
    """The record without its frames after R_max below `fraction` R_max (the collapse)."""
    import dataclasses as dc

    if fraction <= 0:
        return rec
    t, R = np.asarray(rec.data.t), np.asarray(rec.data.R)
    keep = ~((t > t[np.argmax(R)]) & (R < fraction * R.max()))
    return dc.replace(rec, data=rec.data._subset(keep, f"trim({fraction})"))


def cmd_calibrate(args):
    ens = load(WATER)
    noise = frame_noise(frames(ens), 3)["sigma_rel"]
    recs = [trimmed(r, args.trim) for r in subset(ens, None if args.traces == 0 else args.traces)]
    print(f"{len(recs)} water traces: {', '.join(r.name for r in recs)}")
    results = {}
    for proto in args.protocol:
        shared, local = PROTOCOLS[proto]
        extra = tuple(args.free)
        shared = shared + extra
        init_s = {
            "amplitude": args.amplitude,
            "t_offset": args.offset,
            "viscosity": MU_WATER,
            "frequency": 1e6,
            "exponent": 3.7,
        }
        init_s = {k: v for k, v in init_s.items() if k in shared}
        starts = {}
        if args.local_init:  # per-trace starts {name: {R0, t_offset}} (e.g. from `nuclei`)
            rows = json.loads(pathlib.Path(args.local_init).read_text())
            starts = next(r["per_trace"] for r in rows if "per_trace" in r)
        init_l = [
            {
                k: starts.get(rec.name, {}).get(k, v) if k in ("R0", "t_offset") else v
                for k, v in (
                    ("amplitude", args.amplitude),
                    ("t_offset", args.offset),
                    ("R0", args.R0),
                )
                if k in local
            }
            for rec in recs
        ]
        template = water_bubble(amplitude=args.amplitude, R0=args.R0, wall=args.wall, gas=args.gas)
        label = proto + ("+" + "+".join(extra) if extra else "")
        print(f"== {label}: shared {shared}, per trace {local}", flush=True)
        res = calibrate(
            recs,
            shared=shared,
            local=local,
            init_shared=init_s,
            init_local=init_l,
            template=template,
            max_iterations=args.max_iterations,
        )
        results[label] = _summary(res, noise)
    out = {
        "traces": [r.name for r in recs],
        "trim": args.trim,
        "gas": args.gas,
        "amplitude_start": args.amplitude,
        "noise_rel": noise,
        "R0": args.R0,
        "wall": args.wall,
        "results": results,
    }
    path = _report.out_dir() / f"agarose_water_calibrate_{args.tag}.json"
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


def gel_bubble(model="nh", amplitude=-24e6, frequency=1e6, **over):
    """Table I's 0.3 % gel (`imrax.preset("agarose-0.3-<model>")`), polytropic gas."""
    import imrax

    return imrax.preset(
        f"agarose-0.3-{model}", gas="polytropic", amplitude=amplitude, frequency=frequency, **over
    )


def cmd_gel03(args):
    """Table I's 0.3 % gels driven by the pulse calibrated on water: R_max, t(R_max) against
    the 0.3 % ensemble's, and the amplitude each would need."""
    ens = load(GEL03)
    traces = frames(ens)
    meas = measured(traces)
    print("measured 0.3 %:", json.dumps(meas))
    rows = []
    for model in ("nh", "qlkv"):
        amps = np.array(sorted({args.amplitude, *np.arange(-10e6, -40.5e6, -2e6)}))
        R, Rm, tm, ok = curves(gel_bubble(model, frequency=args.frequency), {"amplitude": amps})
        for k, a in enumerate(amps):
            Rk, Rmk, tmk = R[k], Rm[k], tm[k]
            if not np.isfinite(Rmk):
                j = int(np.nanargmax(Rk))
                Rmk, tmk = float(Rk[j]), float(TS[j])
            rms, t0 = ensemble_residual(Rk, traces)
            row = {
                "model": model,
                "amplitude_MPa": float(a / 1e6),
                "frequency_MHz": args.frequency / 1e6,
                "R_max_um": float(Rmk * 1e6),
                "t_Rmax_us": float(tmk * 1e6),
                "t_Rmax_camera_water_clock_us": float((tmk - args.offset) * 1e6),
                "best_offset_us": t0 * 1e6,
                "rms_rel": rms,
            }
            rows.append(row)
            mark = "  <- calibrated" if a == args.amplitude else ""
            print(
                f"  {model:4s} p_A {a / 1e6:6.1f} MPa: R_max {row['R_max_um']:6.1f} um, "
                f"t(R_max) {row['t_Rmax_us']:5.2f} us (camera, water's offset: "
                f"{row['t_Rmax_camera_water_clock_us']:5.2f}); best shared offset "
                f"{t0 * 1e6:+.2f} us, rms {100 * rms:5.1f} %{mark}",
                flush=True,
            )
    out = {"measured": meas, "args": vars(args), "rows": rows}
    tag = f"{-args.amplitude / 1e6:g}MPa_{args.frequency / 1e6:g}MHz"
    path = _report.out_dir() / f"agarose_gel03_pulse_{tag}.json"
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


def cmd_duration(args):
    """Pulse duration against shape: for each lobe frequency, every trace against its best
    amplitude of a 1 MPa grid (its own offset); rms split by R above / below R_max / 2."""
    traces = frames(load(WATER))
    amps = -np.arange(4e6, 60.5e6, 1e6)
    rows = []
    for f in args.frequencies:
        R, *_ = curves(water_bubble(frequency=f), {"amplitude": amps})
        rms, choice, offs = per_trace_best(list(R), traces)
        ch, ci = amps[choice], np.array(choice)
        hi, lo = [], []
        for (t, Rr), c, o in zip(traces, choice, offs):
            r = (_interp_R(R[c], t + o) - Rr) / Rr.max()
            big = Rr > 0.5 * Rr.max()
            hi += list(r[big])
            lo += list(r[~big])
        row = {
            "frequency_MHz": f / 1e6,
            "rms_rel": rms,
            "rms_rel_above_half": float(np.sqrt(np.mean(np.square(hi)))),
            "rms_rel_below_half": float(np.sqrt(np.mean(np.square(lo)))),
            "amplitude_mean_MPa": float(ch.mean() / 1e6),
            "amplitude_sd_MPa": float(ch.std() / 1e6),
            "grid_edge_hits": int(np.sum((ci == 0) | (ci == amps.size - 1))),
            "offset_mean_us": float(np.mean(offs) * 1e6),
            "offset_sd_us": float(np.std(offs) * 1e6),
        }
        rows.append(row)
        print(
            f"  f {f / 1e6:4.2g} MHz: rms {100 * rms:5.2f} % (R > R_max/2: "
            f"{100 * row['rms_rel_above_half']:.2f} %, below: {100 * row['rms_rel_below_half']:.2f} %)"
            f", p_A {row['amplitude_mean_MPa']:.2f} +- {row['amplitude_sd_MPa']:.2f} MPa, offset "
            f"{row['offset_mean_us']:+.2f} +- {row['offset_sd_us']:.2f} us, edge hits "
            f"{row['grid_edge_hits']}",
            flush=True,
        )
    path = _report.out_dir() / "agarose_water_duration.json"
    path.write_text(json.dumps(rows, indent=2))
    print(f"wrote {path}")


def cmd_nuclei(args):
    """Nanometre nuclei at the nominal pulse: a nucleus whose Laplace pressure 2S/R0 is
    comparable with the tension grows late and less (Blake's threshold). For each R0 of the
    grid: R_max, t(R_max), the ensemble rms; and every trace against its best R0 (its own
    offset)."""
    ens = load(WATER)
    traces = frames(ens)
    nuclei = np.geomspace(args.smallest, args.largest, args.n)
    rows = []
    for a in args.amplitudes:
        R, Rm, tm, ok = curves(water_bubble(amplitude=a), nuclei=nuclei)
        for k, r0 in enumerate(nuclei):
            rows.append(
                {
                    "group": "R0",
                    "amplitude_MPa": a / 1e6,
                    "R0_m": float(r0),
                    **_row(
                        f"{a / 1e6:.0f} MPa, R0 = {r0 * 1e9:.3g} nm", R[k], Rm[k], tm[k], traces
                    ),
                }
            )
        good = [k for k in range(nuclei.size) if np.nanmax(R[k]) > 20e-6]
        rms, choice, offs = per_trace_best([R[k] for k in good], traces)
        ch = nuclei[np.array(good)[choice]]
        row = {
            "group": "per-bubble R0",
            "amplitude_MPa": a / 1e6,
            "rms_rel": rms,
            "R0_median_m": float(np.median(ch)),
            "R0_q10_q90_m": [float(np.quantile(ch, 0.1)), float(np.quantile(ch, 0.9))],
            "grid_edge_hits": int(np.sum((ch == nuclei[good[0]]) | (ch == nuclei[good[-1]]))),
            "offset_mean_us": float(np.mean(offs) * 1e6),
            "offset_sd_us": float(np.std(offs) * 1e6),
            "per_trace": {
                r.name: {"R0": float(r0), "t_offset": float(o)}
                for r, r0, o in zip(ens.records, ch, offs)
            },
        }
        rows.append(row)
        print(
            f"  {a / 1e6:.0f} MPa, per-bubble best R0: rms {100 * rms:.2f} %, R0 median "
            f"{row['R0_median_m'] * 1e9:.3g} nm (10-90 %: {row['R0_q10_q90_m'][0] * 1e9:.3g}-"
            f"{row['R0_q10_q90_m'][1] * 1e9:.3g} nm), edge hits {row['grid_edge_hits']}, offset "
            f"{row['offset_mean_us']:+.2f} +- {row['offset_sd_us']:.2f} us",
            flush=True,
        )
    path = _report.out_dir() / "agarose_water_nuclei.json"
    path.write_text(json.dumps(rows, indent=2))
    print(f"wrote {path}")


def cmd_frames(args):
    """The residuals of a calibration fit frame by frame: the traces share the camera's
    frame delays, so a frame whose time is off shows the same residual in every trace.
    Per frame time (10 ns bins): the mean residual over the traces, its standard error, the
    time error it means (mean residual x R_max / the model's dR/dt), and the rms left when
    the per-frame means are removed."""
    from imrax import rheometry as rh

    d = json.loads(pathlib.Path(args.json).read_text())
    res = d["results"][args.result]
    ens = load(WATER)
    byname = {r.name: r for r in ens.records}
    per_frame: dict = {}
    rows_all = []
    for k, name in enumerate(d["traces"]):
        rec = trimmed(byname[name], d.get("trim", 0.0))
        t, R = np.asarray(rec.data.t), np.asarray(rec.data.R)
        values = {n: res["local"][n][k] for n in res["local"]}
        values.update({n: v["value"] for n, v in res["shared"].items()})
        t0 = values.pop("t_offset")
        b = water_bubble(R0=d["R0"], wall=d["wall"], gas=d.get("gas", "polytropic"))
        import imrax

        b = imrax.with_parameters(b, **values)
        model = rh.simulate_record(b, t, offset=t0, rtol=1e-7, atol=1e-9, max_steps=200_000)
        h = 5e-9
        slope = (
            rh.simulate_record(b, t + h, offset=t0, rtol=1e-7, atol=1e-9, max_steps=200_000)
            - rh.simulate_record(b, t - h, offset=t0, rtol=1e-7, atol=1e-9, max_steps=200_000)
        ) / (2 * h)
        r = (model - R) / R.max()
        for ti, ri, si, Ri in zip(t, r, slope, R):
            per_frame.setdefault(round(ti * 1e8), []).append((ri, si / R.max(), Ri / R.max()))
            rows_all.append((round(ti * 1e8), ri))
    table = []
    means = {}
    for key in sorted(per_frame):
        v = np.array(per_frame[key])
        if v.shape[0] < 3:
            continue
        m, se = float(v[:, 0].mean()), float(v[:, 0].std(ddof=1) / math.sqrt(v.shape[0]))
        means[key] = m
        table.append(
            {
                "t_us": key / 100,
                "n": int(v.shape[0]),
                "mean_rel": m,
                "se_rel": se,
                "time_error_ns": float(np.mean(v[:, 0] / v[:, 1]) * 1e9),
                "R_over_Rmax": float(v[:, 2].mean()),
            }
        )
        print(
            f"  t {key / 100:6.2f} us ({v.shape[0]:2d} traces, R/R_max {v[:, 2].mean():.2f}): "
            f"mean residual {100 * m:+5.2f} +- {100 * se:4.2f} %, i.e. a frame-time error "
            f"{table[-1]['time_error_ns']:+6.0f} ns",
            flush=True,
        )
    r_all = np.array([r for _, r in rows_all])
    left = np.array([r - means.get(key, 0.0) for key, r in rows_all])
    out = {
        "source": args.json,
        "result": args.result,
        "rms_rel": float(np.sqrt(np.mean(r_all**2))),
        "rms_rel_per_frame_means_removed": float(np.sqrt(np.mean(left**2))),
        "frames": table,
    }
    print(
        f"  rms {100 * out['rms_rel']:.2f} %; with each frame time's mean removed "
        f"{100 * out['rms_rel_per_frame_means_removed']:.2f} %"
    )
    path = _report.out_dir() / f"agarose_water_frames_{pathlib.Path(args.json).stem}.json"
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("noise")
    sub.add_parser("sweep")
    c = sub.add_parser("calibrate")
    c.add_argument("--traces", type=int, default=12, help="traces (0: all 87)")
    c.add_argument(
        "--protocol", nargs="+", default=["shared", "per-bubble"], choices=list(PROTOCOLS)
    )
    c.add_argument(
        "--free", nargs="*", default=[], help="more shared: viscosity, frequency, exponent"
    )
    c.add_argument("--amplitude", type=float, default=-16e6)
    c.add_argument("--offset", type=float, default=0.0)
    c.add_argument("--R0", type=float, default=0.5e-6)
    c.add_argument("--wall", default="km")
    c.add_argument("--max-iterations", type=int, default=40)
    c.add_argument("--tag", default="subset")
    c.add_argument(
        "--trim", type=float, default=0.0, help="drop frames after R_max below this x R_max"
    )
    c.add_argument("--gas", default="polytropic")
    c.add_argument("--local-init", help="a nuclei JSON: per-trace starts of R0, t_offset")
    d = sub.add_parser("duration")
    d.add_argument("--frequencies", type=float, nargs="+", default=[0.5e6, 1e6, 2e6, 4e6])
    n = sub.add_parser("nuclei")
    n.add_argument("--amplitudes", type=float, nargs="+", default=[-24e6])
    n.add_argument("--smallest", type=float, default=2e-9)
    n.add_argument("--largest", type=float, default=50e-9)
    n.add_argument("--n", type=int, default=15)
    fr = sub.add_parser("frames")
    fr.add_argument("json", help="a calibrate JSON (out/agarose_water_calibrate_*.json)")
    fr.add_argument("--result", default="per-bubble-both")
    g = sub.add_parser("gel03")
    g.add_argument("--amplitude", type=float, required=True, help="calibrated p_A [Pa]")
    g.add_argument("--frequency", type=float, default=1e6, help="calibrated f [Hz]")
    g.add_argument("--offset", type=float, default=0.0, help="water's t_offset [s]")
    args = p.parse_args()
    import jax

    jax.config.update("jax_enable_x64", True)
    {
        "noise": cmd_noise,
        "sweep": cmd_sweep,
        "calibrate": cmd_calibrate,
        "gel03": cmd_gel03,
        "duration": cmd_duration,
        "nuclei": cmd_nuclei,
        "frames": cmd_frames,
    }[args.cmd](args)


if __name__ == "__main__":
    main()
