"""Profile-likelihood intervals (`imrax.rheometry.profile`): the re-fits are constrained
optima, the profile of a nearly linear misfit is the Laplace parabola, an unidentified
parameter is reported unbounded, and the CLI carries the method into its table and JSON.

Cheap forward model of `test_rheometry_fit` (polytropic gas, Tsit5) on records made here.
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_rheometry_fit import FAST, _record, _truth

from imrax import rheometry as rh
from imrax.cli import main
from imrax.rheometry import engine
from imrax.rheometry.profile import (
    ElasticPressure,
    Profile,
    format_profiles,
    plot_profiles,
    profile,
    profile_all,
    valley_starts,
)

NH = "agarose-1.0-nh"


@pytest.fixture(scope="module")
def nh_fit():
    d = _record(NH, offset=-0.6e-6, noise=0.01, seed=3)
    m = rh.make_misfit(d, "nh", **FAST)
    init = {k: 1.2 * v for k, v in _truth(NH).items()}
    res = rh.fit_lm(m, {**init, "t_offset": -0.6e-6}, decrement_tol=0.01)
    assert res.converged, res.message
    return res


@pytest.fixture(scope="module")
def nh_profiles(nh_fit):
    return profile_all(nh_fit, combinations=())


def test_the_refits_are_optima_on_their_constraint(nh_fit, nh_profiles):
    """At every grid point: c.z equals the grid value, the misfit recomputed there is the
    one the profile used, and the gradient J^T r is parallel to c (a constrained
    optimum: no descent left along the free directions), checked with the engine's
    Jacobian, not the solver's state."""
    prof = nh_profiles["viscosity"]
    k = nh_fit.names.index("viscosity")
    problem = engine.as_problem(nh_fit.misfit)
    rss_opt = 2 * nh_fit.loss
    s2 = rss_opt / nh_fit.dof
    assert prof.ok.all()
    for j in range(0, prof.psi.size, 3):
        z = prof.z[j]
        assert z[k] == pytest.approx(prof.psi[j], abs=1e-12)
        r, J = engine.jacobian(jnp.asarray(z), problem)
        r, J = np.asarray(r), np.asarray(J)
        # (a vmapped solve and a single one agree to the solver tolerance)
        assert (r @ r - rss_opt) / s2 == pytest.approx(prof.deviance[j], rel=1e-5, abs=1e-5)
        g = J.T @ r
        g_free = np.delete(g, k)
        # the free components are small against what one standard error would change
        scale = np.sqrt(s2 * np.diag(J.T @ J))
        assert np.all(np.abs(g_free) <= 0.2 * np.delete(scale, k)), (j, g_free, scale)


def test_a_nearly_linear_misfit_profiles_as_the_laplace_parabola(nh_fit, nh_profiles):
    """NH at 1 % noise is close to linear in z: D(psi) = ((psi - psi_hat)/s)^2 within
    15 % within 2.5 standard errors, the interval within 5 % of its width of Laplace's, both sides
    bounded, the optimum at D = 0."""
    unc = nh_fit.uncertainty()
    for name in nh_fit.names:
        prof = nh_profiles[name]
        k = unc.index(name)
        s = unc.se_z[k]
        psi_hat = nh_fit.z[k]
        near = np.abs(prof.psi - psi_hat) < 2.5 * s
        parabola = ((prof.psi - psi_hat) / s) ** 2
        np.testing.assert_allclose(prof.deviance[near], parabola[near], rtol=0.15, atol=0.05)
        assert prof.lower_bounded and prof.upper_bounded
        assert prof.deviance.min() == 0.0 and not prof.better_optimum
        width = unc.upper[k] - unc.lower[k]
        assert abs(prof.lower - unc.lower[k]) < 0.05 * width, name
        assert abs(prof.upper - unc.upper[k]) < 0.05 * width, name
        assert prof.laplace == pytest.approx((unc.lower[k], unc.upper[k]), rel=1e-9)


def test_profile_report_plot_and_bad_input(nh_fit, nh_profiles, tmp_path):
    text = format_profiles(nh_profiles)
    assert "profile interval" in text and "Laplace interval" in text and "mu" in text
    png = tmp_path / "p.png"
    plot_profiles(nh_profiles, png)
    assert png.stat().st_size > 20_000
    row = nh_profiles["viscosity"].as_dict()
    assert row["method"] == "profile" and row["lower_bounded"] and row["failed_points"] == 0
    for what, needle in (
        ("nonsense", "`what`"),
        ({"t_offset": 1.0}, "log-transformed"),
        ({"stiffening": 1}, "not fitted"),
        (3, "`what`"),
    ):
        with pytest.raises(ValueError, match=needle):
            profile(nh_fit, what)
    with pytest.raises(ValueError, match="`level`"):
        profile(nh_fit, "mu", level=1.5)
    with pytest.raises(ValueError, match="`n`"):
        profile(nh_fit, "mu", n=2)


def test_the_elastic_pressure_is_profiled_on_its_curved_constraint(nh_fit):
    """`ElasticPressure` (not log-linear: ln p_E = ln G + ln((5 - 4x - x^4)/2), x = R0/R, for
    NH): every re-fitted point lies on its constraint (the stress recomputed there from the
    NH formula, not from the class), is a constrained optimum (J^T r has no component
    along the constraint's tangent space), and the misfit being close to linear, the
    interval is within 5 % of its width of the Laplace one (the delta method in ln p_E)."""
    R = 0.8 * float(nh_fit.misfit.R_scale)
    es = ElasticPressure(radius=R)
    prof = profile(nh_fit, es)
    names = nh_fit.names
    problem = engine.as_problem(nh_fit.misfit)
    s2 = 2 * nh_fit.loss / nh_fit.dof

    def ln_stress(z):  # independent of the class: the NH elastic integral
        G, R0 = jnp.exp(z[names.index("shear_modulus")]), jnp.exp(z[names.index("R0")])
        x = R0 / R
        return jnp.log(0.5 * G * (5 - 4 * x - x**4))

    assert prof.ok.all() and prof.lower_bounded and prof.upper_bounded
    assert prof.label == f"p_E(R={R * 1e6:.4g} um)"
    for j in range(0, prof.psi.size, 3):
        z = jnp.asarray(prof.z[j])
        assert float(ln_stress(z)) == pytest.approx(prof.psi[j], abs=1e-10)
        r, J = engine.jacobian(z, problem)
        g = np.asarray(J).T @ np.asarray(r)
        n = np.asarray(jax.grad(ln_stress)(z))
        T = np.linalg.svd(n[None, :])[2][1:]  # the constraint's tangent space
        scale = np.sqrt(s2 * np.diag(T @ np.asarray(J).T @ np.asarray(J) @ T.T))
        assert np.all(np.abs(T @ g) <= 0.2 * scale), (j, T @ g, scale)
    lap = es.laplace(nh_fit)
    assert prof.laplace == pytest.approx(lap, rel=1e-9)
    width = lap[1] - lap[0]
    assert abs(prof.lower - lap[0]) < 0.05 * width and abs(prof.upper - lap[1]) < 0.05 * width
    # the value: J_E(R0) = 0 (no stress at the rest radius), NH where alpha is absent
    x = {"shear_modulus": 2e3, "R0": 1e-6}
    assert float(ElasticPressure(radius=1e-6).value(x)) == pytest.approx(0.0, abs=1e-9)
    assert float(ElasticPressure(radius=1e-5).value(x)) == pytest.approx(
        1e3 * (5 - 0.4 - 1e-4), rel=1e-12
    )
    with pytest.raises(ValueError, match="`radius`"):
        ElasticPressure(radius=-1e-6)


def test_the_elastic_pressure_takes_a_held_alpha_from_the_model():
    """A QLKV fit with alpha held (not fitted): p_E at the optimum uses the template's
    alpha, as `Uncertainty.elastic_pressure_at_max` does through the gel's own J_E."""
    d = _record(NH, offset=-0.6e-6, noise=0.01, seed=3)
    m = rh.make_misfit(d, "qlkv", fit=["G", "mu", "R0", "t_offset"], **FAST)
    init = {k: 1.2 * v for k, v in _truth(NH).items()}
    res = rh.fit_lm(m, {**init, "t_offset": -0.6e-6}, decrement_tol=0.01)
    assert float(m.bubble.gel.stiffening) > 0
    lo, hi = ElasticPressure().laplace(res)
    ref = res.uncertainty().elastic_pressure_at_max()["value"]
    assert np.sqrt(lo * hi) == pytest.approx(ref, rel=1e-9)


@pytest.mark.slow
def test_an_unidentified_parameter_is_reported_unbounded():
    """QLKV at large stretch (0.3 % agarose, 1 % noise): G and alpha trade along a valley
    the record does not close. The profile of G is not bounded on at least one side and
    holds the truth; the viscosity stays bounded."""
    name = "agarose-0.3-qlkv"
    d = _record(name, offset=-0.5e-6, noise=0.01, seed=5)
    m = rh.make_misfit(d, "qlkv", **FAST)
    res = rh.fit_lm(m, {**_truth(name), "t_offset": -0.5e-6}, max_iterations=60)
    G = profile(res, "G")
    assert not (G.lower_bounded and G.upper_bounded)
    assert G.contains(_truth(name)["shear_modulus"])
    mu = profile(res, "mu")
    assert mu.lower_bounded and mu.upper_bounded and mu.contains(_truth(name)["viscosity"])


@pytest.mark.slow
def test_the_smc_reference_follows_the_valley():
    """The same unidentified QLKV record: `valley_points` spans the least identified
    parameter's valley (more than 3 log-units of it, every point within its deviance
    cut), and the SMC posterior started from it (default `SMC(reference_points="valley")`)
    holds the truth of G, alpha and mu, its two runs agreeing (R-hat < 1.1)."""
    from imrax.rheometry import posterior as post
    from imrax.rheometry.profile import valley_points

    name = "agarose-0.3-qlkv"
    d = _record(name, offset=-0.5e-6, noise=0.01, seed=5)
    m = rh.make_misfit(d, "qlkv", **FAST)
    res = rh.fit_lm(m, {**_truth(name), "t_offset": -0.5e-6}, max_iterations=60)
    pts = valley_points(res)
    unc = res.uncertainty()
    worst = max(res.space.names, key=lambda n: float(unc.se_z[unc.index(n)]))
    k = res.space.names.index(worst)
    assert pts.shape[0] >= 5 and np.ptp(pts[:, k]) > 3.0
    pr = post.sample(
        res,
        sampler=post.SMC(runs=2, particles=256),
        priors={"stiffening": post.LogUniform(1e-4, 1.0)},
    )
    assert pr.settings["reference_centres"] > 1
    for q in ("shear_modulus", "stiffening", "viscosity"):
        lo, hi = pr.interval(q)
        assert lo <= _truth(name)[q] <= hi, (q, lo, hi)
    assert max(d[0] for d in pr.diagnostics.values()) < 1.1


# the CLI fits of the record start near its optimum, at a solver tolerance far below the
# noise (from the generic start this record's fit stops in a worse basin)
START = [
    "--init",
    "G=37200",
    "--init",
    "mu=0.18",
    "--init",
    "R0=1.56e-6",
    "--init",
    "t_offset=-0.6e-6",
    "--rtol",
    "1e-8",
]


def _write_record(folder):
    d = _record(NH, offset=-0.6e-6, noise=0.01, seed=3)
    csv = folder / "rec.csv"
    np.savetxt(csv, np.column_stack([d.t, d.R]), delimiter=",", header="t_s,R_m", comments="")
    return csv


@pytest.mark.slow  # ~100 s: the command's profile path end to end; the profiles themselves are
# checked in the default run (test_the_refits_are_optima_on_their_constraint and the others)
def test_cli_profile_intervals_in_table_and_json(tmp_path, capsys):
    csv = _write_record(tmp_path)
    out, png = tmp_path / "fit.json", tmp_path / "prof.png"
    rc = main(
        [
            "fit",
            str(csv),
            "--model",
            "nh",
            "--gas",
            "polytropic",
            *START,
            "--uncertainty",
            "profile",
            "--uncertainty-plot",
            str(png),
            "--out",
            str(out),
            "--quiet",
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "profile-likelihood 95 % intervals" in cap.out and "Laplace interval" in cap.out
    js = json.loads(out.read_text())
    assert js["interval_method"] == "profile"
    rows = {r["name"]: r for r in js["parameters"]}
    mu = rows["viscosity"]
    assert mu["interval"] == "profile" and mu["lower_bounded"] and mu["upper_bounded"]
    assert mu["lower"] < mu["value"] < mu["upper"]
    assert js["profiles"]["viscosity"]["upper"] == mu["upper"]
    assert png.stat().st_size > 20_000
    # laplace (the default) says so too; a profile plot without profiles is refused
    assert (
        main(["fit", str(csv), "--model", "nh", "--uncertainty-plot", str(tmp_path / "x.png")]) == 2
    )
    assert "--uncertainty profile" in capsys.readouterr().err


def _cli_posterior(tmp_path, *extra):
    """`imrax fit` of the tests' NH record with `--uncertainty posterior`, 2 chains (or
    runs) and `extra` options, the JSON to `tmp_path / "fit.json"`: (status, record)."""
    csv = _write_record(tmp_path)
    args = ["fit", str(csv), "--model", "nh", "--gas", "polytropic", *START]
    args += ["--uncertainty", "posterior", "--chains", "2", *extra]
    return main([*args, "--out", str(tmp_path / "fit.json"), "--quiet"]), csv


@pytest.mark.slow
def test_cli_posterior_intervals_in_table_and_json(tmp_path, capsys):
    """`--uncertainty posterior` (a short run): the table and JSON carry the posterior's
    intervals, R-hat and prior per row beside the Laplace interval, and the corner plot."""
    out, png = tmp_path / "fit.json", tmp_path / "corner.png"
    rc, csv = _cli_posterior(
        tmp_path, "--draws", "40", "--warmup", "40", "--uncertainty-plot", str(png)
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "posterior" in cap.out and "R-hat" in cap.out
    js = json.loads(out.read_text())
    assert js["interval_method"] == "posterior"
    assert js["posterior"]["chains"] == 2 and js["posterior"]["draws"] == 40
    mu = {r["name"]: r for r in js["parameters"]}["viscosity"]
    assert mu["interval"] == "posterior" and mu["prior"]["type"] == "LogUniform"
    assert mu["lower"] < mu["median"] < mu["upper"]
    # the posterior and Laplace intervals of an identified parameter overlap
    assert mu["lower"] < mu["laplace_upper"] and mu["laplace_lower"] < mu["upper"]
    # the elastic pressure at R_max from the draws, beside its delta-method interval
    (pe,) = js["posterior"]["derived"].values()
    lap = js["elastic_pressure_at_max"]
    assert "elastic pressure at R_max" in cap.out and pe["unit"] == "Pa"
    assert pe["lower"] < pe["median"] < pe["upper"]
    assert pe["lower"] < lap["upper"] and lap["lower"] < pe["upper"]
    assert abs(pe["median"] / lap["value"] - 1) < 0.5 * (lap["upper"] / lap["value"] - 1)
    assert png.stat().st_size > 20_000
    assert main(["fit", str(csv), "--uncertainty", "posterior", "--draws", "0"]) == 2
    assert "--draws" in capsys.readouterr().err


def test_one_point_at_a_time_gives_the_vmapped_profile_and_never_reruns_a_start(
    nh_fit, monkeypatch
):
    """`batch=1` (the CPU default) and one vmapped batch of a pass give the same profile,
    and continuation never re-fits a grid point from the start it was last run from (a
    re-fit is deterministic: that run would change nothing)."""
    runs = []
    solve = engine.solve

    def counting(problem, z0, **kw):
        origins = np.asarray(problem.origin).reshape(-1, problem.origin.shape[-1])
        starts = np.asarray(z0).reshape(origins.shape[0], -1)
        runs.extend(zip(map(bytes, origins), map(bytes, starts), strict=True))
        return solve(problem, z0, **kw)

    monkeypatch.setattr(engine, "solve", counting)
    one = profile(nh_fit, "viscosity", batch=1)
    assert len(runs) == len(set(runs))
    many = profile(nh_fit, "viscosity", batch=12)
    np.testing.assert_allclose(many.psi, one.psi, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(many.deviance, one.deviance, rtol=1e-6, atol=1e-6)
    assert many.lower == pytest.approx(one.lower, rel=1e-8)
    assert many.upper == pytest.approx(one.upper, rel=1e-8)
    with pytest.raises(ValueError, match="`batch`"):
        profile(nh_fit, "viscosity", batch=0)


def _fake_profile(z, deviance, threshold=3.84):
    n = len(deviance)
    return Profile(
        label="x",
        exponents={"x": 1.0},
        log=False,
        psi=np.arange(n, dtype=float),
        values=np.arange(n, dtype=float),
        deviance=np.asarray(deviance, float),
        ok=np.ones(n, bool),
        threshold=threshold,
        level=0.95,
        estimate=0.0,
        lower=0.0,
        upper=1.0,
        lower_bounded=True,
        upper_bounded=True,
        laplace=(0.0, 1.0),
        z=np.asarray(z, float),
        better_optimum=False,
        wall_time=0.0,
    )


def test_valley_starts_are_spread_along_the_confidence_set():
    """Points outside the confidence set are never picked; the lowest-deviance point and
    both ends of the set along its length are."""
    t = np.linspace(-3.0, 3.0, 13)
    z = np.stack([t, -t + 0.1 * t**2, np.zeros_like(t)], axis=1)  # a curved valley
    dev = 0.3 * (t - 1.0) ** 2
    dev[0] = 9.0  # outside
    prof = _fake_profile(z, dev)
    got = valley_starts([prof], k=4)
    inside = np.flatnonzero(dev < 3.84)
    assert got.shape == (4, 3)
    rows = [int(np.flatnonzero(np.all(z == g, axis=1))[0]) for g in got]
    assert set(rows) <= set(inside)
    assert int(np.argmin(dev)) in rows
    assert inside.min() in rows and inside.max() in rows
    assert valley_starts([_fake_profile(z, np.full(13, 9.0))]).size == 0


def test_bad_starts_are_refused(nh_fit):
    with pytest.raises(ValueError, match="`starts`"):
        profile(nh_fit, "viscosity", starts=np.zeros((2, 3)))


@pytest.mark.slow
def test_cli_smc_posterior_intervals_in_json(tmp_path, capsys):
    """`--uncertainty posterior --sampler smc`: the JSON names the sampler, carries no
    gradients and the runs' evaluations, and the posterior interval of the identified
    viscosity overlaps its Laplace interval."""
    out = tmp_path / "fit.json"
    rc, _ = _cli_posterior(tmp_path, "--sampler", "smc", "--draws", "64")
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "tempered SMC: 2 runs x 64 particles" in cap.out
    js = json.loads(out.read_text())
    post = js["posterior"]
    assert post["sampler"].startswith("adaptive tempered SMC") and post["gradients"] == 0
    assert post["evaluations"] > 0 and post["chains"] == 2 and post["draws"] == 64
    mu = {r["name"]: r for r in js["parameters"]}["viscosity"]
    assert mu["interval"] == "posterior" and mu["lower"] < mu["median"] < mu["upper"]
    assert mu["lower"] < mu["laplace_upper"] and mu["laplace_lower"] < mu["upper"]
