"""Tests of the measured-data layer, `imrax.rheometry.data`.

Synthetic records are written to `tmp_path`. The real records are read in place from
`real_data_dir()` (never copied); those tests skip when the folder is absent. Reference
values for the real records come from `shared/data/real/PROVENANCE.md`.
"""

import math
import pathlib

import equinox as eqx
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings

from imrax.rheometry import (
    RadiusData,
    crop_free_oscillation,
    find_collapses,
    from_arrays,
    load_bdt_yang_trial,
    load_collapse_table,
    load_csv,
    load_meta,
    load_nondimensional,
    real_data_dir,
)


def _write_csv(path, header, *columns):
    """Write columns as text that round-trips every float64 (`repr`)."""
    lines = [",".join(header)]
    for row in zip(*columns):
        lines.append(",".join(repr(float(x)) for x in row))
    pathlib.Path(path).write_text("\n".join(lines) + "\n")
    return path


def _record(n=40):
    t = np.arange(n) * 1e-6
    R = 1e-4 * (1.5 + np.sin(np.linspace(0.0, 3.0, n)))
    return t, R


# --------------------------------------------------------------------------------------
# RadiusData basics


def test_radiusdata_is_pytree_with_static_metadata():
    t, R = _record()
    data = from_arrays(t, R, name="rec", source="here")
    leaves = jax.tree_util.tree_leaves(data)
    assert len(leaves) == 3
    assert all(leaf.dtype == jnp.float64 for leaf in leaves)
    np.testing.assert_array_equal(np.asarray(data.weights), np.ones_like(t))
    assert data.name == "rec" and data.source == "here"
    assert len(data) == t.size

    @eqx.filter_jit
    def weighted(d):
        return jnp.sum(d.weights * d.R) / d.R_max

    np.testing.assert_allclose(float(weighted(data)), R.sum() / R.max(), rtol=1e-13)
    # Static metadata lives in the treedef: a different name is a different structure.
    other = from_arrays(t, R, name="other")
    assert jax.tree_util.tree_structure(data) != jax.tree_util.tree_structure(other)


def test_rmax_ignores_masked_frames_and_shift():
    t, R = _record()
    i = int(np.argmax(R))
    w = np.ones_like(R)
    w[i] = 0.0
    data = from_arrays(t, R, weights=w)
    R_masked = R.copy()
    R_masked[i] = -np.inf
    assert float(data.R_max) == R_masked.max()
    assert float(data.t_Rmax) == t[int(np.argmax(R_masked))]
    shifted = data.shift(-data.t_Rmax)
    assert float(shifted.t_Rmax) == 0.0
    np.testing.assert_allclose(np.asarray(shifted.t), t - t[int(np.argmax(R_masked))])
    np.testing.assert_array_equal(np.asarray(shifted.weights), w)


def test_window_is_inclusive_and_validated():
    t, R = _record()
    data = from_arrays(t, R, name="rec")
    win = data.window(t[5], t[20])
    np.testing.assert_array_equal(np.asarray(win.t), t[5:21])
    np.testing.assert_array_equal(np.asarray(win.R), R[5:21])
    assert win.name == "rec"
    assert len(data.window(t_min=t[30])) == 10
    assert len(data.window(t_max=t[9])) == 10
    assert len(data.window(t_min=0.5 * (t[29] + t[30]))) == 10
    with pytest.raises(ValueError, match="t_min"):
        data.window(t[20], t[5])
    with pytest.raises(ValueError, match="at least 5"):
        data.window(t[5], t[8])
    with pytest.raises(ValueError, match="t_max"):
        data.window(t_max=math.nan)


def test_constructor_checks_shapes():
    with pytest.raises(ValueError, match="`R`"):
        RadiusData(np.arange(5.0), np.ones(4))
    with pytest.raises(ValueError, match="`weights`"):
        RadiusData(np.arange(5.0), np.ones(5), np.ones(3))


# --------------------------------------------------------------------------------------
# Round trip and units


@settings(max_examples=25, deadline=None)
@given(
    steps=st.lists(st.floats(1e-9, 1e-5), min_size=5, max_size=30),
    seed=st.integers(0, 2**32 - 1),
)
def test_round_trip_from_arrays_csv(tmp_path_factory, steps, seed):
    rng = np.random.default_rng(seed)
    t = 1e-6 + np.cumsum(steps)
    t = t[np.concatenate([[True], np.diff(t) > 0])]  # float rounding can tie tiny steps
    if t.size < 5:
        return
    R = rng.uniform(1e-6, 5e-4, t.size)
    w = rng.uniform(0.5, 2.0, t.size)
    data = from_arrays(t, R, weights=w, name="rt")
    path = tmp_path_factory.mktemp("rt") / "rec.csv"
    _write_csv(path, ["t_s", "R_m", "w"], data.t, data.R, data.weights)
    back = load_csv(path, weights_column="w")
    np.testing.assert_array_equal(np.asarray(back.t), np.asarray(data.t))
    np.testing.assert_array_equal(np.asarray(back.R), np.asarray(data.R))
    np.testing.assert_array_equal(np.asarray(back.weights), np.asarray(data.weights))
    assert back.name == "rec" and back.source == str(path)


@pytest.mark.parametrize(
    "time_unit, t_factor, radius_unit, r_factor",
    [("us", 1e6, "um", 1e6), ("ms", 1e3, "mm", 1e3), ("s", 1.0, "m", 1.0)],
)
def test_unit_conversions(tmp_path, time_unit, t_factor, radius_unit, r_factor):
    t, R = _record()
    path = _write_csv(tmp_path / "u.csv", ["time", "radius"], t * t_factor, R * r_factor)
    data = load_csv(
        path,
        time_column="time",
        radius_column="radius",
        time_unit=time_unit,
        radius_unit=radius_unit,
    )
    np.testing.assert_allclose(np.asarray(data.t), t, rtol=1e-15, atol=0)
    np.testing.assert_allclose(np.asarray(data.R), R, rtol=1e-15)


def test_pixel_unit(tmp_path):
    t, R = _record()
    pixel = 2.76e-6
    path = _write_csv(tmp_path / "px.csv", ["t_us", "R_px"], t * 1e6, R / pixel)
    data = load_csv(
        path,
        time_column="t_us",
        radius_column="R_px",
        time_unit="us",
        radius_unit="px",
        pixel_size=pixel,
    )
    np.testing.assert_allclose(np.asarray(data.R), R, rtol=1e-15)
    np.testing.assert_allclose(float(data.R_max) / pixel, (R / pixel).max(), rtol=1e-15)


def test_nan_frames_dropped_by_default(tmp_path):
    t, R = _record()
    R = R.copy()
    R[[0, 1, 7]] = np.nan
    path = _write_csv(tmp_path / "nan.csv", ["t_s", "R_m"], t, R)
    data = load_csv(path)
    keep = ~np.isnan(R)
    np.testing.assert_array_equal(np.asarray(data.t), t[keep])
    np.testing.assert_array_equal(np.asarray(data.R), R[keep])
    same = from_arrays(t, R)
    np.testing.assert_array_equal(np.asarray(same.t), t[keep])


def test_combine_two_radius_columns(tmp_path):
    t, R = _record()
    a = R.copy()
    b = 1.01 * R
    a[3] = np.nan
    b[5] = np.nan
    a[0] = b[0] = np.nan
    path = _write_csv(tmp_path / "two.csv", ["t_s", "R_a_m", "R_b_m"], t, a, b)
    cols = ("R_a_m", "R_b_m")
    mean = load_csv(path, radius_column=cols)
    expected = np.array([np.nanmean([x, y]) for x, y in zip(a[1:], b[1:])])
    np.testing.assert_allclose(np.asarray(mean.R), expected, rtol=1e-15)
    assert float(mean.R[2]) == b[3]  # only the finite one
    assert float(mean.R[4]) == a[5]
    first = load_csv(path, radius_column=cols, combine="first")
    np.testing.assert_array_equal(np.asarray(first.R), a[~np.isnan(a)])
    second = load_csv(path, radius_column=cols, combine="second")
    np.testing.assert_array_equal(np.asarray(second.R), b[~np.isnan(b)])


def test_load_nondimensional(tmp_path):
    R_max, p_inf, rho = 3e-4, 101325.0, 998.2
    t_nd = np.linspace(-0.5, 3.0, 30)
    R_nd = 0.5 + 0.5 * np.cos(t_nd)
    path = _write_csv(tmp_path / "nd.csv", ["t_nondim", "R_nondim"], t_nd, R_nd)
    data = load_nondimensional(path, R_max=R_max)
    np.testing.assert_allclose(np.asarray(data.t), t_nd * R_max * np.sqrt(rho / p_inf), rtol=1e-15)
    np.testing.assert_allclose(np.asarray(data.R), R_nd * R_max, rtol=1e-15)
    with pytest.raises(ValueError, match="R_max"):
        load_nondimensional(path, R_max=-1.0)
    with pytest.raises(ValueError, match="rho"):
        load_nondimensional(path, R_max=R_max, rho=0.0)


def _fake_bdt_folder(tmp_path, negative_first=True):
    folder = tmp_path / "FAKE_gel"
    folder.mkdir()
    t_nd = np.linspace(-0.2, 2.0, 40)
    R_nd = np.cos(t_nd) ** 2 + 0.05
    if negative_first:
        R_nd[:2] = [-0.3, -0.01]
    _write_csv(folder / "trial_01.csv", ["t_nondim", "R_nondim"], t_nd, R_nd)
    (folder / "trials_Rmax.csv").write_text("trial,Rmax_m\n01,0.00025\n02,0.0003\n")
    return folder, t_nd, R_nd


def test_load_bdt_yang_trial_synthetic(tmp_path):
    folder, t_nd, R_nd = _fake_bdt_folder(tmp_path)
    data = load_bdt_yang_trial(folder, 1)
    assert data.name == "FAKE_gel/trial_01"
    assert len(data) == t_nd.size - 2  # the two negative artefacts are dropped
    np.testing.assert_allclose(np.asarray(data.R), R_nd[2:] * 2.5e-4, rtol=1e-15)
    np.testing.assert_allclose(
        np.asarray(data.t), t_nd[2:] * 2.5e-4 * np.sqrt(998.0 / 101325.0), rtol=1e-15
    )
    with pytest.raises(ValueError, match="index"):
        load_bdt_yang_trial(folder, 7)
    with pytest.raises(FileNotFoundError, match="trial_02"):
        load_bdt_yang_trial(folder, 2)
    with pytest.raises(ValueError, match="radius_column"):
        load_bdt_yang_trial(folder, 1, nonpositive="error")


# --------------------------------------------------------------------------------------
# Bad inputs: each raises with a message naming the argument


@pytest.fixture
def good_csv(tmp_path):
    t, R = _record()
    return _write_csv(tmp_path / "good.csv", ["t_s", "R_m"], t, R)


def _csv_with(tmp_path, t, R):
    return _write_csv(tmp_path / "bad.csv", ["t_s", "R_m"], t, R)


def test_missing_file(tmp_path):
    missing = tmp_path / "nope.csv"
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        load_csv(missing)
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        load_meta(missing)


def test_missing_columns_list_what_was_found(good_csv):
    with pytest.raises(ValueError, match=r"time_column.*columns found.*'t_s', 'R_m'"):
        load_csv(good_csv, time_column="time")
    with pytest.raises(ValueError, match=r"radius_column.*columns found"):
        load_csv(good_csv, radius_column="R_um")
    with pytest.raises(ValueError, match=r"radius_column.*R_b_m"):
        load_csv(good_csv, radius_column=("R_m", "R_b_m"))
    with pytest.raises(ValueError, match="weights_column"):
        load_csv(good_csv, weights_column="w")


def test_non_finite_time_names_row(tmp_path):
    t, R = _record()
    t = t.copy()
    t[3] = np.nan
    with pytest.raises(ValueError, match=r"time_column.*finite.*data row 4"):
        load_csv(_csv_with(tmp_path, t, R))
    with pytest.raises(ValueError, match=r"`t`.*finite.*index 3"):
        from_arrays(t, R)


@pytest.mark.parametrize("bad_row", [2, 10])
def test_non_monotonic_time_names_row(tmp_path, bad_row):
    t, R = _record()
    t = t.copy()
    t[bad_row] = t[bad_row - 1]  # a duplicate frame time
    with pytest.raises(
        ValueError, match=rf"time_column.*strictly increasing.*data row {bad_row + 1} "
    ):
        load_csv(_csv_with(tmp_path, t, R))
    t[bad_row] = t[bad_row - 1] - 1e-7  # going backwards
    with pytest.raises(ValueError, match=rf"`t`.*strictly increasing.*index {bad_row} "):
        from_arrays(t, R)


def test_nan_radius_with_nan_error(tmp_path):
    t, R = _record()
    R = R.copy()
    R[6] = np.nan
    path = _csv_with(tmp_path, t, R)
    with pytest.raises(ValueError, match=r"radius_column.*data row 7.*nan='error'"):
        load_csv(path, nan="error")
    with pytest.raises(ValueError, match=r"`R`.*nan='error'"):
        from_arrays(t, R, nan="error")
    with pytest.raises(ValueError, match="`nan`"):
        load_csv(path, nan="ignore")
    with pytest.raises(ValueError, match="`nonpositive`"):
        from_arrays(t, R, nonpositive="clip")


@pytest.mark.parametrize("value", [0.0, -1e-5])
def test_non_positive_radius(tmp_path, value):
    t, R = _record()
    R = R.copy()
    R[4] = value
    with pytest.raises(ValueError, match=r"radius_column.*positive.*data row 5"):
        load_csv(_csv_with(tmp_path, t, R))
    with pytest.raises(ValueError, match=r"`R`.*positive"):
        from_arrays(t, R)
    assert len(from_arrays(t, R, nonpositive="drop")) == t.size - 1


def test_infinite_radius(tmp_path):
    t, R = _record()
    R = R.copy()
    R[2] = np.inf
    with pytest.raises(ValueError, match=r"radius_column.*finite"):
        load_csv(_csv_with(tmp_path, t, R))


def test_too_few_valid_points(tmp_path):
    t, R = _record(8)
    R = R.copy()
    R[:4] = np.nan
    with pytest.raises(ValueError, match=r"radius_column.*at least 5"):
        load_csv(_csv_with(tmp_path, t, R))
    with pytest.raises(ValueError, match=r"`R`.*at least 5"):
        from_arrays(t[:4], np.ones(4))
    with pytest.raises(ValueError, match=r"at least 5"):
        from_arrays(t, np.ones(8), weights=[1, 1, 1, 1, 0, 0, 0, 0])


def test_unknown_units(good_csv):
    with pytest.raises(ValueError, match="time_unit"):
        load_csv(good_csv, time_unit="min")
    with pytest.raises(ValueError, match="radius_unit"):
        load_csv(good_csv, radius_unit="inch")
    with pytest.raises(ValueError, match="pixel_size"):
        load_csv(good_csv, radius_unit="px")
    with pytest.raises(ValueError, match="pixel_size"):
        load_csv(good_csv, radius_unit="px", pixel_size=-2.0e-6)
    with pytest.raises(ValueError, match="pixel_size"):
        load_csv(good_csv, radius_unit="m", pixel_size=2.0e-6)
    with pytest.raises(ValueError, match="combine"):
        load_csv(good_csv, radius_column=("R_m", "R_m"), combine="median")


def test_bad_weights():
    t, R = _record()
    with pytest.raises(ValueError, match=r"`weights`.*same shape"):
        from_arrays(t, R, weights=np.ones(t.size - 1))
    w = np.ones_like(t)
    w[5] = -0.5
    with pytest.raises(ValueError, match=r"`weights`.*non-negative.*index 5"):
        from_arrays(t, R, weights=w)
    w[5] = np.nan
    with pytest.raises(ValueError, match=r"`weights`.*finite"):
        from_arrays(t, R, weights=w)


def test_bad_array_shapes():
    t, R = _record()
    with pytest.raises(ValueError, match="`t`"):
        from_arrays(t.reshape(4, -1), R.reshape(4, -1))
    with pytest.raises(ValueError, match="`R`"):
        from_arrays(t, R[:-1])


def test_unreadable_number_names_column(tmp_path):
    path = tmp_path / "text.csv"
    path.write_text("t_s,R_m\n" + "".join(f"{i}e-6,1e-4\n" for i in range(6)) + "7e-6,abc\n")
    with pytest.raises(ValueError, match=r"'R_m'.*line 8.*'abc'"):
        load_csv(path)
    path.write_text("t_s,R_m\n0,1e-4,5\n")
    with pytest.raises(ValueError, match="line 2"):
        load_csv(path)


def test_meta_and_table_errors(tmp_path):
    bad = tmp_path / "bad_meta.csv"
    bad.write_text("key,val\nReq_m,1e-5\n")
    with pytest.raises(ValueError, match="name,value"):
        load_meta(bad)
    meta = tmp_path / "meta.csv"
    meta.write_text("name,value,note\nReq_m,2.5e-5,radius (stored, in um)\ntloc1,60,row\n")
    assert load_meta(meta) == {"Req_m": 2.5e-5, "tloc1": 60}
    table = tmp_path / "table.csv"
    table.write_text("Rmax_m,t1_first_collapse_s\n3e-4,3e-5\n")
    with pytest.raises(ValueError, match=r"stretch_Rmax_over_Req.*columns found"):
        load_collapse_table(table)


def test_real_data_dir_env(tmp_path, monkeypatch):
    monkeypatch.setenv("IMRAX_REAL_DATA", str(tmp_path))
    assert real_data_dir() == tmp_path
    monkeypatch.setenv("IMRAX_REAL_DATA", str(tmp_path / "absent"))
    assert real_data_dir() is None


# --------------------------------------------------------------------------------------
# Collapse finder and free-oscillation window (synthetic)


def _damped_record(n=400, dt=0.25e-6, period=20e-6):
    """R rises to R_max at frame 20, then rings with minima at known times."""
    t = np.arange(n) * dt
    t_peak = t[20]
    s = t - t_peak
    ring = 0.15 + 0.85 * np.exp(-s / 60e-6) * np.abs(np.cos(np.pi * s / period))
    R = 2e-4 * np.where(s < 0, 0.3 + 0.7 * (1 + s / t_peak), ring)
    minima_t = t_peak + period * (np.arange(10) + 0.5)
    expected = [int(np.argmin(np.abs(t - tm))) for tm in minima_t if tm < t[-2]]
    return t, R, expected


def test_find_collapses_synthetic():
    t, R, expected = _damped_record()
    data = from_arrays(t, R)
    np.testing.assert_array_equal(find_collapses(data), expected)


def test_find_collapses_rejects_noise():
    t, R, expected = _damped_record()
    R = R.copy()
    c0 = expected[0]
    # A wiggle near the peak (a local minimum with a clear rebound, but far above
    # depth * R_max) must not count.
    R[25] = R[24] - 0.05 * R.max()
    R[26] = R[24]
    # A noisy double bottom at the first collapse counts once, at the lower frame.
    R[c0 + 2] = R[c0] * 0.99
    R[c0 + 1] = R[c0] * 1.005
    # A flat bottom at the second collapse counts once, at its first frame.
    c1 = expected[1]
    R[c1 + 1] = R[c1]
    data = from_arrays(t, R)
    found = find_collapses(data)
    assert found[0] == c0 + 2
    assert found[1] == c1
    assert len(found) == len(expected)
    # A dip cut off by the end of the record (no rebound after it) is not a collapse.
    cut = from_arrays(t[: expected[2] + 2], R[: expected[2] + 2])
    assert list(find_collapses(cut)) == [c0 + 2, c1]
    # Masked frames are skipped: masking the first collapse's bottom moves it.
    w = np.ones_like(R)
    w[c0 + 2] = 0.0
    assert find_collapses(from_arrays(t, R, weights=w))[0] == c0


def test_crop_free_oscillation_synthetic():
    t, R, expected = _damped_record()
    data = from_arrays(t, R)
    crop = crop_free_oscillation(data)
    assert float(crop.t[0]) == t[20] and len(crop) == t.size - 20
    crop2 = crop_free_oscillation(data, n_collapses=2)
    np.testing.assert_array_equal(np.asarray(crop2.t), t[20 : expected[1] + 1])
    crop_t = crop_free_oscillation(data, t_after_max=10e-6)
    assert float(crop_t.t[-1]) <= t[20] + 10e-6 < float(t[20 + len(crop_t)])
    both = crop_free_oscillation(data, n_collapses=3, t_after_max=30e-6)
    assert float(both.t[-1]) <= t[20] + 30e-6
    with pytest.raises(ValueError, match="n_collapses"):
        crop_free_oscillation(data, n_collapses=len(expected) + 1)
    with pytest.raises(ValueError, match="n_collapses"):
        crop_free_oscillation(data, n_collapses=0)
    with pytest.raises(ValueError, match="t_after_max"):
        crop_free_oscillation(data, t_after_max=-1e-6)


# --------------------------------------------------------------------------------------
# Real records, read in place


@pytest.fixture(scope="module")
def real():
    d = real_data_dir()
    if d is None:
        pytest.skip(
            "real data folder not found: put it at ../shared/data/real beside the repo "
            "or set IMRAX_REAL_DATA"
        )
    return d


def _data_rows(path):
    return len(pathlib.Path(path).read_text().strip().splitlines()) - 1


# Derived R_max (R_a, R_b) in um and its time in us, from PROVENANCE.md section 1 (46_08
# is left out: its R_max time is given as "27-28 us").
_BROWN = {
    "28_04": (239.26, 238.97, 23.0),
    "44_24": (294.86, 293.71, 28.0),
    "46_59": (267.24, 265.90, 25.0),
    "48_08": (173.79, 172.59, 14.0),
}


def test_real_pa_brown_2023(real):
    files = sorted((real / "pa_brown_2023").glob("PolyAcry_12_*.csv"))
    assert len(files) == 5
    for path in files:
        assert _data_rows(path) == 256
        data = load_csv(path, radius_column=("R_a_m", "R_b_m"))
        assert len(data) == 252  # rows 1-4 (t = 0-3 us) are NaN in both columns
        assert float(data.t[0]) == pytest.approx(4e-6, rel=1e-12)
        np.testing.assert_allclose(np.diff(np.asarray(data.t)), 1e-6, rtol=1e-9)
        key = path.stem.removeprefix("PolyAcry_12_")
        if key in _BROWN:
            Ra, Rb, t_max = _BROWN[key]
            first = load_csv(path, radius_column=("R_a_m", "R_b_m"), combine="first")
            second = load_csv(path, radius_column=("R_a_m", "R_b_m"), combine="second")
            assert float(first.R_max) * 1e6 == pytest.approx(Ra, abs=0.005)
            assert float(second.R_max) * 1e6 == pytest.approx(Rb, abs=0.005)
            assert float(first.t_Rmax) * 1e6 == pytest.approx(t_max, abs=1e-6)
        with pytest.raises(ValueError, match="nan='error'"):
            load_csv(path, radius_column=("R_a_m", "R_b_m"), nan="error")


def test_real_softpa_franck_da(real):
    folder = real / "softpa_franck_da"
    path = folder / "A_E2_002.csv"
    data = load_csv(path)
    assert _data_rows(path) == 256 and len(data) == 252
    assert float(data.R_max) * 1e6 == pytest.approx(194.55, abs=0.005)
    assert float(data.t_Rmax) * 1e6 == pytest.approx(19.53, abs=0.005)
    meta = load_meta(folder / "A_E2_002_meta.csv")
    assert meta["Req_m"] == pytest.approx(21.790004e-6, rel=1e-7)
    assert math.isnan(meta["bead_size"])
    tloc = [meta[f"tloc{k}"] for k in range(1, 7)]
    assert tloc == [60, 84, 97, 110, 123, 134]
    # tloc are 1-based rows of the file; compare through the frame times, which are
    # independent of the 4 dropped NaN rows.
    t_file = np.genfromtxt(path, delimiter=",", skip_header=1)[:, 0]
    found = find_collapses(data)
    np.testing.assert_array_equal(np.asarray(data.t)[found[:6]], t_file[np.asarray(tloc) - 1])
    crop = crop_free_oscillation(data, n_collapses=2)
    assert float(crop.t[0]) == float(data.t_Rmax)
    assert float(crop.t[-1]) == t_file[tloc[1] - 1]


def test_real_pa_estrada_2018(real):
    folder = real / "pa_estrada_2018"
    stiff = load_csv(folder / "PAstiff_xy002_RofT.csv")
    assert len(stiff) == 98  # rows 1-3 have no circle fit (NaN)
    assert float(stiff.R_max) * 1e6 == pytest.approx(385.32, abs=0.005)
    assert float(stiff.t_Rmax) * 1e6 == pytest.approx(37.04, abs=0.005)
    px = load_csv(
        folder / "PAstiff_xy002_RofT.csv",
        radius_column="R_px",
        radius_unit="px",
        pixel_size=2.76e-6,
        nonpositive="drop",  # R_px = 0 where there is no fit
    )
    np.testing.assert_allclose(np.asarray(px.R), np.asarray(stiff.R), rtol=1e-15)
    with pytest.raises(ValueError, match="radius_column`='R_px'.*positive"):
        load_csv(
            folder / "PAstiff_xy002_RofT.csv",
            radius_column="R_px",
            radius_unit="px",
            pixel_size=2.76e-6,
        )
    for name in ("PA1_exp2_RofTdata.csv", "PA1_exp3_RofTdata.csv"):
        rec = load_csv(folder / name)
        assert len(rec) == 91 and float(rec.t_Rmax) == 0.0
    exp3 = load_csv(folder / "PA1_exp3_RofTdata.csv")
    assert float(exp3.R_max) * 1e6 == pytest.approx(408.597, abs=5e-4)
    # exp2 is scaled by deltat instead of deltax: rescaled, its R_max is the stiff one.
    exp2 = load_csv(folder / "PA1_exp2_RofTdata.csv")
    assert float(exp2.R_max) * (2.76 / 3.7037037) * 1e6 == pytest.approx(385.32, abs=0.01)


def test_real_pa_pimr_zhu_2025(real):
    folder = real / "pa_pimr_zhu_2025"
    expected = {
        "pIMR_PA_05_Refined.csv": (52, (218, 401), (6.49, 8.46)),
        "pIMR_PA_10_Refined.csv": (39, (215, 416), (5.67, 6.76)),
    }
    for name, (n, (r_lo, r_hi), (s_lo, s_hi)) in expected.items():
        table = load_collapse_table(folder / name)
        assert set(table) == {"Rmax_m", "stretch_Rmax_over_Req", "t1_first_collapse_s"}
        assert all(v.shape == (n,) and v.dtype == np.float64 for v in table.values())
        assert round(table["Rmax_m"].min() * 1e6) == r_lo
        assert round(table["Rmax_m"].max() * 1e6) == r_hi
        assert round(table["stretch_Rmax_over_Req"].min(), 2) == s_lo
        assert round(table["stretch_Rmax_over_Req"].max(), 2) == s_hi
        assert np.all((table["t1_first_collapse_s"] > 1e-6) & (table["t1_first_collapse_s"] < 1e-4))


@pytest.mark.parametrize(
    "material, n_trials, n_first",
    [("PAAm_alginate_0p3perc", 5, 255), ("PEG8K_water", 20, None)],
)
def test_real_bdt_yang(real, material, n_trials, n_first):
    folder = real / "bdt_yang" / material
    header = (folder / "trial_01.csv").read_text().splitlines()[0]
    assert header == "t_nondim,R_nondim"
    rmax = np.genfromtxt(folder / "trials_Rmax.csv", delimiter=",", skip_header=1)[:, 1]
    assert rmax.size == n_trials
    for i in range(1, n_trials + 1):
        data = load_bdt_yang_trial(folder, i)
        # With rho = 998 and p_inf = 101325 the frames are 1 us apart (PROVENANCE.md);
        # the one uneven pair of steps is around the extra sample at the peak, t = 0.
        # Without the extra sample at the peak (t = 0), the frames are on a 1 us grid;
        # dropped NaN frames leave gaps of whole frames.
        t = np.asarray(data.t)
        assert np.count_nonzero(t == 0.0) == 1
        dt = np.diff(t[t != 0.0])
        frames = np.round(dt / 1e-6)
        assert np.all(frames >= 1)
        np.testing.assert_allclose(dt, frames * 1e-6, rtol=0, atol=1e-12)
        assert 1.0 <= float(data.R_max) / rmax[i - 1] < 1.002
        assert abs(float(data.t_Rmax)) < 1e-6
    if n_first is not None:
        assert len(load_bdt_yang_trial(folder, 1)) == n_first
    if material == "PEG8K_water":
        assert len(load_bdt_yang_trial(folder, 3)) == 257 - 45
    else:
        with pytest.raises(ValueError, match="positive"):
            load_nondimensional(folder / "trial_01.csv", R_max=rmax[0])
