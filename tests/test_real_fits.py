"""Small forms of the real-data studies in `inference/` (laser-induced cavitation records).

The records are read in place from `real_data_dir()` (`../shared/data/real`, never copied);
every test here skips, saying why, when that folder is absent. The fits themselves take
minutes on a shared CPU and are marked `slow` (as is the 20 s vapour-limit check of the
soft-PA R_eq); the default tests check the windows, the two-view noise, that the Estrada
study's optimum reproduces its record (one forward solve) and the collapse-time findings
of the PEG and pIMR studies; they fail if the scene, the loaders or the window change.

A cross-check of the joint fit against the single-record API (`fit_lm` + `laplace`) on a
synthetic record needs no real data.
"""

import math

import numpy as np
import pytest

import imrax
from imrax.rheometry import (
    engine,
    events,
    find_collapses,
    from_arrays,
    laser,
    load_bdt_yang_trial,
    load_collapse_table,
    load_csv,
    load_meta,
    make_misfit,
    problem,
    real_data_dir,
)
from imrax.rheometry.transforms import AffineTransform
from imrax.scenes import laser_bubble, rayleigh_collapse_time

REAL = real_data_dir()
needs_real = pytest.mark.skipif(
    REAL is None,
    reason="real LIC records not found: put `shared/data/real/` beside the repository or set "
    "IMRAX_REAL_DATA (the files are read in place, never copied into the repo)",
)


def _estrada():
    return load_csv(REAL / "pa_estrada_2018" / "PAstiff_xy002_RofT.csv")


def _softpa():
    return load_csv(REAL / "softpa_franck_da" / "A_E2_002.csv")


def _rms_at(data, bubble, t_offset, n_collapses=3):
    """RMS misfit (relative to R_max) of `bubble` on the window of `data`."""
    w = events.free_oscillation_record(data, n_collapses)
    t = np.asarray(w.t)
    ts = np.clip(t + t_offset, 0.0, None)
    tr = imrax.simulate(bubble, float(ts[-1]), ts=ts)
    assert tr.ok
    return float(np.sqrt(np.mean((np.asarray(tr.R) - np.asarray(w.R)) ** 2)) / float(w.R_max))


# --------------------------------------------------------------------------------------
# Fast: windows, noise, the studies' optima


@needs_real
def test_window_rule_on_real_records():
    soft = _softpa()
    meta = load_meta(REAL / "softpa_franck_da" / "A_E2_002_meta.csv")
    w = events.free_oscillation_record(soft, 3)
    # from the R_max frame (CSV row 31) through the third collapse (row tloc3 = 97)
    assert float(w.t[0]) == 0.0 and float(w.R[0]) == pytest.approx(float(soft.R_max))
    assert len(w) == meta["tloc3"] - 31 + 1
    est = _estrada()
    we = events.free_oscillation_record(est, 3)
    ce = find_collapses(est)
    assert float(we.t[-1]) == pytest.approx(float(est.t[ce[2]] - est.t_Rmax))
    # growth-free: no frame before R_max, and the radius at the window's start is R_max
    assert np.all(np.asarray(we.t) >= 0) and float(we.R[0]) == float(est.R_max)
    peg = load_bdt_yang_trial(REAL / "bdt_yang" / "PEG8K_water", 4)
    wp = events.free_oscillation_record(peg, 3)
    assert 30 < len(wp) < 120 and float(wp.t[-1]) > 0


@needs_real
def test_brown_two_views_give_a_small_noise_estimate():
    import pathlib
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "inference"))
    import real_brown_2023 as study

    for stem in study.FILES:
        mean, sigma, bias = study.load(REAL, stem)
        # the views agree to ~1 % of R_max frame by frame, with a few-um offset
        assert 0 < sigma < 0.01 * float(mean.R_max)
        assert abs(bias) < 0.02 * float(mean.R_max)


@needs_real
def test_estrada_study_optimum_reproduces_the_record():
    # NH optimum of inference/real_estrada_stiffpa.py (energy gas, 10 points): RMS 1.28 %
    # of R_max. With R_eq at the record's tail median (47 um) instead, the fit is far
    # worse: the record does pin R_eq (and it is not the tail's radius).
    est = _estrada()
    opt = laser_bubble(
        389.6e-6, 67.66e-6, imrax.NeoHookean(1.794e3, 0.1191), gas="energy", n_points=10
    )
    rms = _rms_at(est, opt, 4.005e-6)
    assert rms < 0.015
    tail = events.guess_equilibrium_radius(est)
    assert 44e-6 < tail < 50e-6
    worse = _rms_at(est, imrax.with_parameters(opt, R0=tail), 4.005e-6)
    assert worse > 3 * rms


@needs_real
@pytest.mark.slow  # ~20 s: three energy-equation solves (two compilations)
def test_softpa_meta_R_eq_lies_between_the_two_vapour_limits():
    # With the meta file's R_eq = 21.79 um and the fitted mu (0.054 Pa s, G ~ 0), the first
    # rebound of A_E2_002 (77.6 um) lies between that of the impervious-gas scene (vapour
    # condenses at once) and that of frozen vapour (none condenses): the fit's R_eq of
    # ~30 um (+37 %, see inference/real_softpa_franck.py) stands in for trapped vapour.
    soft = _softpa()
    meta = load_meta(REAL / "softpa_franck_da" / "A_E2_002_meta.csv")
    R_eq = float(meta["Req_m"])
    w = events.free_oscillation_record(soft, 2)
    t, R = np.asarray(w.t), np.asarray(w.R)
    i1 = int(find_collapses(w)[0])
    data_rebound = float(R[i1:].max())
    assert 75e-6 < data_rebound < 80e-6

    def rebound(vapor):
        b = laser_bubble(
            float(soft.R_max),
            R_eq,
            imrax.NeoHookean(0.0, 0.054),
            vapor=vapor,
            gas="energy",
            n_points=10,
        )
        tr = imrax.simulate(b, float(t[-1]), n_save=801)
        _, tc = tr.first_collapse()
        return float(np.max(np.asarray(tr.R)[np.asarray(tr.t) > float(tc)]))

    assert rebound(False) < 0.9 * data_rebound
    assert rebound(True) < 0.9 * data_rebound
    assert rebound("frozen") > 1.1 * data_rebound


@needs_real
def test_zhu_measured_collapse_is_faster_than_the_water_prediction():
    # Eight PA-10 experiments: imrax for water (G = 0) gives t1/t_R close to the Rayleigh-
    # with-vapour value 1.0157; the gel, stretched by R_max/R_eq at the start of the
    # collapse, pulls the wall in and the measured collapses are ~8 % faster.
    tab = load_collapse_table(REAL / "pa_pimr_zhu_2025" / "pIMR_PA_10_Refined.csv")
    medium = imrax.Medium(surface_tension=0.070)
    R_max, lam, t1 = (
        tab["Rmax_m"][:8],
        tab["stretch_Rmax_over_Req"][:8],
        tab["t1_first_collapse_s"][:8],
    )
    tR = np.asarray(rayleigh_collapse_time(R_max, medium))
    tau = t1 / tR
    ratios = []
    for r, s, t in zip(R_max, lam, tR):
        b = laser_bubble(
            float(r),
            float(r / s),
            imrax.Newtonian(1e-3),
            vapor=True,
            medium=medium,
            gas="polytropic",
        )
        tr = imrax.simulate(b, 1.6 * float(t), n_save=3)
        ratios.append(float(tr.first_collapse()[1]) / float(t))
    ratios = np.asarray(ratios)
    assert np.all(np.abs(ratios - 1 / math.sqrt(1 - 3116.78 / 101325)) < 0.01)
    assert tau.mean() < ratios.mean() - 0.05


@needs_real
def test_peg_first_collapse_is_slower_than_a_newtonian_liquid_allows():
    # Why the PEG-8k fits prefer G < 0 (docs/real_data.md, study 4): five typical trials
    # collapse at t1/t_R = 1.13-1.18 (frame of the minimum, from the R_max frame), while the
    # Newtonian scene at the joint fit's viscosity (0.07 Pa s), with vapour, gives
    # 1.06: the collapse is ~2-3 frames slower than any liquid of that viscosity at 1 atm.
    medium = imrax.Medium(surface_tension=0.070)
    for i in (2, 3, 4, 5, 6):
        d = load_bdt_yang_trial(REAL / "bdt_yang" / "PEG8K_water", i)
        w = events.free_oscillation_record(d, 3)
        R_max = float(d.R_max)
        tR = float(rayleigh_collapse_time(R_max, medium))
        data = float(w.t[find_collapses(w)[0]]) / tR
        b = laser_bubble(
            R_max, R_max / 5, imrax.Newtonian(0.07), vapor=True, medium=medium, gas="polytropic"
        )
        tr = imrax.simulate(b, 1.6 * tR, n_save=3)
        model = float(tr.first_collapse()[1]) / tR
        assert data > 1.10 and model < 1.075 and data - model > 0.05, (i, data, model)


# --------------------------------------------------------------------------------------
# Cross-check with the single-record API (synthetic, no real data needed)


@pytest.mark.slow
def test_joint_fit_of_one_record_matches_fit_lm_and_laplace():
    from imrax.rheometry import fit_lm
    from imrax.rheometry.problem import simulate_record

    truth = dict(shear_modulus=2e3, viscosity=0.12, R0=30e-6, start_radius=250e-6)
    tmpl = laser_bubble(250e-6, 30e-6, imrax.NeoHookean(2e3, 0.12), gas="polytropic")
    t = np.arange(0.0, 60e-6, 1e-6)
    R = simulate_record(tmpl, t, offset=0.3e-6)
    R = R + np.random.default_rng(1).normal(0.0, 1.5e-6, R.shape)
    w = events.free_oscillation_record(from_arrays(t, R, name="syn"), 2)
    init = dict(truth, shear_modulus=2.4e3, viscosity=0.1, R0=32e-6, t_offset=0.0)
    jm = problem.make_joint_misfit([w], tmpl)
    res_j = engine.fit_joint(
        jm,
        {k: init[k] for k in ("shear_modulus", "viscosity")},
        [{k: init[k] for k in ("R0", "start_radius", "t_offset")}],
    )
    m = make_misfit(
        w, tmpl, fit=("shear_modulus", "viscosity", "R0", "start_radius", "t_offset"), window="all"
    )
    res_s = fit_lm(m, init)
    assert res_j.converged and res_s.converged
    # the joint fit's stop waits for every direction, fit_lm's for the identified ones: the
    # joint loss is as low or a hair lower
    assert res_j.loss <= res_s.loss * (1 + 1e-6)
    assert res_j.loss == pytest.approx(res_s.loss, rel=5e-4)
    uj, us = res_j.uncertainty(), res_s.uncertainty()
    # the same optimum and the same uncertainty, to well within one standard error (G is
    # weakly identified, so its optimum is flat: compare in units of its standard error)
    np.testing.assert_array_less(np.abs(uj.estimate - us.estimate), 0.15 * us.se)
    np.testing.assert_allclose(uj.se, us.se, rtol=0.1)
    np.testing.assert_array_less(np.abs(uj.lower - us.lower), 0.3 * us.se)
    np.testing.assert_array_less(np.abs(uj.upper - us.upper), 0.3 * us.se)
    np.testing.assert_allclose(uj.corr, us.corr, atol=0.05)


# --------------------------------------------------------------------------------------
# Slow: small forms of the five studies


@needs_real
@pytest.mark.slow
def test_estrada_nh_fit_small():
    res = laser.fit_laser(_estrada(), "nh", gas="energy", n_points=6)
    p = res.sections()
    assert res.converged, res.message
    assert res.sigma < 0.02  # RMS below 2 % of R_max over three collapses
    assert 0.08 < p["shared"]["viscosity"] < 0.17
    assert 55e-6 < p["records"][0]["R0"] < 80e-6


@needs_real
@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason=(
        "known disagreement (see inference/real_softpa_franck.py and docs/real_data.md): the "
        "laser scene needs R_eq = 29-32 um to reproduce the rebounds of A_E2_002, +34..+46 % over the meta file's "
        "21.79 um, with or without a constant vapour pressure; frozen vapour overshoots the "
        "other way (test_softpa_meta_R_eq_lies_between_the_two_vapour_limits): the missing "
        "physics is vapour that only partly condenses during the collapse (mass transfer)"
    ),
)
def test_softpa_fitted_R_eq_agrees_with_meta():
    meta = load_meta(REAL / "softpa_franck_da" / "A_E2_002_meta.csv")
    res = laser.fit_laser(_softpa(), "nh", gas="energy", n_points=6)
    R_eq = res.sections()["records"][0]["R0"]
    assert R_eq == pytest.approx(float(meta["Req_m"]), rel=0.10)


@needs_real
@pytest.mark.slow
def test_peg_G_consistent_with_zero_small():
    # One trial (04) of the study. In the full study (20 trials) only 8 intervals contain 0
    # (most others prefer G < 0) and mu is not consistent across trials: see the report of
    # inference/real_bdt_yang_peg.py.
    d = load_bdt_yang_trial(REAL / "bdt_yang" / "PEG8K_water", 4)
    guess = min(events.guess_equilibrium_radius(d), float(d.R_max) / 4)
    res = laser.fit_laser(
        d,
        "nh",
        gas="energy",
        n_points=6,
        transforms={"shear_modulus": AffineTransform(0.0, 1e3)},
        R_eq_init=guess,
        grid={"shear_modulus": (0.0, 1e3, 3e3)},
        R_eq_factors=(0.5, 0.7, 1.0, 1.4, 2.0),
    )
    G = res.table()[0]
    assert res.converged, res.message
    assert G["lower"] <= 0.0 <= G["upper"]
    assert 0.005 < res.sections()["shared"]["viscosity"] < 0.5


@needs_real
@pytest.mark.slow
def test_brown_joint_fit_of_two_traces_small():
    # Two traces jointly (shared G, mu), residuals in units of the two-view noise of the
    # mean: the model reproduces both through three collapses to within a few noise units.
    import pathlib
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "inference"))
    import real_brown_2023 as study

    recs, noise = [], []
    for stem in study.FILES[1:3]:
        d, s, _ = study.load(REAL, stem)
        recs.append(d)
        noise.append(s)
    res = laser.fit_laser(recs, "nh", gas="energy", n_points=6, noise=noise, n_starts=1)
    assert res.converged, res.message
    assert np.all(res.record_sigma() < 3.0)
    mu = res.table()[1]
    assert 0.02 < mu["lower"] < mu["value"] < mu["upper"] < 0.12
    # per-trace R_eq: ~40 um for both (R_max/R_eq ~ 7.4)
    for row in res.table()[2:]:
        if row["name"] == "R0":
            assert 30e-6 < row["value"] < 50e-6
