"""The wall-speed guard: a Rayleigh-Plesset wall at or past the sound speed stops the solve with
`RESULTS.supersonic_wall` instead of reporting success.

The bug it fixes: Rayleigh-Plesset + polytropic gas + Tsit5 (or Rodas5P) on the 0.3 % gel's
histotripsy scene returned `successful` with R_min ~0.5 nm (R_min/R0 ~ 2e-3) and |Rdot| ~ 5e8
m/s at the first collapse; the Keller-Miksis denominator guard never fires for RP (its
denominator is R)."""

import jax.numpy as jnp
import numpy as np
import pytest

import imrax

C = 1484.0


def _state(b, R, Rdot):
    head = jnp.array([jnp.log(R / b.R0), Rdot / b.scales.velocity, 0.0])
    return jnp.concatenate([head, b.gas.initial_extra(b.medium)])


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rp_guard_fires_at_the_sound_speed_both_ways(sign):
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic", wall="rp")
    assert not bool(b.guards(_state(b, b.R0, sign * 0.99 * C))["supersonic_wall"])
    assert bool(b.guards(_state(b, b.R0, sign * 1.01 * C))["supersonic_wall"])
    # It follows the medium's sound speed, a leaf.
    slow = imrax.with_parameters(b, sound_speed=500.0)
    assert bool(slow.guards(_state(slow, slow.R0, sign * 600.0))["supersonic_wall"])


def test_km_supersonic_collapse_is_still_integrable():
    """The Keller-Miksis wall keeps its own (denominator) guard only: Rdot = -3c is fine."""
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    assert not bool(b.guards(_state(b, 100 * b.R0, -3 * C))["supersonic_wall"])


def test_rp_polytropic_tsit5_collapse_reports_supersonic_wall():
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic", wall="rp")
    tr = imrax.simulate(b, 40e-6, n_save=801, solver="Tsit5")
    assert tr.result == imrax.RESULTS.supersonic_wall
    assert not bool(tr.ok)
    # It stops at the first collapse (after the growth, R_max at ~12 us), not before ...
    t_Rmax = float(tr.max_radius()[1])
    assert 5e-6 < t_Rmax < float(tr.t_final) < 40e-6
    # ... and everything it returns is physical: subsonic, R >= R_min of a sane collapse.
    Rd = np.asarray(tr.Rdot)
    assert np.nanmax(np.abs(Rd)) < C
    assert np.all(np.isnan(np.asarray(tr.R)[np.asarray(tr.t) > float(tr.t_final)]))


def test_rp_growth_is_unaffected_and_its_collapse_is_flagged():
    """The guard is not a numerical artefact: unguarded, RP collapses these scenes at
    2.8e5 m/s (1 % gel, energy gas, Rodas5P; measured with the guard disabled), far past any
    meaning. Its growth phase stays valid and subsonic; Keller-Miksis integrates the same
    collapse, its radiation damping keeping the wall physical."""
    b = imrax.preset("agarose-1.0-qlkv", gas="reduced", wall="rp")
    kw = dict(n_save=201, solver="Rodas5P", rtol=1e-6, atol=1e-8)
    grow = imrax.simulate(b, 10e-6, **kw)
    assert bool(grow.ok), grow.message
    assert float(np.max(np.abs(np.asarray(grow.Rdot)))) < 0.2 * C
    full = imrax.simulate(b, 20e-6, **kw)
    assert full.result == imrax.RESULTS.supersonic_wall
    assert float(grow.t[-1]) < float(full.t_final) < 20e-6
    km = imrax.simulate(imrax.preset("agarose-1.0-qlkv", gas="reduced"), 20e-6, **kw)
    assert bool(km.ok), km.message


def test_max_mach_none_integrates_the_analytic_rayleigh_collapse():
    """`max_mach=None` restores the bare model: the empty-cavity Rayleigh collapse (whose
    wall speed diverges) is integrated through, at t_c = 0.914681 R_max sqrt(rho/P0)."""
    Rmax, rho, P0 = 100e-6, 998.2, 101325.0
    tc = 0.914681 * Rmax * np.sqrt(rho / P0)
    kw = dict(
        R0=Rmax / 100,
        medium=imrax.Medium(surface_tension=0.0),
        gel=imrax.Newtonian(0.0),
        gas=imrax.Polytropic(),
        forcing=imrax.NoForcing(),
        initial=imrax.FreeOscillation(Rmax),
    )
    run = lambda wall: imrax.simulate(
        imrax.Bubble(wall=wall, **kw),
        1.05 * tc,
        n_save=801,
        solver="Rodas5P",
        rtol=1e-9,
        atol=1e-11,
    )
    bare = run(imrax.RayleighPlesset(max_mach=None))
    assert bool(bare.ok), bare.message
    assert abs(float(bare.first_collapse()[1]) / tc - 1) < 1e-3
    assert run(imrax.RayleighPlesset()).result == imrax.RESULTS.supersonic_wall
