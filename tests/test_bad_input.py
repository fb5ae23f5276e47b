"""The public API under bad input (issue 5).

Every invalid value must be refused up front with a `ValueError` that names the offending
argument; a solver failure must come back as a typed `RESULTS` code (or, with `throw=True`, a
clear `RuntimeError`), never as a silent NaN trace.
"""

import math
import os
import subprocess
import sys
import textwrap

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import imrax

N_SAVE = 201


@pytest.fixture(scope="module")
def bubble():
    return imrax.preset("agarose-0.3-qlkv", gas="polytropic")


# ---- physical parameters ----------------------------------------------------------------


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: imrax.Bubble(R0=-1e-6), "R0"),
        (lambda: imrax.Bubble(R0=0.0), "R0"),
        (lambda: imrax.QuadraticKelvinVoigt(-440.0, 0.015, 0.079), "shear_modulus"),
        (lambda: imrax.QuadraticKelvinVoigt(440.0, -0.1, 0.079), "stiffening"),
        (lambda: imrax.NeoHookean(9.1e3, -0.077), "viscosity"),
        (lambda: imrax.Newtonian(-1e-3), "viscosity"),
        (lambda: imrax.Medium(density=-998.2), "density"),
        (lambda: imrax.Medium(sound_speed=0.0), "sound_speed"),
        (lambda: imrax.Medium(ambient_pressure=-1.0), "ambient_pressure"),
        (lambda: imrax.Medium(surface_tension=-0.056), "surface_tension"),
        (lambda: imrax.Medium(temperature=-10.0), "temperature"),
        (lambda: imrax.HistotripsyPulse(frequency=-1e6), "frequency"),
        (lambda: imrax.Polytropic(-1.4), "polytropic_exponent"),
        (lambda: imrax.EnergyEquation(max_temperature=-1.0), "max_temperature"),
        (lambda: imrax.preset("agarose-0.3-qlkv", R0=-0.21e-6), "R0"),
        (lambda: imrax.preset("agarose-1.0-nh", viscosity=-0.15), "viscosity"),
    ],
)
def test_negative_parameter_is_refused_by_name(make, name):
    with pytest.raises(ValueError, match=rf"`{name}` must be (positive|non-negative)"):
        make()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize(
    "make, name",
    [
        (lambda v: imrax.Bubble(R0=v), "R0"),
        (lambda v: imrax.QuadraticKelvinVoigt(v, 0.015, 0.079), "shear_modulus"),
        (lambda v: imrax.HistotripsyPulse(amplitude=v), "amplitude"),
        (lambda v: imrax.Medium(density=v), "density"),
        (lambda v: imrax.preset("agarose-0.3-qlkv", stiffening=v), "stiffening"),
    ],
)
def test_non_finite_parameter_is_refused_by_name(make, name, bad):
    with pytest.raises(ValueError, match=rf"`{name}` must be finite"):
        make(bad)


def test_nan_smuggled_past_the_constructor_is_caught_by_simulate(bubble):
    """A NaN written with `eqx.tree_at` skips `__check_init__`; simulate names its path."""
    b = eqx.tree_at(lambda b: b.gel.viscosity, bubble, jnp.asarray(jnp.nan))
    with pytest.raises(ValueError, match=r"bubble\.gel\.viscosity.*not finite"):
        imrax.simulate(b, 1e-6, n_save=N_SAVE)


# ---- simulate arguments -------------------------------------------------------------------


@pytest.mark.parametrize("t_end", [0.0, -1e-6, math.nan, math.inf])
def test_bad_t_end(bubble, t_end):
    with pytest.raises(ValueError, match="`t_end` must be"):
        imrax.simulate(bubble, t_end, n_save=N_SAVE)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(rtol=0.0), "rtol"),
        (dict(rtol=-1e-6), "rtol"),
        (dict(rtol=1.0), "rtol"),
        (dict(rtol=5.0), "rtol"),
        (dict(rtol=math.nan), "rtol"),
        (dict(rtol=math.inf), "rtol"),
        (dict(rtol=1e-20), "rtol"),
        (dict(rtol="1e-6"), "rtol"),
        (dict(atol=0.0), "atol"),
        (dict(atol=-1e-8), "atol"),
        (dict(atol=math.nan), "atol"),
        (dict(atol=10.0), "atol"),
        (dict(max_steps=0), "max_steps"),
        (dict(max_steps=10.5), "max_steps"),
        (dict(n_save=1), "n_save"),
        (dict(dt0=-1e-9), "dt0"),
        (dict(dt0=math.nan), "dt0"),
        (dict(solver="Euler"), "solver"),
        (dict(solver=42), "solver"),
        (dict(ts=np.array([2e-6, 1e-6])), "ts"),
        (dict(ts=np.array([0.0, 2e-6])), "ts"),  # beyond t_end = 1 us
        (dict(ts=np.array([-1e-7, 0.5e-6])), "ts"),
        (dict(ts=np.array([0.0, math.nan])), "ts"),
        (dict(ts=np.zeros((2, 2))), "ts"),
    ],
)
def test_absurd_solver_settings_are_refused_by_name(bubble, kwargs, name):
    with pytest.raises(ValueError, match=f"`{name}`"):
        imrax.simulate(bubble, 1e-6, **{"n_save": N_SAVE, **kwargs})


def test_not_a_bubble():
    with pytest.raises(ValueError, match="`bubble` must be an imrax.Bubble"):
        imrax.simulate(imrax.Medium(), 1e-6)


# ---- presets and names --------------------------------------------------------------------


def test_unknown_preset_lists_the_valid_ones():
    with pytest.raises(ValueError, match="unknown preset 'agarose-2.0-qlkv'") as info:
        imrax.preset("agarose-2.0-qlkv")
    for name in imrax.presets.PRESETS:
        assert name in str(info.value)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(gas="vapour"), "`gas` must be"),
        (dict(wall="gilmore-1942"), "`wall` must be"),
        (dict(n_points=2), "`n_points` must be an integer >= 3"),
        (dict(n_points=0), "`n_points` must be an integer >= 3"),
        (dict(n_points=12.5), "`n_points` must be an integer >= 3"),
        (dict(shear_modulous=500.0), "unknown parameter.*shear_modulous"),
    ],
)
def test_bad_preset_options(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        imrax.preset("agarose-0.3-qlkv", **kwargs)


def test_energy_equation_needs_three_points():
    with pytest.raises(ValueError, match="`n_points` must be an integer >= 3"):
        imrax.EnergyEquation(n_points=2)
    assert imrax.EnergyEquation(n_points=3).n_extra == 3


# ---- solver failure -----------------------------------------------------------------------


def test_step_budget_failure_is_typed_and_truncated(bubble):
    """Ten steps cannot cover a 40 us run: a typed failure, samples NaN only after it."""
    tr = imrax.simulate(bubble, 40e-6, n_save=N_SAVE, max_steps=10)
    assert tr.result == imrax.RESULTS.max_steps_reached
    assert not bool(tr.ok)
    assert tr.stats["num_steps"] == 10
    t_final = float(tr.t_final)
    assert 0.0 < t_final < 40e-6
    t, R = np.asarray(tr.t), np.asarray(tr.R)
    before = t <= t_final
    assert before.sum() >= 1
    assert np.all(np.isfinite(R[before])) and np.all(R[before] > 0)
    assert np.all(np.isnan(R[~before])) and np.all(np.isnan(np.asarray(tr.p_b)[~before]))
    assert tr.message.startswith("max_steps_reached: ") and "`max_steps`" in tr.message


def test_throw_raises_a_clear_error(bubble):
    with pytest.raises(RuntimeError, match=r"failed at t = .* s: max_steps_reached: .*max_steps"):
        imrax.simulate(bubble, 40e-6, n_save=N_SAVE, max_steps=10, throw=True)


def test_throw_is_silent_on_success(bubble):
    # 0.5 ns fits in ten steps (same compiled solver as above).
    tr = imrax.simulate(bubble, 5e-10, n_save=N_SAVE, max_steps=10, throw=True)
    assert bool(tr.ok) and tr.message == "successful"
    assert np.all(np.isfinite(np.asarray(tr.R)))


# ---- float32 policy -----------------------------------------------------------------------


def test_float32_is_refused_with_a_clear_message():
    """With x64 off (a fresh interpreter: conftest switches it on here) simulate refuses."""
    code = textwrap.dedent(
        """
        import jax
        assert not jax.config.jax_enable_x64
        import imrax
        b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
        try:
            imrax.simulate(b, 1e-6)
        except ValueError as e:
            print("REFUSED:", e)
        else:
            print("ACCEPTED")
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    env["JAX_ENABLE_X64"] = "0"
    env.setdefault("JAX_PLATFORMS", "cpu")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert "REFUSED:" in out.stdout, out.stdout
    assert "float64" in out.stdout and "jax_enable_x64" in out.stdout


def test_result_names_are_the_enumeration_in_its_order():
    """`imrax._results.NAMES` lists every `RESULTS` item once, in code order: each item's code
    (`code_of`, by public comparisons) is its position, an item's flattened value is its code
    (what `simulate` returns through its program), and `describe` gives its message."""
    import jax

    from imrax._results import NAMES, RESULTS, code_of, describe

    assert len(NAMES) == len(RESULTS) == len(set(NAMES))
    for i, name in enumerate(NAMES):
        item = getattr(RESULTS, name)
        assert int(code_of(item)) == i
        assert int(jax.tree_util.tree_leaves(item)[0]) == i
        assert describe(i) == ("successful" if i == 0 else f"{name}: {RESULTS[item]}")
