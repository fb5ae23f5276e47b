"""The program cache (`imrax.cache`): a cached program gives the results of a fresh trace,
a changed version or static setting never loads a stale program, and a damaged entry is
survived (ignored with a warning, rebuilt)."""

import os
import subprocess
import sys
import warnings

import jax
import numpy as np
import pytest

import imrax
from imrax import _cache
from imrax import _solve

KW = dict(solver="Rodas5P", rtol=1e-6, atol=1e-8, n_save=41)
T_END = 4e-6


@pytest.fixture
def cache_dir(tmp_path):
    """A fresh, empty cache for one test; the suite's own cache is restored after."""
    before = _cache.directory()
    _cache.forget()
    root = _cache.enable(tmp_path / "cache")
    if root is None or not _cache._state["exported"]:
        pytest.skip("program cache switched off in this environment (IMRAX_NO_CACHE or "
                    "EQX_ON_ERROR)")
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
    built = imrax.simulate(b, T_END, **KW)              # traced, exported, written
    assert len(_programs(cache_dir)) == 1
    _cache.forget()                                     # as a new process: read from disk
    loaded0 = _cache.stats["loaded"]
    traces = _solve.TRACE_COUNT
    loaded = imrax.simulate(b, T_END, **KW)
    assert _cache.stats["loaded"] == loaded0 + 1
    assert _solve.TRACE_COUNT == traces                 # nothing traced
    _cache.disable()
    fresh = imrax.simulate(b, T_END, **KW)              # the plain equinox.filter_jit path
    for a, c, f in zip(_fields(built), _fields(loaded), _fields(fresh)):
        np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(c, f)
    assert int(loaded.stats["num_steps"]) == int(fresh.stats["num_steps"])
    assert loaded.message == fresh.message == "successful"
    np.testing.assert_equal(loaded.summary(), fresh.summary())   # NaN == NaN here


def test_new_traced_values_reuse_the_entry(cache_dir):
    b = _bubble()
    r1 = imrax.simulate(b, T_END, **KW)
    r2 = imrax.simulate(imrax.with_parameters(b, shear_modulus=2e3), 1.5 * T_END, **KW)
    assert len(_programs(cache_dir)) == 1
    assert float(r2.t[-1]) == pytest.approx(1.5 * T_END)
    assert not np.allclose(np.asarray(r1.R), np.asarray(r2.R))


@pytest.mark.parametrize("change", [
    dict(n_save=42),                       # a static output size
    dict(solver="Kvaerno5"),               # another solver
    dict(save_steps=False),                # another saving option
    dict(gas="isothermal"),                # another component type
    dict(max_steps=5000),                  # another step budget (buffer shape)
])
def test_static_setting_changes_the_key(cache_dir, change):
    b = _bubble()
    imrax.simulate(b, T_END, **KW)
    kw = {**KW, **{k: v for k, v in change.items() if k != "gas"}}
    bb = imrax.preset("agarose-0.3-qlkv", gas=change["gas"]) if "gas" in change else b
    built0 = _cache.stats["built"]
    imrax.simulate(bb, T_END, **kw)
    assert _cache.stats["built"] == built0 + 1
    assert len(_programs(cache_dir)) == 2


def test_version_or_source_change_never_loads_a_stale_program(cache_dir, monkeypatch):
    b = _bubble()
    imrax.simulate(b, T_END, **KW)
    first = _programs(cache_dir)
    for patch in ("version", "source"):
        _cache.forget()
        _cache._environment.cache_clear()
        if patch == "version":
            real = _cache._version
            monkeypatch.setattr(_cache, "_version",
                                lambda n: "999.0" if n == "imrax" else real(n))
        else:
            monkeypatch.setattr(_cache, "_source_hash", lambda: "edited-checkout")
        loaded0, built0 = _cache.stats["loaded"], _cache.stats["built"]
        imrax.simulate(b, T_END, **KW)
        assert _cache.stats["loaded"] == loaded0        # the old entry was not read
        assert _cache.stats["built"] == built0 + 1      # a new one was made
    monkeypatch.undo()
    _cache._environment.cache_clear()
    assert len(_programs(cache_dir)) == len(first) + 2


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty", "foreign"])
def test_damaged_entry_is_ignored_with_one_warning_and_rebuilt(cache_dir, damage):
    b = _bubble()
    good = imrax.simulate(b, T_END, **KW)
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
        again = imrax.simulate(b, T_END, **KW)
    msgs = [str(w.message) for w in caught if "imrax.cache" in str(w.message)]
    assert len(msgs) == 1 and "rebuilding" in msgs[0]
    assert _cache.stats["rejected"] == rejected0 + 1
    np.testing.assert_array_equal(np.asarray(good.R), np.asarray(again.R))
    assert path.read_bytes()[:8] == b"IMRAXEXP" and len(path.read_bytes()) > 1000
    _cache.forget()                                      # the rebuilt entry loads cleanly
    loaded0 = _cache.stats["loaded"]
    imrax.simulate(b, T_END, **KW)
    assert _cache.stats["loaded"] == loaded0 + 1


def test_transformed_calls_bypass_the_cache_and_stay_differentiable(cache_dir):
    b = _bubble()

    def final_radius(G):
        return imrax.simulate(imrax.with_parameters(b, shear_modulus=G), T_END,
                              **{**KW, "solver": "Kvaerno5"}).R[-1]

    g = jax.grad(final_radius)(440.0)
    h = 1.0
    fd = (final_radius(440.0 + h) - final_radius(440.0 - h)) / (2 * h)
    assert np.isfinite(float(g))
    assert float(g) == pytest.approx(float(fd), rel=1e-3)


def test_environment_switches_it_off(monkeypatch, tmp_path):
    monkeypatch.setenv("IMRAX_NO_CACHE", "1")
    assert _cache.disabled_by_environment()
    monkeypatch.setenv("IMRAX_NO_CACHE", "0")
    assert not _cache.disabled_by_environment()
    monkeypatch.setenv("IMRAX_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert _cache.default_dir() == tmp_path / "elsewhere"


def test_cli_second_process_loads_instead_of_tracing(tmp_path):
    """Two `imrax simulate` processes on one cache: the first writes, the second only reads
    (and prints the same numbers); `--no-cache` and IMRAX_NO_CACHE write nothing."""
    env = {**os.environ, "IMRAX_CACHE_DIR": str(tmp_path / "c")}
    env.pop("IMRAX_NO_CACHE", None)
    env.pop("EQX_ON_ERROR", None)
    cmd = [sys.executable, "-m", "imrax", "simulate", "--gas", "polytropic", "--t-end",
           "4e-6", "--n-save", "41", "--solver", "Rodas5P"]
    outs = []
    for _ in range(2):
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        assert "imrax.cache" not in p.stderr
        outs.append(p.stdout)
    assert outs[0] == outs[1]
    files = sorted((tmp_path / "c" / "programs").glob("*.bin"))
    assert len(files) == 2                    # the solve and the summary's extrema
    stamp = [f.stat().st_mtime_ns for f in files]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert [f.stat().st_mtime_ns for f in files] == stamp   # read, not rewritten
    assert p.stdout == outs[0]
    for extra, env_var in (["--no-cache"], {}), ([], {"IMRAX_NO_CACHE": "1"}):
        env_off = {**env, "IMRAX_CACHE_DIR": str(tmp_path / "off"), **env_var}
        p = subprocess.run(cmd[:3] + extra + cmd[3:], env=env_off, capture_output=True,
                           text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        assert p.stdout == outs[0]
        assert not (tmp_path / "off").exists()
