"""Heat in the surrounding material: `imrax.gas.LiquidHeat` (docs/liquid_heat.md).

Checked independently of the code under test:
- the liquid operator on analytic profiles (the steady conduction profile and a moving
  one, differentiated by JAX from their closed forms): its truncation error and that of
  its wall gradient fall at second order in the liquid grid;
- the cold-liquid limit: scaling the liquid's conductivity and heat capacity by F (its
  diffusivity fixed) brings the wall to T_inf and R(t) to the cold-wall solve, at 1/F;
- energy across the wall: what the gas loses by the first law (from p_b and R alone)
  equals what the liquid's temperature field gains;
- without vapour, VaporDiffusion with the liquid is EnergyEquation with it (Newton's wall
  temperature against the closed-form root); the air's mass is conserved with the
  air-mass pressure when the wall temperature moves.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_mass_transfer import _run

import imrax
from imrax.gas import EnergyEquation, LiquidHeat, VaporDiffusion
from imrax.scenes import laser_bubble

MEDIUM = imrax.Medium()
T_INF = float(MEDIUM.temperature)
GEL = imrax.NeoHookean(7.5e3, 0.1)


def _operator_errors(M, profile, R, Rdot):
    """Max truncation error of the liquid's rate and of its wall gradient on `profile`
    (theta(y), theta(infinity) = 0), against the exact operator by JAX derivatives."""
    liquid = LiquidHeat(n_points=M)
    y = np.asarray(liquid.grid)
    theta = jnp.asarray([profile(v) for v in y])
    T_w = T_INF * (1 + profile(1.0))
    rate = np.asarray(liquid.rates(R, Rdot, T_w, theta, MEDIUM))
    d1 = jax.grad(profile)
    d2 = jax.grad(d1)
    D = float(liquid.diffusivity(MEDIUM))
    exact = np.asarray(
        [Rdot / R * (v - 1 / v**2) * d1(v) + D / R**2 * (d2(v) + 2 * d1(v) / v) for v in y]
    )
    c, d = liquid.wall_gradient(theta, MEDIUM)
    grad = (c * T_w + d) / (float(liquid.conductivity) * T_INF)
    # Relative to the size of the terms (the steady profile's exact rate is 0).
    scale = np.max(np.abs([D / R**2 * d2(v) for v in y]))
    scale += np.max(np.abs([Rdot / R * (v - 1 / v**2) * d1(v) for v in y]))
    rel_grad = abs(float(grad) - float(d1(1.0))) / abs(float(d1(1.0)))
    return np.max(np.abs(rate - exact)) / scale, rel_grad


@pytest.mark.parametrize(
    "name,profile,Rdot",
    [
        # Steady conduction: theta = a / y is harmonic, so the rate is 0 at rest.
        ("steady", lambda y: 0.05 / y, 0.0),
        # A thermal layer on a moving wall (advection and diffusion both act).
        ("moving", lambda y: 0.05 * jnp.exp(-3.0 * (y - 1)) / y, -40.0),
    ],
)
def test_liquid_operator_converges_at_second_order(name, profile, Rdot):
    R = 20e-6 if name == "moving" else 50e-6
    errs = [_operator_errors(M, profile, R, Rdot) for M in (16, 32, 64)]
    rate_err = [e[0] for e in errs]
    grad_err = [e[1] for e in errs]
    grad_order = [math.log2(a / b) for a, b in zip(grad_err[:-1], grad_err[1:])]
    assert min(grad_order) > 1.8, grad_err
    assert grad_err[-1] < 5e-3
    if name == "steady":
        # 1/y is a Moebius function of the grid coordinate s: the central differences of
        # the mapped operator are exact on it (measured: 3e-14 to 3e-13).
        assert max(rate_err) < 1e-11, rate_err
    else:
        rate_order = [math.log2(a / b) for a, b in zip(rate_err[:-1], rate_err[1:])]
        assert min(rate_order) > 1.8, rate_err
        assert rate_err[-1] < 3e-3


def _energy_scene(gas, R_max=100e-6, R_eq=40e-6):
    return laser_bubble(R_max, R_eq, GEL, gas=gas)


def test_cold_liquid_limit():
    """K_l and c_l times F (the diffusivity held): the liquid's effusivity grows as F, the
    wall's excursion from T_inf and R(t)'s departure from the cold-wall solve fall as 1/F."""
    N, M, t_end = 8, 8, 20e-6
    ts = np.linspace(0.0, t_end, 81)
    cold = _run(_energy_scene(EnergyEquation(n_points=N)), t_end, ts, 1e-8, 1e-11)
    assert cold.ok
    dR, dT = [], []
    for F in (1.0, 1e2, 1e3):
        liquid = LiquidHeat(n_points=M, conductivity=0.55 * F, specific_heat=4181.0 * F)
        bubble = _energy_scene(EnergyEquation(n_points=N, liquid=liquid))
        tr = _run(bubble, t_end, ts, 1e-8, 1e-11)
        assert tr.ok
        T_w = bubble.gas.wall_temperature(tr.gas_state, bubble.medium)
        dR.append(float(np.max(np.abs(np.asarray(tr.R) - np.asarray(cold.R)))) / 100e-6)
        dT.append(float(np.max(np.abs(np.asarray(T_w) - T_INF))))
    # measured at F = 1e3: dR 9.9e-6 and dT 0.084 K, 1/F of F = 1's
    assert dR[0] > 1e-3 and dT[0] > 1.0
    for i in (1, 2):
        assert dR[i] < 1.3 * dR[i - 1] / (10.0 if i == 2 else 100.0)
        assert dT[i] < 1.3 * dT[i - 1] / (10.0 if i == 2 else 100.0)
    assert dR[2] < 1.5e-5 and dT[2] < 0.12


def _liquid_energy(gas, tr, medium):
    """Heat the liquid holds [J], 4 pi R^3 rho c_l T_inf int_1^inf theta y^2 dy, by the
    trapezoidal rule in the grid coordinate s (theta = 0 at s = 1)."""
    liquid = gas.liquid
    M, L = liquid.n_points, float(liquid.length)
    s = np.arange(M) / M
    y, dy = 1 + L * s / (1 - s), L / (1 - s) ** 2
    T_l = np.asarray(gas.liquid_temperature(tr.gas_state, medium, tr.p_b))
    theta = T_l / T_INF - 1
    w = np.full(M, 1.0 / M)
    w[0] = 0.5 / M
    integral = theta @ (w * y**2 * dy)
    rho_c = float(medium.density) * float(liquid.specific_heat)
    return 4 * np.pi * np.asarray(tr.R) ** 3 * rho_c * T_INF * integral


def test_energy_balance_across_the_wall():
    """The heat the gas gives up, by the first law from p_b(t) and R(t) alone,
    Q(t) = -[p V/(kappa - 1)]_0^t - int p dV, is the heat the liquid's temperature field
    holds at t (no vapour: conduction is the only exchange). The liquid's scheme is not
    conservative: the gap is its discretisation error, second order (measured 8.7e-2,
    2.2e-2 at M = 32, 64 with length 0.1; 1.5e-2 at M = 32 with length 0.02, this test)."""
    N, M, t_end = 8, 32, 20e-6
    liquid = LiquidHeat(n_points=M, length=0.02)
    gas = EnergyEquation(n_points=N, liquid=liquid)
    bubble = _energy_scene(gas)
    ts = np.linspace(0.0, t_end, 4001)
    tr = _run(bubble, t_end, ts, rtol=1e-9, atol=1e-12)
    assert tr.ok
    R, Rd, p = (np.asarray(a) for a in (tr.R, tr.Rdot, tr.p_b))
    kappa = float(gas.heat_capacity_ratio)
    V = 4 / 3 * np.pi * R**3
    power = 4 * np.pi * p * Rd * R**2  # p dV/dt
    p_dV = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(ts) * (power[1:] + power[:-1]))])
    Q_gas = -(p * V - p[0] * V[0]) / (kappa - 1) - p_dV
    E_liq = _liquid_energy(gas, tr, bubble.medium)
    scale = np.max(np.abs(Q_gas))
    assert scale > 5e-8  # the gas gives up ~1e-7 J through the collapse
    assert np.max(np.abs(E_liq - Q_gas)) / scale < 2.5e-2


def test_no_vapour_with_liquid_is_the_energy_equation_with_it():
    """saturation_pressure = 0, uniform grid, wall-flux pressure: VaporDiffusion's rates
    (Newton's wall temperature with the latent-heat term, zero here) are EnergyEquation's
    (the closed-form root), at generic states with a warm liquid."""
    N, M = 10, 8
    liquid = LiquidHeat(n_points=M)
    vd = VaporDiffusion(
        n_points=N, saturation_pressure=0.0, stretching=0.0, pressure="wall-flux", liquid=liquid
    )
    en = EnergyEquation(n_points=N, liquid=liquid)
    rng = np.random.default_rng(3)
    for _ in range(4):
        tau = rng.uniform(-0.3, 2.0, N)
        theta = rng.uniform(0.0, 0.2, M - 1)
        R, Rdot, p = 1e-5 * rng.uniform(0.5, 2), rng.uniform(-50, 50), 1e5 * rng.uniform(0.2, 5)
        x_e = jnp.asarray(np.concatenate([tau, theta]))
        x_v = jnp.asarray(np.concatenate([tau, np.zeros(N), theta]))
        pd_e, r_e = en.rates(R, Rdot, p, x_e, MEDIUM)
        pd_v, r_v = vd.rates(R, Rdot, p, x_v, MEDIUM)
        T_e = float(en.wall_temperature(x_e, MEDIUM))
        assert abs(T_e - T_INF) > 0.1  # the wall is warm at these states
        np.testing.assert_allclose(float(vd.wall_temperature(x_v, MEDIUM, p)), T_e, rtol=1e-13)
        np.testing.assert_allclose(float(pd_v), float(pd_e), rtol=1e-11)
        np.testing.assert_allclose(np.asarray(r_v[:N]), np.asarray(r_e[:N]), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(
            np.asarray(r_v[2 * N :]), np.asarray(r_e[N:]), rtol=1e-11, atol=1e-12
        )
        assert np.all(np.asarray(r_v[N : 2 * N]) == 0.0)


def test_wall_balance_holds_with_vapour():
    """At the solved wall temperature the gas's conduction plus the latent heat of the
    vapour entering the bubble equals the liquid's conduction (flux balance to round-off),
    and the vapour at the wall is saturated at that temperature."""
    N, M = 8, 8
    gas = VaporDiffusion(n_points=N, liquid=LiquidHeat(n_points=M))
    rng = np.random.default_rng(5)
    for _ in range(4):
        tau = rng.uniform(0.0, 1.5, N)
        k = rng.uniform(0.05, 0.6, N)
        theta = rng.uniform(0.0, 0.1, M - 1)
        p = 1e5 * rng.uniform(0.3, 3)
        x = jnp.asarray(np.concatenate([tau, k, theta]))
        T_w = gas.wall_temperature(x, MEDIUM, p)
        inputs = gas._wall_inputs(x, jnp.asarray(p), MEDIUM)
        flux = gas.liquid.wall_gradient(jnp.asarray(theta), MEDIUM)
        liquid_flux = abs(float(flux[0] * T_w + flux[1]))
        assert abs(float(gas._wall_balance(T_w, inputs, MEDIUM))) < 1e-10 * liquid_flux
        k_all = gas.mass_fraction(x, p, MEDIUM)
        pv = 1.17e11 * np.exp(-5200.0 / float(T_w))
        Ra, Rv = float(gas.gas_constant), float(gas.vapor_gas_constant)
        np.testing.assert_allclose(
            float(k_all[-1]), Ra * pv / (Ra * pv + Rv * (p - pv)), rtol=1e-12
        )


def test_air_mass_is_conserved_with_a_warm_wall():
    """The air-mass pressure rate with the liquid (the wall node's temperature and vapour
    content move, their rates from the implicit wall balance): the air's mass is constant
    to solver tolerance through a laser collapse, while the wall warms by kelvins."""
    gas = VaporDiffusion(n_points=8, liquid=LiquidHeat(n_points=8))
    bubble = laser_bubble(200e-6, 50e-6, GEL, vapor="diffusion", gas=gas)
    t_end = 40e-6
    ts = np.linspace(0.0, t_end, 81)
    tr = _run(bubble, t_end, ts, 1e-8, 1e-11)
    assert tr.ok
    m = np.asarray(gas.gas_mass(tr.R, tr.p_b, tr.gas_state, bubble.medium))
    T_w = np.asarray(gas.wall_temperature(tr.gas_state, bubble.medium, tr.p_b))
    print("air mass drift", np.max(np.abs(m / m[0] - 1)), "T_w max", T_w.max())
    assert np.max(T_w) - T_INF > 0.5
    assert np.max(np.abs(m / m[0] - 1)) < 1e-6
