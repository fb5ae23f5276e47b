"""Stress, strain and strain-rate fields in the gel, and the paper's findings (issue 3).

The four Table I simulations are solved once per module (energy-equation gas, the same save
times as `imrax reproduce`) and shared by every test through the `trajectories` fixture.
"""

import csv
import json
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import imrax
from imrax import fields as F
from imrax import paper

CASES = paper.CASES


@pytest.fixture(scope="module")
def trajectories():
    return {c: paper.simulate_case(*c) for c in CASES}


def _with_gel(tr, gel):
    return eqx.tree_at(lambda t: t.bubble.gel, tr, gel)


def _instants(tr, n=40):
    """Sample indices spread over the run, plus R_max and the first collapse, skipping
    instants where the bubble is within 20 % of R0 (where J nearly vanishes)."""
    R = np.asarray(tr.R)
    R0 = float(tr.bubble.R0)
    idx = set(np.linspace(0, R.size - 1, n).astype(int).tolist())
    i_max = int(np.argmax(R))
    idx |= {i_max, i_max + int(np.argmin(R[i_max:]))}
    keep = [i for i in sorted(idx) if abs(R[i] / R0 - 1) > 0.2 and np.isfinite(R[i])]
    return np.asarray(keep)


def _gauss_panels(edges, n):
    x, w = np.polynomial.legendre.leggauss(n)
    a, b = edges[:-1, None], edges[1:, None]
    nodes = 0.5 * (b - a) * x[None, :] + 0.5 * (a + b)
    weights = 0.5 * (b - a) * w[None, :]
    return nodes.ravel(), weights.ravel()


# ---------------------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------------------
def test_round_trip_and_wall():
    """The maps r <-> r0 round-trip over five decades of R/R0 (including R < R0) to within
    their conditioning: r -> r0 -> r to 1e-13 (d ln r / d ln r0 = (r0/r)^3 <= 1), and
    r0 -> r -> r0 to 8 eps (1 + lam^3), lam = r/r0, since d ln r0 / d ln r = lam^3 amplifies
    the rounding of r near the wall of a large bubble. Incompressibility
    r^3 - r0^3 = R^3 - R0^3 holds, and the wall maps exactly: r0(R) = R0, r(R0) = R."""
    rng = np.random.default_rng(0)
    R0 = 0.3e-6
    R = R0 * 10 ** rng.uniform(-0.5, 3, 400)
    r0 = R0 * 10 ** rng.uniform(0, 4, 400)
    r = F.current_radius(r0, R, R0)
    assert np.all(np.asarray(r) >= R)
    lam3 = (np.asarray(r) / r0) ** 3
    err = np.abs(np.asarray(F.reference_radius(r, R, R0)) / r0 - 1)
    np.testing.assert_array_less(err, 8 * np.finfo(float).eps * (1 + lam3))
    rr = R * (1 + 10 ** rng.uniform(-9, 2, 400))
    np.testing.assert_allclose(
        F.current_radius(F.reference_radius(rr, R, R0), R, R0), rr, rtol=1e-13
    )
    np.testing.assert_allclose(
        np.asarray(r) ** 3 - r0**3, R**3 - R0**3, rtol=1e-10, atol=1e-12 * np.max(r0) ** 3
    )
    assert np.all(np.asarray(F.reference_radius(R, R, R0)) == R0)
    assert np.all(np.asarray(F.current_radius(np.full_like(R, R0), R, R0)) == R)


def test_wall_of_a_trajectory(trajectories):
    """On a real run, the Eulerian grid at zero offset from the wall has r0 = R0 exactly and
    the elastic stress there is the gel's stress at the wall stretch R/R0."""
    tr = trajectories[("agarose-0.3", "qlkv")]
    f = F.eulerian(tr, np.zeros(1), from_wall=True)
    assert np.all(np.asarray(f.r0) == float(tr.bubble.R0))
    np.testing.assert_allclose(
        f.elastic_stress[:, 0],
        tr.bubble.gel.elastic_stress(tr.R / tr.bubble.R0),
        rtol=1e-13,
        atol=1e-12 * float(tr.bubble.gel.shear_modulus),
    )


def test_lagrangian_matches_eulerian(trajectories):
    """Fields along a path r(t) equal the Eulerian fields evaluated at r(t); inside the
    bubble the Eulerian grid is NaN and flagged invalid."""
    tr = trajectories[("agarose-1.0", "qlkv")]
    r0 = np.asarray(F.PAPER_DISTANCES)
    lag = F.lagrangian(tr, r0)
    np.testing.assert_allclose(lag.r, F.path(tr, r0))
    R, Rd = tr.R[:, None], tr.Rdot[:, None]
    gel, R0 = tr.bubble.gel, tr.bubble.R0
    np.testing.assert_allclose(
        lag.radial_stress,
        F.radial_stress(gel, R0, R, Rd, lag.r),
        rtol=1e-9,
        atol=1e-9 * float(gel.shear_modulus),
    )
    np.testing.assert_allclose(
        lag.radial_strain, F.radial_strain(R0, R, lag.r), rtol=1e-9, atol=1e-10
    )
    np.testing.assert_allclose(lag.r0, np.broadcast_to(r0, lag.r0.shape), rtol=1e-9)
    grid = np.linspace(0.0, 200e-6, 101)
    eu = F.eulerian(tr, grid)
    inside = grid[None, :] < np.asarray(tr.R)[:, None]
    assert np.array_equal(~np.asarray(eu.valid), inside)
    assert np.all(np.isnan(np.asarray(eu.radial_stress)[inside]))
    assert np.all(np.isfinite(np.asarray(eu.radial_stress)[~inside]))
    with pytest.raises(ValueError, match="r0 must be >= R0"):
        F.lagrangian(tr, np.asarray([0.5e-6]))


# ---------------------------------------------------------------------------------------
# Consistency with the wall equation: J = int_R^inf 3 tau_rr / r dr
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(c))
def test_stress_integral_reproduces_J(trajectories, case):
    """Integrating 3 tau_rr / r from R to infinity gives J = J_E(R) - 4 mu Rdot/R of the wall
    equation to 1e-6 relative, at ~40 instants (growth, R_max, collapse with R < R0, rebound).

    Substitution: r0 = R0 / q, q in (0, 1], so dr/r = (r0^2 / r^3) dr0 and
    J = int_0^1 3 tau(r(q)) R0^3 / (r^3 q^4) dq; the integrand is ~q^2 at q -> 0 and varies
    on the scale q ~ R0/R and, when R < R0, in a layer of width ~(R/R0)^3 at the wall q = 1,
    so it is integrated with 24-point Gauss-Legendre on panels graded geometrically towards
    q = 1e-12 (the rest contributes < 1e-20 relative) and towards q = 1. It is evaluated
    twice: along Lagrangian paths (`lagrangian`, nodes in r0) and with the Eulerian
    pointwise stress at the mapped radii (`radial_stress`, which inverts r -> r0)."""
    tr = trajectories[case]
    gel, R0 = tr.bubble.gel, float(tr.bubble.R0)
    idx = _instants(tr)
    assert idx.size > 25
    if case[0] == "agarose-0.3":
        assert np.min(np.asarray(tr.R)[idx]) < R0  # the collapse below R0 is covered
    edges = np.concatenate(
        [[1e-12], np.geomspace(1e-11, 0.5, 100), 1 - np.geomspace(0.5, 1e-12, 100)[1:], [1.0]]
    )
    q, w = _gauss_panels(edges, 24)
    r0 = R0 / q
    sub = eqx.tree_at(lambda t: (t.t, t.R, t.Rdot), tr, (tr.t[idx], tr.R[idx], tr.Rdot[idx]))
    lag = F.lagrangian(sub, r0)
    jac = 3.0 * R0**3 / q**4
    J_lag = np.sum(np.asarray(lag.radial_stress) / np.asarray(lag.r) ** 3 * (jac * w), axis=1)
    R, Rd = sub.R[:, None], sub.Rdot[:, None]
    r = F.current_radius(r0[None, :], R, R0)
    tau = F.radial_stress(gel, R0, R, Rd, r)
    J_eul = np.sum(np.asarray(tau) / np.asarray(r) ** 3 * (jac * w), axis=1)
    J_E = np.asarray(gel.elastic_integral(sub.R, R0))
    J_V = -4.0 * float(gel.viscosity) * np.asarray(sub.Rdot / sub.R)
    scale = np.abs(J_E) + np.abs(J_V)
    np.testing.assert_array_less(np.abs(J_lag - (J_E + J_V)), 1e-6 * scale)
    np.testing.assert_array_less(np.abs(J_eul - (J_E + J_V)), 1e-6 * scale)


# ---------------------------------------------------------------------------------------
# Pointwise identities
# ---------------------------------------------------------------------------------------
def _qlkv_energy(G, a):
    # W = G/2 [(I1 - 3) + a/2 (I1 - 3)^2], the quadratic law of Yang et al. (2020).
    def W(lams):
        i1 = jnp.sum(lams**2)
        return 0.5 * G * ((i1 - 3) + 0.5 * a * (i1 - 3) ** 2)

    return W


@pytest.mark.parametrize(
    "gel",
    [imrax.QuadraticKelvinVoigt(7.5e3, 0.028, 0.15), imrax.NeoHookean(31e3, 0.15)],
    ids=["qlkv", "nh"],
)
def test_stresses_from_strain_energy_and_velocity(gel):
    """Elastic part: the deviatoric Cauchy stress of the strain energy,
    sigma_i = lam_i dW/dlam_i - p with lam = (l^-2, l, l), gives tau_rr and tau_tt =
    -tau_rr/2. Viscous part: 2 mu D with v = R^2 Rdot / r^2, D_rr = dv/dr, D_tt = v/r.
    Strain rate: D_rr. Everything by AD, independent of the fields code."""
    G = float(gel.shear_modulus)
    a = float(getattr(gel, "stiffening", 0.0))
    W = _qlkv_energy(G, a)
    R0, R, Rd = 1.3e-6, 80e-6, -35.0
    mu = float(gel.viscosity)
    for r in np.geomspace(R * (1 + 1e-7), 20 * R, 25):
        r0 = float(F.reference_radius(r, R, R0))
        lam = r / r0
        lams = jnp.asarray([lam**-2, lam, lam])
        s = lams * jax.grad(W)(lams)
        dev_e = s - jnp.mean(s)
        v = lambda x: R**2 * Rd / x**2  # noqa: E731
        D_rr, D_tt = jax.grad(v)(r), v(r) / r
        dev = dev_e + 2 * mu * jnp.asarray([D_rr, D_tt, D_tt])
        tau = F.radial_stress(gel, R0, R, Rd, r)
        np.testing.assert_allclose(tau, dev[0], rtol=1e-10)
        np.testing.assert_allclose(F.hoop_stress(gel, R0, R, Rd, r), dev[1], rtol=1e-10)
        np.testing.assert_allclose(F.hoop_stress(gel, R0, R, Rd, r), -0.5 * tau, rtol=1e-14)
        np.testing.assert_allclose(F.elastic_stress(gel, R0, R, r), dev_e[0], rtol=1e-10)
        np.testing.assert_allclose(F.radial_strain_rate(R, Rd, r), D_rr, rtol=1e-12)


def test_fields_hoop_is_minus_half_radial(trajectories):
    """On the Fields of a real run, tau_tt = -tau_rr / 2 (a traceless deviator)."""
    tr = trajectories[("agarose-1.0", "qlkv")]
    for f in (
        F.lagrangian(tr, np.asarray(F.PAPER_DISTANCES)),
        F.eulerian(tr, np.linspace(1e-6, 300e-6, 50)),
    ):
        ok = np.asarray(f.valid)
        np.testing.assert_allclose(
            np.asarray(f.hoop_stress)[ok], -0.5 * np.asarray(f.radial_stress)[ok], rtol=1e-15
        )
        np.testing.assert_allclose(
            np.asarray(f.radial_stress)[ok],
            np.asarray(f.elastic_stress)[ok] + np.asarray(f.viscous_stress)[ok],
            rtol=1e-12,
            atol=1e-9,
        )


def _synthetic(R0=1.0e-6, a=60.0, T=10e-6, n=20001, gel=None):
    """A trajectory with analytic R(t) = R0 (1 + a sin^2(pi t/T)) on [0, 1.25 T]: symmetric
    about R_max at T/2, first minimum at T."""
    t = np.linspace(0.0, 1.25 * T, n)
    R = R0 * (1 + a * np.sin(np.pi * t / T) ** 2)
    Rd = R0 * a * (np.pi / T) * np.sin(2 * np.pi * t / T)
    bubble = imrax.Bubble(R0=R0, gel=gel or imrax.QuadraticKelvinVoigt(7.5e3, 0.028, 0.15))
    return imrax.Trajectory(
        t=jnp.asarray(t),
        R=jnp.asarray(R),
        Rdot=jnp.asarray(Rd),
        p_b=jnp.ones_like(t),
        T=None,
        y=None,
        bubble=bubble,
        result=imrax.RESULTS.successful,
        t_final=jnp.asarray(t[-1]),
        stats={},
    )


def test_strain_rate_is_time_derivative_of_strain(trajectories):
    """Along a path, dE_rr/dt by central finite differences equals the strain rate: to 1e-6
    relative on an analytic R(t), and to 2e-3 relative on a real run away from collapse
    (where the FD error of the 10-ns samples, not the fields, dominates)."""
    tr = _synthetic()
    r0 = np.asarray([2e-6, 10e-6, 50e-6])
    f = F.lagrangian(tr, r0)
    t = np.asarray(tr.t)
    E, rate = np.asarray(f.radial_strain), np.asarray(f.radial_strain_rate)
    fd = (E[2:] - E[:-2]) / (t[2:] - t[:-2])[:, None]
    np.testing.assert_allclose(fd, rate[1:-1], rtol=1e-6, atol=1e-6 * np.max(np.abs(rate)))
    real = trajectories[("agarose-0.3", "qlkv")]
    f = F.lagrangian(real, r0)
    t = np.asarray(real.t)
    E, rate = np.asarray(f.radial_strain), np.asarray(f.radial_strain_rate)
    sel = (t > 2e-6) & (t < 20e-6)
    i = np.nonzero(sel)[0]
    i = i[(i > 0) & (i < t.size - 1)]
    fd = (E[i + 1] - E[i - 1]) / (t[i + 1] - t[i - 1])[:, None]
    np.testing.assert_allclose(fd, rate[i], rtol=2e-3, atol=2e-3 * np.max(np.abs(rate[i])))


def test_qlkv_alpha_zero_equals_neo_hookean(trajectories):
    """QLKV with alpha = 0 gives the neo-Hookean fields, on both kinds of grid."""
    tr = trajectories[("agarose-1.0", "nh")]
    q = _with_gel(tr, imrax.QuadraticKelvinVoigt(31e3, 0.0, 0.15))
    for fn, x in (
        (F.lagrangian, np.asarray(F.PAPER_DISTANCES)),
        (F.eulerian, np.linspace(0, 150e-6, 40)),
    ):
        a, b = fn(tr, x), fn(q, x)
        for name in (
            "elastic_stress",
            "viscous_stress",
            "radial_stress",
            "hoop_stress",
            "radial_strain",
            "radial_strain_rate",
        ):
            np.testing.assert_allclose(
                getattr(b, name), getattr(a, name), rtol=1e-13, atol=1e-12, err_msg=name
            )
    np.testing.assert_allclose(F.transition_distance(q), F.transition_distance(tr), rtol=1e-12)


# ---------------------------------------------------------------------------------------
# Derived quantities
# ---------------------------------------------------------------------------------------
def test_mirror_asymmetry_limits():
    """For an R(t) symmetric about R_max the elastic stress is perfectly symmetric (A = 0)
    and the viscous stress, odd in Rdot, perfectly antisymmetric (A = 1)."""
    tr = _synthetic()
    assert float(F.stress_asymmetry(tr, 10e-6, component="elastic")) < 1e-5
    assert abs(float(F.stress_asymmetry(tr, 10e-6, component="viscous")) - 1) < 1e-5
    ph = F.phase_durations(tr)
    np.testing.assert_allclose(ph.t_max, 5e-6, rtol=1e-9)
    np.testing.assert_allclose(ph.t_collapse, 10e-6, rtol=1e-9)
    # R = 2 R0 when sin^2(pi t/T) = 1/a.
    np.testing.assert_allclose(ph.t_onset, 10e-6 / np.pi * np.arcsin(np.sqrt(1 / 60)), rtol=1e-5)


def test_phase_durations(trajectories):
    """Durations add up, the Rayleigh scaling uses 0.915 R_max sqrt(rho/P0), and the growth
    onset is where R crosses 2 R0."""
    for c in CASES:
        tr = trajectories[c]
        ph = F.phase_durations(tr)
        np.testing.assert_allclose(ph.growth + ph.collapse, ph.t_collapse - ph.t_onset, rtol=1e-12)
        np.testing.assert_allclose(ph.ratio, ph.collapse / ph.growth, rtol=1e-14)
        np.testing.assert_allclose(
            ph.rayleigh_time, 0.915 * ph.R_max * np.sqrt(998.2 / 101325.0), rtol=1e-14
        )
        np.testing.assert_allclose(ph.collapse_scaled * ph.rayleigh_time, ph.collapse, rtol=1e-14)
        t, R = np.asarray(tr.t), np.asarray(tr.R)
        R_on = np.interp(float(ph.t_onset), t, R)
        np.testing.assert_allclose(R_on, 2 * float(tr.bubble.R0), rtol=2e-2)
        # The collapse is close to Rayleigh's (within 20 %): an inertial collapse.
        assert 0.8 < float(ph.collapse_scaled) < 1.05


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(c))
def test_transition_distance_is_a_root(trajectories, case):
    """The transition distance is a root of sigma_V - sigma_E (not a grid point: it does not
    move with the bracketing grid), elastic origin dominates just inside it and viscous just
    outside, and the time of the largest total compressive stress jumps there from R_max
    to growth onset (the slope change of Fig. 8)."""
    tr = trajectories[case]
    d = float(F.transition_distance(tr))
    assert 3e-6 < d < 30e-6
    d2 = float(F.transition_distance(tr, n_grid=37, r0_max=3e-4, n_sub=17, n_refine=14))
    np.testing.assert_allclose(d2, d, rtol=1e-10)
    e, v = F.max_compressive_stress_by_origin(tr, np.asarray([d]))
    np.testing.assert_allclose(v, e, rtol=1e-9)
    x = np.asarray([0.97 * d, 1.03 * d])
    e, v = (np.asarray(a) for a in F.max_compressive_stress_by_origin(tr, x))
    assert e[0] > v[0] and v[1] > e[1]
    ph = F.phase_durations(tr)
    tm = np.asarray(F.time_of_max_compressive_stress(tr, x))
    assert abs(tm[0] - float(ph.t_max)) < 0.05 * float(ph.growth)
    assert tm[1] < 0.1 * float(ph.growth)
    # The total maximum is within 2 % of the larger of the two origins on both sides.
    tot = np.asarray(F.max_compressive_stress(tr, x))
    np.testing.assert_allclose(tot, np.maximum(e, v), rtol=2e-2)


def test_field_gradients_match_finite_differences(trajectories):
    """d/d(G, alpha) of the maximum compressive stress at 10 um (max over saved samples; the
    perturbation is too small to move the argmax) through the fields, for a fixed R(t),
    matches central finite differences to 1e-7. The gradient through the solver is the slow
    test below."""
    tr = trajectories[("agarose-1.0", "qlkv")]
    x = jnp.asarray([10e-6])

    def f(p):
        gel = imrax.QuadraticKelvinVoigt(p[0], p[1], 0.15)
        return F.max_compressive_stress(_with_gel(tr, gel), x)[0]

    p = jnp.asarray([7.5e3, 0.028])
    g = np.asarray(jax.grad(f)(p))
    h = np.asarray(p) * 1e-5
    fd = [(f(p.at[i].add(h[i])) - f(p.at[i].add(-h[i]))) / (2 * h[i]) for i in range(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-7)
    assert g[0] > 0 and g[1] > 0  # stiffer gels, larger elastic compression at R_max


@pytest.mark.slow
@pytest.mark.parametrize(
    "case", [("agarose-1.0", "qlkv"), ("agarose-0.3", "qlkv")], ids=lambda c: "-".join(c)
)
def test_gradient_through_solver_matches_finite_differences(case):
    """Reverse-mode gradient of the maximum compressive stress at 10 um (max over saved
    samples) with respect to G and alpha, through `simulate` (energy gas, 12 points,
    rtol 1e-10), matches central finite differences (step 1e-4 relative) to 1e-5 relative.
    In the 1 % gel the maximum is elastic (at R_max), in the 0.3 % gel viscous (at growth
    onset), so both stress paths are differentiated. ~2 minutes on 2 cores."""
    gel, _ = case
    ts = jnp.linspace(0.0, 9e-6 if gel == "agarose-1.0" else 3e-6, 901)

    def f(p):
        b = imrax.preset(f"{gel}-qlkv", n_points=12, shear_modulus=p[0], stiffening=p[1])
        tr = imrax.simulate(b, ts[-1], ts=ts, rtol=1e-10, atol=1e-12)
        return F.max_compressive_stress(tr, jnp.asarray([10e-6]))[0]

    p = jnp.asarray({"agarose-1.0": (7.5e3, 0.028), "agarose-0.3": (440.0, 0.015)}[gel])
    g = np.asarray(jax.grad(f)(p))
    h = np.asarray(p) * 1e-4
    fd = np.asarray([(f(p.at[i].add(h[i])) - f(p.at[i].add(-h[i]))) / (2 * h[i]) for i in range(2)])
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-9 * float(f(p)))


# ---------------------------------------------------------------------------------------
# The paper's findings (Mancia et al. 2021), one test each
# ---------------------------------------------------------------------------------------
R10 = np.asarray([10e-6])


def test_finding_a_qlkv_larger_elastic_compression_in_stiff_gel(trajectories):
    """(a) In the 1 % gel, QLKV gives a larger maximum compressive elastic stress at 10 um
    than neo-Hookean (strain stiffening)."""
    q = float(
        F.max_compressive_stress(trajectories[("agarose-1.0", "qlkv")], R10, component="elastic")[0]
    )
    n = float(
        F.max_compressive_stress(trajectories[("agarose-1.0", "nh")], R10, component="elastic")[0]
    )
    assert q > 1.5 * n, (q, n)


def test_finding_b_collapse_longer_relative_to_growth_in_stiff_gel(trajectories):
    """(b) The collapse phase lasts longer relative to growth in the 1 % gel than in the
    0.3 % gel (for both constitutive models)."""
    for model in ("qlkv", "nh"):
        soft = F.phase_durations(trajectories[("agarose-0.3", model)])
        stiff = F.phase_durations(trajectories[("agarose-1.0", model)])
        assert float(stiff.ratio) > float(soft.ratio) + 0.05, (model, stiff.ratio, soft.ratio)
        assert float(stiff.ratio) > 1 and float(soft.ratio) > 1


def test_finding_c_origin_of_largest_compression_at_10um(trajectories):
    """(c) With the QLKV model (the paper's), the largest compressive stress at 10 um is of
    viscous origin at growth onset in the 0.3 % gel, and elastic, at maximum radius, in the
    1 % gel. Checked on the total stress: where its maximum is in time, and which part
    dominates it there."""
    for gel, origin in (("agarose-0.3", "viscous"), ("agarose-1.0", "elastic")):
        tr = trajectories[(gel, "qlkv")]
        f = F.lagrangian(tr, R10)
        tau = np.asarray(f.radial_stress)[:, 0]
        k = int(np.argmin(tau))
        te, tv = float(f.elastic_stress[k, 0]), float(f.viscous_stress[k, 0])
        ph = F.phase_durations(tr)
        t_k = float(tr.t[k])
        if origin == "viscous":
            assert t_k < float(ph.t_onset) + 0.1 * float(ph.growth), (gel, t_k)
            assert float(tr.Rdot[k]) > 0 and abs(tv) > 3 * abs(te)
        else:
            assert abs(t_k - float(ph.t_max)) < 0.05 * float(ph.growth), (gel, t_k)
            assert abs(te) > 10 * abs(tv)


def test_finding_d_largest_stress_is_tensile_at_collapse_in_soft_gel(trajectories):
    """(d) In the 0.3 % gel the largest stress at 10 um is tensile, at collapse (both
    models)."""
    for model in ("qlkv", "nh"):
        tr = trajectories[("agarose-0.3", model)]
        tens = float(F.max_tensile_stress(tr, R10)[0])
        comp = float(F.max_compressive_stress(tr, R10)[0])
        assert tens > 2 * comp, (model, tens, comp)
        ph = F.phase_durations(tr)
        t_t = float(F.time_of_max_tensile_stress(tr, R10)[0])
        assert abs(t_t - float(ph.t_collapse)) < 0.01 * float(ph.collapse), (model, t_t)


# ---------------------------------------------------------------------------------------
# reproduce
# ---------------------------------------------------------------------------------------
def test_reproduce_refuses_to_overwrite(tmp_path):
    """An existing output stops `main` before any work (and `run` returns exit status 2)."""
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(FileExistsError, match="force"):
        paper.main(str(tmp_path), quick=True, verbose=False)
    from imrax.cli import build_parser

    args = build_parser().parse_args(["reproduce", "--out", str(tmp_path)])
    assert args.func(args) == 2
    assert (tmp_path / "summary.json").read_text() == "{}"


@pytest.mark.slow
def test_reproduce_quick(tmp_path, trajectories):
    """`main(quick=True)` writes every figure and both tables, consistent with `fields`."""
    s = paper.main(str(tmp_path), quick=True, verbose=False)
    from PIL import Image

    for p in paper.outputs(str(tmp_path)):
        assert os.path.getsize(p) > 100, p
        if p.endswith(".png"):
            with Image.open(p) as im:
                assert im.format == "PNG" and min(im.size) > 200, p
    with open(tmp_path / "transition_distances.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["gel"], r["model"]) for r in rows] == list(CASES)
    for r in rows:
        d = float(F.transition_distance(trajectories[(r["gel"], r["model"])]))
        np.testing.assert_allclose(float(r["distance_um"]), d * 1e6, atol=1e-4)
    data = json.loads((tmp_path / "summary.json").read_text())["cases"]
    assert data == json.loads(json.dumps(s))
    for g, m in CASES:
        c = data[f"{g}-{m}"]
        tr = trajectories[(g, m)]
        np.testing.assert_allclose(c["R_max_m"], float(tr.max_radius()[0]))
        np.testing.assert_allclose(
            c["max_tensile_stress_Pa"], float(F.max_tensile_stress(tr, R10)[0])
        )
    s2 = paper.main(str(tmp_path), quick=True, force=True, verbose=False)
    assert s2 == s
