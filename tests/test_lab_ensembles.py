"""The lab's ensemble files (concatenated traces): the reader on small files written here,
the real files' trace counts against their folder's README, and `imrax fit ENSEMBLE.csv`
(issue 35, item 1)."""

import json

import numpy as np
import pytest

import imrax
from imrax import rheometry as rh
from imrax.cli import main
from imrax.rheometry.lab_ensembles import is_lab_ensemble, load_lab_ensemble

SEP = "-1000,-1000\n"


def _trace(n, t0=0.5, dt=1.0, r0=20.0, dr=10.0):
    """`n` rows of a trace in us, um (times t0 + k dt, radii r0 + k dr)."""
    return "".join(f"{t0 + k * dt},{r0 + k * dr}\n" for k in range(n))


def test_separators_inf_rows_repeats_and_short_traces(tmp_path):
    text = (
        "inf,inf\n"
        + SEP
        + _trace(6)
        + SEP
        + "0.5,20\n1.5,30\n1.5,34\n2.5,40\n3.5,50\n4.5,60\n5.5,70\n"  # a repeated frame
        + SEP
        + _trace(3)  # too short
        + SEP
        + _trace(5, t0=0.25, r0=30.0)
    )
    path = tmp_path / "ens.csv"
    path.write_text(text)
    ens = load_lab_ensemble(path)
    assert ens.n_traces == 4 and len(ens) == 3
    assert [r.name for r in ens.records] == ["ens-01", "ens-02", "ens-04"]
    assert ens.skipped == ["ens-03"]
    assert (ens.time_unit, ens.radius_unit) == ("us", "um")
    # SI: us -> s and um -> m, exactly the decimal values
    r1 = ens.records[0]
    assert r1.data.t[0] == 0.5e-6 and r1.data.R[-1] == 70e-6
    assert r1.amplitude == -24e6 and r1.metadata == {"trace": 1, "line": 3}
    # the repeated frame: one frame at the mean radius, the trace named in a note
    r2 = ens.records[1].data
    assert len(r2) == 6
    assert float(r2.R[1]) == pytest.approx(32e-6, rel=1e-15)
    assert np.all(np.diff(np.asarray(r2.t)) > 0)
    notes = "\n".join(ens.notes)
    assert "ens-02: merged 2 frames at t = 1.5 us (R = 30, 34 um)" in notes
    assert "ens-03 (line " in notes and "skipped, 3 frame(s)" in notes
    assert "dropped 1 row(s) with a non-finite value (line(s) 1)" in notes
    assert ens.records[2].data.t[0] == 0.25e-6


@pytest.mark.parametrize(
    "first, needle",
    [
        # the time-shifted variants' first rows (water: a radius of 1e-321; 2.5 %: 7e-4)
        ("0,1.264808053353591153e-321", "dropped 3 frame(s) with no radius"),
        ("9.999999988985486254e-05,7.248460531180734353e-04", "dropped 1 lone row(s)"),
    ],
)
def test_zero_radius_rows_and_a_lone_first_row_are_not_traces(tmp_path, first, needle):
    # the time-shifted variant: one lone row, then each trace opens with an R = 0 row
    text = first + "\n" + SEP + "-3,0\n" + _trace(5, t0=-2.5) + SEP
    text += "-4,0\n" + _trace(6, t0=-3.5)
    path = tmp_path / "shifted.csv"
    path.write_text(text)
    ens = load_lab_ensemble(path)
    assert ens.n_traces == 2 and [len(r.data) for r in ens.records] == [5, 6]
    assert float(ens.records[1].data.t[0]) == pytest.approx(-3.5e-6, rel=1e-15)
    notes = "\n".join(ens.notes)
    assert needle in notes


def test_time_uncertainty_column_is_kept_per_frame(tmp_path):
    rows = "".join(f"{k}.5,{20 + 10 * k},0.0{k + 1}\n" for k in range(5))
    rows += "2.5,99,0.09\n".replace("2.5", "5.5")  # a sixth frame
    path = tmp_path / "err.csv"
    path.write_text(rows + "-1000,-1000,-1000\n" + rows)
    ens = load_lab_ensemble(path)
    assert len(ens) == 2
    assert ens.records[0].metadata["t_error_s"] == pytest.approx(
        (1e-8, 2e-8, 3e-8, 4e-8, 5e-8, 9e-8), rel=1e-12
    )


def test_unit_rule_and_given_units(tmp_path):
    si = tmp_path / "si.csv"  # seconds and metres: span 5e-6 s, largest radius 7e-5 m
    si.write_text("".join(f"{k * 1e-6},{(20 + 10 * k) * 1e-6}\n" for k in range(6)))
    ens = load_lab_ensemble(si)
    assert (ens.time_unit, ens.radius_unit) == ("s", "m")
    assert float(ens.records[0].data.R[-1]) == pytest.approx(70e-6, rel=1e-15)
    us = tmp_path / "us.csv"
    us.write_text(_trace(6))
    with pytest.raises(ValueError, match="`time_unit`='s' makes the file's time span 5 s"):
        load_lab_ensemble(us, time_unit="s")
    ens = load_lab_ensemble(us, time_unit="us", radius_unit="um")
    assert "(given" in ens.notes[0]
    normd = tmp_path / "normd.csv"  # R / R_max: neither um nor m
    normd.write_text("".join(f"{k * 0.4},{0.5 + 0.1 * k}\n" for k in range(6)))
    with pytest.raises(ValueError, match="pass `radius_unit`"):
        load_lab_ensemble(normd)
    mid = tmp_path / "mid.csv"  # a time span of 0.05: neither us nor s
    mid.write_text("".join(f"{k * 0.01},{20 + 10 * k}\n" for k in range(6)))
    with pytest.raises(ValueError, match="pass `time_unit`"):
        load_lab_ensemble(mid)


def test_bad_files_are_named_with_the_line_and_the_fix(tmp_path):
    cases = {
        "empty.csv": ("", "is empty"),
        "header.csv": ("t_s,R_m\n1e-6,2e-5\n", "line 1: 't_s,R_m' is not 2 or 3 numbers"),
        "back.csv": (_trace(3) + "1.0,50\n" + _trace(3), "line 4 (trace back-01)"),
        "short.csv": (_trace(3) + SEP + _trace(2), "none of its 2 trace(s) has 5 frames"),
        "width.csv": ("1,2\n2,3,4\n", "line 2: 3 columns"),
    }
    for name, (text, needle) in cases.items():
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
            load_lab_ensemble(path)
    with pytest.raises(ValueError, match="`min_frames`"):
        load_lab_ensemble(tmp_path / "back.csv", min_frames=3)
    with pytest.raises(ValueError, match="`amplitude`"):
        load_lab_ensemble(tmp_path / "back.csv", amplitude=-24.0)
    with pytest.raises(FileNotFoundError, match="no.csv"):
        load_lab_ensemble(tmp_path / "no.csv")


def test_the_format_is_told_from_records_and_manifests(tmp_path):
    (tmp_path / "ens.csv").write_text(_trace(6) + SEP + _trace(6))
    (tmp_path / "rec.csv").write_text("t_s,R_m\n" + _trace(6))
    (tmp_path / "man.csv").write_text("file,amplitude_Pa\nrec.csv,-24e6\n")
    assert is_lab_ensemble(tmp_path / "ens.csv")
    assert not is_lab_ensemble(tmp_path / "rec.csv")
    assert not is_lab_ensemble(tmp_path / "man.csv")
    assert not is_lab_ensemble(tmp_path / "absent.csv")


# --------------------------------------------------------------------------------------
# The real files (skipped without shared/data/real)

REAL = rh.real_data_dir()
FOLDER = None if REAL is None else REAL / "agarose_michigan_prime"
needs_real = pytest.mark.skipif(
    FOLDER is None or not FOLDER.is_dir(), reason="shared/data/real is absent"
)


@needs_real
@pytest.mark.parametrize(
    "file, n_traces, frames, mean_Rmax_um, sd_Rmax_um",
    [
        # the folder README's table: traces, frames per trace, mean R_max +- sd
        ("absTime/histotripsy_gelConc00.csv", 87, (13, 25), 156.5, 15.5),
        # 0.3 %: 9-15 rows, 14 frames at most once the repeated frames are merged
        ("absTime/histotripsy_gelConc03.csv", 17, (9, 14), 152.5, 20.3),
        ("absTime/histotripsy_gelConc25.csv", 26, (2, 6), 74.7, 10.7),
    ],
)
def test_real_ensembles_match_their_readme(file, n_traces, frames, mean_Rmax_um, sd_Rmax_um):
    assert FOLDER is not None
    ens = load_lab_ensemble(FOLDER / file)
    assert ens.n_traces == n_traces
    assert (ens.time_unit, ens.radius_unit) == ("us", "um")
    n = [len(r.data) for r in ens.records]
    assert frames[0] <= min(n) and max(n) == frames[1]
    # R_max over every trace (the skipped ones too: the README counts them) from the kept
    # ones and the raw file; the README's sd is the population one (ddof 0)
    if not ens.skipped:
        Rmax = np.array([float(r.data.R_max) for r in ens.records]) * 1e6
        assert Rmax.mean() == pytest.approx(mean_Rmax_um, abs=0.05)
        assert Rmax.std() == pytest.approx(sd_Rmax_um, abs=0.1)


@needs_real
def test_real_files_repeated_frames_and_short_traces():
    assert FOLDER is not None
    gel03 = load_lab_ensemble(FOLDER / "absTime/histotripsy_gelConc03.csv")
    merges = [s for s in gel03.notes if ": merged " in s]
    # README: 5 repeated frames in the 0.3 % set (a frame filmed three times repeats twice)
    assert sum(int(s.split("merged ")[1].split()[0]) - 1 for s in merges) == 5
    gel25 = load_lab_ensemble(FOLDER / "absTime/histotripsy_gelConc25.csv")
    assert len(gel25.skipped) == 3 and len(gel25) == 23
    err = load_lab_ensemble(FOLDER / "wTimeError/histotripsy0_rt_wTimeError.csv")
    assert err.n_traces == 87 and all("t_error_s" in r.metadata for r in err.records)
    shifted = load_lab_ensemble(FOLDER / "histotripsy3_timeShifted.csv")
    assert shifted.n_traces == 19  # the README: 19 in the shifted files


# --------------------------------------------------------------------------------------
# imrax fit ENSEMBLE.csv


def test_cli_routes_an_ensemble_file_to_the_reader(tmp_path, capsys):
    path = tmp_path / "ens.csv"
    path.write_text(_trace(3) + SEP + _trace(2))
    assert main(["fit", str(path), "--model", "nh"]) == 2
    err = capsys.readouterr().err
    assert "ens.csv" in err and "none of its 2 trace(s) has 5 frames" in err
    path.write_text(_trace(6) + SEP + _trace(6))
    assert main(["fit", str(path), "--model", "nh", "--amplitudes", "-20e6,-24e6"]) == 2
    assert "give one pulse amplitude in Pa" in capsys.readouterr().err


@pytest.mark.slow  # ~60 s on an idle core (310 s measured on the shared ones): a 3-trace NH
# series fit with the polytropic gas
def test_cli_fits_an_ensemble_file_end_to_end(tmp_path, capsys):
    """Three noise-free NH traces at -20 MPa written as a lab file (us, um, separators, a
    repeated frame, a 3-frame trace): the command reads them and recovers the gel."""
    truth = {"shear_modulus": 8e3, "viscosity": 0.12}
    t = 0.3 + 0.5 * np.arange(36)  # us, on the camera's clock
    blocks = []
    for r0, t0 in ((1.1e-6, -0.4e-6), (1.4e-6, -0.6e-6), (0.9e-6, -0.5e-6)):
        b = imrax.preset("agarose-1.0-nh", gas="polytropic", amplitude=-20e6, R0=r0, **truth)
        R = rh.simulate_record(b, t * 1e-6, offset=t0, rtol=1e-9, atol=1e-11) * 1e6
        keep = R > 3.0
        blocks.append("".join(f"{a:.6f},{b:.12g}\n" for a, b in zip(t[keep], R[keep])))
    lines = blocks[1].splitlines()
    blocks[1] = "\n".join(lines[:5] + lines[4:]) + "\n"  # frame 5 filmed twice
    text = SEP.join(blocks) + SEP + _trace(3)
    path, out = tmp_path / "ens.csv", tmp_path / "fit.json"
    path.write_text(text)
    rc = main(
        ["fit", str(path), "--model", "nh", "--gas", "polytropic", "--amplitudes", "-20e6"]
        + ["--out", str(out)]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "ens-04 (line" in cap.err and "skipped" in cap.err
    js = json.loads(out.read_text())
    shared = {r["name"]: r["value"] for r in js["parameters"]}
    assert shared["viscosity"] == pytest.approx(0.12, rel=5e-3)
    assert [r["name"] for r in js["records"]] == ["ens-01", "ens-02", "ens-03"]


def test_the_one_record_reader_refuses_an_ensemble_naming_its_reader(tmp_path, capsys):
    path = tmp_path / "ens.csv"
    path.write_text(_trace(6) + SEP + _trace(6))
    with pytest.raises(ValueError, match="lab ensemble file.*load_lab_ensemble"):
        rh.load_record(path)
    assert main(["fit", str(path), "--scene", "laser"]) == 2
    assert "is a lab ensemble file" in capsys.readouterr().err
