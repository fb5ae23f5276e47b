"""Keller-Miksis in a Tait liquid's enthalpy and Gilmore's equation (issue 33): against an
independent SciPy integration of the same equations, and their low-Mach limits (Keller-Miksis
at second order in 1/c, Rayleigh-Plesset at first order)."""

import equinox as eqx
import numpy as np
import pytest
from scipy_reference import solve_reference

import imrax
from imrax.presets import TABLE_I

_WALLS = {
    ("km-enthalpy", "advanced"): imrax.KellerMiksisEnthalpy(),
    ("km-enthalpy", "imr"): imrax.KellerMiksisEnthalpy(convention="imr"),
    ("gilmore", "gilmore"): imrax.Gilmore(),
    ("gilmore", "imr"): imrax.Gilmore(convention="imr"),
}


# ~40 s each (a compile and a Radau solve): the IMRv2 conventions run with -m slow
@pytest.mark.parametrize(
    "wall,convention",
    [
        pytest.param(*k, id="-".join(k), marks=pytest.mark.slow if k[1] == "imr" else ())
        for k in _WALLS
    ],
)
def test_enthalpy_walls_match_the_scipy_reference(wall, convention):
    """0.3 % agarose (QLKV), polytropic gas, the paper's -24 MPa pulse (the far field's Tait
    enthalpy matters): R_max, its time, the collapse time and R(t) through the first collapse
    against the SciPy Radau solve of the same equations (tests/scipy_reference, written
    independently), for each convention; and the wall equation matters (R_max moves from
    the pressure-form Keller-Miksis's)."""
    G, a, mu, R0 = TABLE_I[("agarose-0.3", "qlkv")]
    b = eqx.tree_at(
        lambda b: b.wall,
        imrax.preset("agarose-0.3-qlkv", gas="polytropic"),
        _WALLS[wall, convention],
    )
    ref = solve_reference(
        30e-6,
        gas="polytropic",
        wall=wall,
        convention="imr" if convention == "imr" else "advanced",
        method="Radau",
        rtol=1e-9,
        atol=1e-11,
        G=G,
        alpha=a,
        mu=mu,
        R0=R0,
    )
    assert ref["success"], ref["message"]
    tr = imrax.simulate(b, 30e-6, ts=ref["t"], rtol=1e-8, atol=1e-8)
    assert bool(tr.ok), tr.message
    s = tr.summary()
    assert abs(s["R_max_m"] / ref["R_max"] - 1) < 1e-6
    assert abs(s["t_Rmax_s"] / ref["t_Rmax"] - 1) < 1e-5
    assert abs(s["t_collapse_s"] / ref["t_collapse"] - 1) < 1e-6
    upto = ref["t"] < ref["t_collapse"]
    err = np.abs(np.asarray(tr.R)[upto] - ref["R"][upto])
    assert np.max(err) < 1e-5 * ref["R_max"]
    km = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    R_max_km = imrax.simulate(km, 30e-6, n_save=301, rtol=1e-8, atol=1e-8).summary()["R_max_m"]
    assert abs(s["R_max_m"] / R_max_km - 1) > 1e-3


_R0 = 50e-6
_TS = np.linspace(0.0, 40e-6, 801)
_SPEEDS = (1484.0, 4 * 1484.0, 16 * 1484.0)


def _free_collapse(wall):
    """R(t) [m] of a bubble released at rest at 3 R0 (NH gel, polytropic gas, no forcing:
    through the first collapse, to R_min ~ 0.46 R0, and the rebound) at each sound speed of
    `_SPEEDS` (the Tait constant B follows c, so the liquid's stiffness does too)."""
    b = imrax.Bubble(
        R0=_R0,
        gel=imrax.NeoHookean(5e3, 0.05),
        gas=imrax.Polytropic(),
        forcing=imrax.NoForcing(),
        wall=wall,
        initial=imrax.FreeOscillation(3 * _R0),
    )
    out = []
    for c in _SPEEDS:
        tr = imrax.simulate(
            imrax.with_parameters(b, sound_speed=c), 40e-6, ts=_TS, rtol=1e-10, atol=1e-12
        )
        assert bool(tr.ok), tr.message
        out.append(np.asarray(tr.R))
    return np.array(out)


@pytest.fixture(scope="module")
def pressure_walls():
    return {
        "km": _free_collapse(imrax.KellerMiksis()),
        "rp": _free_collapse(imrax.RayleighPlesset()),
    }


@pytest.mark.parametrize("wall", ["km-enthalpy", "gilmore"])
def test_low_mach_limit(wall, pressure_walls):
    """As c grows (x4 each step) the enthalpy form and Gilmore approach Keller-Miksis at
    second order (the difference falls ~16x; measured 13-24x) and Rayleigh-Plesset at
    first order (~4x; measured 3.2-3.8x), over the whole record; at water's c they differ
    from Keller-Miksis (max |dR| / R(0) 7e-5 and 3e-4 measured) much less than from
    Rayleigh-Plesset (9e-2)."""
    X = _free_collapse(_WALLS[wall, "advanced" if wall == "km-enthalpy" else "gilmore"])
    scale = 3 * _R0
    to_km = np.max(np.abs(X - pressure_walls["km"]), axis=1) / scale
    to_rp = np.max(np.abs(X - pressure_walls["rp"]), axis=1) / scale
    assert to_km[0] > 1e-5  # the form matters at water's sound speed
    assert np.all(to_km < 0.01 * to_rp)
    assert np.all(to_km[:-1] / to_km[1:] > 10)  # second order
    assert np.all((2.5 < to_rp[:-1] / to_rp[1:]) & (to_rp[:-1] / to_rp[1:] < 6))  # first order


def test_tait_liquid_and_names():
    """The Tait liquid's enthalpy is the integral of 1/rho (trapezoid, 1e-8), its default B
    gives the medium's sound speed at P0, the walls are scene names, and a bad constant or
    convention is refused by name."""
    from imrax._components import wall_of

    med = imrax.Medium()
    w = imrax.Gilmore()
    P0 = float(med.ambient_pressure)
    p = np.linspace(P0, 50e6, 20001)
    rho = np.asarray(w.density(p, med))
    h_trap = np.concatenate([[0.0], np.cumsum(0.5 * (1 / rho[1:] + 1 / rho[:-1]) * np.diff(p))])
    np.testing.assert_allclose(np.asarray(w.enthalpy(p, med))[1:], h_trap[1:], rtol=1e-8)
    assert abs(float(w.sound_speed(P0, med)) / float(med.sound_speed) - 1) < 1e-12
    assert float(w.density(P0, med)) == pytest.approx(float(med.density), rel=1e-14)
    n, B = w.tait_constants(med)
    assert abs(float(B) - 3.07e8) < 1e6  # 998.2 * 1484^2 / 7.15 - P0
    assert isinstance(wall_of("gilmore"), imrax.Gilmore)
    assert wall_of("gilmore-imr").convention == "imr"
    assert isinstance(wall_of("km-enthalpy"), imrax.KellerMiksisEnthalpy)
    assert wall_of("km-enthalpy-imr").convention == "imr"
    with pytest.raises(ValueError, match="tait_pressure"):
        imrax.Gilmore(tait_pressure=-1.0)
    with pytest.raises(ValueError, match="tait_exponent"):
        imrax.KellerMiksisEnthalpy(tait_exponent=1.0)
    with pytest.raises(ValueError, match="convention"):
        imrax.Gilmore(convention="advanced")
