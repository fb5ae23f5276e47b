"""The laser fit's start fixed by the frames (`imrax.rheometry.events.peak_from_frames`,
`fit_laser(start=...)`, `imrax fit --scene laser`).

Synthetic records are made by imrax's laser scene sampled with the peak between two frames
(the frames before the peak mirror those after it: a free bubble released at rest is
time-symmetric about its maximum to first order in its viscosity), and the real records of
`../shared/data/real` where present.
"""

import json
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

import imrax
from imrax.rheometry import RadiusData, load_csv, real_data_dir
from imrax.rheometry.events import frame_noise, peak_from_frames, peak_window
from imrax.rheometry.laser import fit_laser

R_MAX, R_EQ, G, MU = 300e-6, 40e-6, 5e3, 0.05


def _record(phase, dt=2e-6, noise=0.0, n_before=4, n=60, seed=0, n_points=8):
    """Frames t_j = (j - n_before + phase) dt on the record's clock with the true peak at 0
    (phase in [0, 1): the peak falls `phase` of a frame after frame n_before - 1)."""
    b = imrax.scenes.laser_bubble(R_MAX, R_EQ, imrax.NeoHookean(G, MU), n_points=n_points)
    t = (np.arange(n) - n_before + phase) * dt
    ts = np.abs(t)
    order = np.argsort(ts)
    tr = imrax.simulate(b, float(ts.max()), ts=jnp.asarray(ts[order]), solver="Rodas5P",
                        rtol=1e-9, atol=1e-12, save_steps=False)  # fmt: skip
    R = np.empty(n)
    R[order] = np.asarray(tr.R)
    R = R + noise * np.random.default_rng(seed).standard_normal(n)
    return RadiusData(t + 10e-6, R, name=f"synthetic phase {phase}"), 10e-6


@pytest.mark.parametrize("phase", [0.2, 0.5, 0.8])
def test_peak_from_frames_between_frames(phase):
    d, t_true = _record(phase, noise=0.3e-6, seed=int(10 * phase))
    pk = peak_from_frames(d, noise=0.3e-6)
    lo, hi = pk.bracket
    assert lo < pk.t_peak < hi  # the parabola's peak lies between the frames either side
    assert lo < t_true < hi
    assert abs(pk.t_peak - t_true) < 4 * pk.t_se + abs(pk.t_systematic) + 0.05e-6
    assert abs(pk.R_peak - R_MAX) < 4 * pk.R_se + 0.5e-6
    # noise-free: the vertex is exact to the parabola's truncation error (a small fraction
    # of a frame), and the quartic is closer still
    d0, _ = _record(phase)
    p0 = peak_from_frames(d0, noise=0.0)
    assert abs(p0.t_peak - t_true) < 0.05 * 2e-6
    assert abs(p0.t_peak + p0.t_systematic - t_true) < abs(p0.t_peak - t_true) + 1e-9


def test_frame_noise_estimates_white_noise():
    d, _ = _record(0.3, dt=1e-6, noise=0.5e-6, n=200, seed=3)
    assert frame_noise(d) == pytest.approx(0.5e-6, rel=0.25)


def test_peak_window_starts_at_the_peak():
    d, t_true = _record(0.7)
    win, pk = peak_window(d, 2)
    t = np.asarray(win.t)
    assert t[0] >= 0 and np.all(np.diff(t) > 0)
    # t = 0 is the peak: the first kept frame is the first frame after the peak
    i = int(np.argmax(np.asarray(d.t) > pk.t_peak))
    assert t[0] == pytest.approx(float(d.t[i]) - pk.t_peak, abs=1e-15)


@pytest.mark.slow  # ~1-2 min: a grid start and a Levenberg-Marquardt fit
def test_fit_with_start_from_frames_covers_the_truth():
    d, t_true = _record(0.6, noise=0.5e-6, seed=7, n=70)
    res = fit_laser(d, "nh", n_collapses=2, gas="energy", n_points=8, start="frames", rtol=1e-7)
    assert res.converged
    unc = res.uncertainty()
    assert unc.contains("shear_modulus", G) and unc.contains("viscosity", MU)
    s = res.summary()
    peak = s["start"]["records"][0]["peak"]
    assert peak["bracket_s"][0] < peak["t_peak_s"] < peak["bracket_s"][1]
    # the held start's uncertainty widens the intervals, never narrows them
    for row in s["parameters"]:
        assert row["se"] >= row["se_without_start"] * (1 - 1e-12)


@pytest.mark.slow  # ~3 min: an NH fit and two QLKV fits
def test_qlkv_from_the_nh_optimum_is_no_worse_than_nh():
    """QLKV nests NH (alpha = 0): started from the NH optimum, the QLKV fit's loss cannot
    exceed NH's; on an NH record its alpha interval holds 0 and G, mu cover the truth."""
    from imrax.rheometry.laser import fit_laser_qlkv

    d, _ = _record(0.4, noise=0.5e-6, seed=11, n=70)
    kw = dict(n_collapses=2, gas="energy", n_points=8, start="frames", rtol=1e-7)
    nh = fit_laser(d, "nh", **kw)
    res = fit_laser_qlkv(d, nh=nh, **kw)
    assert res.converged
    assert res.loss <= nh.loss * (1 + 1e-6)
    assert "best start" in res.message
    unc = res.uncertainty()
    assert unc.contains("shear_modulus", G) and unc.contains("viscosity", MU)
    k = unc.index("stiffening")
    assert unc.lower[k] <= 0.02  # the NH truth (alpha = 0) is not excluded by much


@pytest.mark.skipif(real_data_dir() is None, reason="../shared/data/real not present")
def test_peak_within_the_bracket_on_real_records():
    real = real_data_dir()
    assert real is not None
    files = [real / "pa_estrada_2018" / "PAstiff_xy002_RofT.csv",
             real / "softpa_franck_da" / "A_E2_002.csv"]  # fmt: skip
    records = [load_csv(f) for f in files if f.exists()]
    brown = sorted((real / "pa_brown_2023").glob("PolyAcry_*.csv"))
    records += [load_csv(f, radius_column="R_a_m") for f in brown]
    yang = real / "bdt_yang"
    for folder in ("PEG8K_water", "PAAm_alginate_0p3perc"):
        if (yang / folder).exists():
            records += [imrax.rheometry.load_bdt_yang_trial(yang / folder, i) for i in (1, 2)]
    assert records
    for d in records:
        pk = peak_from_frames(d)
        lo, hi = pk.bracket
        assert lo <= pk.t_peak <= hi, d.name
        assert pk.t_se < (hi - lo)  # the frames do say where the peak is


def test_laser_cli_refuses_what_it_does_not_use(tmp_path):
    d, _ = _record(0.5, n=30)
    f = tmp_path / "r.csv"
    np.savetxt(f, np.column_stack([d.t, d.R]), delimiter=",", header="t_s,R_m", comments="")
    for extra, msg in (
        (["--window", "all"], "--window is not used by --scene laser"),
        (["--protocol", "imr", "--vapor", "none"], "--protocol imr runs with vapour"),
        (["--model", "both"], "one model at a time"),
        (["--uncertainty", "profile"], "Laplace intervals"),
    ):
        p = subprocess.run(
            [sys.executable, "-m", "imrax", "fit", str(f), "--scene", "laser", *extra],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert p.returncode != 0 and msg in p.stderr, (extra, p.stderr)


@pytest.mark.slow  # ~2 min: the command end to end
def test_laser_cli_end_to_end(tmp_path):
    # low noise, so that the frames put the peak well within a tenth of a frame: a held
    # start that is off by more than its standard error biases the fit (measured: at 0.2 um
    # noise this record's peak is 0.6 us off, G comes out 9.3 kPa, the residual 6x the noise)
    d, _ = _record(0.4, noise=0.05e-6, seed=2, n=70)
    f = tmp_path / "r.csv"
    np.savetxt(f, np.column_stack([d.t, d.R]), delimiter=",", header="t_s,R_m", comments="")
    out = tmp_path / "fit.json"
    p = subprocess.run(
        [sys.executable, "-m", "imrax", "fit", str(f), "--scene", "laser", "--model", "nh",
         "--vapor", "none", "--points", "8", "--collapses", "2", "--out", str(out), "--quiet"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    js = json.loads(out.read_text())
    rows = {r["label"]: r for r in js["parameters"]}
    for label, truth in (("G", G), ("mu", MU)):
        r = rows[label]
        assert {"value", "se", "rel_se", "lower", "upper"} <= set(r)
        assert r["lower"] <= truth <= r["upper"]
    assert js["start"]["rule"] == "frames" and js["scene"] == "laser"
    assert "first rebound" in p.stdout


@pytest.mark.skipif(real_data_dir() is None, reason="../shared/data/real not present")
def test_laser_cli_reads_a_nondimensional_bdt_yang_trial():
    """`imrax fit .../bdt_yang/PEG8K_water/trial_01.csv --scene laser` reads the trial as
    `load_bdt_yang_trial` does (SI units from the folder's trials_Rmax.csv)."""
    import argparse

    from imrax.cli._fit_shared import read_record

    real = real_data_dir()
    assert real is not None
    folder = real / "bdt_yang" / "PEG8K_water"
    if not folder.exists():
        pytest.skip("bdt_yang/PEG8K_water not present")
    args = argparse.Namespace(time_column="t_s", radius_column="R_m", time_unit="s",
                              radius_unit="m")  # fmt: skip
    d = read_record(folder / "trial_01.csv", args)
    ref = imrax.rheometry.load_bdt_yang_trial(folder, 1)
    np.testing.assert_array_equal(np.asarray(d.t), np.asarray(ref.t))
    np.testing.assert_array_equal(np.asarray(d.R), np.asarray(ref.R))
    assert 50e-6 < float(d.R_max) < 500e-6  # metres, not the file's R/R_max
