"""Sanity checks of the independent SciPy reference solver (`tests/scipy_reference.py`).

These tests check the reference against analytic results only (no imrax import), so
that it can in turn be trusted as a cross-check of imrax.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from scipy_reference import (  # noqa: E402
    DEFAULTS,
    elastic_stress_integral,
    pulse,
    pulse_rate,
    solve_reference,
    temperature_from_kirchhoff,
)

GEL_03_QLKV = dict(G=440.0, alpha=0.015, mu=0.079, R0=0.21e-6)
GEL_1_QLKV = dict(G=7.5e3, alpha=0.028, mu=0.15, R0=1.3e-6)


def _downward_crossing_times(t, x):
    """Times where the sampled signal `x` crosses zero from above (linear interpolation)."""
    i = np.nonzero((x[:-1] > 0.0) & (x[1:] <= 0.0))[0]
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])


# ---------------------------------------------------------------------------------------
# Component checks
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [0.0, 0.015, 0.3])
def test_elastic_integral_zero_at_R0_and_derivative(alpha):
    """J_E(R0) = 0, dJ_E/dR matches central differences, slope at R0 is -4G/R0."""
    R0, G = 1e-6, 1e4
    J, dJ = elastic_stress_integral(R0, R0, G, alpha)
    assert abs(J) < 1e-12 * G
    # Linearisation J_E ~ -4 G (R - R0)/R0 holds for every alpha.
    assert dJ == pytest.approx(-4.0 * G / R0, rel=1e-12)
    for R in (0.3 * R0, 2.0 * R0, 50.0 * R0):
        h = 1e-6 * R
        fd = (
            elastic_stress_integral(R + h, R0, G, alpha)[0]
            - elastic_stress_integral(R - h, R0, G, alpha)[0]
        ) / (2 * h)
        assert elastic_stress_integral(R, R0, G, alpha)[1] == pytest.approx(fd, rel=1e-6)


def test_pulse_shape_and_rate():
    """Pulse peaks at p_A at t = d, vanishes outside [0, 2d], and its rate matches FD."""
    omega, n = 2 * math.pi * 1e6, 3.7
    d = math.pi / omega
    args = (-24e6, omega, d, n)
    assert pulse(d, *args) == pytest.approx(-24e6)
    assert pulse(0.0, *args) == 0.0 and pulse(2 * d + 1e-12, *args) == 0.0
    assert np.isfinite(pulse(np.nextafter(0.0, 1.0), *args))
    t = np.linspace(0.05e-6, 0.95e-6, 7)
    h = 1e-12
    fd = (pulse(t + h, *args) - pulse(t - h, *args)) / (2 * h)
    np.testing.assert_allclose(pulse_rate(t, *args), fd, rtol=1e-6, atol=1e3)


def test_kirchhoff_inverse():
    """T(tau) inverts tau(T) = A/2 (T^2 - T_inf^2) + B (T - T_inf)."""
    A, B, T_inf = DEFAULTS["A"], DEFAULTS["B"], DEFAULTS["T_inf"]
    T = np.array([50.0, 298.15, 1e3, 3e4])
    tau = 0.5 * A * (T**2 - T_inf**2) + B * (T - T_inf)
    np.testing.assert_allclose(temperature_from_kirchhoff(tau, A, B, T_inf), T, rtol=1e-12)


# ---------------------------------------------------------------------------------------
# (1) Equilibrium
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("gas", ["energy", "polytropic", "isothermal"])
@pytest.mark.parametrize("wall", ["km", "rp"])
def test_equilibrium_without_forcing(gas, wall):
    """Unforced bubble starting in equilibrium stays at R0 (to 1e-10 relative) and T_inf."""
    params = dict(GEL_1_QLKV)
    out = solve_reference(
        20e-6, gas=gas, wall=wall, forcing="none", t_eval=np.linspace(0, 20e-6, 201), **params
    )
    assert out["success"], out["message"]
    R0 = params["R0"]
    assert np.max(np.abs(out["R"] / R0 - 1.0)) < 1e-10
    p_b0 = DEFAULTS["P0"] + 2 * DEFAULTS["S"] / R0
    assert np.max(np.abs(out["p_b"] / p_b0 - 1.0)) < 1e-9
    if gas == "energy":
        assert np.max(np.abs(out["T"] / DEFAULTS["T_inf"] - 1.0)) < 1e-9


# ---------------------------------------------------------------------------------------
# (2) Linear natural frequency and the Rayleigh collapse
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "gas, G, alpha",
    [
        ("polytropic", 0.0, 0.0),
        ("polytropic", 2e4, 0.0),
        ("polytropic", 2e4, 0.1),
        ("isothermal", 5e3, 0.02),
    ],
)
def test_linear_natural_frequency(gas, G, alpha):
    r"""Small free oscillations of an inviscid bubble (Rayleigh-Plesset wall).

    Linearising $R = R_0(1+\epsilon)$ in $R\ddot R + \tfrac32\dot R^2 = (p_w - P_0)/\rho$
    with $p_b = p_{b0}(R_0/R)^{3k}$, $p_{b0} = P_0 + 2S/R_0$, and $J_E \approx -4G\epsilon$
    (for every alpha) gives
    $\omega_0^2 = [3k p_{b0} - 2S/R_0 + 4G]/(\rho R_0^2)$. The amplitude is 1e-4, so the
    nonlinear frequency shift (O(eps^2)) is far below the 1e-3 tolerance.
    """
    R0 = 10e-6
    P0, S, rho, kappa = DEFAULTS["P0"], DEFAULTS["S"], DEFAULTS["rho"], DEFAULTS["kappa"]
    k = kappa if gas == "polytropic" else 1.0
    omega0 = math.sqrt((3 * k * (P0 + 2 * S / R0) - 2 * S / R0 + 4 * G) / (rho * R0**2))
    period = 2 * math.pi / omega0
    t_end = 8.25 * period
    t = np.linspace(0.0, t_end, 16001)
    out = solve_reference(
        t_end,
        gas=gas,
        wall="rp",
        forcing="none",
        R0=R0,
        R_init=R0 * (1 + 1e-4),
        G=G,
        alpha=alpha,
        mu=0.0,
        t_eval=t,
    )
    assert out["success"], out["message"]
    crossings = _downward_crossing_times(t, out["R"] - R0)
    assert len(crossings) == 8
    measured = (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    assert measured == pytest.approx(period, rel=1e-3)
    # The first minimum after the largest maximum sits half a period later.
    assert out["t_collapse"] - out["t_Rmax"] == pytest.approx(0.5 * period, rel=1e-3)


def test_rayleigh_collapse_time():
    r"""A nearly empty, inviscid, tension-free cavity collapses in $0.914681\,R\sqrt{\rho/P_0}$.

    Adiabatic gas ($k = \kappa$), Rayleigh-Plesset wall, R_init = 10 R0: the gas
    pressure at the start is $10^{-4.2} P_0$ and only cushions the very end of the
    collapse (the relative shift of the collapse time is below 1e-4).
    """
    R0, R_init = 1e-6, 10e-6
    P0, rho = DEFAULTS["P0"], DEFAULTS["rho"]
    t_rayleigh = 0.914681 * R_init * math.sqrt(rho / P0)
    out = solve_reference(
        1.2 * t_rayleigh,
        gas="polytropic",
        wall="rp",
        forcing="none",
        S=0.0,
        R0=R0,
        R_init=R_init,
        rtol=1e-8,
        atol=1e-10,
    )
    assert out["success"], out["message"]
    assert out["R_max"] == pytest.approx(R_init, rel=1e-12)
    assert out["t_collapse"] == pytest.approx(t_rayleigh, rel=1e-3)


# ---------------------------------------------------------------------------------------
# Internal consistency of the options
# ---------------------------------------------------------------------------------------


def test_scaled_and_raw_si_agree_polytropic():
    """The scaled and raw-SI integrations of the same (forced) polytropic run agree."""
    kw = dict(
        gas="polytropic", t_eval=np.linspace(0, 12e-6, 401), rtol=1e-10, atol=1e-12, **GEL_1_QLKV
    )
    a = solve_reference(12e-6, scaled=True, **kw)
    b = solve_reference(12e-6, scaled=False, **{**kw, "atol": 1e-16})
    assert a["success"] and b["success"]
    np.testing.assert_allclose(b["R"], a["R"], rtol=1e-6)
    assert b["R_max"] == pytest.approx(a["R_max"], rel=1e-7)


def test_keller_miksis_tends_to_rayleigh_plesset():
    """Keller-Miksis with a huge sound speed reproduces Rayleigh-Plesset."""
    kw = dict(gas="polytropic", t_eval=np.linspace(0, 12e-6, 401), **GEL_1_QLKV)
    rp = solve_reference(12e-6, wall="rp", **kw)
    km = solve_reference(12e-6, wall="km", c=1e9, **kw)
    np.testing.assert_allclose(km["R"], rp["R"], rtol=1e-5)


def test_bad_options_raise():
    with pytest.raises(ValueError, match="gas"):
        solve_reference(1e-6, gas="vdw")
    with pytest.raises(TypeError, match="unknown"):
        solve_reference(1e-6, Ca=3.0)


# ---------------------------------------------------------------------------------------
# (3) The paper's cases (Mancia et al. 2021, Table I, QLKV)
# ---------------------------------------------------------------------------------------


PAPER_CASES = pytest.mark.parametrize(
    "params, ratio_range",
    [(GEL_03_QLKV, (500.0, 900.0)), (GEL_1_QLKV, (60.0, 120.0))],
    ids=["0.3pct_qlkv", "1pct_qlkv"],
)


@PAPER_CASES
def test_paper_cases(params, ratio_range):
    """The histotripsy pulse grows the bubble to ~1e-4 m, then it collapses and rebounds."""
    out = solve_reference(40e-6, gas="energy", n_points=25, rtol=1e-8, atol=1e-10, **params)
    assert out["success"], out["message"]
    ratio = out["R_max"] / params["R0"]
    assert ratio_range[0] < ratio < ratio_range[1]
    assert 1e-6 < out["t_Rmax"] < out["t_collapse"] < 40e-6
    assert np.nanmin(out["T"]) > 0.0


@pytest.mark.slow
@PAPER_CASES
def test_paper_cases_tolerance_and_convention(params, ratio_range):
    """Tighter tolerance changes R_max/t_collapse by < 1e-7; the two far-field
    conventions agree to O(1/c) (here: 1e-2 relative) at R_max."""
    kw = dict(gas="energy", n_points=25, **params)
    loose = solve_reference(40e-6, rtol=1e-8, atol=1e-10, **kw)
    tight = solve_reference(40e-6, rtol=1e-10, atol=1e-12, **kw)
    imr = solve_reference(40e-6, convention="imr", rtol=1e-8, atol=1e-10, **kw)
    assert loose["success"] and tight["success"] and imr["success"]
    assert loose["R_max"] == pytest.approx(tight["R_max"], rel=1e-7)
    assert loose["t_collapse"] == pytest.approx(tight["t_collapse"], rel=1e-7)
    assert imr["R_max"] == pytest.approx(tight["R_max"], rel=1e-2)
