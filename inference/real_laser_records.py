"""Every real laser record of the studies through the user's command, `imrax fit --scene laser`.

    python inference/real_laser_records.py [--protocol imrax|imr] [--model nh|qlkv]
        [--only SUBSTRING ...] [--out out/real_laser] [--json out/real_laser.json]
    python inference/real_laser_records.py --merge out/a.json out/b.json [--json all.json]

Runs, in a fresh process each (as a user would, the program cache shared), `imrax fit
RECORD --scene laser --model nh --protocol imrax --out ... --plot ...` on each record of
the five studies in `docs/real_data.md`: the stiff-PA record of Estrada et al. (2018), the
five Brown (2023) PA traces (alone, and the five jointly), the soft-PA record of the Franck
lab, the 20 PEG-8k/water and 5 PAAm/alginate trials of bdt_yang. (The pIMR tables hold
no R(t) traces.) The imrax protocol: vapour mass transfer, the start held at the peak
the frames give (`imrax.rheometry.events.peak_from_frames`), R_eq fitted; `--protocol imr`
holds R_eq at the tail and starts at the R_max frame.

Printed per record: frames, wall time of the command, converged, residual RMS, G and mu with
their standard errors (the start's uncertainty included) and 95 % intervals, R_eq, the first
rebound against the data's, and whether the held peak time lies inside the frames' bracket.
Each command's JSON and PNG are kept under `--out`.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "inference"))

import _report  # noqa: E402


def records(real: pathlib.Path) -> list[tuple[str, list[str], list[str]]]:
    """(label, files, extra CLI arguments) of every record of the studies."""
    out = [("estrada/PAstiff_xy002", [str(real / "pa_estrada_2018/PAstiff_xy002_RofT.csv")], [])]
    brown = sorted((real / "pa_brown_2023").glob("PolyAcry_*.csv"))
    col = ["--radius-column", "R_a_m"]
    out += [(f"brown/{p.stem}", [str(p)], col) for p in brown]
    out.append(("brown/joint (5 traces)", [str(p) for p in brown], col))
    out.append(("franck/A_E2_002", [str(real / "softpa_franck_da/A_E2_002.csv")], []))
    for folder in ("PEG8K_water", "PAAm_alginate_0p3perc"):
        for p in sorted((real / "bdt_yang" / folder).glob("trial_*.csv")):
            out.append((f"{folder.split('_')[0]}/{p.stem}", [str(p)], []))
    return out


def run_one(label, files, extra, args) -> dict:
    tag = label.replace("/", "_").replace(" ", "_").replace("(", "").replace(")", "")
    out_json = pathlib.Path(args.out) / f"{tag}_{args.model}_{args.protocol}.json"
    out_png = out_json.with_suffix(".png")
    cmd = [
        str(pathlib.Path(sys.executable).parent / "imrax"),
        "fit",
        *files,
        "--scene",
        "laser",
        "--model",
        args.model,
        "--protocol",
        args.protocol,
        *extra,
        "--out",
        str(out_json),
        "--plot",
        str(out_png),
        "--force",
    ]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    row = {"label": label, "command": " ".join(cmd), "wall_s": wall, "rc": proc.returncode}
    if not out_json.exists() or proc.returncode not in (0, 1):
        row["error"] = (proc.stderr or proc.stdout)[-2000:]
        return row
    res = json.loads(out_json.read_text())
    params = {p["name"]: p for p in res["parameters"]}
    row.update(
        converged=res.get("converged"),
        iterations=res.get("iterations"),
        n_frames=res.get("n_frames"),
        residual_um=[1e6 * s for s in res["residual_rms_m"]],
        parameters=params,
        first_rebound=res.get("first_rebound"),
        start=res.get("start"),
        json=str(out_json),
        png=str(out_png),
    )
    return row


def _peak_inside(row) -> str:
    st = row.get("start") or {}
    peaks = [r["peak"] for r in st.get("records", []) if r.get("peak")]
    if not peaks:
        return "-"
    ok = [p["bracket_s"][0] <= p["t_peak_s"] <= p["bracket_s"][1] for p in peaks]
    return "yes" if all(ok) else "NO"


def _pm(params, name, scale, fmt):
    p = next((v for k, v in params.items() if k == name or k.startswith(name + "[")), None)
    if p is None:
        return "-"
    return (
        f"{p['value'] * scale:{fmt}} +- {p['se'] * scale:{fmt}} "
        f"[{p['lower'] * scale:{fmt}}, {p['upper'] * scale:{fmt}}]"
    )


def report(rows) -> None:
    print(
        "\n| record | frames | wall [s] | converged | residual [um] | G [kPa] (95 %) | "
        "mu [Pa s] (95 %) | R_eq [um] | first rebound [um] model / data | peak in bracket |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['label']} | | {r['wall_s']:.0f} | error: {r['error'][-120:]!r} |")
            continue
        p = r["parameters"]
        req = [v["value"] * 1e6 for k, v in p.items() if k.startswith("R_eq") or k == "R0"]
        rb = [
            f"{b['model_m'] * 1e6:.1f} / {b['data_m'] * 1e6:.1f}"
            for b in (r["first_rebound"] or [])
            if b.get("model_m") is not None and b.get("data_m") is not None
        ]
        print(
            f"| {r['label']} | {r['n_frames']} | {r['wall_s']:.0f} | {r['converged']} | "
            f"{', '.join(f'{s:.2f}' for s in r['residual_um'])} | "
            f"{_pm(p, 'shear_modulus', 1e-3, '.3g')} | {_pm(p, 'viscosity', 1.0, '.3g')} | "
            f"{', '.join(f'{v:.1f}' for v in req)} | {'; '.join(rb)} | {_peak_inside(r)} |"
        )
    walls = [r["wall_s"] for r in rows]
    print(
        f"\n{len(rows)} commands; wall time per command: median {sorted(walls)[len(walls) // 2]:.0f} s, "
        f"longest {max(walls):.0f} s ({max(rows, key=lambda r: r['wall_s'])['label']}); "
        f"over 180 s: {sum(w > 180 for w in walls)}"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--protocol", default="imrax", choices=["imrax", "imr"])
    ap.add_argument("--model", default="nh", choices=["nh", "qlkv"])
    ap.add_argument("--only", nargs="*", help="run only the records whose label contains one")
    ap.add_argument("--out", default="out/real_laser", help="folder for each command's files")
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--merge", nargs="+", metavar="JSON", help="print the rows of several runs")
    args = ap.parse_args(argv)
    if args.merge:
        rows = [r for p in args.merge for r in json.loads(pathlib.Path(p).read_text())]
        report(rows)
        if args.json:
            pathlib.Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
        return
    real = _report.real_dir_or_exit()
    os.makedirs(args.out, exist_ok=True)
    todo = [r for r in records(real) if not args.only or any(s in r[0] for s in args.only)]
    rows = []
    for label, files, extra in todo:
        row = run_one(label, files, extra, args)
        rows.append(row)
        print(
            f"{label}: {row['wall_s']:.0f} s, rc {row['rc']}"
            + (f", residual {row['residual_um']} um" if "residual_um" in row else "")
            + (f"\n{row['error']}" if "error" in row else ""),
            flush=True,
        )
        if args.json:
            pathlib.Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            pathlib.Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    report(rows)


if __name__ == "__main__":
    main()
