"""Pressure series: the manifest, `fit_series` from a start without the truth, and `imrax fit
MANIFEST.csv` end to end (issue 19, item 5)."""

import json

import numpy as np
import pytest

import imrax
from imrax import rheometry as rh
from imrax.cli import main
from imrax.rheometry import series

# --------------------------------------------------------------------------------------
# The manifest

_RECORD = "t_s,R_m\n" + "".join(f"{k * 2e-7:.3e},{(10 + k) * 1e-6:.3e}\n" for k in range(8))


def _folder(tmp_path, manifest: str, files=("a.csv", "b.csv", "c.csv")):
    for f in files:
        (tmp_path / f).write_text(_RECORD)
    path = tmp_path / "manifest.csv"
    path.write_text(manifest)
    return path


def test_manifest_reads_records_amplitudes_and_metadata(tmp_path, monkeypatch):
    sub = tmp_path / "series"
    sub.mkdir()
    path = _folder(
        sub, "file,amplitude_Pa,operator,focus_mm\na.csv,-12e6,ab,1.5\nb.csv,-2.4e7,cd,\n"
    )
    monkeypatch.chdir(tmp_path)  # paths are relative to the manifest, not the cwd
    recs = series.load_manifest(path)
    assert [r.name for r in recs] == ["a", "b"]
    assert [r.amplitude for r in recs] == [-12e6, -24e6]
    assert recs[0].metadata == {"operator": "ab", "focus_mm": 1.5}
    assert recs[1].metadata == {"operator": "cd", "focus_mm": None}
    assert len(recs[0].data) == 8 and recs[0].data.name == "a"
    assert recs[0].file == str((sub / "a.csv").resolve())
    assert series.is_manifest(path) and not series.is_manifest(sub / "a.csv")


def test_a_manifest_frequency_sets_that_records_pulse(tmp_path):
    path = _folder(tmp_path, "file,amplitude_Pa,frequency_Hz\na.csv,-12e6,1.5e6\nb.csv,-24e6,\n")
    recs = series.load_manifest(path)
    pulses = series._pulses(recs)
    assert pulses == [{"frequency": 1.5e6}, {}]
    t = series._templates("nh", [r.amplitude for r in recs], "polytropic", 1, pulses)
    default = imrax.preset("agarose-0.3-nh", gas="polytropic").forcing.frequency
    assert float(t[0].forcing.frequency) == 1.5e6 != float(default)
    assert float(t[1].forcing.frequency) == float(default)
    assert float(t[0].forcing.amplitude) == -12e6 and float(t[1].forcing.amplitude) == -24e6
    bad = _folder(tmp_path, "file,amplitude_Pa,frequency_Hz\na.csv,-12e6,-3\n")
    with pytest.raises(ValueError, match="frequency_Hz"):
        series._pulses(series.load_manifest(bad))


def test_a_bubble_template_is_a_series_model():
    """fit_series takes an imrax.Bubble as its model: each record gets that template at its
    amplitude, the gel's declared parameters are the shared ones."""
    b = imrax.preset("agarose-1.0-qlkv", gas="polytropic")
    t = series._templates(b, [-12e6, -30e6], "energy", 25)
    assert [float(x.forcing.amplitude) for x in t] == [-12e6, -30e6]
    assert type(t[0].gas) is type(b.gas)  # its own gas, not `gas=`
    assert float(t[1].gel.shear_modulus) == float(b.gel.shear_modulus)
    assert series._gel_names(b) == ("shear_modulus", "stiffening", "viscosity")
    assert series._gel_names(imrax.preset("agarose-1.0-nh")) == ("shear_modulus", "viscosity")


@pytest.mark.parametrize(
    "manifest, needles",
    [
        ("file,amplitude_Pa\na.csv,-12e6\nmissing.csv,-16e6\n", ["row 2", "not found"]),
        ("file,amplitude_Pa\na.csv,\nb.csv,-16e6\n", ["row 1", "empty"]),
        ("file,amplitude_Pa\na.csv,-12e6\nb.csv,minus 16\n", ["row 2", "as a number"]),
        ("file,amplitude_Pa\na.csv,-12e6\nb.csv,-16e6\na.csv,-20e6\n", ["row 3", "repeats row 1"]),
        ("file,amplitude_MPa\na.csv,-12\nb.csv,-16\n", ["amplitude_MPa", "must be in Pa"]),
        ("file,amplitude\na.csv,-12e6\n", ["'amplitude'", "must be in Pa"]),
        ("file,amplitude_Pa,amplitude_MPa\na.csv,-12e6,-12\n", ["mixed units"]),
        ("file,amplitude_Pa\na.csv,-12e6\nb.csv,-16 MPa\n", ["row 2", "unit"]),
        ("file,amplitude_Pa\na.csv,-12e6\nb.csv,-16\nc.csv,-20e6\n", ["row 2", "mixed units"]),
        ("file,amplitude_Pa\na.csv,-12\nb.csv,-16\n", ["look like MPa"]),
        ("file,amplitude_Pa\na.csv,-12e6\nb.csv,nan\n", ["row 2", "not finite"]),
        ("file,amplitude_Pa\na.csv,0\n", ["row 1", "is 0"]),
        ("file,amplitude_Pa\n", ["no rows"]),
        ("file,operator\na.csv,ab\n", ["no amplitude_Pa column"]),
        ("file,amplitude_Pa\na.csv,-12e6,extra\n", ["row 1", "fields"]),
    ],
    ids=[
        "missing-file",
        "empty-amplitude",
        "non-numeric",
        "repeated-file",
        "MPa-column",
        "no-unit-column",
        "two-unit-columns",
        "unit-in-value",
        "mixed-units",
        "all-MPa",
        "nan",
        "zero",
        "no-rows",
        "no-amplitude-column",
        "extra-field",
    ],
)
def test_manifest_errors_are_one_line_naming_the_row(tmp_path, manifest, needles):
    path = _folder(tmp_path, manifest)
    with pytest.raises(ValueError) as e:
        series.load_manifest(path)
    msg = str(e.value)
    assert len(msg.splitlines()) == 1, msg
    for needle in needles:
        assert needle in msg, msg
    # the command says the same in one line, exit status 2, before any fit
    out = tmp_path / "fit.json"
    assert main(["fit", str(path), "--out", str(out), "--quiet"]) == 2
    assert not out.exists()


def test_a_bad_record_is_named_with_its_manifest_row(tmp_path):
    path = _folder(tmp_path, "file,amplitude_Pa\na.csv,-12e6\nb.csv,-16e6\n")
    (tmp_path / "b.csv").write_text("t_s,R_m\n0,1e-5\n1e-7,2e-5\n")
    with pytest.raises(ValueError, match=r"row 2 \(line 3\) \(b.csv\): .*at least 5"):
        series.load_manifest(path)


def test_fit_series_validates_its_arguments():
    d = rh.from_arrays(np.arange(8) * 2e-7, (10 + np.arange(8)) * 1e-6, name="a")
    e = rh.from_arrays(np.arange(8) * 2e-7, (10 + np.arange(8)) * 1e-6, name="b")
    cases = [
        (([d, e], [-12e6]), {}, "`amplitudes` holds 1 values for 2 records"),
        (([d, e], [-12e6, 0.0]), {}, "`amplitudes[1]`"),
        (([d, e], [-12e6, np.inf]), {}, "not finite"),
        (([d, e], [-12e6, -20e6]), {"model": "kv"}, "`model`"),
        (([d, d], [-12e6, -20e6]), {}, "share the name"),
        (([d, e],), {}, "`amplitudes` is missing"),
        (([d, e], [-12e6, -20e6]), {"init": {"E": 1.0}}, "`init`"),
        (([d, e], [-12e6, -20e6]), {"pad_to": 4}, "`pad_to`"),
        (([d, e], [-12e6, -20e6]), {"local_init": [{}]}, "`local_init`"),
    ]
    for args, kwargs, needle in cases:
        with pytest.raises(ValueError, match=needle.replace("[", r"\[").replace("]", r"\]")):
            series.fit_series(*args, **kwargs)


# --------------------------------------------------------------------------------------
# A noise-free synthetic series (polytropic gas, 1 % gel at other values, 3 amplitudes)

TRUTH = {"shear_modulus": 8e3, "viscosity": 0.12}
AMPS = (-16e6, -24e6, -30e6)
R0S = (1.1e-6, 1.4e-6, 1.25e-6)
OFFSETS = (-1.3e-6, -0.4e-6, -0.9e-6)


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """Three records, 4 Mfps, 15 us, frames where the bubble is above 3 um; written as CSV
    files with a manifest."""
    folder = tmp_path_factory.mktemp("series")
    t = np.arange(60) * 0.25e-6
    rows = ["file,amplitude_Pa,R0_true_m"]
    for k, (a, r0, t0) in enumerate(zip(AMPS, R0S, OFFSETS)):
        b = imrax.preset("agarose-1.0-nh", gas="polytropic", amplitude=a, R0=r0, **TRUTH)
        R = rh.simulate_record(b, t, offset=t0, rtol=1e-9, atol=1e-11)
        keep = R > 3e-6
        np.savetxt(
            folder / f"rec{k}.csv",
            np.column_stack([t[keep], R[keep]]),
            delimiter=",",
            header="t_s,R_m",
            comments="",
            fmt="%.12e",
        )
        rows.append(f"rec{k}.csv,{a:.6e},{r0}")
    (folder / "manifest.csv").write_text("\n".join(rows) + "\n")
    return folder


@pytest.fixture(scope="module")
def fitted(synthetic):
    lines = []
    res = series.fit_series(
        series.load_manifest(synthetic / "manifest.csv"),
        model="nh",
        gas="polytropic",
        progress=lines.append,
    )
    return res, lines


def test_fit_series_recovers_a_noise_free_series_without_the_truth(fitted):
    res, lines = fitted
    assert res.converged, res.message
    p = res.sections()
    assert p["shared"]["shear_modulus"] == pytest.approx(TRUTH["shear_modulus"], rel=2e-3)
    assert p["shared"]["viscosity"] == pytest.approx(TRUTH["viscosity"], rel=2e-3)
    for k in range(3):
        assert p["records"][k]["R0"] == pytest.approx(R0S[k], rel=5e-3)
        assert p["records"][k]["t_offset"] == pytest.approx(OFFSETS[k], abs=5e-9)
    assert list(res.misfit.names) == ["rec0", "rec1", "rec2"]
    assert np.all(np.asarray(res.record_sigma()) < 1e-4)
    assert series.failed_records(res) == []
    # progress: the start scan (two lines), then the engine's (compilation, iterations)
    assert lines[0].startswith("start:") and lines[1].startswith("start:")
    assert len(lines) >= 3


def test_the_start_scan_lands_near_the_records_without_the_truth(synthetic):
    recs = series.load_manifest(synthetic / "manifest.csv")
    starts = series.series_start([r.data for r in recs], AMPS, "nh")
    for s in starts:
        assert 0.02e-6 < s["R0"] < 20e-6
        # the scan's R_max matches the record's (default gel, so not the true R0); the
        # offset puts the simulated maximum within a few frames of the record's
        assert abs(s["t_offset"]) < 3e-6


@pytest.mark.slow  # ~55 s; the series command is run end to end in the default run on record
# files with --amplitudes (test_cli_fits_record_files_with_amplitudes), the manifest reader
# by the series data tests
def test_cli_fits_a_manifest_end_to_end(synthetic, fitted, tmp_path, capsys):
    out, png = tmp_path / "fit.json", tmp_path / "fit.png"
    rc = main(
        [
            "fit",
            str(synthetic / "manifest.csv"),
            "--model",
            "nh",
            "--gas",
            "polytropic",
            "--out",
            str(out),
            "--plot",
            str(png),
            "--quiet",
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert cap.err == ""  # --quiet
    assert "shared parameters" in cap.out and "rec2" in cap.out
    js = json.loads(out.read_text())
    shared = {r["name"]: r for r in js["parameters"]}
    assert set(shared) == {"shear_modulus", "viscosity"}
    for k in ("name", "value", "se", "rel_se", "lower", "upper"):
        assert k in shared["viscosity"]
    assert shared["shear_modulus"]["value"] == pytest.approx(8e3, rel=2e-3)
    assert [r["name"] for r in js["records"]] == ["rec0", "rec1", "rec2"]
    r1 = js["records"][1]
    assert r1["amplitude_Pa"] == -24e6 and r1["file"].endswith("rec1.csv")
    assert r1["metadata"] == {"R0_true_m": 1.4e-6}
    assert {p["name"] for p in r1["parameters"]} == {"R0", "t_offset"}
    assert r1["R0_m"] == pytest.approx(1.4e-6, rel=5e-3)
    assert r1["residual_rms_m"] < 1e-8 and not r1["solve_failed"]
    assert js["converged"] and js["failed_records"] == []
    assert png.stat().st_size > 20_000
    # outputs are only overwritten with --force, checked before the fit
    assert main(["fit", str(synthetic / "manifest.csv"), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err


def test_cli_fits_record_files_with_amplitudes(synthetic, fitted, tmp_path, capsys):
    out = tmp_path / "fit.json"
    files = [str(synthetic / f"rec{k}.csv") for k in range(3)]
    rc = main(
        [
            "fit",
            *files,
            "--amplitudes",
            "-16e6,-24e6,-30e6",
            "--model",
            "nh",
            "--gas",
            "polytropic",
            "--out",
            str(out),
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    progress = [s for s in cap.err.splitlines() if s.startswith("imrax fit: ")]
    assert len(progress) >= 3 and "start:" in progress[0]  # progress on stderr
    js = json.loads(out.read_text())
    assert [r["amplitude_Pa"] for r in js["records"]] == [-16e6, -24e6, -30e6]
    assert {r["name"]: r["value"] for r in js["parameters"]}["viscosity"] == pytest.approx(
        0.12, rel=2e-3
    )


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--amplitudes", "-16e6,-24e6"], "2 value(s) for 3 record file(s)"),
        ([], "--amplitudes"),
        (["--amplitudes", "-16e6,-24e6,-30e6", "--model", "both"], "--model both"),
        (["--amplitudes", "-16e6,-24e6,-30e6", "--window", "all"], "--window"),
        (["--amplitudes", "-16e6,-24,-30e6"], "mixed units"),
    ],
)
def test_cli_series_user_errors(synthetic, extra, needle, capsys):
    files = [str(synthetic / f"rec{k}.csv") for k in range(3)]
    assert main(["fit", *files, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err


@pytest.mark.slow  # ~20 s: an unsolvable record's message; the series' one-line errors for bad
# input are checked in the default run (test_cli_series_user_errors and the manifest tests)
def test_a_record_that_cannot_be_solved_is_named(synthetic, fitted, tmp_path, capsys):
    """A typo in one amplitude (-5 GPa): that record's solve fails (the wall reaches the
    sound speed). At the start scan the error names it; from a given start the fit's
    message and `failed_records` name it, and the fit is not converged."""
    recs = series.load_manifest(synthetic / "manifest.csv")
    amps = [-16e6, -24e6, -5e9]
    with pytest.raises(ValueError, match="rec2"):
        series.fit_series(recs, amps, "nh", gas="polytropic")
    res = series.fit_series(
        recs,
        amps,
        "nh",
        gas="polytropic",
        init=TRUTH,
        max_iterations=2,
        local_init=[{"R0": r, "t_offset": o} for r, o in zip(R0S, OFFSETS)],
    )
    assert series.failed_records(res) == ["rec2"]
    assert "rec2" in res.message and not res.converged
    # the command: one line naming the record, exit status 2
    bad = tmp_path / "manifest.csv"
    bad.write_text(
        "file,amplitude_Pa\n"
        + "".join(f"{synthetic / f'rec{k}.csv'},{a}\n" for k, a in enumerate(amps))
    )
    assert main(["fit", str(bad), "--model", "nh", "--gas", "polytropic"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "rec2" in err[-1] and err[-1].startswith("imrax fit: error")


@pytest.mark.slow  # ~40 s: one joint fit with a third per-record parameter
def test_a_per_record_amplitude_scale_recovers_a_hydrophone_error():
    """The engine's per-record parameters can include the pulse amplitude (a hydrophone's
    calibration error): record 2 was driven 5 % harder than its recorded amplitude, and the
    joint fit, started at the recorded amplitudes, finds it (noise-free, polytropic gas)."""
    from imrax.rheometry import AffineTransform, engine, problem

    base = imrax.preset("agarose-1.0-nh", gas="polytropic")
    true, known = [-20e6, -31.5e6], [-20e6, -30e6]
    t = 0.2e-6 * np.arange(100)
    recs = []
    for k, a in enumerate(true):
        R = rh.simulate_record(
            imrax.with_parameters(base, amplitude=a),
            t,
            offset=-0.5e-6,
            solver="Tsit5",
            rtol=1e-9,
            atol=1e-11,
        )
        keep = R > 0.01 * R.max()
        recs.append(rh.from_arrays(t[keep], R[keep], name=f"r{k}"))
    models = [imrax.with_parameters(base, amplitude=a) for a in known]
    jm = problem.make_joint_misfit(
        recs,
        models,
        shared=("G", "mu"),
        local=("R0", "t_offset", "amplitude"),
        transforms={"amplitude": AffineTransform(0.0, 1e6)},
        solver="Tsit5",
        rtol=1e-9,
        atol=1e-11,
        pad_to=128,
    )
    res = engine.fit_joint(
        jm,
        {"G": 25e3, "mu": 0.12},
        [{"R0": 1.3e-6, "t_offset": -0.5e-6, "amplitude": a} for a in known],
    )
    assert res.converged, res.message
    assert res.shared["shear_modulus"] == pytest.approx(31e3, rel=1e-5)
    assert res.shared["viscosity"] == pytest.approx(0.15, rel=1e-5)
    for rec, a in zip(res.records, true):
        assert rec["amplitude"] == pytest.approx(a, rel=1e-6)
        assert rec["R0"] == pytest.approx(1.3e-6, rel=1e-5)
