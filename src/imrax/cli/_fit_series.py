"""`imrax fit MANIFEST.csv` (or `imrax fit A.csv B.csv ... --amplitudes P1,P2,...`): a
histotripsy pressure series fitted jointly ([`imrax.rheometry.series.fit_series`][]): a
shared table of the gel's parameters and a per-record table of each record's R0, time offset
and residual."""

from __future__ import annotations

import argparse
import os
import sys

from ._fit_shared import (
    columns,
    interval_rows,
    intervals,
    parse_init,
    plot_intervals,
    read_record,
    write_json,
)


def series_records(args: argparse.Namespace, files: list[str]) -> tuple[list, str]:
    """The series' `SeriesRecord`s and a label of where they came from."""
    from ..rheometry.lab_ensembles import is_lab_ensemble
    from ..rheometry.series import (
        SeriesRecord,
        check_amplitudes,
        is_manifest,
        load_manifest,
    )
    from ._common import UserError
    from ._design import _numbers

    if any(is_lab_ensemble(f) for f in files):
        from ._ensemble import ensemble_records

        return ensemble_records(args, files)

    manifests = [f for f in files if is_manifest(f)]
    if manifests:
        if len(files) > 1:
            raise UserError(
                f"{manifests[0]} is a series manifest: give one manifest, or "
                "record files with --amplitudes, not both"
            )
        if args.amplitudes is not None:
            raise UserError(
                f"--amplitudes: {files[0]} is a manifest, which lists each "
                "record's amplitude (column amplitude_Pa); drop --amplitudes"
            )
        from ._inputs import check_units

        recs = load_manifest(files[0], **columns(args))
        for rec in recs:
            check_units(rec.data, args)
        return recs, files[0]
    if args.amplitudes is None:
        raise UserError(
            f"{len(files)} record files: give each one's pulse amplitude in Pa "
            "with --amplitudes P1,P2,... (or list them in a manifest with the "
            "header file,amplitude_Pa)"
        )
    amps = _numbers(args.amplitudes, "--amplitudes")
    if len(amps) != len(files):
        raise UserError(
            f"--amplitudes: {len(amps)} value(s) for {len(files)} record file(s): "
            "give one amplitude in Pa per file, in the files' order"
        )
    check_amplitudes(amps, [f"--amplitudes value {i + 1} ({f})" for i, f in enumerate(files)])
    seen = {}
    for i, f in enumerate(files):
        key = os.path.normcase(os.path.abspath(f))
        if key in seen:
            raise UserError(
                f"record file {f} is given twice (positions {seen[key] + 1} and "
                f"{i + 1}): list each record once"
            )
        seen[key] = i
    stems = [os.path.splitext(os.path.basename(f))[0] for f in files]
    names = [s if stems.count(s) == 1 else f for s, f in zip(stems, files)]
    recs = []
    for f, a, n in zip(files, amps, names):
        recs.append(
            SeriesRecord(
                data=read_record(f, args, name=n),
                amplitude=float(a),
                name=n,
                file=os.path.abspath(f),
            )
        )
    return recs, f"{len(files)} record files"


def _rows_with_rel(rows, level):
    """`JointFitResult.table()` rows in the single fit's JSON shape (`rel_se` for the
    log-scaled parameters, i.e. all but the time offset)."""
    out = []
    for r in rows:
        rel = None if r["name"] == "t_offset" or not r["value"] else r["se"] / abs(r["value"])
        out.append(
            {
                "name": r["name"],
                "label": r["label"],
                "unit": r["unit"],
                "value": r["value"],
                "se": r["se"],
                "rel_se": rel,
                "lower": r["lower"],
                "upper": r["upper"],
                "level": level,
                "identified": r["identified"],
            }
        )
    return out


def _series_report(res, recs, level=0.95):
    """`(shared rows, per-record dicts)` of a series fit, in SI units."""
    from ..rheometry.series import failed_records

    rows = res.table(level)
    shared = _rows_with_rel([r for r in rows if r["record"] is None], level)
    bad = set(failed_records(res))
    sig = res.record_sigma()
    records = []
    for k, rec in enumerate(recs):
        name = res.misfit.names[k]
        m = res.misfit.record(k)
        scale = float(m.R_scale)
        local = _rows_with_rel([r for r in rows if r["record"] == name], level)
        records.append(
            {
                "name": name,
                "file": rec.file,
                "amplitude_Pa": rec.amplitude,
                "metadata": dict(rec.metadata),
                "n_frames": len(rec.data),
                "parameters": local,
                **{r["name"] + ("_m" if r["name"] == "R0" else "_s"): r["value"] for r in local},
                "residual_rms_m": float(sig[k]) * scale,
                "residual_rms_rel": float(sig[k]),
                "R_max_m": scale,
                "solve_failed": name in bad,
            }
        )
    return shared, records


def _format_series(res, shared, records) -> str:
    pct = "95 % Laplace interval"
    lines = [
        "shared parameters:",
        (f"  {'parameter':<14} {'value':>12} {'std err':>11} {'rel':>8}   {pct:<27} identified"),
    ]
    for r in shared:
        label = f"{r['label']} [{r['unit']}]" if r["unit"] not in ("", "-") else r["label"]
        rel = "" if r["rel_se"] is None else f"{100 * r['rel_se']:7.2f}%"
        lines.append(
            f"  {label:<14} {r['value']:12.5g} {r['se']:11.3g} {rel:>8}   "
            f"[{r['lower']:11.4g}, {r['upper']:11.4g}]  "
            f"{'yes' if r['identified'] else 'NO'}"
        )
    width = max([6] + [len(r["name"]) for r in records])
    lines += [
        "",
        "records:",
        (
            f"  {'record':<{width}} {'p_A [MPa]':>9} {'R0 [um]':>9} {'s.e.':>8} "
            f"{'t_offset [us]':>13} {'s.e. [us]':>9} {'frames':>6} {'rms [um]':>8}"
        ),
    ]
    for r in records:
        p = {row["name"]: row for row in r["parameters"]}
        R0, t0 = p.get("R0"), p.get("t_offset")
        cells = [f"  {r['name']:<{width}} {r['amplitude_Pa'] / 1e6:9.4g}"]
        cells.append(
            f"{R0['value'] * 1e6:9.4g} {100 * R0['rel_se']:7.1f}%" if R0 else f"{'':9} {'':8}"
        )
        cells.append(
            f"{t0['value'] * 1e6:13.4f} {t0['se'] * 1e6:9.3g}" if t0 else f"{'':13} {'':9}"
        )
        cells.append(f"{r['n_frames']:6d} {r['residual_rms_m'] * 1e6:8.3f}")
        lines.append(" ".join(cells) + ("   SOLVE FAILED" if r["solve_failed"] else ""))
    return "\n".join(lines)


def run(args: argparse.Namespace, files: list[str]) -> int:
    from ._common import UserError

    if args.model == "both":
        raise UserError(
            "--model both compares the models on one record; fit a series with "
            "--model qlkv or --model nh"
        )
    for opt, bad in (
        ("--method optax", args.method == "optax"),
        ("--window", args.window is not None),
        ("--multistart", args.multistart != 1),
    ):
        if bad:
            raise UserError(
                f"{opt} is for one record; a series is fitted by "
                "Levenberg-Marquardt over every frame of every record from its "
                "start scan"
            )
    if args.max_iterations is not None and args.max_iterations < 1:
        raise UserError(f"--max-iterations must be a positive integer, got {args.max_iterations}")
    recs, where = series_records(args, files)
    init = parse_init(args.init)
    from ..rheometry.series import failed_records, fit_series, plot_series
    from ..rheometry.verdict import convergence_verdict

    progress = (
        None
        if args.quiet
        else (lambda line: print(f"imrax fit: {line}", file=sys.stderr, flush=True))
    )
    n_frames = sum(len(r.data) for r in recs)
    amps = [r.amplitude for r in recs]
    print(
        f"series          {where} ({len(recs)} records, {n_frames} frames; amplitudes "
        f"{min(amps) / 1e6:.4g} to {max(amps) / 1e6:.4g} MPa)"
    )
    res = fit_series(
        recs,
        model=args.model,
        gas=args.gas,
        n_points=args.points,
        init=init,
        rtol=args.rtol,
        max_iterations=60 if args.max_iterations is None else args.max_iterations,
        pad_to=args.pad_to,
        progress=progress,
    )
    shared, records = _series_report(res, recs)
    local = ", ".join(res.records[0])  # the per-record parameters' names
    print(
        f"model           {args.model} (gas={args.gas}); shared "
        f"{', '.join(r['label'] for r in shared)}; per record {local}"
    )
    print(
        f"converged       {convergence_verdict(res.converged, res.message)}; "
        f"{res.n_steps} iterations, "
        f"{res.wall_time:.1f} s ({res.compile_time:.1f} s compiling)"
    )
    print(f"residual        {100 * res.sigma:.3f} % of each record's R_max (rms, all records)")
    print(_format_series(res, shared, records))
    profs = None if args.uncertainty == "laplace" else intervals(res, args)
    shared, extra = interval_rows(shared, profs)
    summary = res.summary()
    out = {
        "kind": "series",
        "model": args.model,
        "gas": args.gas,
        "n_points": args.points,
        "data": [os.path.abspath(f) for f in files],
        "n_records": len(recs),
        "n_frames": int(res.n_frames),
        "parameters": shared,
        "records": records,
        "failed_records": failed_records(res),
        "loss": float(res.loss),
        "sigma_rel": float(res.sigma),
        "iterations": int(res.n_steps),
        "converged": bool(res.converged),
        "wall_time_s": float(res.wall_time),
        "compile_time_s": float(res.compile_time),
        "message": res.message,
        "correlation": summary.get("correlation"),
        "best_elastic_combination": summary.get("best_elastic_combination"),
        "interval_method": args.uncertainty,
        **extra,
    }
    write_json(out, args.out)
    if args.plot:
        plot_series(
            res,
            args.plot,
            amplitudes=amps,
            title=f"{os.path.basename(files[0]) if len(files) == 1 else where}: "
            f"{args.model} fit, " + ", ".join(f"{r['label']} = {r['value']:.4g}" for r in shared),
        )
        print(f"wrote           {args.plot}")
    if args.uncertainty_plot:
        args.data = where
        plot_intervals({args.model: profs}, args)
    bad = out["failed_records"]
    if bad:
        print(
            f"imrax fit: error: the solve of record(s) {', '.join(bad)} failed at the "
            "optimum (their frames carry the penalty residual): check their amplitudes, "
            "or drop them from the series",
            file=sys.stderr,
        )
    return 0 if res.converged and not bad else 1
