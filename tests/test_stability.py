"""Numerical stability at the extremes (issue 5): property tests and the model's guards.

The property tests draw random scenes from the physical ranges of the stability map
(`benchmarks/stability.py`) and check the contract of `imrax.simulate`: it either succeeds
with a finite, positive radius, pressure and temperature everywhere, or it returns a typed
failure whose samples are finite up to `t_final` and NaN after; never NaN with a success code.
The guard tests drive each guard of `Bubble.guards` on purpose.
"""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import imrax
from imrax._results import NAMES

N_SAVE = 201
FAILURES = NAMES[1:]  # every typed failure (NAMES[0] is success)
C = 1484.0  # medium sound speed [m/s]


def _log_uniform(lo, hi):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda x: 10.0**x)


SCENES = st.fixed_dictionaries(
    {
        "R0": _log_uniform(0.05e-6, 50e-6),
        "amplitude": st.floats(-60e6, -1e6),
        "shear_modulus": st.one_of(st.just(0.0), _log_uniform(100.0, 1e5)),
        "stiffening": st.one_of(st.just(0.0), st.floats(0.0, 1.0)),
        "viscosity": _log_uniform(1e-3, 1.0),
    }
)
PROPERTY = settings(
    max_examples=8,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def _check_contract(tr):
    """`simulate`'s output contract; returns True on success."""
    t = np.asarray(tr.t)
    fields = [np.asarray(tr.R), np.asarray(tr.Rdot), np.asarray(tr.p_b)]
    if tr.T is not None:
        fields.append(np.asarray(tr.T))
    if bool(tr.ok):
        assert tr.result == imrax.RESULTS.successful
        for f in fields:
            assert np.all(np.isfinite(f)), "NaN/inf with a success code"
        assert np.all(fields[0] > 0) and np.all(fields[2] > 0)
        if tr.T is not None:
            assert np.all(fields[3] > 0)
        assert float(tr.t_final) == pytest.approx(float(t[-1]), rel=1e-12)
        return True
    assert tr.result != imrax.RESULTS.successful
    msg = tr.message
    assert msg.split(":")[0] in FAILURES
    assert len(msg) > 40  # a sentence saying why and what to do
    t_final = float(tr.t_final)
    assert t_final < float(t[-1])
    before = t < t_final
    for f in fields:
        g = f.reshape(f.shape[0], -1)
        assert np.all(np.isfinite(g[before])), "NaN before the failure time"
        assert np.all(np.isnan(g[t > t_final * (1 + 1e-12)])), "samples after failure not NaN"
    return False


def _scene(gas, n_points=6, **params):
    return imrax.preset("agarose-0.3-qlkv", gas=gas, n_points=n_points, **params)


@PROPERTY
@given(SCENES)
def test_polytropic_success_is_finite_or_failure_is_typed(params):
    tr = imrax.simulate(_scene("polytropic", **params), 15e-6, n_save=N_SAVE)
    if _check_contract(tr):
        # A tension pulse never shrinks the bubble below its rest radius before it grows.
        assert float(np.max(tr.R)) > params["R0"]


@PROPERTY
@given(SCENES)
def test_energy_success_is_finite_or_failure_is_typed(params):
    tr = imrax.simulate(_scene("energy", **params), 15e-6, n_save=N_SAVE)
    if _check_contract(tr):
        assert float(np.max(tr.R)) > params["R0"]
        # The wall node is held at the medium temperature.
        assert np.allclose(np.asarray(tr.T)[:, -1], 298.15, rtol=0, atol=1e-9)


# ---- the guards, one by one ---------------------------------------------------------------


def _state(bubble, R, Rdot, logp=0.0, extra=None):
    sc = bubble.scales
    head = jnp.array([jnp.log(R / bubble.R0), Rdot / sc.velocity, logp])
    if extra is None:
        extra = bubble.gas.initial_extra(bubble.medium)
    return jnp.concatenate([head, extra])


def test_guards_of_a_sane_state_are_all_clear():
    b = _scene("energy")
    g = b.guards(b.initial_state())
    assert not any(bool(v) for v in g.values())
    g = b.guards(_state(b, 100 * b.R0, -3 * C))  # supersonic *collapse* is integrable
    assert not any(bool(v) for v in g.values())


@pytest.mark.parametrize("field", [0, 1, 2, 5])
def test_non_finite_state_is_nonphysical(field):
    b = _scene("energy")
    y = b.initial_state().at[field].set(jnp.nan)
    assert bool(b.guards(y)["nonphysical_state"])


def test_radius_below_1e_minus_4_R0_is_nonphysical():
    b = _scene("polytropic")
    assert not bool(b.guards(_state(b, 2e-4 * b.R0, 0.0))["nonphysical_state"])
    assert bool(b.guards(_state(b, 0.5e-4 * b.R0, 0.0))["nonphysical_state"])


def test_km_denominator_guard_fires_near_the_sound_speed():
    """(1 - Rdot/c) R + 4 mu/(rho c) <= 1e-3 R, i.e. Rdot >= c (1 - 1e-3) + 4 mu/(rho R)."""
    b = _scene("polytropic", R0=50e-6, viscosity=1e-3)
    R = 100e-6
    limit = C * (1 - 1e-3 + 4e-3 / (998.2 * C * R))
    assert not bool(b.guards(_state(b, R, 0.99 * limit))["supersonic_wall"])
    assert bool(b.guards(_state(b, R, 1.001 * limit))["supersonic_wall"])


def test_temperature_guard_covers_the_kirchhoff_square_root():
    """tau = A/2 (T^2 - T_inf^2) + B (T - T_inf); T = 0 at tau_0, and the square root of the
    inversion T(tau) has a negative radicand below tau_c = -(A T_inf + B)^2 / (2 A)."""
    gas = imrax.EnergyEquation(n_points=6)
    m = imrax.Medium()
    A, B, Ti = 5.28e-5, 1.165e-2, 298.15
    tau_ref = (A * Ti + B) * Ti  # the state holds tau / tau_ref

    def tau(T):
        return (A / 2 * (T**2 - Ti**2) + B * (T - Ti)) / tau_ref

    tau_0 = tau(0.0)
    tau_c = -((A * Ti + B) ** 2) / (2 * A) / tau_ref
    assert tau_c < tau_0 < 0
    for T in (50.0, 600.0, 5e5):
        x = jnp.zeros(6).at[2].set(tau(T))
        assert float(gas.temperature(x, m)[2]) == pytest.approx(T, rel=1e-9)
        assert not bool(gas.temperature_invalid(x, m))
    for x2 in (1.01 * tau_0, 0.5 * (tau_0 + tau_c), 1.01 * tau_c, tau(2e6)):
        assert bool(gas.temperature_invalid(jnp.zeros(6).at[2].set(x2), m))
    capped = imrax.EnergyEquation(n_points=6, max_temperature=500.0)
    assert bool(capped.temperature_invalid(jnp.zeros(6).at[2].set(tau(600.0)), m))


# ---- the guards through simulate ------------------------------------------------------------


def test_supersonic_expansion_stops_with_supersonic_wall():
    """Keller-Miksis is singular where (1 - Rdot/c) R + 4 mu/(rho c) vanishes. Its radiation
    term keeps a gas-driven wall below ~c/(3 kappa - 1), but a far-field tension beyond
    rho c^2 / 2 ~ 1.1 GPa pulls the wall to the sound speed: imrax must stop there."""
    b = _scene(
        "polytropic", R0=50e-6, viscosity=1e-3, shear_modulus=0.0, stiffening=0.0, amplitude=-2e9
    )
    tr = imrax.simulate(b, 2e-6, n_save=N_SAVE)
    assert tr.result == imrax.RESULTS.supersonic_wall
    assert 0.1e-6 < float(tr.t_final) < 1e-6  # during the 1 us pulse
    assert "sound speed" in tr.message
    assert float(np.nanmax(np.asarray(tr.Rdot))) < C
    _check_contract(tr)
    # Half that tension stays subsonic and is integrated to the end.
    tr = imrax.simulate(imrax.with_parameters(b, amplitude=-0.5e9), 2e-6, n_save=N_SAVE)
    assert bool(tr.ok), tr.message
    assert float(np.max(np.asarray(tr.Rdot))) < C


def test_low_temperature_cap_stops_the_paper_case_at_its_collapse():
    """With `max_temperature` = 500 K the paper's 0.3 % case must stop in the final
    compression (T only rises above ~300 K then), after its maximum at 12.4 us."""
    b = imrax.preset("agarose-0.3-qlkv", n_points=6)
    b = eqx.tree_at(lambda b: b.gas, b, imrax.EnergyEquation(n_points=6, max_temperature=500.0))
    tr = imrax.simulate(b, 40e-6, n_save=N_SAVE)
    assert tr.result == imrax.RESULTS.temperature_invalid
    assert 20e-6 < float(tr.t_final) < 26e-6
    Rmax, _ = tr.max_radius()
    assert 140e-6 < float(Rmax) < 160e-6
    _check_contract(tr)


def test_unresolvable_collapse_fails_fast_with_step_size_collapse():
    """Water, R0 = 50 nm, -60 MPa, adiabatic gas: R_max/R0 ~ 1e4 and the collapse reaches
    ~200 c at sub-nm radius, where the step falls below float64's spacing of time. The
    SciPy reference also stops there ("step size less than spacing between numbers").
    imrax must say so quickly (dtmin), not spend 100 000 steps, and keep R_max:
    489.887 um from `tests/scipy_reference.py` (Radau, rtol 1e-9)."""
    b = _scene(
        "polytropic", R0=0.05e-6, viscosity=1e-3, shear_modulus=0.0, stiffening=0.0, amplitude=-60e6
    )
    tr = imrax.simulate(b, 200e-6, n_save=N_SAVE)
    assert tr.result == imrax.RESULTS.step_size_collapse
    assert int(tr.stats["num_steps"]) < 10_000
    assert 85e-6 < float(tr.t_final) < 95e-6
    Rmax, _ = tr.max_radius()
    assert float(Rmax) == pytest.approx(489.887e-6, rel=1e-4)
    _check_contract(tr)


def test_dtmin_does_not_change_the_paper_case():
    """The 0.3 % QLKV case keeps R_max = 149.59 um, t_collapse = 25.62 us."""
    tr = imrax.simulate(imrax.preset("agarose-0.3-qlkv"), 40e-6)
    assert bool(tr.ok)
    Rmax, _ = tr.max_radius()
    _, tc = tr.first_collapse()
    assert float(Rmax) == pytest.approx(149.593e-6, rel=2e-5)
    assert float(tc) == pytest.approx(25.62e-6, rel=1e-3)
