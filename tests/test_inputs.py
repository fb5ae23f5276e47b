"""`imrax fit`'s inputs (issue 34 items 1, 3): folders, glob patterns, the reader of each
format, the scene a MATLAB record implies, and the convergence verdict."""

import argparse
import os

import numpy as np
import pytest

from imrax.cli import _inputs, main
from imrax.rheometry.inputs import READERS, expand_inputs, load_records, reader_for
from imrax.rheometry.verdict import convergence_verdict

sio = pytest.importorskip("scipy.io")


def _csv(path, n=20):
    with open(path, "w") as f:
        f.write("t_s,R_m\n")
        for k in range(n):
            f.write(f"{k * 0.5e-6!r},{1e-4 * (1 + 0.5 * np.sin(k / 3.0))!r}\n")
    return path


def _mat(path, n=20):
    t = np.arange(n) * 0.5e-6
    sio.savemat(path, {"Rnew": (1e-4 * (1 + 0.5 * np.cos(t / 5e-6)))[:, None], "t": t[:, None]})
    return path


def test_folder_and_glob_expand_sorted(tmp_path):
    _csv(tmp_path / "b.csv")
    _mat(tmp_path / "a.mat")
    (tmp_path / "notes.txt").write_text("not a record")
    assert expand_inputs([str(tmp_path)]) == [str(tmp_path / "a.mat"), str(tmp_path / "b.csv")]
    assert expand_inputs([str(tmp_path / "*.mat")]) == [str(tmp_path / "a.mat")]
    with pytest.raises(FileNotFoundError, match=r"no file matches the pattern .*\*\.h5"):
        expand_inputs([str(tmp_path / "*.h5")])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=r"folder .*empty' holds no record file"):
        expand_inputs([str(empty)])


def test_folder_with_a_manifest_is_its_series(tmp_path):
    _csv(tmp_path / "r1.csv")
    (tmp_path / "manifest.csv").write_text("file,amplitude_Pa\nr1.csv,-2e7\n")
    assert expand_inputs([str(tmp_path)]) == [str(tmp_path / "manifest.csv")]


def test_readers_by_format(tmp_path):
    assert [r.name for r in READERS] == ["mat", "csv"]
    assert reader_for(_mat(tmp_path / "x.mat")).name == "mat"
    assert reader_for(_csv(tmp_path / "x.csv")).name == "csv"
    # a MATLAB file whatever its name: the header says so
    os.rename(tmp_path / "x.mat", tmp_path / "x.dat")
    assert reader_for(tmp_path / "x.dat").name == "mat"
    (rec,) = load_records(tmp_path / "x.dat")
    assert len(rec) == 20
    with pytest.raises(ValueError, match=r"x\.csv' is a CSV record: R_max is for MATLAB"):
        load_records(tmp_path / "x.csv", R_max=1e-4)


def _args(**kw):
    base = dict(
        data=[],
        scene=None,
        quiet=True,
        time_column="t_s",
        radius_column="R_m",
        time_unit="s",
        radius_unit="m",
        pixel_size=None,
        frame_rate=None,
        rmax=None,
        rho=998.2,
        p_inf=101325.0,
        trust_units=False,
    )
    base.update(kw)
    return argparse.Namespace(**base)


def test_scene_follows_the_format(tmp_path):
    a = _args(data=[str(_mat(tmp_path / "r.mat"))])
    _inputs.prepare(a)
    assert a.scene == "laser"
    b = _args(data=[str(_csv(tmp_path / "r.csv"))])
    _inputs.prepare(b)
    assert b.scene == "histotripsy"
    c = _args(data=[str(tmp_path / "r.mat")], scene="histotripsy")
    _inputs.prepare(c)
    assert c.scene == "histotripsy"


def test_ensemble_is_not_one_record(tmp_path):
    cells = np.empty((1, 2), dtype=object)
    cells[0, 0] = np.linspace(1.0, 0.2, 30)[:, None]
    cells[0, 1] = np.linspace(1.0, 0.3, 30)[:, None]
    tcells = np.empty((1, 2), dtype=object)
    tcells[0, 0] = tcells[0, 1] = np.linspace(0.0, 2.0, 30)[:, None]
    path = tmp_path / "ens.mat"
    sio.savemat(path, {"R_nondim_All": cells, "t_nondim_All": tcells, "RmaxList": [[2e-4, 3e-4]]})
    assert len(_inputs.read_records(path, _args())) == 2
    with pytest.raises(Exception, match=r"ens\.mat' holds 2 records .*--scene laser"):
        _inputs.read_one(path, _args())
    # the scales in the wrong unit are caught like a record's radii
    sio.savemat(path, {"R_nondim_All": cells, "t_nondim_All": tcells, "RmaxList": [[200, 300]]})
    with pytest.raises(ValueError, match=r"ens\.mat.*micrometres: pass --radius-unit um"):
        _inputs.read_records(path, _args())
    assert float(_inputs.read_records(path, _args(radius_unit="um"))[1].R_max) == pytest.approx(
        3e-4
    )


def test_cli_refuses_a_pixel_record_without_its_pixel_size(tmp_path, capsys):
    px = np.r_[0.0, 0.0, np.linspace(20.0, 96.0, 20), np.linspace(90.0, 10.0, 20)]
    path = tmp_path / "R_data.mat"
    sio.savemat(path, {"Rnew": px[:, None], "CircleFitPar": np.zeros((px.size, 2))})
    out = tmp_path / "fit.json"
    rc = main(["fit", str(path), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and not out.exists()
    assert err[-1].startswith("imrax fit: error: file ") and "R_data.mat" in err[-1]
    assert "--pixel-size" in err[-1]


@pytest.mark.parametrize(
    ("converged", "message", "expected"),
    [
        (
            False,
            "successful; the solve at the optimum failed before the window's end",
            "no: the solve at the optimum failed before the window's end",
        ),
        (
            False,
            "nonlinear_max_steps_reached; Gauss-Newton step left 0.74 s.e. (grid start 23.7 s)",
            "no: the iteration budget ran out (raise --max-iterations); Gauss-Newton step",
        ),
        (
            False,
            "successful; Gauss-Newton step left 3.2 s.e. (start scan 4.0 s)",
            "no: the optimiser stopped short of the optimum (Gauss-Newton step left 3.2 s.e. "
            "(start scan 4.0 s))",
        ),
        (
            True,
            "successful; Gauss-Newton step left 0.01 s.e.",
            "yes: the optimiser's stopping test passed; Gauss-Newton step left 0.01 s.e.",
        ),
        (False, "successful after 40 iterations", "no: the optimiser stopped short"),
        (
            True,
            "nonlinear_max_steps_reached; Gauss-Newton step left 0.0521 s.e.",
            "yes: Gauss-Newton step left 0.0521 s.e.; the iteration budget ran out there",
        ),
    ],
)
def test_convergence_verdict_says_one_thing(converged, message, expected):
    v = convergence_verdict(converged, message)
    assert v.startswith(expected)
    assert v.startswith("yes: ") == converged
    if not converged:
        assert "successful" not in v and "passed" not in v


def test_the_one_record_entry_point_reads_matlab(tmp_path):
    """`rheometry.load_record` (the CLI's and the manifest's entry point) reads a MATLAB
    record, and refuses an ensemble by name."""
    from imrax.rheometry.datasets import load_record

    rec = load_record(_mat(tmp_path / "one.mat"), name="x")
    assert rec.name == "x" and len(rec) == 20
    cells = np.empty((1, 2), dtype=object)
    cells[0, 0] = cells[0, 1] = np.linspace(1.0, 0.2, 30)[:, None]
    tcells = np.empty((1, 2), dtype=object)
    tcells[0, 0] = tcells[0, 1] = np.linspace(0.0, 2.0, 30)[:, None]
    path = tmp_path / "ens.mat"
    sio.savemat(path, {"R_nondim_All": cells, "t_nondim_All": tcells, "RmaxList": [[2e-4, 3e-4]]})
    with pytest.raises(ValueError, match=r"ens\.mat' holds 2 records \(an ensemble\)"):
        load_record(path)
