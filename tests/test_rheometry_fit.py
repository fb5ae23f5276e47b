"""Tests of the rheometry inversion: misfit, fits, uncertainty, model comparison, CLI.

Fast tests use a cheap forward model (polytropic gas, explicit Tsit5, which is accurate
for this non-stiff gas model) on records generated here; the tests marked `slow` use the
default energy-equation model and the records in `data/`.
"""

from __future__ import annotations

import importlib
import json
import math
import pathlib
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import imrax
from imrax import rheometry as rh

fitmod = importlib.import_module("imrax.rheometry.fit")  # the module (rh.fit is the function)

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
# One cheap model for every fast test (so that the compiled fits are shared): polytropic
# gas, explicit Tsit5 at tight tolerances, records padded to 128 frames.
FAST = dict(gas="polytropic", solver="Tsit5", rtol=1e-9, atol=1e-11, pad_to=128)
DT = 0.2e-6  # 5 Mfps, as the records in data/


def _record(
    name,
    *,
    offset,
    noise=0.0,
    seed=0,
    n=128,
    dt=DT,
    rtol=1e-10,
    atol=1e-12,
    gas="polytropic",
    solver="Tsit5",
):
    """A camera-like record of a preset: frames k*dt, simulation time k*dt + offset,
    Gaussian noise of `noise` * R_max, bubbles below 4 sigma (or 1 % of R_max when
    noise-free) not detected."""
    bubble = imrax.preset(name, gas=gas)
    t = dt * np.arange(n)
    R = rh.simulate_record(bubble, t, offset=offset, rtol=rtol, atol=atol, solver=solver)
    sigma = noise * R.max()
    rng = np.random.default_rng(seed)
    Rn = R + sigma * rng.standard_normal(n)
    keep = R > max(4 * sigma, 0.01 * R.max())
    return rh.from_arrays(t[keep], Rn[keep], name=name)


def _truth(name):
    gel, model = name.rsplit("-", 1)
    G, a, mu, R0 = imrax.presets.TABLE_I[(gel, model)]
    out = {"shear_modulus": G, "viscosity": mu, "R0": R0}
    if model == "qlkv":
        out["stiffening"] = a
    return out


def _true_pe(res, truth):
    """True elastic pressure at the record's maximum radius, p_E = -J_E(R_max)."""
    vals = {k: truth[k] for k in ("shear_modulus", "stiffening", "R0") if k in res.params}
    b = imrax.with_parameters(res.misfit.bubble, **vals)
    return float(-b.gel.elastic_integral(jnp.asarray(float(res.misfit.R_scale)), b.R0))


# --------------------------------------------------------------------------------------
# Misfit and its derivatives


def test_residuals_vanish_at_truth_and_offset_is_a_shift():
    """The misfit of the generating parameters is at the solver's accuracy, and shifting the
    record's clock is exactly absorbed by the offset."""
    d = _record("agarose-1.0-nh", offset=-0.7e-6)
    m = rh.make_misfit(d, "nh", **FAST)
    z = m.space.to_unconstrained({**_truth("agarose-1.0-nh"), "t_offset": -0.7e-6})
    r = np.asarray(eqx.filter_jit(rh.residuals)(z, m))
    assert np.max(np.abs(r)) < 1e-6
    shifted = rh.from_arrays(np.asarray(d.t) + 3.3e-6, d.R)
    m2 = rh.make_misfit(shifted, "nh", **FAST)
    z2 = m2.space.to_unconstrained({**_truth("agarose-1.0-nh"), "t_offset": -4.0e-6})
    r2 = np.asarray(eqx.filter_jit(rh.residuals)(z2, m2))
    np.testing.assert_allclose(r2, r, atol=1e-9)
    # a wrong offset is penalised
    z3 = z.at[-1].add(1.0)
    assert float(eqx.filter_jit(rh.loss)(z3, m)) > 1e3 * float(0.5 * r @ r)


def test_misfit_gradients_match_finite_differences():
    """Reverse-mode gradient of the loss and forward-mode Jacobian of the residuals both
    match central differences, for every parameter (G, alpha, mu, R0, offset), off the
    optimum."""
    name = "agarose-0.3-qlkv"
    d = _record(name, offset=-0.5e-6, noise=0.01, seed=1)
    m = rh.make_misfit(d, "qlkv", **FAST)
    x = {**_truth(name), "t_offset": -0.5e-6}
    z = m.space.to_unconstrained(x) + jnp.array([0.2, -0.1, 0.15, -0.2, 0.7])
    loss = eqx.filter_jit(rh.loss)
    g = np.asarray(eqx.filter_jit(jax.grad(rh.loss))(z, m))
    r, J = fitmod.engine.jacobian(z, fitmod.engine.as_problem(m))
    J = np.asarray(J)
    h = 1e-4
    resid = eqx.filter_jit(rh.residuals)
    for k in range(z.size):
        e = jnp.zeros_like(z).at[k].set(h)
        fd_g = (float(loss(z + e, m)) - float(loss(z - e, m))) / (2 * h)
        fd_J = (np.asarray(resid(z + e, m)) - np.asarray(resid(z - e, m))) / (2 * h)
        assert abs(g[k] - fd_g) <= 1e-4 * max(abs(fd_g), 1e-3 * np.max(np.abs(g))), (k, g, fd_g)
        assert np.max(np.abs(J[:, k] - fd_J)) <= 1e-4 * np.max(np.abs(fd_J)), k
    # the forward-mode Jacobian and the reverse-mode gradient agree: g = J^T r
    np.testing.assert_allclose(J.T @ np.asarray(r), g, rtol=1e-7, atol=1e-12)


def test_evaluation_counts_and_window():
    d = _record("agarose-1.0-nh", offset=-0.7e-6)
    m = rh.make_misfit(d, "nh", **FAST)
    # default window: growth and first collapse, which ends the visible record
    tc = rh.collapse_times(d)
    assert tc.size == 1 and float(m.t_window) == pytest.approx(tc[0])
    grow = m.with_window("max_radius")
    assert 5 <= grow.n_frames < m.n_frames
    assert float(grow.t_window) == pytest.approx(float(d.t_Rmax))
    z = m.space.to_unconstrained({**_truth("agarose-1.0-nh"), "t_offset": -0.7e-6})
    rh.reset_counts()
    fitmod.engine.jacobian(z, fitmod.engine.as_problem(m))
    eqx.filter_jit(rh.residuals)(z, m)
    assert rh.counts() == {"solves": 2, "jacobians": 1, "gradients": 0}
    with pytest.raises(ValueError, match="collapse"):
        rh.make_misfit(d, "nh", window="second_collapse", **FAST)
    with pytest.raises(ValueError, match="at least 5"):
        rh.make_misfit(d, "nh", window=float(d.t[2]), **FAST)
    with pytest.raises(ValueError, match="cannot fit"):
        rh.make_misfit(d, "nh", fit=("stiffening",), **FAST)


# --------------------------------------------------------------------------------------
# Fits


@pytest.fixture(scope="module")
def noisy_nh():
    """Noisy (1 % of R_max) NH record of the 1 % gel; fitted by LM from 30 % off, to 0.01
    standard errors."""
    name = "agarose-1.0-nh"
    d = _record(name, offset=-0.7e-6, noise=0.01, seed=2021)
    m = rh.make_misfit(d, "nh", **FAST)
    init = {"shear_modulus": 1.3 * 31e3, "viscosity": 0.7 * 0.15, "R0": 1.3 * 1.3e-6}
    res = rh.fit_lm(m, init, decrement_tol=0.01)
    return name, d, m, init, res


@pytest.mark.slow  # ~50 s: both optimisers to convergence
def test_lm_and_optax_reach_the_same_optimum(noisy_nh):
    name, d, m, init, lm = noisy_nh
    # optax's L-BFGS adds an int32 memory index to an int64 arange inside its update: not
    # valid under the suite's strict dtype promotion (conftest.py), so this fit is traced
    # with the standard rules (imrax's own code is checked strictly everywhere else)
    with jax.numpy_dtype_promotion("standard"):
        opt = rh.fit_optax(m, init, max_iterations=150)
    assert lm.converged and opt.converged
    assert opt.evaluations["gradients"] >= opt.n_steps
    assert lm.evaluations["jacobians"] == lm.n_steps
    unc = lm.uncertainty()
    # same point, to a small fraction of the standard error of every parameter
    np.testing.assert_array_less(np.abs(lm.z - opt.z), 0.05 * unc.se_z)
    assert opt.loss == pytest.approx(lm.loss, rel=1e-4)


def test_noisy_record_recovered_within_intervals(noisy_nh):
    """mu and the best-identified elastic combination within 5 %, every true parameter
    inside its 95 % interval, and the residual scatter is the noise."""
    name, d, m, init, res = noisy_nh
    truth = {**_truth(name), "t_offset": -0.7e-6}
    unc = res.uncertainty()
    assert res.sigma == pytest.approx(0.01, rel=0.25)
    for k, v in truth.items():
        assert unc.contains(k, v), (k, v, unc.table())
    assert abs(res.params["viscosity"] / truth["viscosity"] - 1) < 0.05
    pe = unc.elastic_pressure_at_max()
    assert abs(pe["value"] / _true_pe(res, truth) - 1) < 0.05
    assert pe["lower"] <= _true_pe(res, truth) <= pe["upper"]
    comb = unc.best_elastic_combination()
    true_comb = np.prod([truth[k] ** e for k, e in comb["exponents"].items()])
    assert abs(comb["value"] / true_comb - 1) < 0.05
    assert comb["rel_se"] <= unc.se_z[unc.index("G")] + 1e-12


@pytest.mark.slow  # ~15 s: the neo-Hookean twin of test_noise_free_qlkv_recovered_from_2x_off
def test_noise_free_record_recovered_from_2x_off():
    """From a start 2x off in every parameter (offset unknown: guessed from the growth),
    LM recovers every identifiable parameter to 1e-3 (NH: all of them)."""
    name = "agarose-1.0-nh"
    d = _record(name, offset=-0.7e-6)
    m = rh.make_misfit(d, "nh", **FAST)
    truth = _truth(name)
    init = {
        "shear_modulus": 2 * truth["shear_modulus"],
        "viscosity": 0.5 * truth["viscosity"],
        "R0": 2 * truth["R0"],
    }
    res = rh.fit_lm(m, init, max_iterations=60)
    assert res.converged, res.message
    for k, v in truth.items():
        assert abs(res.params[k] / v - 1) < 1e-3, (k, res.params[k], v)
    assert abs(res.params["t_offset"] + 0.7e-6) < 1e-3 * DT


def test_noise_free_qlkv_recovered_from_2x_off():
    """QLKV from 2x off in every parameter: noise-free, even G and alpha separately are
    identifiable in principle, and LM recovers all of them to 1e-3 (it needs about 110
    iterations to travel the flat G-alpha valley; at 1 % noise the valley is not
    identified, see test_unidentified_direction_gets_a_wide_interval)."""
    name = "agarose-1.0-qlkv"
    d = _record(name, offset=-0.3e-6)
    m = rh.make_misfit(d, "qlkv", **FAST)
    t = _truth(name)
    init = {
        "shear_modulus": 2 * t["shear_modulus"],
        "stiffening": 0.5 * t["stiffening"],
        "viscosity": 2 * t["viscosity"],
        "R0": 0.5 * t["R0"],
    }
    res = rh.fit_lm(m, init, max_iterations=200)
    assert res.converged, res.message
    for k, v in t.items():
        assert abs(res.params[k] / v - 1) < 1e-3, (k, res.params[k], v)
    assert abs(res.params["t_offset"] + 0.3e-6) < 1e-3 * DT


def test_schedule_lengthens_the_window(noisy_nh):
    """Growth first, then growth and collapse: the same optimum as the direct fit; the
    stages after the first collapse add no frame (the bubble is lost from view) and are
    skipped."""
    name, d, m, init, direct = noisy_nh
    res, stages = rh.fit_schedule(m, init, decrement_tol=0.01)
    assert [s[0] for s in stages] == ["max_radius", "first_collapse", "second_collapse", "all"]
    assert stages[0][3] and stages[1][3] and stages[0][1] < stages[1][1]
    assert not stages[2][3] and not stages[3][3]
    assert res.n_frames == direct.n_frames
    z = np.asarray(direct.misfit.space.to_unconstrained(res.params))  # same coordinates
    np.testing.assert_array_less(np.abs(z - direct.z), 0.05 * direct.uncertainty().se_z)


def test_multistart_vmap_matches_single_fit(noisy_nh):
    name, d, m, init, single = noisy_nh
    inits = [init, {"shear_modulus": 20e3, "viscosity": 0.2, "R0": 1.0e-6}]
    best, all_ = rh.fit_multistart(m, inits, decrement_tol=0.01)
    assert len(all_) == 2 and all(r.converged for r in all_)
    unc = single.uncertainty()
    np.testing.assert_array_less(np.abs(best.z - single.z), 0.05 * unc.se_z)


def test_one_record_is_the_engine_with_k_1_and_a_joint_fit_agrees(noisy_nh):
    """A single-record fit is the inversion engine's problem with one record: the same
    residuals and Jacobian; and a joint fit of that record alone (G, mu shared; R0 and
    the offset per record) reaches the same optimum with the same standard errors, in the
    same result type with the same shared and per-record sections."""
    from imrax.rheometry import engine, problem

    name, d, m, init, single = noisy_nh
    r, J = engine.jacobian(jnp.asarray(single.z), engine.as_problem(single.misfit))
    np.testing.assert_allclose(np.asarray(r), single.residuals, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(J), single.jacobian, rtol=1e-9, atol=1e-12)
    win = d.window(t_max=float(m.t_window))
    jm = problem.make_joint_misfit(
        [win],
        m.bubble,
        shared=("G", "mu"),
        local=("R0", "t_offset"),
        solver="Tsit5",
        rtol=1e-9,
        atol=1e-11,
        pad_to=128,
    )
    lines = []
    res = engine.fit_joint(
        jm,
        {"G": init["shear_modulus"], "mu": init["viscosity"]},
        [{"R0": init["R0"], "t_offset": single.params["t_offset"] + 0.2 * DT}],
        decrement_tol=0.01,
        progress=lines.append,
    )
    assert res.converged, res.message
    assert any(line.startswith("iteration") for line in lines), lines
    unc = single.uncertainty()
    rows = {row["name"]: row for row in res.table()}
    for k in ("shear_modulus", "viscosity", "R0", "t_offset"):
        se = float(unc.se[unc.index(k)])
        assert abs(rows[k]["value"] - single.params[k]) < 0.05 * se, k
        assert rows[k]["se"] == pytest.approx(se, rel=0.02), k
    assert res.n_frames == single.n_frames
    # one result type, the same sections: the material shared, the record's own apart
    assert type(res) is type(single) is rh.FitResult
    assert set(single.shared) == set(res.shared) == {"shear_modulus", "viscosity"}
    assert set(single.records[0]) == set(res.records[0]) == {"R0", "t_offset"}
    assert [r["record"] is None for r in single.table()] == [True, True, False, False]
    for k, v in single.shared.items():
        assert res.shared[k] == pytest.approx(v, rel=0.05 * unc.se[unc.index(k)] / v)


# --------------------------------------------------------------------------------------
# Uncertainty


def test_laplace_covariance_and_student_t():
    from scipy import stats

    for p, nu in ((0.975, 3), (0.975, 40), (0.995, 7.5), (0.6, 1)):
        assert rh.student_t_quantile(p, nu) == pytest.approx(stats.t.ppf(p, nu), rel=1e-9)
    # a linear least-squares problem in z: covariance is sigma^2 (J^T J)^-1 exactly
    rng = np.random.default_rng(0)
    d = _record("agarose-1.0-nh", offset=-0.7e-6)
    m = rh.make_misfit(d, "nh", **FAST)
    n, p = m.n_frames, m.space.size
    J = np.zeros((m.t.size, p))
    J[np.asarray(m.weights) > 0] = rng.standard_normal((n, p))
    r = np.zeros(m.t.size)
    r[np.asarray(m.weights) > 0] = 0.01 * rng.standard_normal(n)
    z = np.asarray(m.space.to_unconstrained({**_truth("agarose-1.0-nh"), "t_offset": 0.0}))
    fake = fitmod._make_result(m, z, r, J, 1, True, "test", 0.0, 0.0, {}, None, "")
    u = rh.laplace(fake)
    Jv = J[np.asarray(m.weights) > 0]
    s2 = float(r @ r) / (n - p)
    np.testing.assert_allclose(u.cov_z, s2 * np.linalg.inv(Jv.T @ Jv), rtol=1e-10)
    q = stats.t.ppf(0.975, n - p)
    k = u.index("mu")
    assert u.lower[k] == pytest.approx(np.exp(z[k] - q * u.se_z[k]), rel=1e-12)
    assert u.upper[k] == pytest.approx(np.exp(z[k] + q * u.se_z[k]), rel=1e-12)
    assert u.se[k] == pytest.approx(np.exp(z[k]) * u.se_z[k], rel=1e-12)
    # the best combination has the conditional variance: never above a marginal one
    c = u.best_combination("G", ("mu", "R0"))
    assert c["rel_se"] ** 2 <= u.cov_z[0, 0] + 1e-15
    others = [u.index("mu"), u.index("R0")]
    C = u.cov_z
    cond = C[0, 0] - C[0, others] @ np.linalg.solve(C[np.ix_(others, others)], C[others, 0])
    assert c["rel_se"] ** 2 == pytest.approx(cond, rel=1e-9)


def test_unidentified_direction_gets_a_wide_interval():
    """G/alpha at fixed G*alpha (QLKV at large stretch) is not identified: the intervals
    of G and alpha are wide and they are anti-correlated, while their best combination is
    tight. A 1-D check of the Jacobian's smallest singular direction."""
    name = "agarose-0.3-qlkv"
    d = _record(name, offset=-0.5e-6, noise=0.01, seed=5)
    m = rh.make_misfit(d, "qlkv", **FAST)
    z = m.space.to_unconstrained({**_truth(name), "t_offset": -0.5e-6})
    _, J = fitmod.engine.jacobian(z, fitmod.engine.as_problem(m))
    w = np.asarray(m.weights) > 0
    r = np.where(w, 0.01 * np.random.default_rng(5).standard_normal(w.size), 0.0)
    fake = fitmod._make_result(m, np.asarray(z), r, J, 1, True, "t", 0, 0, {}, None, "")
    u = rh.laplace(fake)
    iG, ia = u.index("G"), u.index("alpha")
    assert u.corr[iG, ia] < -0.99
    assert u.se_z[iG] > 1 and not u.identified("G") and not u.identified("alpha")
    assert u.identified("mu")
    # a combination far along the unidentified direction: its interval is (0, inf), not
    # an overflow error
    c = u.combination({"G": 400.0, "alpha": -400.0})
    assert c["lower"] == 0.0 and c["upper"] == math.inf and c["rel_se"] > 400
    comb = u.best_elastic_combination()
    assert comb["rel_se"] < 0.05
    assert comb["exponents"]["stiffening"] == pytest.approx(1.0, abs=0.2)


# --------------------------------------------------------------------------------------
# Model comparison


def test_nested_models_compared_by_aic_bic(noisy_nh):
    """On a neo-Hookean record, QLKV (which contains NH as alpha -> 0) fits no better than
    NH beyond noise, and BIC prefers the simpler NH."""
    name, d, m_nh, init, nh = noisy_nh
    m_q = rh.make_misfit(d, "qlkv", **FAST)
    q = rh.fit_lm(m_q, {**init, "stiffening": 1e-3})
    cmp = rh.compare_models({"nh": nh, "qlkv": q})
    assert cmp["models"]["qlkv"]["k"] == cmp["models"]["nh"]["k"] + 1
    assert cmp["preferred_bic"] == "nh"
    assert q.loss <= nh.loss * 1.05
    c = cmp["models"]["nh"]
    assert c["aic"] == pytest.approx(c["n"] * math.log(2 * nh.loss / c["n"]) + 2 * (c["k"] + 1))
    assert abs(c["lag1_autocorrelation"]) < 0.4  # white residuals: the model fits
    other = m_nh.with_window("max_radius")
    fake = eqx.tree_at(lambda r: r.misfit, nh, other)
    with pytest.raises(ValueError, match="other frames"):
        rh.compare_models({"nh": nh, "x": fake})


# --------------------------------------------------------------------------------------
# Bad data


def _write(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, match",
    [
        ("t_s,R_m\n0,1e-5\nnan,2e-5\n2e-7,3e-5\n3e-7,4e-5\n4e-7,5e-5\n5e-7,6e-5\n", "finite"),
        ("t_s,R_m\n0,1e-5\n1e-7,-2e-5\n2e-7,3e-5\n3e-7,4e-5\n4e-7,5e-5\n5e-7,6e-5\n", "positive"),
        ("t_s,R_m\n0,1e-5\n1e-7,2e-5\n", "at least 5"),
        ("t_s,R_m\n0,1e-5\n2e-7,2e-5\n1e-7,3e-5\n3e-7,4e-5\n4e-7,5e-5\n5e-7,6e-5\n", "increasing"),
        (
            "time,radius\n0,1e-5\n1e-7,2e-5\n2e-7,3e-5\n3e-7,4e-5\n4e-7,5e-5\n5e-7,6e-5\n",
            "not a column",
        ),
    ],
    ids=["nan-time", "negative-radius", "two-points", "unsorted", "wrong-columns"],
)
def test_bad_data_gives_a_clear_error(tmp_path, text, match):
    path = _write(tmp_path / "bad.csv", text)
    with pytest.raises(ValueError, match=match):
        rh.load_csv(path)
    # the CLI turns it into one line on stderr and exit status 2, before any fit
    out = tmp_path / "fit.json"
    proc = subprocess.run(
        [sys.executable, "-m", "imrax", "fit", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "error" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_nan_radius_is_dropped_or_rejected():
    t = DT * np.arange(8)
    R = np.array([1, 2, np.nan, 4, 5, 6, 7, 8]) * 1e-5
    assert len(rh.from_arrays(t, R)) == 7
    with pytest.raises(ValueError, match="NaN"):
        rh.from_arrays(t, R, nan="error")
    with pytest.raises(ValueError, match="RadiusData"):
        rh.make_misfit({"t": t, "R": R})


def test_cli_refuses_to_overwrite(tmp_path):
    out = _write(tmp_path / "fit.json", "{}")
    proc = subprocess.run(
        [sys.executable, "-m", "imrax", "fit", str(DATA / "agarose-1.0-nh.csv"), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "--force" in proc.stderr
    assert out.read_text() == "{}"


# --------------------------------------------------------------------------------------
# The records in data/ (slow: energy equation)


def _records():
    meta = json.loads((DATA / "truth.json").read_text())
    return meta["records"]


@pytest.mark.slow
def test_energy_gradients_match_finite_differences():
    """As the fast gradient test, with the default model (energy equation, Kvaerno5)."""
    name = "agarose-0.3-qlkv"
    d = rh.load_csv(DATA / f"{name}.csv")
    m = rh.make_misfit(d, "qlkv", rtol=1e-9, atol=1e-11)
    truth = _records()[name]
    x = {k: truth[k] for k in ("shear_modulus", "stiffening", "viscosity", "R0", "t_offset")}
    z = m.space.to_unconstrained(x) + jnp.array([0.2, -0.1, 0.15, -0.2, 0.7])
    r, J = fitmod.engine.jacobian(z, fitmod.engine.as_problem(m))
    g = np.asarray(eqx.filter_jit(jax.grad(rh.loss))(z, m))
    np.testing.assert_allclose(np.asarray(J).T @ np.asarray(r), g, rtol=1e-6, atol=1e-10)
    resid = eqx.filter_jit(rh.residuals)
    h = 1e-4
    for k in range(z.size):
        e = jnp.zeros_like(z).at[k].set(h)
        fd = (np.asarray(resid(z + e, m)) - np.asarray(resid(z - e, m))) / (2 * h)
        assert np.max(np.abs(np.asarray(J)[:, k] - fd)) <= 1e-3 * np.max(np.abs(fd)), k


# The records were generated once, with a seed fixed before any fit (data/generate.py).
# In agarose-1.0-nh the noise draw happens to put the truth at chi2(truth) - chi2(opt) =
# 13.2 (4 parameters: a 1 % tail event): G, mu and R0 fall outside their 95 % intervals
# (their combinations do not). With calibrated intervals (test_intervals_are_calibrated:
# coverage 0.94-0.975 per parameter) all parameters of one record are inside only about
# 88 % of the time, so four records pass together only about 60 % of the time. The case
# is kept, marked as the known (strict) failure of this draw, rather than re-seeding.
_TABLE1 = [
    "agarose-0.3-nh",
    "agarose-0.3-qlkv",
    pytest.param(
        "agarose-1.0-nh",
        marks=pytest.mark.xfail(
            strict=True, reason="this noise draw is a 1 % tail event (see comment)"
        ),
    ),
    "agarose-1.0-qlkv",
]


@pytest.mark.slow
@pytest.mark.parametrize("name", _TABLE1)
def test_table1_records_recovered(name):
    """The records in data/ (energy equation, 1 % noise, unknown offset), fitted from the
    generic start: every true parameter inside its 95 % interval; the best-identified
    elastic combination (the elastic pressure at R_max, p_E = -J_E(R_max)) within 5 %;
    mu within 5 % where its standard error allows it (< 2.5 %), and the best-identified
    viscous combination mu R0^e within 5 % in every case."""
    truth = _records()[name]
    d = rh.load_csv(DATA / f"{name}.csv")
    model = truth["model"]
    m = rh.make_misfit(d, model, pad_to=256)
    res = rh.fit_lm(m, rh.default_initial(model))
    assert res.converged, res.message
    unc = res.uncertainty()
    for k in unc.names:
        assert unc.contains(k, truth[k]), (k, truth[k], unc.table())
    pe = unc.elastic_pressure_at_max()
    assert abs(pe["value"] / _true_pe(res, truth) - 1) < 0.05, pe
    assert pe["lower"] <= _true_pe(res, truth) <= pe["upper"], pe
    comb = unc.best_viscous_combination()
    true = np.prod([truth[k] ** e for k, e in comb["exponents"].items()])
    assert abs(comb["value"] / true - 1) < 0.05, comb
    if unc.se_z[unc.index("mu")] < 0.025:
        assert abs(res.params["viscosity"] / truth["viscosity"] - 1) < 0.05


@pytest.mark.slow
def test_intervals_are_calibrated():
    """Coverage of the 95 % Laplace intervals over 60 noise realisations (cheap model):
    every parameter's coverage is near 0.95 (>= 0.85; 2x too small standard errors would
    give about 0.67) and the reported standard error matches the actual scatter."""
    name = "agarose-1.0-nh"
    truth = {**_truth(name), "t_offset": -0.5e-6}
    bubble = imrax.preset(name, gas="polytropic")
    t = DT * np.arange(128)
    R = rh.simulate_record(
        bubble, t, offset=truth["t_offset"], rtol=1e-10, atol=1e-12, solver="Tsit5"
    )
    sigma = 0.01 * R.max()
    seen = R >= 4 * sigma
    rng = np.random.default_rng(7)
    inside, err, se = [], [], []
    for _ in range(60):
        d = rh.from_arrays(t, np.where(seen, R + sigma * rng.standard_normal(R.size), np.nan))
        m = rh.make_misfit(d, "nh", **FAST)
        res = rh.fit_lm(m, {k: v for k, v in truth.items() if k != "t_offset"}, decrement_tol=0.01)
        assert res.converged
        u = res.uncertainty()
        inside.append([u.contains(k, truth[k]) for k in u.names])
        zt = np.asarray(res.misfit.space.to_unconstrained(truth))
        err.append(res.z - zt)
        se.append(u.se_z)
    coverage = np.mean(inside, axis=0)
    assert np.all(coverage >= 0.85), coverage
    ratio = np.std(err, axis=0, ddof=1) / np.mean(se, axis=0)
    assert np.all((ratio > 0.7) & (ratio < 1.4)), ratio


@pytest.mark.slow
def test_noise_free_energy_record_recovered_from_2x_off():
    """The default model (energy equation, Kvaerno5): a noise-free NH record is recovered
    from 2x off in every parameter to 1e-3."""
    name = "agarose-1.0-nh"
    kw = dict(rtol=1e-8, atol=1e-10)
    d = _record(name, offset=-0.3e-6, gas="energy", solver=None, **kw)
    m = rh.make_misfit(d, "nh", **kw)
    t = _truth(name)
    init = {
        "shear_modulus": 2 * t["shear_modulus"],
        "viscosity": 0.5 * t["viscosity"],
        "R0": 2 * t["R0"],
    }
    res = rh.fit_lm(m, init, max_iterations=60)
    assert res.converged, res.message
    for k, v in t.items():
        assert abs(res.params[k] / v - 1) < 1e-3, (k, res.params[k], v)
    assert abs(res.params["t_offset"] + 0.3e-6) < 1e-3 * DT


@pytest.mark.slow
def test_cli_fit_on_a_record(tmp_path):
    out, png = tmp_path / "fit.json", tmp_path / "fit.png"
    name = "agarose-0.3-nh"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "imrax",
            "fit",
            str(DATA / f"{name}.csv"),
            "--model",
            "nh",
            "--out",
            str(out),
            "--plot",
            str(png),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "mu" in proc.stdout and "correlation" in proc.stdout
    res = json.loads(out.read_text())
    truth = _records()[name]
    rows = {r["name"]: r for r in res["parameters"]}
    for k in ("shear_modulus", "viscosity", "R0"):
        assert rows[k]["lower"] <= truth[k] <= rows[k]["upper"]
    assert res["converged"] and res["iterations"] > 0 and res["wall_time_s"] > 0
    assert res["t_offset_s"] == pytest.approx(truth["t_offset"], abs=0.1 * DT)
    x = truth["R0"] / float(rh.load_csv(DATA / f"{name}.csv").R_max)
    p_E = 0.5 * truth["shear_modulus"] * (5 - 4 * x - x**4)  # -J_E of NH at R_max
    assert abs(res["elastic_pressure_at_max"]["value"] / p_E - 1) < 0.05
    assert png.stat().st_size > 10_000
