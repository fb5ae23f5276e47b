"""Forward model: analytic limits, convergence, invariances and gradients (issue 2)."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import curve_fit

import imrax
from imrax import _solve

P0, RHO, S = 101325.0, 998.2, 0.056

GELS = {
    "newtonian": imrax.Newtonian(0.05),
    "nh": imrax.NeoHookean(5e3, 0.05),
    "qlkv": imrax.QuadraticKelvinVoigt(5e3, 0.02, 0.05),
}
MEMORY_GELS = {
    "maxwell-arm": imrax.QuadraticMaxwellArm(5e3, 0.02, 0.05, 1e-7),
    "sls": imrax.QuadraticStandardLinearSolid(5e3, 0.02, 0.05, 1e-7, 0.2),
    "oldroyd-b": imrax.OldroydB(0.05, 1e-7, 0.2),
}
GASES = {
    "energy": imrax.EnergyEquation(n_points=8),
    "polytropic": imrax.Polytropic(),
    "isothermal": imrax.Isothermal(),
}


@pytest.mark.parametrize("gas", list(GASES))
@pytest.mark.parametrize("gel", list(GELS) + list(MEMORY_GELS))
def test_equilibrium_is_a_fixed_point(gel, gas):
    """No forcing, at rest at R0 with p_b = P0 + 2S/R0 (and the gel relaxed): every rate of
    the model vanishes, for every gel and gas (the memory gels' state included)."""
    g = MEMORY_GELS[gel] if gel in MEMORY_GELS else GELS[gel]
    b = imrax.Bubble(R0=2e-6, gel=g, gas=GASES[gas], forcing=imrax.NoForcing())
    y0 = b.initial_state()
    f = np.asarray(jax.jit(lambda b, y: b.vector_field(0.3, y, None))(b, y0))
    assert np.max(np.abs(f)) < 1e-12, f


# One solve in the default run (the others are slow: each is its own compile, ~11 s, and
# the fixed point above already holds for every combination).
@pytest.mark.parametrize(
    "gel,gas",
    [
        pytest.param(g, s, marks=() if (g, s) == ("qlkv", "energy") else pytest.mark.slow)
        for g in GELS
        for s in GASES
    ],
)
def test_equilibrium_is_stationary(gel, gas):
    """No forcing, at rest at R0 with p_b = P0 + 2S/R0: the bubble stays put."""
    b = imrax.Bubble(R0=2e-6, gel=GELS[gel], gas=GASES[gas], forcing=imrax.NoForcing())
    tr = imrax.simulate(b, 20e-6, n_save=50, rtol=1e-8, atol=1e-10)
    assert bool(tr.ok), tr.message
    assert np.max(np.abs(np.asarray(tr.R) / 2e-6 - 1)) < 1e-10
    if tr.T is not None:
        assert np.max(np.abs(np.asarray(tr.T) - 298.15)) < 1e-6


def test_rayleigh_collapse_time():
    """Empty, inviscid, tension-free, incompressible cavity: t_c = 0.914681 R_max sqrt(rho/P0)."""
    Rmax = 100e-6
    medium = imrax.Medium(surface_tension=0.0)
    b = imrax.Bubble(
        R0=Rmax / 100,  # gas content of a 1-um bubble: p_b(0) = 1e-6 P0, negligible
        medium=medium,
        gel=imrax.Newtonian(0.0),
        gas=imrax.Polytropic(),
        forcing=imrax.NoForcing(),
        # The analytic empty-cavity collapse runs the wall far past the sound speed on
        # purpose (incompressible model): lift the default Mach-1 guard.
        wall=imrax.RayleighPlesset(max_mach=None),
        initial=imrax.FreeOscillation(Rmax),
    )
    tc_exact = 0.914681 * Rmax * np.sqrt(RHO / P0)
    ts = jnp.linspace(0.0, 1.05 * tc_exact, 4001)
    tr = imrax.simulate(b, 1.05 * tc_exact, ts=ts, rtol=1e-9, atol=1e-11)
    assert bool(tr.ok), tr.message
    _, tc = tr.first_collapse()
    assert abs(float(tc) / tc_exact - 1) < 1e-3


def _damped(t, A, beta, omega, phi, C):
    return A * np.exp(-beta * t) * np.cos(omega * t + phi) + C


@pytest.mark.parametrize("G", [0.0, 20e3])
def test_linear_natural_frequency_and_damping(G):
    """omega0^2 = [3k(P0 + 2S/R0) - 2S/R0 + 4G]/(rho R0^2); damping rate 2 mu/(rho R0^2)."""
    R0, mu, k = 10e-6, 2e-3, 1.4
    b = imrax.Bubble(
        R0=R0,
        gel=imrax.NeoHookean(G, mu),
        gas=imrax.Polytropic(k),
        forcing=imrax.NoForcing(),
        wall=imrax.RayleighPlesset(),
        initial=imrax.FreeOscillation(R0 * (1 + 1e-5)),
    )
    w0 = np.sqrt((3 * k * (P0 + 2 * S / R0) - 2 * S / R0 + 4 * G) / (RHO * R0**2))
    beta = 2 * mu / (RHO * R0**2)
    t_end = 12 * 2 * np.pi / w0
    tr = imrax.simulate(b, t_end, n_save=3000, rtol=1e-10, atol=1e-13)
    t, x = np.asarray(tr.t) * w0, (np.asarray(tr.R) / R0 - 1) / 1e-5  # dimensionless fit
    p, _ = curve_fit(_damped, t, x, p0=[1.0, beta / w0, np.sqrt(1 - (beta / w0) ** 2), 0.0, 0.0])
    assert abs(p[2] * w0 / np.sqrt(w0**2 - beta**2) - 1) < 1e-3
    assert abs(p[1] * w0 / beta - 1) < 2e-2


def test_keller_miksis_tends_to_rayleigh_plesset():
    """The KM-RP difference in R_max falls like 1/c."""
    base = imrax.preset("agarose-1.0-qlkv", gas="polytropic")
    rp = imrax.simulate(eqx.tree_at(lambda b: b.wall, base, imrax.RayleighPlesset()), 10e-6)
    rmax_rp = float(rp.max_radius()[0])
    diffs = []
    for c in (1484.0, 1484.0e1, 1484.0e2):
        tr = imrax.simulate(imrax.with_parameters(base, sound_speed=c), 10e-6)
        diffs.append(abs(float(tr.max_radius()[0]) / rmax_rp - 1))
    assert diffs[0] > 1e-3  # compressibility matters at the real sound speed
    assert 5 < diffs[0] / diffs[1] < 20 and 5 < diffs[1] / diffs[2] < 20
    assert diffs[2] < 1e-3


def _oscillating(gas, R0=10e-6, start=2.0):
    return imrax.Bubble(
        R0=R0,
        gel=imrax.Newtonian(1e-3),
        gas=gas,
        forcing=imrax.NoForcing(),
        initial=imrax.FreeOscillation(start * R0),
    )


def test_energy_equation_limits():
    """Fast conduction -> isothermal law; no conduction -> adiabatic law."""
    t_end = 8e-6
    iso = imrax.simulate(_oscillating(imrax.Isothermal()), t_end, n_save=400)
    adi = imrax.simulate(_oscillating(imrax.Polytropic(1.4)), t_end, n_save=400)
    fast = imrax.simulate(
        _oscillating(
            imrax.EnergyEquation(n_points=8, conductivity_slope=1e-8, conductivity_offset=1e4)
        ),
        t_end,
        n_save=400,
    )
    off = imrax.simulate(
        _oscillating(
            imrax.EnergyEquation(n_points=8, conductivity_slope=1e-16, conductivity_offset=1e-14)
        ),
        t_end,
        n_save=400,
    )
    for tr in (iso, adi, fast, off):
        assert bool(tr.ok), tr.message
    err = lambda a, b: np.max(np.abs(np.asarray(a.R) - np.asarray(b.R))) / 20e-6
    assert err(fast, iso) < 1e-4
    assert err(off, adi) < 1e-4
    assert err(iso, adi) > 1e-2  # the two limits are distinguishable in this scene


def test_grid_convergence_second_order():
    """Energy equation: successive differences of R(t) under grid doubling shrink ~4x
    (observed order from N = 8, 16, 32, 64, Richardson-style, no reference needed). A gentle
    oscillation (start at 1.2 R0): a violent collapse is pre-asymptotic at these N."""
    t_end = 4e-6
    Rs = []
    for N in (8, 16, 32, 64):
        tr = imrax.simulate(
            _oscillating(imrax.EnergyEquation(n_points=N), start=1.2),
            t_end,
            n_save=100,
            rtol=1e-10,
            atol=1e-12,
        )
        assert bool(tr.ok), tr.message
        Rs.append(np.asarray(tr.R))
    d = [np.max(np.abs(Rs[i] - Rs[i + 1])) for i in range(3)]
    orders = np.log2(np.array(d[:-1]) / np.array(d[1:]))
    assert np.all(orders > 1.6) and np.all(orders < 2.6), (d, orders)


def test_tolerance_convergence():
    """Error against a tight reference falls as the tolerance tightens."""
    b = imrax.preset("agarose-1.0-qlkv", gas="polytropic")
    ref = imrax.simulate(b, 20e-6, rtol=1e-12, atol=1e-14)
    errs = []
    for rtol in (1e-4, 1e-6, 1e-8):
        tr = imrax.simulate(b, 20e-6, rtol=rtol, atol=rtol * 1e-2)
        errs.append(
            abs(float(tr.max_radius()[0]) / float(ref.max_radius()[0]) - 1)
            + abs(float(tr.first_collapse()[1]) / float(ref.first_collapse()[1]) - 1)
        )
    assert errs[0] > errs[1] > errs[2], errs
    assert errs[2] < 1e-6


@pytest.mark.slow  # ~20 s; vmap = loop is also checked by test_sweep, retracing by test_recompile
def test_vmap_equals_loop_and_no_recompile():
    base = imrax.preset("agarose-1.0-qlkv", gas="polytropic")
    Gs = jnp.array([5e3, 7.5e3, 10e3])

    def rmax(G):
        tr = imrax.simulate(imrax.with_parameters(base, shear_modulus=G), 12e-6, n_save=300)
        return tr.R

    batch = jax.vmap(rmax)(Gs)
    n0 = _solve.trace_count()
    loop = [rmax(G) for G in Gs]
    n1 = _solve.trace_count()
    loop2 = [rmax(G * 1.01) for G in Gs]  # new values: no new trace
    assert _solve.trace_count() == n1
    assert n1 - n0 <= 1
    # Equal to within the solver tolerance (batched linear algebra rounds differently, and
    # adaptive step selection turns rounding into O(rtol) differences).
    np.testing.assert_allclose(np.asarray(batch), np.stack(loop), rtol=1e-6)
    assert not np.allclose(np.stack(loop), np.stack(loop2))


def _scalar_of_R(theta, adjoint):
    G, a, mu, R0 = theta
    b = imrax.Bubble(
        R0=R0, gel=imrax.QuadraticKelvinVoigt(G, a, mu), gas=imrax.EnergyEquation(n_points=6)
    )
    tr = imrax.simulate(b, 6e-6, n_save=61, rtol=1e-10, atol=1e-12, adjoint=adjoint)
    return jnp.mean(tr.R) / 1e-4


# Forward mode (~23 s) is `slow`: the fit's forward-mode Jacobian is checked against finite
# differences in the default run by test_rheometry_fit.
# Both slow (~55 s each): reverse-mode derivatives of a solve against central differences
# stay in the default run in test_adjoint (polytropic, both adjoints) and test_posterior.
@pytest.mark.slow
@pytest.mark.parametrize("mode", ["reverse", "forward"])
def test_gradients_match_finite_differences(mode):
    theta = jnp.array([7.5e3, 0.028, 0.15, 1.3e-6])
    if mode == "reverse":
        g = jax.grad(lambda th: _scalar_of_R(th, diffrax.RecursiveCheckpointAdjoint()))(theta)
    else:
        g = jax.jacfwd(lambda th: _scalar_of_R(th, diffrax.ForwardMode()))(theta)
    f = jax.jit(lambda th: _scalar_of_R(th, diffrax.RecursiveCheckpointAdjoint()))
    for i in range(4):
        h = 1e-4 * theta[i]
        e = jnp.zeros(4).at[i].set(h)
        fd = (f(theta + e) - f(theta - e)) / (2 * h)
        assert abs(float(g[i]) / float(fd) - 1) < 2e-4, (i, g[i], fd)
