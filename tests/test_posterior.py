"""Tests of posterior sampling (`imrax.rheometry.posterior`).

Exact targets: a residual function linear in z, whose posterior is Gaussian (known noise)
or multivariate Student-t (noise marginalised) with known mean and covariance; priors
alone (no data), whose draws must follow the prior through the change of variables; a
truncated Gaussian (a region of NaN log density, which must be rejected). Then one small
real fit (the cheap polytropic / Tsit5 model of test_rheometry_fit.py): the reverse-mode
gradient of the log posterior against the fit's forward-mode Jacobian, and the posterior
interval of an identified parameter against the Laplace interval.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

import imrax
from imrax import rheometry as rh
from imrax.rheometry import posterior as post
from imrax.rheometry.posterior.density import _BoundMap, _ProblemResiduals
from imrax.rheometry.transforms import AffineTransform, LogTransform, ParameterSpace

DT = 0.2e-6


def _linear_problem(seed=1, n=40):
    """r(z) = A z - b with correlated columns (a-c correlation 0.99) and very different
    scales; noise 0.5."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, 3)) @ np.diag([1.0, 5.0, 0.2])
    A[:, 2] += A[:, 0]
    b = A @ np.array([0.3, -1.0, 2.0]) + 0.5 * rng.standard_normal(n)
    Aj, bj = jnp.asarray(A), jnp.asarray(b)
    z_ls = np.linalg.lstsq(A, b, rcond=None)[0]
    space = ParameterSpace(("a", "b", "c"), (AffineTransform(0.0, 1.0),) * 3)
    return (lambda z: Aj @ z - bj), A, b, z_ls, space


# --------------------------------------------------------------------------------------
# Exact posteriors


@pytest.mark.parametrize("known_sigma", [True, False])
def test_linear_model_posterior_is_exact(known_sigma, tmp_path):
    """Flat priors, r linear in z. Known sigma: the posterior is N(z_ls, s^2 (A^T A)^-1).
    Unknown sigma (Jeffreys, marginalised, log L = -N/2 log S): multivariate t with N - p
    degrees of freedom, covariance S_min/(N - p - 2) (A^T A)^-1. In coordinates whitened
    by the exact covariance the draws have mean 0 and covariance I, within Monte-Carlo
    error (ESS ~ 4000: standard error of a mean 0.016, of a variance ~0.03)."""
    fn, A, b, z_ls, space = _linear_problem()
    n, p = A.shape
    flat = {k: post.Flat() for k in space.names}
    if known_sigma:
        res = post.sample_least_squares(
            fn,
            z_ls,
            space,
            priors=flat,
            sigma=0.5,
            seed=3,
            sampler=post.NUTS(draws=1000, warmup=200),
        )
        cov = 0.25 * np.linalg.inv(A.T @ A)
    else:
        res = post.sample_least_squares(
            fn, z_ls, space, priors=flat, seed=4, sampler=post.NUTS(draws=1000, warmup=200)
        )
        S = float(np.sum((A @ z_ls - b) ** 2))
        cov = S / (n - p - 2) * np.linalg.inv(A.T @ A)
    z = res.z.reshape(-1, p)
    w = (z - z_ls) @ np.linalg.cholesky(np.linalg.inv(cov))
    np.testing.assert_allclose(w.mean(axis=0), 0.0, atol=0.08)
    np.testing.assert_allclose(np.cov(w.T), np.eye(p), atol=0.12)
    assert res.divergences == 0
    assert max(d[0] for d in res.diagnostics.values()) < 1.01
    assert min(d[1] for d in res.diagnostics.values()) > 1000
    # the reported Laplace intervals are the exact ones of this linear problem (Student-t
    # or normal quantile times the standard error)
    q = scipy.stats.norm.ppf(0.975) if known_sigma else scipy.stats.t.ppf(0.975, n - p)
    s2 = 0.25 if known_sigma else float(np.sum((A @ z_ls - b) ** 2)) / (n - p)
    se = np.sqrt(np.diag(s2 * np.linalg.inv(A.T @ A)))
    lap = np.array([res.laplace[k][1:] for k in space.names])
    np.testing.assert_allclose(lap, np.stack([z_ls - q * se, z_ls + q * se], 1), rtol=1e-9)
    if known_sigma:
        attrs = _read_netcdf_back(res, tmp_path / "post.nc")
        assert json.loads(attrs["sampler_statistics"])["divergences"] == res.divergences


def _read_netcdf_back(res, path):
    """`res.to_netcdf(path)` read back with ArviZ (0.x: `arviz.from_netcdf`; 1.x:
    `xarray.open_datatree`): the draws, the sample statistics and the attributes are those
    of `res`, and R-hat and ESS recomputed by ArviZ from the file equal `res`'s and the
    ones `format()` prints. Returns the attributes read back."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import arviz as az

    assert res.to_netcdf(path) == str(path)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        res.to_netcdf(path)
    major = int(az.__version__.split(".")[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if major >= 1:
            import xarray as xr

            tree = xr.open_datatree(path, engine="h5netcdf")
            posterior, stats = tree["posterior"].to_dataset(), tree["sample_stats"].to_dataset()
            attrs = dict(tree.attrs)
        else:
            idata = az.from_netcdf(path)
            posterior, stats, attrs = idata.posterior, idata.sample_stats, dict(idata.attrs)
        rhat = az.rhat(posterior)
        ess_bulk = az.ess(posterior, method="bulk")
        ess_tail = az.ess(posterior, method="tail")
    lines = {}
    for line in res.format().splitlines()[1 : 1 + len(res.names)]:  # the parameters' rows
        lines[line.split()[0]] = line
    for row in res.table():
        n = row["name"]
        np.testing.assert_array_equal(posterior[n].values, res.draws[n])
        again = (float(rhat[n]), float(ess_bulk[n]), float(ess_tail[n]))
        assert again == res.diagnostics[n], (n, again, res.diagnostics[n])
        # the printed R-hat and bulk ESS (the two columns before the prior) are these
        shown = lines[row["label"]].rsplit("  " + str(res.priors[n]), 1)[0].split()[-2:]
        assert shown == [f"{again[0]:.3f}", f"{again[1]:.0f}"], (shown, again)
    for k, v in res.sample_stats.items():
        np.testing.assert_array_equal(stats[k].values, v)
    assert json.loads(attrs["priors"]) == {n: res.priors[n].to_dict() for n in res.names}
    diag = json.loads(attrs["diagnostics"])
    assert {n: (d["rhat"], d["ess_bulk"], d["ess_tail"]) for n, d in diag.items()} == {
        n: v for n, v in res.diagnostics.items()
    }
    assert json.loads(attrs["settings"]) == json.loads(json.dumps(res.settings))
    return attrs


def test_priors_alone_through_the_change_of_variables():
    """No data (zero residuals, known sigma): the draws follow the priors. A LogUniform
    prior on a log-transformed parameter gives ln x uniform; a Uniform prior on a
    log-transformed parameter gives x uniform (density e^z in z: this fails without the
    Jacobian ln|dx/dz|); a Normal prior on an affine one gives the normal. Checked by
    deciles and by Kolmogorov-Smirnov distance (the bound 0.05 is ~3 standard errors for
    ESS ~ 1000)."""
    space = ParameterSpace(
        ("g", "alpha", "t"), (LogTransform(), LogTransform(), AffineTransform(0.0, 2.0))
    )
    priors = {
        "g": post.LogUniform(1e-3, 1e3),
        "alpha": post.Uniform(0.0, 1.0),
        "t": post.Normal(1.0, 0.5),
    }
    z0 = np.array([0.0, math.log(0.5), 0.5])

    def zero(z):
        return jnp.zeros(10) * z[0]

    res = post.sample_least_squares(
        zero, z0, space, priors=priors, sigma=1.0, seed=0, sampler=post.NUTS(draws=1500, warmup=200)
    )
    lg = np.log(np.ravel(res.draws["g"]))
    al = np.ravel(res.draws["alpha"])
    t = np.ravel(res.draws["t"])
    assert lg.min() >= math.log(1e-3) and lg.max() <= math.log(1e3)
    assert al.min() > 0 and al.max() <= 1
    qs = np.linspace(0.1, 0.9, 9)
    np.testing.assert_allclose(
        np.quantile(lg, qs), math.log(1e-3) + qs * math.log(1e6), atol=0.07 * math.log(1e6)
    )
    np.testing.assert_allclose(np.quantile(al, qs), qs, atol=0.07)
    np.testing.assert_allclose(np.quantile(t, qs), scipy.stats.norm.ppf(qs, 1.0, 0.5), atol=0.07)
    assert scipy.stats.kstest(al, "uniform").statistic < 0.05
    assert scipy.stats.kstest(t, "norm", args=(1.0, 0.5)).statistic < 0.05
    # without the data every log density in the trace is the log prior in z
    np.testing.assert_allclose(
        np.ravel(res.sample_stats["lp"]),
        np.ravel(
            -math.log(math.log(1e6))
            + np.log(al)
            + scipy.stats.norm.logpdf(t, 1.0, 0.5)
            + math.log(2.0)
        ),
        atol=1e-9,
    )


def test_bound_map_is_a_smooth_clamp_of_the_laplace_scale():
    """The sampler's map u -> z of a bounded coordinate: `to_u` inverts `to_z`, its
    derivative and log-Jacobian are those of autodiff, it is the identity (to ~exp(-d/s))
    d = 10-20 scales from every bound, and it stays inside the support everywhere."""
    inf = math.inf
    bm = _BoundMap(
        lo=jnp.array([-inf, 0.0, -inf, 0.0, -20.0]),
        hi=jnp.array([inf, inf, 1.0, 1.0, -12.2]),
        scale=jnp.array([1.0, 0.3, 0.2, 0.25, 0.12]),
    )
    z = jnp.array([0.3, 0.05, 0.9, 0.5, -13.2])
    u = bm.to_u(z)
    np.testing.assert_allclose(bm.to_z(u), z, rtol=0, atol=1e-12)
    for uu in (u - 3.0, u, u + 3.0):
        d = jnp.diagonal(jax.jacfwd(bm.to_z)(uu))
        np.testing.assert_allclose(bm.derivative(uu), d, rtol=1e-7)
        assert float(bm.log_jacobian(uu)) == pytest.approx(float(jnp.sum(jnp.log(d))), abs=1e-6)
    far = _BoundMap(
        lo=jnp.array([0.0, -inf]), hi=jnp.array([10.0, 5.0]), scale=jnp.array([0.1, 0.5])
    )
    zf = jnp.array([2.0, 0.0])  # 20 and 10 scales from the nearest bound
    np.testing.assert_allclose(far.to_u(zf), zf, rtol=0, atol=1e-4)
    np.testing.assert_allclose(far.derivative(zf), 1.0, rtol=0, atol=1e-4)
    zz = bm.to_z(jnp.linspace(-60.0, 60.0, 241)[:, None] * jnp.ones(5))
    lo, hi = np.asarray(bm.lo), np.asarray(bm.hi)
    assert np.all(np.asarray(zz) >= lo) and np.all(np.asarray(zz) <= hi)


def test_nonfinite_log_density_is_rejected():
    """A residual function that is NaN for z > 0.5 (a failed solve): the sampler does not
    crash, never returns a draw there, and the draws follow the Gaussian N(0, 1)
    truncated at 0.5 (mean -phi(0.5)/Phi(0.5) = -0.509, variance 0.481)."""
    space = ParameterSpace(("u",), (AffineTransform(0.0, 1.0),))

    def fn(z):
        r = jnp.full(4, z[0] / 2.0)  # sum r^2 = z^2: N(0, 1) with sigma = 1
        return jnp.where(z[0] > 0.5, jnp.nan, r)

    res = post.sample_least_squares(
        fn,
        np.array([-0.5]),
        space,
        priors={"u": post.Flat()},
        sigma=1.0,
        sampler=post.NUTS(draws=1500, warmup=200),
        seed=1,
        jacobian=np.full((4, 1), 0.5),
    )
    u = np.ravel(res.z)
    assert np.all(u <= 0.5) and np.all(np.isfinite(res.sample_stats["lp"]))
    b = 0.5
    mean = -scipy.stats.norm.pdf(b) / scipy.stats.norm.cdf(b)
    var = 1 - b * scipy.stats.norm.pdf(b) / scipy.stats.norm.cdf(b) - mean**2
    assert abs(u.mean() - mean) < 0.06
    assert abs(u.var() - var) < 0.06
    assert res.divergences > 0  # trajectories into the NaN region were cut


_SPLIT = textwrap.dedent(
    """
    import jax, jax.numpy as jnp, numpy as np
    jax.config.update("jax_enable_x64", True)
    from imrax.rheometry import posterior as post
    from imrax.rheometry.transforms import AffineTransform, ParameterSpace
    rng = np.random.default_rng(1)
    A = rng.standard_normal((40, 3))
    b = A @ np.array([0.3, -1.0, 2.0]) + 0.5 * rng.standard_normal(40)
    Aj, bj = jnp.asarray(A), jnp.asarray(b)
    z = np.linalg.lstsq(A, b, rcond=None)[0]
    space = ParameterSpace(("a", "b", "c"), (AffineTransform(0.0, 1.0),) * 3)
    flat = {k: post.Flat() for k in space.names}
    kw = dict(priors=flat, sigma=0.5, seed=3)
    nuts = post.NUTS(draws=600, warmup=150)
    two = post.sample_least_squares(lambda u: Aj @ u - bj, z, space, sampler=nuts, **kw)
    one = post.sample_least_squares(lambda u: Aj @ u - bj, z, space,
                                    sampler=post.NUTS(draws=600, warmup=150, devices=1), **kw)
    # without the metric's adaptation: one program per device, no pooling
    fixed = [post.sample_least_squares(
                 lambda u: Aj @ u - bj, z, space,
                 sampler=post.NUTS(draws=600, warmup=150, adapt_metric=False, devices=n), **kw)
             for n in (2, 1)]
    cov = 0.25 * np.linalg.inv(A.T @ A)
    w = (two.z.reshape(-1, 3) - z) @ np.linalg.cholesky(np.linalg.inv(cov))
    print(len(jax.local_devices()), two.settings["devices"], one.settings["devices"],
          max(float(np.max(np.abs(two.z - one.z))), float(np.max(np.abs(fixed[0].z - fixed[1].z)))),
          float(np.max(np.abs(two.z - two.z[::-1]))),
          float(np.max(np.abs(w.mean(0)))), float(np.max(np.abs(np.cov(w.T) - np.eye(3)))),
          max(d[0] for d in two.diagnostics.values()))
    """
)


def test_chains_split_over_host_devices():
    """4 chains on 2 host devices (a fresh process started with
    `--xla_force_host_platform_device_count=2`; by default the chains are split over every
    device that divides them) are the 4 chains of a one-device run: each chain keeps its
    random keys and the warm-up's metric pools both devices' chains, so the draws agree
    to rounding; and they sample the exact Gaussian posterior of a linear model (whitened
    mean 0 and covariance I within Monte-Carlo error, ESS ~ 2000)."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    out = subprocess.run(
        [sys.executable, "-c", _SPLIT], env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    n, d2, d1, same, other, mean, cov, rhat = out.stdout.split()[-8:]
    assert (int(n), int(d2), int(d1)) == (2, 2, 1)
    assert float(same) < 1e-6 and float(other) > 0.1
    assert float(mean) < 0.1 and float(cov) < 0.15 and float(rhat) < 1.01


def test_bad_device_counts_name_the_argument():
    fn, A, b, z_ls, space = _linear_problem()
    flat = {k: post.Flat() for k in space.names}
    n = len(jax.local_devices())
    with pytest.raises(ValueError, match="`devices` must lie in"):
        post.sample_least_squares(
            fn, z_ls, space, priors=flat, sampler=post.NUTS(draws=5, devices=n + 1)
        )
    if n == 1:
        with pytest.raises(ValueError, match="multiple of the number of devices"):
            post.sample_least_squares(
                fn,
                z_ls,
                space,
                priors=flat,
                sampler=post.NUTS(chains=3, draws=5, devices=jax.local_devices() * 2),
            )
    with pytest.raises(ValueError, match="`chains` must be a positive integer"):
        post.NUTS(chains=0)
    with pytest.raises(ValueError, match="`warmup` must be an integer >= 0"):
        post.NUTS(warmup=-1)
    with pytest.raises(ValueError, match="`chain_method` must be"):
        post.NUTS(chain_method="parallel")


# --------------------------------------------------------------------------------------
# Tempered SMC


def test_smc_linear_model_posterior_is_exact(tmp_path):
    """`sampler=SMC(...)` on the linear model with the noise marginalised: the draws of 2 runs
    of 1000 particles follow the multivariate t (whitened mean 0, covariance I within
    Monte-Carlo error), the runs agree (R-hat < 1.01) and nothing needs a gradient."""
    fn, A, b, z_ls, space = _linear_problem()
    n, p = A.shape
    flat = {k: post.Flat() for k in space.names}
    res = post.sample_least_squares(
        fn,
        z_ls,
        space,
        priors=flat,
        seed=4,
        sampler=post.SMC(runs=2, particles=1000, reference_points=None),
    )
    S = float(np.sum((A @ z_ls - b) ** 2))
    cov = S / (n - p - 2) * np.linalg.inv(A.T @ A)
    z = res.z.reshape(-1, p)
    w = (z - z_ls) @ np.linalg.cholesky(np.linalg.inv(cov))
    np.testing.assert_allclose(w.mean(axis=0), 0.0, atol=0.1)
    np.testing.assert_allclose(np.cov(w.T), np.eye(p), atol=0.15)
    assert max(d[0] for d in res.diagnostics.values()) < 1.01
    s = res.summary()
    assert s["sampler"].startswith("adaptive tempered SMC") and s["gradients"] == 0
    assert s["evaluations"] > 0 and res.settings["stages"][0] >= 1
    assert "tempered SMC: 2 runs x 1000 particles" in res.format()
    # a derived quantity (a + c, a t marginal of scale^2 S/(N-p) a'(A'A)^-1 a) from the
    # draws: its interval is the exact t interval within Monte-Carlo error
    u = np.array([1.0, 0.0, 1.0])
    scale = math.sqrt(S / (n - p) * u @ np.linalg.inv(A.T @ A) @ u)
    half = scipy.stats.t.ppf(0.975, n - p) * scale
    d = res.with_derived("a + c", res.draws["a"] + res.draws["c"], "m")
    row = d.summary()["derived"]["a + c"]
    assert row["lower"] == pytest.approx(u @ z_ls - half, abs=0.15 * scale)
    assert row["upper"] == pytest.approx(u @ z_ls + half, abs=0.15 * scale)
    assert "a + c: median" in d.format() and res.derived == {}
    # the netCDF file holds the runs: each one's tempering schedule and log evidence
    attrs = _read_netcdf_back(d, tmp_path / "smc.nc")
    runs = json.loads(attrs["smc_runs"])
    assert runs["log_evidence"] == res.settings["log_evidence"]
    assert [len(t) - 1 for t in runs["temperatures"]] == res.settings["stages"]
    assert all(t[0] == 0.0 and t[-1] == 1.0 for t in runs["temperatures"])
    assert json.loads(attrs["derived"])["a + c"]["upper"] == row["upper"]
    with pytest.raises(ValueError, match="`values`"):
        res.with_derived("a", np.zeros(3))


def _mixture(lo_w=0.3):
    """A normalised 2-D mixture: weight `lo_w` at (-3, 0) (sd 0.2), the rest at (3, 0.5)
    (sd 0.6 and 0.3)."""

    def logdensity(u):
        a = jax.scipy.stats.norm.logpdf(u, jnp.array([-3.0, 0.0]), 0.2).sum() + math.log(lo_w)
        b = jax.scipy.stats.norm.logpdf(u, jnp.array([3.0, 0.5]), jnp.array([0.6, 0.3])).sum()
        return jnp.logaddexp(a, b + math.log(1 - lo_w))

    return logdensity


def test_smc_weighs_separate_modes_by_their_mass_and_estimates_the_evidence():
    """Two modes 6 apart (14-30 of their widths): a chain started in one never reaches the
    other; SMC's particles, started from one broad Gaussian over both, end in each in
    proportion to its mass (0.3 / 0.7, binomial s.e. 0.015 for 1000 particles), with each
    mode's mean and spread, and each run's log evidence is ln 1 = 0 (the density is
    normalised) within 0.15."""
    pt = post.SMC(particles=1000, runs=2).run(
        _mixture(0.3), np.zeros(2), np.diag([4.0, 1.0]), seed=2
    )
    assert pt.z.shape == (2, 1000, 2)
    for z in pt.z:
        right = z[:, 0] > 0
        assert abs(right.mean() - 0.7) < 0.06
        np.testing.assert_allclose(z[right].mean(0), [3.0, 0.5], atol=0.08)
        np.testing.assert_allclose(z[~right].mean(0), [-3.0, 0.0], atol=0.05)
        np.testing.assert_allclose(z[right].std(0), [0.6, 0.3], rtol=0.15)
        np.testing.assert_allclose(z[~right].std(0), [0.2, 0.2], rtol=0.15)
    np.testing.assert_allclose(pt.log_evidence, 0.0, atol=0.15)
    # a reference of two centres (one near each mode, each its own covariance; padded
    # with 14 components of weight 0): the same weights and evidence
    two = post.SMC(particles=1000, runs=2).run(
        _mixture(0.3),
        np.array([[-2.5, 0.0], [2.5, 0.0]]),
        np.stack([0.1 * np.eye(2), np.diag([0.3, 0.1])]),
        seed=3,
    )
    assert all(abs((z[:, 0] > 0).mean() - 0.7) < 0.06 for z in two.z)
    np.testing.assert_allclose(two.log_evidence, 0.0, atol=0.15)
    assert all(t[0] == 0.0 and t[-1] == 1.0 and np.all(np.diff(t) > 0) for t in pt.temperatures)
    np.testing.assert_allclose(
        pt.lp, np.asarray(jax.vmap(_mixture(0.3))(pt.z.reshape(-1, 2))).reshape(2, -1), rtol=1e-12
    )


def test_smc_bad_input_names_the_argument():
    fn, A, b, z_ls, space = _linear_problem()
    flat = {k: post.Flat() for k in space.names}
    with pytest.raises(ValueError, match="`sampler` must be imrax.rheometry.posterior.NUTS"):
        post.sample_least_squares(fn, z_ls, space, priors=flat, sampler="mh")  # pyright: ignore[reportArgumentType]
    with pytest.raises(ValueError, match="SMC.reference_points='valley'. needs a fit"):
        post.sample_least_squares(fn, z_ls, space, priors=flat, sampler=post.SMC())
    with pytest.raises(ValueError, match="`particles` must be an integer >= 8"):
        post.SMC(particles=4)
    with pytest.raises(ValueError, match="`target_ess` must lie in"):
        post.SMC(target_ess=1.0)
    with pytest.raises(ValueError, match="`reference_points` must be 'valley'"):
        post.SMC(reference_points="profile")
    with pytest.raises(ValueError, match="`cov` must be symmetric positive definite"):
        post.SMC(runs=2).run(_mixture(), np.zeros(2), -np.eye(2))
    with pytest.raises(ValueError, match="the reference does not cover the target"):
        post.SMC(particles=64, runs=2, max_stages=2).run(
            _mixture(), np.full(2, 40.0), 1e-4 * np.eye(2)
        )


# --------------------------------------------------------------------------------------
# Priors


@pytest.mark.parametrize(
    "prior,ref",
    [
        (post.Uniform(-2.0, 3.0), scipy.stats.uniform(-2.0, 5.0)),
        (post.LogUniform(1e-2, 1e4), scipy.stats.loguniform(1e-2, 1e4)),
        (post.Normal(2.0, 0.3), scipy.stats.norm(2.0, 0.3)),
        (post.LogNormal(5e-7, 0.4), scipy.stats.lognorm(0.4, scale=5e-7)),
    ],
)
def test_prior_densities_and_quantiles_match_scipy(prior, ref):
    qs = np.array([0.01, 0.2, 0.5, 0.9, 0.999])
    xs = np.array([prior.quantile(q) for q in qs])
    np.testing.assert_allclose(xs, ref.ppf(qs), rtol=1e-9)
    np.testing.assert_allclose(
        np.asarray(prior.log_prob(jnp.asarray(xs))), ref.logpdf(xs), rtol=1e-9, atol=1e-9
    )
    lo, hi = prior.support()
    if math.isfinite(lo):
        assert float(prior.log_prob(lo - 1e-3 * (hi - lo))) == -math.inf
    if math.isfinite(hi):
        assert float(prior.log_prob(hi * 1.001 + 1e-3)) == -math.inf
    assert json.loads(json.dumps(prior.to_dict()))["type"] == type(prior).__name__
    assert float(post.Flat().log_prob(3.0)) == 0.0 and not post.Flat().proper


def test_bad_prior_input_names_the_argument():
    with pytest.raises(ValueError, match="`hi`"):
        post.Uniform(1.0, 1.0)
    with pytest.raises(ValueError, match="`lo`.*positive"):
        post.LogUniform(0.0, 1.0)
    with pytest.raises(ValueError, match="`lo`.*finite"):
        post.Uniform(-math.inf, 1.0)
    with pytest.raises(ValueError, match="`sd`"):
        post.Normal(0.0, -1.0)
    with pytest.raises(ValueError, match="`median`"):
        post.LogNormal(-1.0, 0.1)
    with pytest.raises(ValueError, match="`sigma`"):
        post.LogNormal(1.0, "x")
    names = ("shear_modulus", "viscosity", "R0", "t_offset")
    with pytest.raises(ValueError, match=r"`priors\['G'\]`"):
        post.resolve_priors(names, {"G": (1.0, 1e5)})
    with pytest.raises(ValueError, match="'stiffening', which is not fitted"):
        post.resolve_priors(names, {"stiffening": post.Uniform(0, 1)})
    with pytest.raises(ValueError, match="no default prior for 'amplitude'"):
        post.resolve_priors(names + ("amplitude",))
    with pytest.raises(ValueError, match="`priors` must be a dict"):
        post.resolve_priors(names, [post.Flat()])


def test_default_priors_and_overrides():
    pri = post.resolve_priors(
        ("shear_modulus", "stiffening", "viscosity", "R0", "t_offset"),
        {"G": post.LogUniform(10.0, 1e5), "mu": post.Flat()},
    )
    assert pri["shear_modulus"] == post.LogUniform(10.0, 1e5)
    assert isinstance(pri["viscosity"], post.Flat)
    assert pri["stiffening"] == post.Uniform(0.0, 1.0)
    assert pri["R0"] == post.LogUniform(2e-9, 5e-6)
    # a gel's own parameter gets the prior its declaration gives (Zener's relaxation time)
    from imrax.gel import NeoHookeanZener as Zener

    (tau,) = [p for p in Zener.parameters if p.name == "relaxation_time"]
    assert tau.prior is not None and tau.prior[0] == "LogUniform"
    pri = post.default_priors(("relaxation_time", "shear_modulus"), gel=Zener)
    assert pri["relaxation_time"] == post.LogUniform(*tau.prior[1:])
    assert dict(post.DEFAULT_PRIORS)["relaxation_time"] == pri["relaxation_time"]
    # a laser scene: R0 is R_eq (tens of um); several records: a base key applies to all,
    # a record's own key wins
    pri = post.resolve_priors(
        (
            "shear_modulus",
            "viscosity",
            "R0[a]",
            "start_radius[a]",
            "R0[b]",
            "start_radius[b]",
            "t_offset[a]",
            "t_offset[b]",
        ),
        {"R_max": post.LogUniform(1e-4, 1e-3), "R0[b]": post.LogUniform(1e-5, 1e-4)},
    )
    assert pri["R0[a]"] == post.LASER_R0_PRIOR and pri["R0[a]"].hi >= 68e-6 * 10
    assert pri["R0[b]"] == post.LogUniform(1e-5, 1e-4)
    assert pri["start_radius[a]"] == pri["start_radius[b]"] == post.LogUniform(1e-4, 1e-3)


# --------------------------------------------------------------------------------------
# A real fit (cheap forward model)


@pytest.fixture(scope="module")
def nh_fit():
    """A noisy (1 % of R_max) NH record of the 1 % gel (as test_rheometry_fit's `noisy_nh`)
    fitted with the polytropic gas and Tsit5 at rtol 1e-6 (the misfit's discretisation
    error is then far below the noise and the gradient costs ~15 ms)."""
    bubble = imrax.preset("agarose-1.0-nh", gas="polytropic")
    t = DT * np.arange(128)
    R = rh.simulate_record(bubble, t, offset=-0.7e-6, rtol=1e-10, atol=1e-12, solver="Tsit5")
    sigma = 0.01 * R.max()
    Rn = R + sigma * np.random.default_rng(2021).standard_normal(t.size)
    keep = R > 4 * sigma
    d = rh.from_arrays(t[keep], Rn[keep], name="agarose-1.0-nh")
    m = rh.make_misfit(d, "nh", gas="polytropic", solver="Tsit5", rtol=1e-6, atol=1e-8, pad_to=128)
    init = {"shear_modulus": 1.3 * 31e3, "viscosity": 0.7 * 0.15, "R0": 1.3 * 1.3e-6}
    return rh.fit_lm(m, init, decrement_tol=0.01)


def test_log_posterior_gradient_is_the_transposed_jacobian(nh_fit):
    """Reverse-mode `jax.grad` of the log posterior through `problem_residuals` (whose
    custom JVP is one forward-mode solve with p tangents) equals the analytic gradient
    from the fit's forward-mode Jacobian: -(N/S) J^T r from the likelihood, plus the
    priors' terms in z (LogUniform on a log parameter: 0; Flat on mu: d(z)/dz = 1;
    Uniform on the offset: 0)."""
    fit = nh_fit
    space = fit.space
    pri = post.resolve_priors(fit.names, {"mu": post.Flat()})
    lp = post.LogPosterior(
        residual_fn=_ProblemResiduals(rh.engine.as_problem(fit.misfit)),
        space=space,
        priors=tuple(pri[n] for n in fit.names),
        n_frames=fit.n_frames,
    )
    v, g = jax.jit(jax.value_and_grad(lambda z, f: f(z)))(jnp.asarray(fit.z), lp)
    r, J = np.asarray(fit.residuals), np.asarray(fit.jacobian)
    S = float(r @ r)
    expect = -fit.n_frames / S * (J.T @ r)
    expect[fit.names.index("viscosity")] += 1.0
    np.testing.assert_allclose(np.asarray(g), expect, rtol=1e-6, atol=1e-8)
    prior_const = sum(
        -math.log(math.log(p.hi / p.lo))
        if isinstance(p, post.LogUniform)
        else -math.log(p.hi - p.lo)
        if isinstance(p, post.Uniform)
        else 0.0
        for p in pri.values()
    )
    # ln|dx/dz|: z for the log parameters (cancelling the LogUniform's 1/x), the frame
    # interval for the offset
    dt = float(space.transforms[fit.names.index("t_offset")].scale)
    assert float(v) == pytest.approx(
        -0.5 * fit.n_frames * math.log(S)
        + prior_const
        + float(fit.z[fit.names.index("viscosity")])
        + math.log(dt),
        rel=1e-10,
    )
    # an optimum outside a prior is refused before any sampling, naming the parameter
    with pytest.raises(ValueError, match="shear_modulus.*outside its prior"):
        post.sample(fit, priors={"G": post.LogUniform(1.0, 1e3)})


@pytest.mark.slow
def test_real_fit_posterior_matches_laplace_where_identified(nh_fit):
    """With 1 % noise every parameter of the NH record is identified and the likelihood
    nearly Gaussian in mu: the posterior 95 % interval of mu (flat prior) agrees with the
    Laplace interval within 20 % of its width, and the chains have mixed (R-hat < 1.05).
    (4 chains x 1000 draws gave [0.1412, 0.1614] against Laplace's [0.1416, 0.1617]; the
    posterior is skewed along the mu-R0 trade-off, whose whitened variance is ~2, so
    shorter runs scatter by ~10 % of the width. ~2 min on one core.)"""
    fit = nh_fit
    res = post.sample(
        fit, priors={"mu": post.Flat()}, seed=0, sampler=post.NUTS(draws=300, warmup=150)
    )
    lap = fit.uncertainty()
    k = lap.index("viscosity")
    width = lap.upper[k] - lap.lower[k]
    lo, hi = res.interval("mu")
    assert abs(lo - lap.lower[k]) < 0.2 * width and abs(hi - lap.upper[k]) < 0.2 * width
    assert max(d[0] for d in res.diagnostics.values()) < 1.05
    # G and the offset, whose likelihood is nearly Gaussian too, agree as well
    for name in ("shear_modulus", "t_offset"):
        k = lap.index(name)
        width = lap.upper[k] - lap.lower[k]
        lo, hi = res.interval(name)
        assert abs(lo - lap.lower[k]) < 0.2 * width and abs(hi - lap.upper[k]) < 0.2 * width


@pytest.mark.slow  # ~45 s: the outputs' plumbing on a real fit; the sampler's correctness is
# checked in the default run (the linear model's exact posterior, the gradient test)
def test_real_fit_posterior_outputs(nh_fit, tmp_path):
    """A short posterior of the real fit (2 chains x 20 draws): every draw admissible with
    a finite log density, and the outputs (JSON summary, InferenceData, corner plot) carry
    the same draws and numbers."""
    fit = nh_fit
    res = post.sample(
        fit,
        priors={"mu": post.Flat()},
        seed=1,
        sampler=post.NUTS(chains=2, draws=20, warmup=20, max_tree_depth=4),
    )
    assert np.all(np.isfinite(res.sample_stats["lp"]))
    for n in fit.names:
        lo, hi = res.priors[n].support()
        assert np.all((res.draws[n] >= lo) & (res.draws[n] <= hi))
    # the draws in z and in physical units are the same points
    x = fit.space.to_physical(jnp.asarray(res.z))
    for n in fit.names:
        np.testing.assert_allclose(np.asarray(x[n]), res.draws[n], rtol=1e-12)
    lap = fit.uncertainty()
    k = lap.index("viscosity")
    lo, hi = res.interval("mu")
    summ = json.loads(json.dumps(res.summary()))
    row = {r["name"]: r for r in summ["parameters"]}["viscosity"]
    assert row["lower"] == pytest.approx(lo) and row["prior"] == {"type": "Flat"}
    assert row["laplace_lower"] == pytest.approx(lap.lower[k])
    assert summ["gradients"] >= 2 * 40  # at least one leapfrog step per iteration and chain
    assert summ["gradients"] > int(np.sum(res.sample_stats["n_steps"]))  # + the warm-up's
    idata = res.to_inference_data()
    assert idata.posterior["viscosity"].shape == (2, 20)
    np.testing.assert_array_equal(idata.posterior["viscosity"].values, res.draws["viscosity"])
    assert json.loads(idata.posterior.attrs["priors"])["viscosity"] == {"type": "Flat"}
    assert int(idata.sample_stats["diverging"].sum()) == res.divergences
    fig = res.plot_corner(tmp_path / "corner.png")
    assert (tmp_path / "corner.png").stat().st_size > 10_000
    # the diagonal shows each parameter's median and interval (dashed) and the Laplace
    # interval (dotted) at the reported values (radii in um, times in us)
    for i, name in enumerate(res.names):
        ax = fig.axes[i * len(res.names) + i]
        xs = sorted(line.get_xdata()[0] for line in ax.lines)
        f = 1e6 if name in ("R0", "t_offset") else 1.0
        expect = sorted(
            [*res.interval(name), float(np.median(res.draws[name])), *res.laplace[name][1:]]
        )
        np.testing.assert_allclose(xs, f * np.array(expect), rtol=1e-12)
        # the view spans the draws
        x = f * np.ravel(res.draws[name])
        assert ax.get_xlim()[0] <= x.min() and ax.get_xlim()[1] >= x.max()
