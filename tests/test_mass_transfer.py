"""Vapour mass transfer in the bubble: `imrax.gas.VaporDiffusion` (docs/mass_transfer.md).

Checked independently of the code under test:
- the no-vapour limit is the energy equation (rates and trajectories, both scenes);
- the SciPy reference of `tests/scipy_reference.py` (`gas="vapor-diffusion"`, written from
  the document's equations, finding the air-mass pressure rate by a complex-step derivative
  instead of imrax's closed form) on a laser collapse with strong condensation;
- the mass of air is conserved to solver tolerance (air-mass pressure) and its drift under
  the wall-flux pressure falls as the grid is refined;
- the rest radius is the root of the static balance of air and saturated vapour;
- R(t) converges at second order on the stretched grid.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy_reference import solve_reference, vapor_rest_radius

import imrax
from imrax.gas import EnergyEquation, VaporDiffusion, saturation_vapor_pressure
from imrax.scenes import laser_bubble

P0, S = 101325.0, 0.056
PV = 1.17e11 * math.exp(-5200.0 / 298.15)
R_MAX, R_EQ, GEL = 385e-6, 47e-6, imrax.NeoHookean(7.5e3, 0.1)


def _laser(gas, R_max=R_MAX, R_eq=R_EQ):
    return laser_bubble(R_max, R_eq, GEL, vapor="diffusion", gas=gas)


def _run(bubble, t_end, ts, rtol=1e-9, atol=1e-12):
    return imrax.simulate(
        bubble,
        t_end,
        ts=jnp.asarray(ts),
        solver="Rodas5P",
        rtol=rtol,
        atol=atol,
        save_steps=False,
    )


def test_no_vapour_rates_are_the_energy_equation():
    """saturation_pressure = 0 on the uniform grid with the wall-flux pressure: the rates are
    those of EnergyEquation at any state (k stays 0: its rate is exactly 0)."""
    N = 10
    vd = VaporDiffusion(n_points=N, saturation_pressure=0.0, stretching=0.0, pressure="wall-flux")
    en = EnergyEquation(n_points=N)
    medium = imrax.Medium()
    rng = np.random.default_rng(1)
    for _ in range(5):
        tau = jnp.asarray(rng.uniform(-0.5, 3.0, N))
        R, Rdot, p = 1e-5 * rng.uniform(0.5, 2), rng.uniform(-50, 50), 1e5 * rng.uniform(0.2, 5)
        pd_e, x_e = en.rates(R, Rdot, p, tau, medium)
        pd_v, x_v = vd.rates(R, Rdot, p, jnp.concatenate([tau, jnp.zeros(N)]), medium)
        np.testing.assert_allclose(float(pd_v), float(pd_e), rtol=1e-13)
        np.testing.assert_allclose(np.asarray(x_v[:N]), np.asarray(x_e), rtol=1e-12, atol=1e-14)
        assert np.all(np.asarray(x_v[N:]) == 0.0)


@pytest.mark.parametrize("scene", ["histotripsy", "laser"])
def test_no_vapour_trajectory_is_the_energy_equation(scene):
    N = 12
    vd = VaporDiffusion(n_points=N, saturation_pressure=0.0, stretching=0.0, pressure="wall-flux")
    if scene == "laser":
        energy = laser_bubble(300e-6, 40e-6, GEL, gas=EnergyEquation(n_points=N))
        vapour = laser_bubble(300e-6, 40e-6, GEL, vapor="diffusion", gas=vd)
        t_end = 60e-6
    else:
        energy = imrax.preset("agarose-0.3-qlkv", n_points=N)
        vapour = eqx.tree_at(lambda b: b.gas, energy, vd)
        t_end = 20e-6
    ts = np.linspace(0, t_end, 41)
    a, b = _run(energy, t_end, ts), _run(vapour, t_end, ts)
    assert a.ok and b.ok
    scale = float(np.max(np.asarray(a.R)))
    np.testing.assert_allclose(np.asarray(b.R), np.asarray(a.R), rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(np.asarray(b.T), np.asarray(a.T), rtol=1e-6)


@pytest.mark.parametrize("pressure,stretching", [("air-mass", 3.0), ("wall-flux", 0.0)])
def test_agrees_with_scipy_reference(pressure, stretching):
    """The collapse of a laser bubble to 84 um (33.5 us), by which time (air-mass pressure)
    the vapour fraction next to the wall has fallen from 0.91 to 0.06 while the core's has
    not moved: condensation through a diffusion layer, on a coarse grid (N = 8) so the
    reference stays cheap (its cost grows steeply in the last microsecond of the collapse)."""
    N, t_end = 8, 33.5e-6
    ts = np.linspace(0.0, t_end, 35)
    gas = VaporDiffusion(n_points=N, stretching=stretching, pressure=pressure)
    tr = _run(_laser(gas), t_end, ts)
    ref = solve_reference(
        t_end,
        gas="vapor-diffusion",
        n_points=N,
        forcing="none",
        R0=R_EQ,
        R_init=R_MAX,
        G=7.5e3,
        mu=0.1,
        pv=PV,
        beta=stretching,
        pressure_rate=pressure,
        t_eval=ts,
        rtol=1e-8,
        atol=1e-11,
    )
    assert tr.ok and ref["success"]
    np.testing.assert_allclose(np.asarray(tr.R), ref["R"], rtol=1e-7)
    np.testing.assert_allclose(np.asarray(tr.p_b), ref["p_b"], rtol=1e-6)
    k = np.asarray(tr.gas_state)[:, N:]
    np.testing.assert_allclose(k, ref["k"], rtol=0, atol=1e-6)
    if pressure == "air-mass":
        assert k[-1, -1] < 0.1 and k[-1, 0] > 0.85  # the diffusion layer the test is about
    np.testing.assert_allclose(np.asarray(tr.T)[:, :N], ref["T"], rtol=1e-7)


def _air_mass(gas, tr, medium):
    return np.asarray(
        jax.vmap(lambda R, p, x: gas.gas_mass(R, p, x, medium))(tr.R, tr.p_b, tr.gas_state)
    )


def test_air_mass_is_conserved():
    """Through the violent first collapse (p_b ~ 1e8 Pa, 5000 K) and two rebounds."""
    gas = VaporDiffusion(n_points=16)
    b = _laser(gas)
    ts = np.linspace(0, 150e-6, 151)
    tr = _run(b, 150e-6, ts, rtol=1e-8, atol=1e-11)
    assert tr.ok
    m = _air_mass(gas, tr, b.medium)
    m0 = (P0 + 2 * S / R_EQ) * R_EQ**3 * 4 * math.pi / 3 / (float(gas.gas_constant) * 298.15)
    # the air of the bubble at rest at R_eq, to the quadrature's error on the stretched grid
    assert m[0] == pytest.approx(m0, rel=1e-5)
    assert np.max(np.abs(m / m[0] - 1)) < 1e-8  # measured 3e-10 at rtol 1e-8
    T = np.asarray(tr.T)
    assert T.max() > 1500  # the collapse the conservation is tested through


def test_wall_flux_air_drift_falls_with_the_grid():
    """The wall-flux pressure (IMR's) on the uniform grid loses air in the condensing
    collapse; refining the grid reduces the loss."""
    ts = np.linspace(0, 60e-6, 61)
    drift = []
    for N in (25, 50):
        gas = VaporDiffusion(n_points=N, stretching=0.0, pressure="wall-flux")
        b = _laser(gas)
        tr = _run(b, 60e-6, ts, rtol=1e-7, atol=1e-10)
        assert tr.ok
        m = _air_mass(gas, tr, b.medium)
        drift.append(abs(m[-1] / m[0] - 1))
    assert drift[0] > 0.3  # measured 0.98 at N = 25 (docs/mass_transfer.md)
    assert drift[1] < 0.75 * drift[0]


def test_rest_radius_is_the_static_balance_of_air_and_saturated_vapour():
    """At rest the air is back at T_inf with its initial mass and the vapour saturated:
    p_g,eq (R_eq/R_f)^3 + p_v = P0 + 2S/R_f (the gel is stress-free only at R_eq; a Newtonian
    liquid keeps the balance exact)."""
    R_eq = 40e-6
    b = laser_bubble(250e-6, R_eq, imrax.Newtonian(0.2), vapor="diffusion", n_points=12)
    tr = imrax.simulate(b, 400e-6, n_save=11, solver="Rodas5P")
    assert tr.ok
    lo = vapor_rest_radius(R_eq, PV, P0, S)
    assert float(tr.R[-1]) == pytest.approx(lo, rel=1e-5)
    k = np.asarray(b.gas.mass_fraction(tr.gas_state[-1], tr.p_b[-1], b.medium))
    k_w = 1 / (1 + (461.5 / 287.0) * (float(tr.p_b[-1]) / PV - 1))
    np.testing.assert_allclose(k, k_w, rtol=2e-3)  # uniform and saturated


@pytest.mark.slow  # ~1.5 min: three grids through the first collapse and rebound
def test_grid_convergence_second_order():
    """The scheme is second order; on grids that resolve the diffusion layer (N >= 25 at
    the default stretching) the observed order is 2.7-2.8 (pre-asymptotic: N = 12 and 24
    give 1.3, the layer not yet resolved)."""
    ts = np.array([40e-6, 60e-6])
    R = []
    for N in (25, 50, 100):
        tr = _run(_laser(VaporDiffusion(n_points=N)), 60e-6, ts, rtol=1e-9, atol=1e-12)
        assert tr.ok
        R.append(np.asarray(tr.R))
    e1, e2 = np.abs(R[0] - R[1]), np.abs(R[1] - R[2])
    order = np.log2(e1 / e2)
    assert np.all((order > 1.8) & (order < 3.5)), order
    assert np.all(e2 < 1e-3 * R_MAX)  # N = 50 within 0.1 % of R_max of N = 100


def test_initial_state_and_bad_arguments():
    gas = VaporDiffusion(n_points=6)
    b = _laser(gas)
    R, Rd, p = b.initial.state(b.R0, b.medium)
    assert float(p) == pytest.approx((P0 + 2 * S / R_EQ) * (R_EQ / R_MAX) ** 3 + PV, rel=1e-12)
    x0 = np.asarray(b.initial_state())[3:]
    k_w = 287.0 * PV / (287.0 * PV + 461.5 * (float(p) - PV))
    np.testing.assert_allclose(x0[:6], 0.0)
    np.testing.assert_allclose(x0[6:], k_w, rtol=2e-3)
    assert x0[6] > 0.9  # the bubble at R_max is mostly vapour
    assert float(saturation_vapor_pressure(298.15)) == pytest.approx(PV, rel=1e-14)
    with pytest.raises(ValueError, match="n_points"):
        VaporDiffusion(n_points=2)
    with pytest.raises(ValueError, match="pressure"):
        VaporDiffusion(pressure="exact")
    with pytest.raises(ValueError, match="stretching"):
        VaporDiffusion(stretching=-1.0)
    with pytest.raises(ValueError, match="diffusivity"):
        VaporDiffusion(diffusivity=-1e-6)
    with pytest.raises(ValueError, match="brings its own gas"):
        laser_bubble(R_MAX, R_EQ, GEL, vapor="diffusion", gas="polytropic")
    with pytest.raises(ValueError, match="vapor='diffusion'"):
        laser_bubble(R_MAX, R_EQ, GEL, vapor=True, gas=gas)
