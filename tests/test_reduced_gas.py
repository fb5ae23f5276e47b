"""The reduced-order gas (lumped wall heat flux): limits, invariants, and its measured error
against the full energy equation."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import imrax
from imrax.gas import transfer_coefficient

T_END = 40e-6
TS = jnp.linspace(0.0, T_END, 2001)
KW = dict(ts=TS, solver="Rodas5P", rtol=1e-8, atol=1e-10)


def _with_gas(name, gas):
    return eqx.tree_at(lambda b: b.gas, imrax.preset(name), gas)


def _err(tr, ref):
    """max |R - R_ref| / R_max on the common grid (the benchmark's R error)."""
    return float(
        np.nanmax(np.abs(np.asarray(tr.R) - np.asarray(ref.R))) / float(ref.max_radius()[0])
    )


def test_transfer_coefficient_limits():
    # Low Peclet: parabolic profile, beta -> 5; high Peclet: thin layer, beta ~ sqrt(Pe/2).
    assert transfer_coefficient(1e-6) == pytest.approx(5.0, rel=1e-6)
    assert transfer_coefficient(1e-3) == pytest.approx(5.0, rel=1e-4)
    for pe in (1e4, 1e6):
        assert transfer_coefficient(pe) == pytest.approx(np.sqrt(pe / 2) + 2.0, rel=1e-3)
    pe = np.logspace(-2, 5, 30)
    assert np.all(np.diff(transfer_coefficient(pe)) > 0)  # monotone in between
    with pytest.raises(ValueError, match="peclet"):
        transfer_coefficient(-1.0)


def test_negative_coefficient_is_rejected():
    with pytest.raises(ValueError, match="heat_transfer_coefficient"):
        imrax.ReducedHeatTransfer(heat_transfer_coefficient=-1.0)


@pytest.fixture(scope="module")
def scene03():
    return {
        "energy": imrax.simulate(imrax.preset("agarose-0.3-qlkv"), T_END, **KW),
        "polytropic": imrax.simulate(
            imrax.preset("agarose-0.3-qlkv", gas="polytropic"), T_END, **KW
        ),
        "isothermal": imrax.simulate(
            imrax.preset("agarose-0.3-qlkv", gas="isothermal"), T_END, **KW
        ),
        "reduced": imrax.simulate(imrax.preset("agarose-0.3-qlkv", gas="reduced"), T_END, **KW),
    }


def test_zero_transfer_is_adiabatic_polytropic(scene03):
    tr = imrax.simulate(
        _with_gas("agarose-0.3-qlkv", imrax.ReducedHeatTransfer(heat_transfer_coefficient=0.0)),
        T_END,
        **KW,
    )
    assert _err(tr, scene03["polytropic"]) < 1e-7
    np.testing.assert_allclose(np.asarray(tr.p_b), np.asarray(scene03["polytropic"].p_b), rtol=1e-5)


def test_infinite_transfer_is_isothermal(scene03):
    tr = imrax.simulate(
        _with_gas("agarose-0.3-qlkv", imrax.ReducedHeatTransfer(heat_transfer_coefficient=1e5)),
        T_END,
        **KW,
    )
    assert _err(tr, scene03["isothermal"]) < 1e-5
    assert float(np.nanmax(np.abs(np.asarray(tr.T) - 298.15))) < 20.0


def test_mean_temperature_is_the_ideal_gas_law(scene03):
    """The extra state integrates d ln T/dt = d ln p/dt + 3 Rdot/R; at fixed gas mass it must
    stay equal to T_inf p R^3 / (p_0 R_0^3) along the whole run."""
    tr = scene03["reduced"]
    b = tr.bubble
    p0 = float(b.medium.ambient_pressure + 2 * b.medium.surface_tension / b.R0)
    T_law = 298.15 * np.asarray(tr.p_b) * np.asarray(tr.R) ** 3 / (p0 * float(b.R0) ** 3)
    np.testing.assert_allclose(np.asarray(tr.T)[:, 0], T_law, rtol=1e-6)
    # Around the collapse (same number of save times: no recompilation) the gas heats up.
    t_c = float(tr.first_collapse()[1])
    near = imrax.simulate(b, T_END, **{**KW, "ts": jnp.linspace(t_c - 2e-9, t_c + 2e-9, 2001)})
    assert float(np.max(np.asarray(near.T))) > 1000.0


def test_reduced_error_against_energy_equation_03(scene03):
    """0.3 % gel: measured R error vs the full energy equation (N = 25). The reduced model
    sits far below both polytropic limits (measured: 3.4e-5 vs 1.5e-3 isothermal and 8.6e-2
    adiabatic)."""
    ref = scene03["energy"]
    e_red = _err(scene03["reduced"], ref)
    e_iso = _err(scene03["isothermal"], ref)
    e_poly = _err(scene03["polytropic"], ref)
    assert e_red < 2e-4
    assert e_red < 0.2 * e_iso < 0.2 * e_poly
    # Collapse time to 1 ns, R_max to 1e-6.
    assert (
        abs(float(scene03["reduced"].first_collapse()[1]) - float(ref.first_collapse()[1])) < 1e-9
    )
    assert float(scene03["reduced"].max_radius()[0]) == pytest.approx(
        float(ref.max_radius()[0]), rel=1e-6
    )


@pytest.mark.slow
def test_reduced_error_against_energy_equation_10():
    """1 % gel (measured: 3.7e-4 vs 2.5e-3 isothermal and 3.3e-2 adiabatic)."""
    ref = imrax.simulate(imrax.preset("agarose-1.0-qlkv"), T_END, **KW)
    red = imrax.simulate(imrax.preset("agarose-1.0-qlkv", gas="reduced"), T_END, **KW)
    iso = imrax.simulate(imrax.preset("agarose-1.0-qlkv", gas="isothermal"), T_END, **KW)
    assert _err(red, ref) < 1e-3
    assert _err(red, ref) < 0.3 * _err(iso, ref)
