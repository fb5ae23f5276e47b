"""The laser-induced cavitation scene (`model.md` section 9), `imrax.scenes`, and the joint
fit of `imrax.rheometry.laser` on synthetic laser records made by imrax.

Physics checked: the initial state of section 9; the rest radius is R_eq (isothermal gas)
or the root of the static balance with vapour; Rayleigh's collapse time of an empty cavity
with and without a constant vapour pressure; the vapour is a constant partial pressure
(the gas part alone follows the polytropic law); a synthetic record is recovered.
"""

import math

import numpy as np
import pytest
from scipy_reference import vapor_rest_radius

import imrax
from imrax.rheometry import engine, events, from_arrays, laser, problem
from imrax.scenes import (
    WithVapor,
    laser_bubble,
    rayleigh_collapse_time,
    saturation_vapor_pressure,
)

P0, S, RHO = 101325.0, 0.056, 998.2


def test_saturation_vapor_pressure_formula():
    # model.md section 1: 1.17e11 exp(-5200/T) Pa; 3.1168 kPa at 25 C (the value the pIMR
    # code of Zhu et al. uses, 3116.7757 Pa, is reproduced to 1e-6).
    assert float(saturation_vapor_pressure(298.15)) == pytest.approx(3116.7757, rel=1e-6)
    assert float(saturation_vapor_pressure(373.15)) == pytest.approx(
        1.17e11 * math.exp(-5200 / 373.15), rel=1e-14
    )


def test_laser_scene_takes_every_gas_name_of_the_presets():
    """One name-to-component table: `imrax.preset("laser-pa", gas="reduced")` builds the
    reduced gas as `imrax.preset("agarose-0.3-qlkv", gas="reduced")` does (it raised
    before), with and without vapour; an unknown name is refused with the valid ones."""
    b = imrax.preset("laser-pa", gas="reduced")
    assert isinstance(b.gas, imrax.ReducedHeatTransfer)
    assert type(b.gas) is type(imrax.preset("agarose-0.3-qlkv", gas="reduced").gas)
    v = imrax.scenes.preset("laser-pa", gas="reduced", vapor=True)
    assert isinstance(v.gas, WithVapor) and isinstance(v.gas.gas, imrax.ReducedHeatTransfer)
    assert imrax.scenes.WithVapor is imrax.gas.WithVapor
    with pytest.raises(ValueError, match="'energy', 'reduced', 'polytropic', 'isothermal'"):
        imrax.preset("laser-pa", gas="ideal")


@pytest.mark.parametrize("vapor", [False, True, 2000.0])
def test_initial_state_is_section_9(vapor):
    R_max, R_eq = 300e-6, 30e-6
    b = laser_bubble(R_max, R_eq, imrax.NeoHookean(2e3, 0.1), vapor=vapor, gas="isothermal")
    pv = {False: 0.0, True: 3116.7757, 2000.0: 2000.0}[vapor]
    R, Rd, p = b.initial.state(b.R0, b.medium)
    assert float(R) == R_max and float(Rd) == 0.0
    p_expected = (P0 + 2 * S / R_eq) * (R_eq / R_max) ** 3 + pv
    assert float(p) == pytest.approx(p_expected, rel=1e-6)
    assert float(b.R0) == R_eq
    assert isinstance(b.forcing, imrax.NoForcing)
    assert isinstance(b.gas, WithVapor) == bool(vapor)
    # the gel starts stretched by R_max / R_eq: J_E is that of the stretched state
    assert float(b.gel.elastic_integral(R, b.R0)) < 0


def test_isothermal_bubble_comes_to_rest_at_R_eq():
    # gas p R^3 = (P0 + 2S/R_eq) R_eq^3 and J_E(R_eq) = 0: the only rest state is R_eq.
    R_eq = 40e-6
    b = laser_bubble(300e-6, R_eq, imrax.NeoHookean(3e3, 0.3), gas="isothermal")
    tr = imrax.simulate(b, 400e-6, n_save=11)
    assert tr.ok
    assert float(tr.R[-1]) == pytest.approx(R_eq, rel=1e-5)
    assert abs(float(tr.Rdot[-1])) < 1e-4


def test_vapor_rest_radius_solves_static_balance():
    # Newtonian liquid, isothermal gas + constant vapour: rest radius R_f is the root of
    # p_g,eq (R_eq/R_f)^3 + p_v = P0 + 2S/R_f with p_g,eq = P0 + 2S/R_eq.
    R_eq, pv = 40e-6, 3116.7757
    b = laser_bubble(300e-6, R_eq, imrax.Newtonian(0.3), vapor=True, gas="isothermal")
    tr = imrax.simulate(b, 400e-6, n_save=11)
    assert tr.ok
    lo = vapor_rest_radius(R_eq, pv, P0, S)
    assert float(tr.R[-1]) == pytest.approx(lo, rel=1e-5)
    assert float(tr.R[-1]) > R_eq * 1.005  # the vapour pushes it ~1 % above R_eq


@pytest.mark.parametrize("vapor", [False, True])
def test_rayleigh_collapse_time(vapor):
    # Inviscid, no surface tension, incompressible wall, almost no gas (R_max/R_eq = 200):
    # the first collapse is Rayleigh's, t = 0.91468 R_max sqrt(rho/(P0 - p_v)). A vapour
    # compressed with the gas would not give the (P0 - p_v) law.
    medium = imrax.Medium(surface_tension=0.0)
    R_max = 200e-6
    b = laser_bubble(
        R_max,
        R_max / 200,
        imrax.Newtonian(0.0),
        vapor=vapor,
        medium=medium,
        gas="isothermal",
        wall="rp",
    )
    pv = float(saturation_vapor_pressure(medium.temperature)) if vapor else 0.0
    t_R = float(rayleigh_collapse_time(R_max, medium, vapor_pressure=pv))
    tr = imrax.simulate(b, 1.05 * t_R, n_save=201, rtol=1e-8, atol=1e-10)
    _, tc = tr.first_collapse()
    assert float(tc) == pytest.approx(t_R, rel=2e-3)
    # and the vapour's effect (1.5 %) is resolved: the two laws differ by far more than that
    other = float(rayleigh_collapse_time(R_max, medium, vapor_pressure=3116.7757 - pv))
    assert abs(float(tc) - other) > 5 * 2e-3 * t_R


def test_vapor_is_a_constant_partial_pressure():
    # With the adiabatic polytropic gas, (p_b - p_v) R^{3k} is constant along the solution
    # (the gas part alone is compressed), while p_b R^{3k} is not.
    b = laser_bubble(300e-6, 30e-6, imrax.NeoHookean(2e3, 0.2), vapor=True, gas="polytropic")
    tr = imrax.simulate(b, 60e-6, n_save=301)
    assert tr.ok
    R, p = np.asarray(tr.R), np.asarray(tr.p_b)
    pv = float(saturation_vapor_pressure(298.15))
    inv = (p - pv) * R ** (3 * 1.4)
    np.testing.assert_allclose(inv, inv[0], rtol=1e-4)
    raw = p * R ** (3 * 1.4)
    assert raw.max() / raw.min() > 10.0


def test_frozen_vapor_initial_state():
    # vapor="frozen": the vapour of R_max is part of the gas (no WithVapor wrapper), so
    # p_b(0) holds it, and a bad `vapor` string is refused (no solve: a fast test).
    frozen = laser_bubble(
        300e-6, 30e-6, imrax.NeoHookean(2e3, 0.2), vapor="frozen", gas="polytropic"
    )
    assert not isinstance(frozen.gas, WithVapor)
    _, _, p0 = frozen.initial.state(frozen.R0, frozen.medium)
    assert float(p0) == pytest.approx((P0 + 2 * S / 30e-6) * 0.1**3 + 3116.7757, rel=1e-6)
    with pytest.raises(ValueError, match="frozen"):
        laser_bubble(300e-6, 30e-6, imrax.NeoHookean(2e3, 0.2), vapor="ice")


@pytest.mark.slow
def test_frozen_vapor_is_compressed_with_the_gas():
    # vapor="frozen": the vapour of R_max cannot condense; with the polytropic gas the whole
    # content follows p_b R^{3k} = const, and the rebound is larger than with either the
    # impervious gas alone or the constant (instantly condensing) vapour.
    args = (300e-6, 30e-6, imrax.NeoHookean(2e3, 0.2))
    frozen = laser_bubble(*args, vapor="frozen", gas="polytropic")
    assert not isinstance(frozen.gas, WithVapor)
    tr = imrax.simulate(frozen, 60e-6, n_save=1201)  # one n_save: one compilation
    R, p = np.asarray(tr.R), np.asarray(tr.p_b)
    inv = p * R ** (3 * 1.4)
    np.testing.assert_allclose(inv, inv[0], rtol=1e-4)
    assert float(p[0]) == pytest.approx((P0 + 2 * S / 30e-6) * 0.1**3 + 3116.7757, rel=1e-6)

    def rebound(b):
        t = imrax.simulate(b, 60e-6, n_save=1201)
        _, tc = t.first_collapse()
        after = np.asarray(t.t) > float(tc)
        return float(np.max(np.asarray(t.R)[after]))

    r_frozen = rebound(frozen)
    r_gas = rebound(laser_bubble(*args, gas="polytropic"))
    r_const = rebound(laser_bubble(*args, vapor=True, gas="polytropic"))
    assert r_frozen > 1.2 * r_gas and r_frozen > 1.2 * r_const
    with pytest.raises(ValueError, match="frozen"):
        laser_bubble(*args, vapor="ice")


def test_energy_equation_gas_with_vapor_runs_and_rests():
    b = laser_bubble(
        200e-6, 25e-6, imrax.NeoHookean(3e3, 0.2), vapor=True, gas="energy", n_points=8
    )
    tr = imrax.simulate(b, 200e-6, n_save=5)
    assert tr.ok and tr.T.shape == (5, 9)
    # the temperature relaxes to T_inf and the bubble to just above R_eq
    np.testing.assert_allclose(np.asarray(tr.T[-1]), 298.15, rtol=1e-3)
    assert 25e-6 < float(tr.R[-1]) < 25e-6 * 1.02


def test_presets_and_flat_names():
    b = imrax.preset("laser-pa", gas="isothermal", R0=35e-6, start_radius=310e-6)
    assert float(b.R0) == 35e-6 and float(b.initial.start_radius) == 310e-6
    names = imrax.parameter_names(b)
    assert names["start_radius"] == ("initial", "start_radius")
    same = imrax.scenes.preset("laser-pa", gas="isothermal", R0=35e-6, start_radius=310e-6)
    assert float(same.gel.shear_modulus) == float(b.gel.shear_modulus)
    q = imrax.preset("laser-pa-qlkv")
    assert isinstance(q.gel, imrax.QuadraticKelvinVoigt)
    with pytest.raises(ValueError, match="unknown laser scene"):
        imrax.preset("laser-xx")
    v = imrax.scenes.preset("laser-pa", vapor=True, gas="polytropic")
    assert float(v.gas.vapor_partial_pressure) == pytest.approx(3116.7757, rel=1e-6)


@pytest.mark.slow  # ~30 s: two laser solves with vapour and their gradient
def test_vapor_pressure_is_one_parameter():
    """`with_parameters(vapor_pressure=...)` moves the initial state's and the condensing
    vapour's pressure together: the same bubble as `laser_bubble(vapor=...)`; and its
    derivative is that of both (finite difference)."""
    import jax

    gel = imrax.NeoHookean(1e3, 0.05)
    b = laser_bubble(300e-6, 40e-6, gel, vapor=True, gas="polytropic")
    b8 = imrax.with_parameters(b, vapor_pressure=8e3)
    assert float(b8.initial.vapor_pressure) == 8e3 == float(b8.gas.vapor_partial_pressure)
    ref = laser_bubble(300e-6, 40e-6, gel, vapor=8e3, gas="polytropic")
    kw = dict(ts=np.linspace(0.0, 40e-6, 41), rtol=1e-9, atol=1e-11)
    np.testing.assert_array_equal(
        np.asarray(imrax.simulate(b8, 40e-6, **kw).R),
        np.asarray(imrax.simulate(ref, 40e-6, **kw).R),
    )

    def R_end(pv):
        return imrax.simulate(imrax.with_parameters(b, vapor_pressure=pv), 40e-6, **kw).R[-1]

    g = float(jax.grad(R_end)(8e3))
    fd = (float(R_end(8e3 + 10.0)) - float(R_end(8e3 - 10.0))) / 20.0
    assert g == pytest.approx(fd, rel=1e-4)
    # The frozen scene has no condensing vapour: only the initial state moves.
    bf = imrax.with_parameters(laser_bubble(300e-6, 40e-6, gel, vapor="frozen"), vapor_pressure=8e3)
    assert float(bf.initial.vapor_pressure) == 8e3


def test_bad_input():
    gel = imrax.NeoHookean(2e3, 0.1)
    with pytest.raises(ValueError, match="must exceed `R_eq`"):
        laser_bubble(30e-6, 40e-6, gel)
    with pytest.raises(ValueError, match="vapor"):
        laser_bubble(300e-6, 30e-6, gel, vapor=-1.0)
    with pytest.raises(ValueError, match="gas"):
        laser_bubble(300e-6, 30e-6, gel, gas="ideal")
    with pytest.raises(ValueError, match="gel"):
        laser_bubble(300e-6, 30e-6, "nh")
    with pytest.raises(ValueError, match="already a WithVapor"):
        WithVapor(WithVapor(imrax.Isothermal(), 1.0), 1.0)


# --------------------------------------------------------------------------------------
# Window rule and joint fit on synthetic laser records


def _synthetic(
    R_max, R_eq, G, mu, *, dt=1e-6, t_end=120e-6, offset=0.4e-6, noise=0.0, seed=0, gas="polytropic"
):
    from imrax.rheometry.problem import simulate_record

    b = laser_bubble(R_max, R_eq, imrax.NeoHookean(G, mu), gas=gas)
    t = np.arange(0.0, t_end, dt)
    R = simulate_record(b, t, offset=offset)
    R = R + np.random.default_rng(seed).normal(0.0, noise, R.shape)
    # frames before the simulation's start: the growth phase, which the window removes
    pre = np.arange(-8, 0) * dt
    R_pre = R_max * (1 - ((pre + offset) / (10 * dt)) ** 2)
    return from_arrays(
        np.concatenate([pre, t]), np.concatenate([R_pre, R]), name=f"syn-{R_eq * 1e6:.0f}"
    )


def test_window_rule_starts_at_Rmax_and_stops_at_a_collapse():
    d = _synthetic(250e-6, 30e-6, 2e3, 0.2, t_end=150e-6)
    w = events.free_oscillation_record(d, n_collapses=2)
    assert float(w.t[0]) == 0.0  # the R_max frame is the new origin
    assert float(w.R[0]) == pytest.approx(float(d.R_max))
    colls = imrax.rheometry.find_collapses(d)
    assert float(w.t[-1]) == pytest.approx(float(d.t[colls[1]] - d.t_Rmax))
    # more collapses asked for than there are: the last one found
    w9 = events.free_oscillation_record(d, n_collapses=99)
    assert float(w9.t[-1]) == pytest.approx(float(d.t[colls[-1]] - d.t_Rmax))


def test_joint_residuals_vanish_at_the_truth_and_padding_does_not_count():
    # Two noise-free records of one gel, of different lengths (the shorter padded with
    # zero-weight frames), evaluated by the vmapped joint residual at the true parameters:
    # every residual is at solver precision and the padded frames are exactly 0; moving
    # the shared G moves both records' residuals, moving record 1's R_eq only record 1's.
    # (No fit: the fit itself is the slow test below.)
    import dataclasses

    import jax.numpy as jnp

    cases = [(260e-6, 32e-6, 0.4e-6, 2), (200e-6, 22e-6, 0.7e-6, 1)]
    # t_end as in the window test above: the same record length, one compiled solve
    raw = [
        _synthetic(R_max, R_eq, 3e3, 0.15, t_end=150e-6, offset=off)
        for R_max, R_eq, off, _ in cases
    ]
    recs = [events.free_oscillation_record(d, n) for d, (*_, n) in zip(raw, cases)]
    assert len(recs[1]) < len(recs[0])
    tmpl = laser_bubble(260e-6, 32e-6, imrax.NeoHookean(3e3, 0.15), gas="polytropic")
    jm = problem.make_joint_misfit(recs, tmpl)
    assert jm.n_params == 2 + 2 * 3 and jm.n_frames == len(recs[0]) + len(recs[1])
    # truth: the record clock starts at its R_max frame, so t_offset = offset + t(frame)
    truth = {("shear_modulus", None): 3e3, ("viscosity", None): 0.15}
    for k, (d, (R_max, R_eq, off, _)) in enumerate(zip(raw, cases)):
        truth.update(
            {("R0", k): R_eq, ("start_radius", k): R_max, ("t_offset", k): off + float(d.t_Rmax)}
        )
    names = jm.full_names()
    z = jnp.asarray(
        [float(jm.transform(n, k).inverse(jnp.asarray(truth[(n, k)]))) for n, k in names]
    )
    jm_c = dataclasses.replace(jm, names=("", ""))  # as fit_joint calls it
    r = np.asarray(engine.record_residuals(z, jm_c))
    w = np.asarray(jm.stacked.weights) > 0
    assert np.max(np.abs(r[w])) < 1e-3  # relative to R_max
    assert np.all(r[~w] == 0.0)
    dG = np.asarray(engine.record_residuals(z.at[0].add(0.3), jm_c))  # G x e^0.3
    assert np.all(np.max(np.abs(dG - r), axis=1) > 5e-3)
    i = names.index(("R0", 1))
    dR = np.asarray(engine.record_residuals(z.at[i].add(0.1), jm_c))  # R_eq[1] x e^0.1
    np.testing.assert_allclose(dR[0], r[0], rtol=0, atol=1e-12)
    assert np.max(np.abs(dR[1] - r[1])) > 1e-3  # (record 1 ends at its first collapse)


@pytest.mark.slow
def test_joint_fit_recovers_synthetic_records():
    # Two noise-free records of one gel, different R_max / R_eq / offsets: the joint fit
    # from the grid start (R_eq guesses off by 15 %) recovers every parameter. (From a
    # start at G/2, 2 mu without the grid, LM ends in a local minimum: the misfit of an
    # oscillating record has one per mismatched collapse.)
    truth = {"G": 3e3, "mu": 0.15}
    recs = [
        _synthetic(260e-6, 32e-6, 3e3, 0.15, t_end=70e-6, offset=0.4e-6),
        _synthetic(200e-6, 22e-6, 3e3, 0.15, t_end=70e-6, offset=0.7e-6),
    ]
    # a small grid that does not hold the truth (2 x 2 gel points, 4 R_eq factors) and one
    # start, to keep this test short; the studies use the default grid and 3 starts
    res = laser.fit_laser(
        recs,
        "nh",
        gas="polytropic",
        n_collapses=2,
        R_eq_init=[28e-6, 25e-6],
        max_iterations=30,
        n_starts=1,
        grid={"shear_modulus": (1e3, 5e3), "viscosity": (0.08, 0.25)},
        R_eq_factors=(0.85, 1.0, 1.2, 1.45),
    )
    p = res.sections()
    assert res.converged, res.message
    assert p["shared"]["shear_modulus"] == pytest.approx(truth["G"], rel=2e-3)
    assert p["shared"]["viscosity"] == pytest.approx(truth["mu"], rel=2e-3)
    assert p["records"][0]["R0"] == pytest.approx(32e-6, rel=1e-3)
    assert p["records"][1]["R0"] == pytest.approx(22e-6, rel=1e-3)
    assert p["records"][0]["start_radius"] == pytest.approx(260e-6, rel=1e-4)
    # the record clock starts at the R_max frame, which is the true peak moved by -offset
    # to the nearest frame: t_offset = offset + (frame of R_max) - 0
    for k, off in enumerate((0.4e-6, 0.7e-6)):
        frame = recs[k].t_Rmax
        assert p["records"][k]["t_offset"] == pytest.approx(off + float(frame), abs=2e-9)
    # the table has every parameter with a finite interval bracketing the value
    rows = res.table()
    assert len(rows) == 2 + 2 * 3
    for row in rows:
        assert row["lower"] <= row["value"] <= row["upper"]
    # the joint Jacobian is block sparse: record 0's residuals do not depend on record 1's
    n = res.residuals.shape[1]
    assert np.all(res.jacobian[:n, 2 + 3 :] == 0.0)
    assert np.any(res.jacobian[n:, 2 + 3 :] != 0.0)


def test_one_rayleigh_collapse_time():
    """One function for both uses: the scenes' and the fields' are the same object, with
    Rayleigh's constant by default; the paper's scaled durations divide by its rounded
    0.915 (so that they are the paper's numbers)."""
    import imrax.fields as F
    import imrax.scenes as S

    assert F.rayleigh_collapse_time is S.rayleigh_collapse_time
    m = imrax.Medium()
    t = float(S.rayleigh_collapse_time(100e-6, m))
    assert t == pytest.approx(0.914681 * 100e-6 * np.sqrt(998.2 / 101325.0), rel=1e-15)
    tr = imrax.simulate(imrax.preset("agarose-1.0-nh", gas="polytropic"), 20e-6, n_save=201)
    ph = F.phase_durations(tr)
    assert float(ph.rayleigh_time) == pytest.approx(
        0.915 * float(ph.R_max) * np.sqrt(998.2 / 101325.0), rel=1e-14
    )
