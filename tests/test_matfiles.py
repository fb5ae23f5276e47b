"""The MATLAB readers (`imrax.rheometry.matfiles`, issue 34 item 1): every layout on small
files written here (SciPy's `savemat` for v5, h5py for v7.3), and the folder of the labs'
files in `shared/data/real/mat_formats_prime/` where it is present."""

import math
import pathlib
import sys

import numpy as np
import pytest

from imrax.rheometry import matfiles
from imrax.rheometry.datasets import real_data_dir
from imrax.rheometry.inputs import load_records, reader_for

sio = pytest.importorskip("scipy.io")
h5py = pytest.importorskip("h5py")

RHO, P_INF = 998.2, 101325.0


def _record_arrays(n=40):
    t = np.arange(n) * 0.5e-6  # 2 Mfps
    R = 200e-6 * (0.2 + 0.8 * np.abs(np.cos(np.linspace(0.0, 3.0, n))))
    return t, R


def test_v5_record_reads_rnew_and_t_unchanged(tmp_path):
    t, R = _record_arrays()
    R[3] = 0.0  # the image analysis' "no circle fitted"
    path = tmp_path / "rec.mat"
    sio.savemat(path, {"Rnew": R[:, None], "t": t[:, None], "RmaxAll": np.array([[R.max()]])})
    data = matfiles.load_mat(path)
    keep = np.arange(t.size) != 3
    np.testing.assert_array_equal(np.asarray(data.t), t[keep])
    np.testing.assert_array_equal(np.asarray(data.R), R[keep])
    assert data.name == "rec" and data.source == str(path)
    assert reader_for(path).name == "mat"
    assert len(load_records(path)) == 1


def test_variables_chosen_by_option_and_missing_one_named(tmp_path):
    t, R = _record_arrays()
    path = tmp_path / "two.mat"
    sio.savemat(path, {"Rfit": R, "time_us": t * 1e6, "other": np.eye(3)})
    with pytest.raises(
        ValueError, match=r"two\.mat.*no radius record.*Rfit \(1x40\).*radius_variable"
    ):
        matfiles.load_mat(path)
    data = matfiles.load_mat(path, radius_variable="Rfit", time_variable="time_us", time_unit="us")
    np.testing.assert_allclose(np.asarray(data.t), t, rtol=1e-15, atol=0)
    with pytest.raises(ValueError, match=r"no variable 'nope'.*Rfit"):
        matfiles.load_mat(path, radius_variable="nope")
    with pytest.raises(ValueError, match=r"'other' is not a numeric vector"):
        matfiles.load_mat(path, radius_variable="other", time_variable="time_us")


def test_image_analysis_layout_needs_pixel_size_and_frame_rate(tmp_path):
    px = np.array([0, 0, 24.5, 40.7, 50.6, 57.8, 65.3, 69.5, 73.8, 77.7, 60.0, 30.0])
    path = tmp_path / "R_data.mat"
    sio.savemat(path, {"Rnew": px[:, None], "CircleFitPar": np.zeros((px.size, 2))})
    with pytest.raises(ValueError, match=r"R_data\.mat.*pixels.*pixel_size"):
        matfiles.load_mat(path)
    with pytest.raises(ValueError, match=r"R_data\.mat.*no time variable.*frame_rate"):
        matfiles.load_mat(path, pixel_size=1.6e-6)
    data = matfiles.load_mat(path, pixel_size=1.6e-6, frame_rate=2e6)
    np.testing.assert_allclose(np.asarray(data.R), px[2:] * 1.6e-6, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(data.t), np.arange(2, px.size) / 2e6, rtol=1e-15)


def _ensemble_cells():
    cells_R, cells_t = [], []
    for k in range(3):
        n = 30 + k
        cells_t.append(np.linspace(0.0, 3.0, n)[:, None])
        cells_R.append((0.1 + 0.9 * np.abs(np.cos(np.linspace(0.0, 3.0, n))))[:, None])
    return cells_R, cells_t


def _cell(items):
    c = np.empty((1, len(items)), dtype=object)
    for i, x in enumerate(items):
        c[0, i] = x
    return c


def test_v5_ensemble_made_dimensional_with_the_files_scales(tmp_path):
    cells_R, cells_t = _ensemble_cells()
    cells_R.insert(1, np.zeros((1, 0)))  # an experiment with no trace
    cells_t.insert(1, np.zeros((1, 0)))
    rmax = np.array([[250e-6, 0.0, 300e-6, 180e-6, 999e-6]])  # one more value than cells
    path = tmp_path / "Rt_nondim_exp.mat"
    sio.savemat(
        path, {"R_nondim_All": _cell(cells_R), "t_nondim_All": _cell(cells_t), "RmaxList": rmax}
    )
    recs = matfiles.load_mat_records(path)
    assert [r.name for r in recs] == ["Rt_nondim_exp[1]", "Rt_nondim_exp[3]", "Rt_nondim_exp[4]"]
    for rec, k in zip(recs, (0, 2, 3)):  # cell k of the file, its scale RmaxList[k]
        s = rmax[0, k]
        np.testing.assert_allclose(np.asarray(rec.R), cells_R[k].ravel() * s, rtol=1e-15)
        t_expected = cells_t[k].ravel() * s * math.sqrt(RHO / P_INF)
        np.testing.assert_allclose(np.asarray(rec.t), t_expected, rtol=1e-14)
    # the time scale from a frame rate instead: frames 1/f apart
    recs = matfiles.load_mat_records(path, frame_rate=1e6)
    np.testing.assert_allclose(np.diff(np.asarray(recs[0].t)), 1e-6, rtol=1e-12)
    # scales given: one for all
    recs = matfiles.load_mat_records(path, R_max=100e-6)
    assert float(recs[1].R_max) == pytest.approx(100e-6 * cells_R[2].max(), rel=1e-15)


def test_ensemble_without_scales_names_what_is_missing(tmp_path):
    cells_R, cells_t = _ensemble_cells()
    path = tmp_path / "ens.mat"
    sio.savemat(path, {"R_nondim_All": _cell(cells_R), "t_nondim_All": _cell(cells_t)})
    with pytest.raises(ValueError, match=r"ens\.mat.*without their scales \(no RmaxList\).*--rmax"):
        matfiles.load_mat_records(path)
    sio.savemat(
        path,
        {
            "R_nondim_All": _cell(cells_R),
            "t_nondim_All": _cell(cells_t),
            "RmaxList": [[1e-4, 2e-4]],
        },
    )
    with pytest.raises(ValueError, match=r"RmaxList has 2 values for 3 records"):
        matfiles.load_mat_records(path)
    with pytest.raises(ValueError, match=r"3 records.*R_max has 2 values"):
        matfiles.load_mat_records(path, R_max=[1e-4, 2e-4])
    with pytest.raises(ValueError, match=r"ensemble.*load_mat_records"):
        matfiles.load_mat(path)


def _write_v73(path, variables):
    """A MATLAB v7.3 file as MATLAB writes one: HDF5 with a 512-byte text header, each
    variable transposed (MATLAB is column-major), cells as object references."""
    with h5py.File(path, "w", userblock_size=512) as f:
        refs = f.create_group("#refs#")
        for name, value in variables.items():
            if isinstance(value, list):
                ref_type = h5py.special_dtype(ref=h5py.Reference)
                ds = f.create_dataset(name, (len(value), 1), dtype=ref_type)
                for i, v in enumerate(value):
                    inner = refs.create_dataset(
                        f"{name}_{i}", data=np.asarray(v, dtype=np.float64)[None, :]
                    )
                    inner.attrs["MATLAB_class"] = np.bytes_(b"double")
                    ds[i, 0] = inner.ref
                ds.attrs["MATLAB_class"] = np.bytes_(b"cell")
            else:
                ds = f.create_dataset(name, data=np.asarray(value, dtype=np.float64).reshape(1, -1))
                ds.attrs["MATLAB_class"] = np.bytes_(b"double")
    with open(path, "r+b") as f:
        text = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created by: imrax tests"
        f.write(text.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM")  # version 2.0, little-endian


def test_v73_record_and_ensemble_read_through_h5py(tmp_path):
    t, R = _record_arrays()
    path = tmp_path / "GE_RofTdata_0.mat"
    _write_v73(path, {"Rnew": R, "t": t, "RmaxAll": np.array([R.max()])})
    with pytest.raises(
        NotImplementedError
    ):  # what SciPy says of the file: the HDF5 reader is needed
        sio.loadmat(path)
    data = matfiles.load_mat(path)
    np.testing.assert_array_equal(np.asarray(data.R), R)
    np.testing.assert_array_equal(np.asarray(data.t), t)
    cells_R, cells_t = _ensemble_cells()
    path = tmp_path / "ens73.mat"
    _write_v73(
        path,
        {
            "R_nondim_All": [c.ravel() for c in cells_R],
            "t_nondim_All": [c.ravel() for c in cells_t],
            "RmaxList": np.array([1e-4, 2e-4, 3e-4]),
        },
    )
    recs = load_records(path)
    assert len(recs) == 3
    np.testing.assert_allclose(np.asarray(recs[2].R), cells_R[2].ravel() * 3e-4, rtol=1e-15)


def test_missing_reader_names_the_mat_extra(tmp_path, monkeypatch):
    t, R = _record_arrays()
    path = tmp_path / "rec.mat"
    sio.savemat(path, {"Rnew": R, "t": t})
    monkeypatch.setitem(sys.modules, "scipy", None)  # import scipy now fails
    with pytest.raises(ImportError, match=r"rec\.mat' \(MATLAB v5\) needs scipy.*imrax\[mat\]"):
        matfiles.load_mat(path)
    path73 = tmp_path / "rec73.mat"
    _write_v73(path73, {"Rnew": R, "t": t})
    monkeypatch.setitem(sys.modules, "h5py", None)
    with pytest.raises(
        ImportError, match=r"rec73\.mat' \(MATLAB v7\.3 \(HDF5\)\) needs h5py.*imrax\[mat\]"
    ):
        matfiles.load_mat(path73)


def test_a_file_that_is_not_matlab_is_refused_by_name(tmp_path):
    path = tmp_path / "broken.mat"
    path.write_bytes(b"\xa4\x00\x01 this is not a MATLAB file" * 10)
    with pytest.raises(
        ValueError, match=r"broken\.mat' is not a MATLAB file.*\.mat file saved by MATLAB"
    ):
        matfiles.load_mat(path)


# ---- the labs' files ----------------------------------------------------------------------

FOLDER = None if real_data_dir() is None else real_data_dir() / "mat_formats_prime"
needs_folder = pytest.mark.skipif(
    FOLDER is None or not FOLDER.is_dir(), reason="shared/data/real/mat_formats_prime is absent"
)


@needs_folder
def test_every_file_of_the_folder_reads_or_is_refused_with_its_reason():
    assert FOLDER is not None
    files = sorted(FOLDER.rglob("*.mat"))
    assert len(files) == 64
    read, refused = {}, {}
    for f in files:
        try:
            read[f.relative_to(FOLDER).as_posix()] = load_records(f)
        except ValueError as e:
            refused[f.relative_to(FOLDER).as_posix()] = str(e)
    # refused: the image analysis' pixels without their pixel size, and the unnamed matrices
    assert sorted(refused) == [f"10percent/s{i}/R_data.mat" for i in range(1, 5)] + [
        "synthetic_data.mat"
    ]
    for name, msg in refused.items():
        assert name.split("/")[-1] in msg and "\n" not in msg
    assert "pixel_size" in refused["10percent/s1/R_data.mat"]
    assert "synthetic_data (cell of 32 256x4 arrays)" in refused["synthetic_data.mat"]
    singles = [k for k in read if "RofTdata" in k]
    assert len(singles) == 39 and all(len(read[k]) == 1 for k in singles)
    ensembles = {k: len(v) for k, v in read.items() if "nondim" in k}
    assert ensembles["Ag0.5/Rt_nondim_exp.mat"] == 10  # 11 cells, the first empty
    assert ensembles["Ag5.0/Rt_nondim_exp.mat"] == 9  # 10 cells (RmaxList 11), one empty
    assert ensembles["10percent/Rt_nondim_exp.mat"] == 4  # v7.3
    assert len(ensembles) == 20 and sum(ensembles.values()) == 208


@needs_folder
def test_lab_record_matches_its_stored_rmax_and_ensemble():
    assert FOLDER is not None
    f = FOLDER / "Ag2.5" / "2E6_Ag_RofTdata_003.mat"
    data = matfiles.load_mat(f)
    stored = sio.loadmat(f)["RmaxAll"].item()
    assert float(data.R_max) == stored  # the file's own R_max, read unchanged
    assert np.median(np.diff(np.asarray(data.t))) == pytest.approx(0.5e-6, rel=1e-9)  # 2 Mfps
    # the v7.3 record of 10percent/s1 is record 1 of the folder's (v7.3) ensemble
    ge = matfiles.load_mat(FOLDER / "10percent" / "s1" / "GE_RofTdata_0.mat")
    ens = matfiles.load_mat_records(FOLDER / "10percent" / "Rt_nondim_exp.mat")[0]
    assert float(ens.R_max) == pytest.approx(float(ge.R_max), rel=1e-12)
    # the time scale R_max sqrt(rho / p_inf): frames 0.4995 us apart against the record's 0.5
    dt = np.median(np.diff(np.asarray(ens.t)))
    assert dt == pytest.approx(0.5e-6, rel=2e-3)
    # the image analysis' pixels of the same bubble: 1.6 um per pixel
    px = matfiles.load_mat(
        FOLDER / "10percent" / "s1" / "R_data.mat", pixel_size=1.6e-6, frame_rate=2e6
    )
    assert float(px.R_max) == pytest.approx(float(ge.R_max), rel=0.01)


@needs_folder
def test_ensemble_scales_pair_with_cells_by_index():
    """`RmaxList[k]` is cell k's scale: with the frames 0.5 us (or 1 us) apart, t_nd * R_max
    * sqrt(rho / p_inf) spaces every record's frames alike only for that pairing."""
    assert FOLDER is not None
    for f in sorted(FOLDER.rglob("Rt_nondim_exp*.mat")):
        recs = matfiles.load_mat_records(f)
        spacing = np.array([np.median(np.diff(np.asarray(r.t))) for r in recs])
        assert np.ptp(spacing) / spacing.mean() < 1e-3, f.name
        assert pathlib.Path(recs[0].source) == f
