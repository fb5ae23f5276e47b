"""The program cache (`imrax.cache`): a cached program gives the results of a fresh trace,
a changed version or static setting never loads a stale program, and a damaged entry is
survived (ignored with a warning, rebuilt)."""

import os
import subprocess
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import imrax
from imrax import _cache, _solve

KW = dict(solver="Rodas5P", rtol=1e-6, atol=1e-8, n_save=41)
T_END = 4e-6


@pytest.fixture
def cache_dir(tmp_path):
    """A fresh, empty cache for one test; the suite's own cache is restored after."""
    before = _cache.directory()
    _cache.forget()
    root = _cache.enable(tmp_path / "cache")
    if root is None or not _cache._state["exported"]:
        pytest.skip(
            "program cache switched off in this environment (IMRAX_NO_CACHE or EQX_ON_ERROR)"
        )
    yield root
    _cache.forget()
    if before is None:
        _cache.disable()
    else:
        _cache.enable(before)


def _programs(root):
    return sorted((root / "programs").glob("*.bin"))


def _bubble():
    return imrax.preset("agarose-0.3-qlkv", gas="polytropic")


def _fields(tr):
    return [np.asarray(x) for x in (tr.t, tr.R, tr.Rdot, tr.p_b, tr.t_final, *tr.steps)]


def test_cached_program_equals_fresh_trace(cache_dir):
    b = _bubble()
    built = imrax.simulate(b, T_END, **KW)  # traced, exported, written
    assert len(_programs(cache_dir)) == 1
    _cache.forget()  # as a new process: read from disk
    loaded0 = _cache.stats["loaded"]
    traces = _solve.trace_count()
    loaded = imrax.simulate(b, T_END, **KW)
    assert _cache.stats["loaded"] == loaded0 + 1
    assert _solve.trace_count() == traces  # nothing traced
    _cache.disable()
    fresh = imrax.simulate(b, T_END, **KW)  # the plain equinox.filter_jit path
    for a, c, f in zip(_fields(built), _fields(loaded), _fields(fresh)):
        np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(c, f)
    assert int(loaded.stats["num_steps"]) == int(fresh.stats["num_steps"])
    assert loaded.message == fresh.message == "successful"
    np.testing.assert_equal(loaded.summary(), fresh.summary())  # NaN == NaN here


def test_new_traced_values_reuse_the_entry(cache_dir):
    b = _bubble()
    r1 = imrax.simulate(b, T_END, **KW)
    r2 = imrax.simulate(imrax.with_parameters(b, shear_modulus=2e3), 1.5 * T_END, **KW)
    assert len(_programs(cache_dir)) == 1
    assert float(r2.t[-1]) == pytest.approx(1.5 * T_END)
    assert not np.allclose(np.asarray(r1.R), np.asarray(r2.R))


def _sim_key(bubble, **kw):
    args, options = _solve._arguments(bubble, T_END, **{**_DEFAULTS, **kw})
    return _solve._simulate_arrays.key(*args, **options)


_DEFAULTS = dict(
    ts=None,
    n_save=2001,
    solver=None,
    rtol=1e-6,
    atol=1e-8,
    max_steps=100_000,
    dt0=None,
    pcoeff=0.3,
    icoeff=0.3,
    adjoint=None,
    save_steps=True,
)


def test_every_static_setting_is_in_the_key_and_traced_values_are_not():
    """A different key is a different file: no static change can load another's program."""
    b = _bubble()
    base = _sim_key(b, **KW)
    changed = {
        "n_save": _sim_key(b, **{**KW, "n_save": 42}),
        "solver": _sim_key(b, **{**KW, "solver": "Kvaerno5"}),
        "save_steps": _sim_key(b, **{**KW, "save_steps": False}),
        "max_steps": _sim_key(b, **{**KW, "max_steps": 5000}),
        "pcoeff": _sim_key(b, **{**KW, "pcoeff": 0.2}),
        "gas": _sim_key(imrax.preset("agarose-0.3-qlkv", gas="isothermal"), **KW),
        "grid": _sim_key(imrax.preset("agarose-0.3-qlkv", n_points=12), **KW),
        "grid2": _sim_key(imrax.preset("agarose-0.3-qlkv", n_points=13), **KW),
        "gel": _sim_key(imrax.preset("agarose-0.3-nh", gas="polytropic"), **KW),
        "wall": _sim_key(imrax.preset("agarose-0.3-qlkv", gas="polytropic", wall="rp"), **KW),
        "convention": _sim_key(
            imrax.preset("agarose-0.3-qlkv", gas="polytropic", wall="km-imr"), **KW
        ),
        "save times": _sim_key(b, **{**KW, "n_save": None, "ts": np.linspace(0, T_END, 41)}),
    }
    keys = [base, *changed.values()]
    assert None not in keys
    assert len(set(keys)) == len(keys), changed
    # Traced values (parameters, end time, tolerances) share the entry.
    same = [
        _sim_key(imrax.with_parameters(b, shear_modulus=2e3, viscosity=0.3), **KW),
        _sim_key(b, **{**KW, "rtol": 1e-7, "atol": 1e-9}),
        _sim_key(imrax.preset("agarose-1.0-qlkv", gas="polytropic"), **KW),
    ]
    assert set(same) == {base}


def test_version_platform_or_source_change_changes_every_key(monkeypatch):
    b = _bubble()
    base = _sim_key(b, **KW)
    real_version = _cache._version
    real_env = _cache._environment
    for patch in ("imrax", "jax", "equinox", "source", "x64"):
        real_env.cache_clear()
        with monkeypatch.context() as m:
            if patch in ("imrax", "jax", "equinox"):
                m.setattr(
                    _cache, "_version", lambda n, p=patch: "999.0" if n == p else real_version(n)
                )
            elif patch == "source":
                m.setattr(_cache, "_source_hash", lambda: "edited-checkout")
            else:
                m.setattr(_cache, "_environment", lambda x64, backend: real_env(not x64, backend))
            assert _sim_key(b, **KW) != base, patch
    real_env.cache_clear()
    assert _sim_key(b, **KW) == base


@_cache.cached(name="tests.toy")
def _toy(x, *, power):
    return {"y": jnp.sum(x**power), "x": x}


def test_a_stale_entry_is_not_loaded(cache_dir, monkeypatch):
    """An entry written under another imrax version stays on disk and is not read."""
    x = jnp.linspace(0.0, 1.0, 5)
    _toy(x, power=2)
    assert len(_programs(cache_dir)) == 1
    _cache.forget()
    real = _cache._version
    monkeypatch.setattr(_cache, "_version", lambda n: "999.0" if n == "imrax" else real(n))
    _cache._environment.cache_clear()
    loaded0, built0 = _cache.stats["loaded"], _cache.stats["built"]
    assert float(_toy(x, power=2)["y"]) == pytest.approx(float(jnp.sum(x**2)))
    assert (_cache.stats["loaded"], _cache.stats["built"]) == (loaded0, built0 + 1)
    assert len(_programs(cache_dir)) == 2
    monkeypatch.undo()
    _cache._environment.cache_clear()


def test_static_argument_selects_its_own_program(cache_dir):
    x = jnp.arange(4.0)
    assert float(_toy(x, power=2)["y"]) == 14.0
    assert float(_toy(x, power=3)["y"]) == 36.0  # not the power-2 program
    _cache.forget()
    assert float(_toy(x, power=3)["y"]) == 36.0  # ... nor when both are read from disk
    assert float(_toy(x, power=2)["y"]) == 14.0
    assert len(_programs(cache_dir)) == 2


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty", "foreign"])
def test_damaged_entry_is_ignored_with_one_warning_and_rebuilt(cache_dir, damage):
    x = jnp.linspace(0.0, 2.0, 7)
    good = _toy(x, power=2)
    (path,) = _programs(cache_dir)
    raw = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "flip":
        path.write_bytes(raw[:-100] + bytes([raw[-100] ^ 0xFF]) + raw[-99:])
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        path.write_bytes(b"not a program at all" * 10)
    _cache.forget()
    _cache._warned.clear()
    rejected0 = _cache.stats["rejected"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again = _toy(x, power=2)
        _cache.forget()
        _toy(x, power=2)  # the rebuilt entry: no warning
    msgs = [str(w.message) for w in caught if "imrax.cache" in str(w.message)]
    assert len(msgs) == 1 and "rebuilding" in msgs[0], msgs
    assert _cache.stats["rejected"] == rejected0 + 1
    np.testing.assert_array_equal(np.asarray(good["y"]), np.asarray(again["y"]))
    assert path.read_bytes()[:8] == b"IMRAXEXP"


def test_transformed_calls_bypass_the_cache_and_stay_differentiable(cache_dir):
    x = jnp.linspace(0.5, 1.5, 3)
    served0, bypassed0 = _cache.stats["served"], _cache.stats["bypassed"]
    g = jax.grad(lambda v: _toy(v, power=3)["y"])(x)
    np.testing.assert_allclose(np.asarray(g), 3 * np.asarray(x) ** 2, rtol=1e-14)
    v = jax.vmap(lambda v: _toy(v, power=2)["y"])(jnp.stack([x, 2 * x]))
    np.testing.assert_allclose(np.asarray(v), [np.sum(x**2), np.sum(4 * x**2)], rtol=1e-14)
    assert _cache.stats["served"] == served0
    assert _cache.stats["bypassed"] >= bypassed0 + 2
    assert _programs(cache_dir) == []


def test_environment_switches_it_off(monkeypatch, tmp_path):
    monkeypatch.setenv("IMRAX_NO_CACHE", "1")
    assert _cache.disabled_by_environment()
    monkeypatch.setenv("IMRAX_NO_CACHE", "0")
    assert not _cache.disabled_by_environment()
    monkeypatch.setenv("IMRAX_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert _cache.default_dir() == tmp_path / "elsewhere"


def test_cli_second_process_loads_instead_of_tracing(tmp_path):
    """Two `imrax simulate` processes on one cache: the first writes, the second only reads
    (and prints the same numbers); `--no-cache` writes nothing."""
    env = {**os.environ, "IMRAX_CACHE_DIR": str(tmp_path / "c")}
    env.pop("IMRAX_NO_CACHE", None)
    env.pop("EQX_ON_ERROR", None)
    cmd = [
        sys.executable,
        "-m",
        "imrax",
        "simulate",
        "--gas",
        "polytropic",
        "--t-end",
        "4e-6",
        "--n-save",
        "41",
        "--solver",
        "Rodas5P",
    ]
    outs, stamp = [], []
    for _ in range(2):
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        assert "imrax.cache" not in p.stderr
        outs.append(p.stdout)
        files = sorted((tmp_path / "c" / "programs").glob("*.bin"))
        assert len(files) == 1  # the solve (the summary is computed on the host)
        if not stamp:
            stamp = [f.stat().st_mtime_ns for f in files]
    assert [f.stat().st_mtime_ns for f in files] == stamp  # read, not rewritten
    assert outs[0] == outs[1]
    env_off = {**env, "IMRAX_CACHE_DIR": str(tmp_path / "off")}
    p = subprocess.run(
        cmd[:3] + ["--no-cache"] + cmd[3:], env=env_off, capture_output=True, text=True, timeout=300
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout == outs[0]  # the fresh trace prints the same numbers
    assert not (tmp_path / "off").exists()


@pytest.mark.slow  # ~55 s (two fits); the export and load of a fit's programs are checked in
# the default run by test_cli_second_process_loads_instead_of_tracing and the key tests
def test_a_fit_after_a_fit_with_progress_is_still_exported(cache_dir):
    """A fit run with `progress` traces its inner programs with their host callbacks (the
    evaluation counters, iteration reports); JAX's trace cache then holds them. A later fit
    without `progress` in the same process is exported to the cache all the same (traced
    afresh), with the same optimum, and no warning."""
    from imrax import rheometry as rh

    b = imrax.preset("agarose-1.0-nh", gas="polytropic")
    t = 0.2e-6 * np.arange(128)
    R = rh.simulate_record(b, t, offset=-0.5e-6, rtol=1e-9, atol=1e-11, solver="Tsit5")
    keep = R > 0.01 * R.max()
    m = rh.make_misfit(
        rh.from_arrays(t[keep], R[keep]),
        "nh",
        gas="polytropic",
        solver="Tsit5",
        rtol=1e-8,
        atol=1e-10,
    )
    z0 = m.space.to_unconstrained(
        {"shear_modulus": 25e3, "viscosity": 0.12, "R0": 1.2e-6, "t_offset": -0.4e-6}
    )
    lines = []
    # scaled: the start's Jacobian, an inner jitted program, is traced inside the solve
    first = rh.engine.solve(m, z0, scaled=True, max_iterations=30, progress=lines.append)
    assert any(s.startswith("iteration") for s in lines)
    built = _cache.stats["built"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        second = rh.engine.solve(m, z0, scaled=True, max_iterations=30)
    assert _cache.stats["built"] > built
    np.testing.assert_allclose(second.z, first.z, rtol=1e-9, atol=1e-12)
