"""`imrax.sweep`: batched results equal single solves; chunking, masking, no recompilation;
sharding over four forced host devices and over two `jax.distributed` processes. The sharded
tests start subprocesses: by default they run a small, short, explicit-solver sweep (a few
seconds of compilation each); the `slow` versions repeat them on the full Rodas5P scene
(`pytest -m slow tests/test_sweep.py`)."""

import json
import os
import socket
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import imrax
import imrax._solve as solve_mod

T_END = 30e-6
KW = dict(solver="Rodas5P", rtol=1e-6, atol=1e-8, n_save=121)
G = np.array([250.0, 440.0, 900.0, 2000.0, 5000.0, 9000.0])


def _bubble():
    return imrax.preset("agarose-0.3-qlkv", gas="polytropic")


@pytest.fixture(scope="module")
def base_sweep():
    return imrax.sweep.run(
        _bubble(),
        T_END,
        parameters={"shear_modulus": G},
        chunk_size=4,
        devices=jax.devices()[:1],
        **KW,
    )


def test_members_equal_single_solves(base_sweep):
    out = base_sweep
    assert out.shape == (G.size,) and len(out) == G.size and np.all(out.ok)
    for i in (0, 3, 5):
        b = imrax.with_parameters(_bubble(), shear_modulus=G[i])
        tr = imrax.simulate(b, T_END, **KW)
        scale = float(tr.max_radius()[0])
        # vmap changes the floating-point rounding, and the adaptive steps follow it: the two
        # agree to the solver's accuracy (its error at rtol 1e-6 is ~5e-4), not bitwise.
        assert np.max(np.abs(out.R[i] - np.asarray(tr.R))) / scale < 2e-5
        assert out.R_max[i] == pytest.approx(float(tr.max_radius()[0]), rel=1e-6)
        assert out.t_collapse[i] == pytest.approx(float(tr.first_collapse()[1]), rel=1e-5)
    # Physics, not just plumbing: a stiffer gel grows less.
    assert np.all(np.diff(out.R_max) < 0)


def test_chunking_padding_and_no_recompilation(base_sweep):
    """4 + 2 (padded) members equal one chunk of 6; new values reuse the compiled chunk."""
    one = imrax.sweep.run(
        _bubble(),
        T_END,
        parameters={"shear_modulus": G},
        chunk_size=6,
        devices=jax.devices()[:1],
        **KW,
    )
    np.testing.assert_allclose(one.R, base_sweep.R, rtol=1e-9, atol=0)
    before = solve_mod.trace_count()
    again = imrax.sweep.run(
        _bubble(),
        T_END,
        parameters={"shear_modulus": G * 1.1 + 3.0},
        chunk_size=4,
        devices=jax.devices()[:1],
        **KW,
    )
    assert solve_mod.trace_count() == before  # same chunk shape, new values: no new trace
    assert np.all(again.R_max < base_sweep.R_max)


def test_failed_and_invalid_members_are_masked_not_raised():
    vals = np.array([440.0, np.nan, -100.0, 600.0])
    out = imrax.sweep.run(
        _bubble(),
        T_END,
        parameters={"shear_modulus": vals},
        chunk_size=4,
        devices=jax.devices()[:1],
        **KW,
    )
    np.testing.assert_array_equal(out.ok, [True, False, False, True])
    np.testing.assert_array_equal(out.result[1:3], [-1, -1])
    assert np.all(np.isnan(out.R[1:3])) and np.all(np.isnan(out.R_max[1:3]))
    assert "invalid input" in out.message(2)
    # A solver failure (step budget) is reported per member as well.
    short = imrax.sweep.run(
        _bubble(),
        T_END,
        parameters={"shear_modulus": vals[:1]},
        devices=jax.devices()[:1],
        chunk_size=4,
        **{**KW, "max_steps": 20},
    )
    assert not short.ok[0] and "max_steps" in short.message(0)


def test_nuclei_outer_product_and_grid():
    grid = imrax.sweep.grid(shear_modulus=[300.0, 3000.0], viscosity=[0.05, 0.1, 0.2])
    assert grid["shear_modulus"].tolist() == [300.0] * 3 + [3000.0] * 3
    out = imrax.sweep.run(
        _bubble(),
        T_END,
        parameters={"shear_modulus": [300.0, 3000.0]},
        nuclei=[0.15e-6, 0.21e-6, 0.3e-6],
        chunk_size=4,
        devices=jax.devices()[:1],
        **KW,
    )
    assert out.shape == (2, 3)
    np.testing.assert_allclose(out.reshaped("R0")[1], [0.15e-6, 0.21e-6, 0.3e-6])
    R_max = out.reshaped("R_max")
    assert np.all(R_max[0] > R_max[1])  # softer gel grows more, at every nucleus size
    with pytest.raises(ValueError, match="unknown parameter"):
        imrax.sweep.run(_bubble(), T_END, parameters={"shear_modulu": [1.0]})
    with pytest.raises(ValueError, match="one length"):
        imrax.sweep.run(
            _bubble(), T_END, parameters={"shear_modulus": [1.0, 2.0], "viscosity": [0.1]}
        )


def test_progress_bar(capsys):
    imrax.sweep.run(
        _bubble(),
        T_END,
        parameters={"shear_modulus": G},
        chunk_size=4,
        progress=True,
        devices=jax.devices()[:1],
        **KW,
    )
    err = capsys.readouterr().err
    assert "imrax.sweep" in err and "4/6" in err and "6/6" in err


_SHARD_SCRIPT = textwrap.dedent("""
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np, imrax
    cfg = json.loads(sys.argv[1])
    G, t_end, kw = np.array(cfg["G"]), cfg["t_end"], cfg["kw"]
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    assert len(jax.devices()) == 4
    many = imrax.sweep.run(b, t_end, parameters={"shear_modulus": G}, chunk_size=4, **kw)
    one = imrax.sweep.run(b, t_end, parameters={"shear_modulus": G}, chunk_size=4,
                          devices=jax.devices()[:1], **kw)
    np.savez(sys.argv[2], R4=many.R, R1=one.R, Rmax4=many.R_max, Rmax1=one.R_max,
             ok=many.ok, n=many.n_devices)
""")


def _assert_same_members(R, R_max, R_ref, R_max_ref):
    """Equal to the solver's accuracy. Different XLA programs (sharded, vmapped, single) round
    differently and the adaptive steps follow the rounding, so agreement is ~1e-6, not
    bitwise; a misplaced or lost member would differ by ~1e-1 (the G values differ by 2x)."""
    assert R.shape == R_ref.shape
    err = np.max(np.abs(R - R_ref), axis=1) / R_max_ref
    assert np.all(err < 2e-5), err
    np.testing.assert_allclose(R_max, R_max_ref, rtol=1e-6)


def _env(n_devices):
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={n_devices}"
    env["JAX_PLATFORMS"] = "cpu"
    return env


#: The default (fast) sharded runs: growth phase only, explicit solver, one member per device.
SMALL = dict(
    G=[250.0, 900.0, 2000.0, 9000.0, 440.0],
    t_end=6e-6,
    kw=dict(solver="Tsit5", rtol=1e-7, atol=1e-9, n_save=31),
)
FULL = dict(G=G.tolist(), t_end=T_END, kw=KW)


def _four_devices(tmp_path, cfg):
    out = tmp_path / "shard.npz"
    subprocess.run(
        [sys.executable, "-c", _SHARD_SCRIPT, json.dumps(cfg), str(out)],
        env=_env(4),
        check=True,
        timeout=900,
    )
    d = np.load(out)
    assert int(d["n"]) == 4 and np.all(d["ok"])
    assert d["R4"].shape == (len(cfg["G"]), cfg["kw"]["n_save"])
    _assert_same_members(d["R4"], d["Rmax4"], d["R1"], d["Rmax1"])
    return d


def test_sharded_over_four_host_devices_equals_single_device_small(tmp_path):
    """5 members over 4 devices (two chunks of 4, the second padded)."""
    d = _four_devices(tmp_path, SMALL)
    assert np.all(np.diff(d["Rmax4"][:4]) < 0)  # stiffer gel, smaller bubble: order kept


@pytest.mark.slow
def test_sharded_over_four_host_devices_equals_single_device(tmp_path):
    _four_devices(tmp_path, dict(FULL, G=G[:5].tolist()))


_DIST_SCRIPT = textwrap.dedent("""
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    pid, port, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}", num_processes=2,
                               process_id=pid, initialization_timeout=300)
    import numpy as np, imrax
    assert jax.process_count() == 2 and len(jax.devices()) == 4
    cfg = json.loads(sys.argv[4])
    G, t_end, kw = np.array(cfg["G"]), cfg["t_end"], cfg["kw"]
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    res = imrax.sweep.run(b, t_end, parameters={"shear_modulus": G}, chunk_size=4, **kw)
    np.savez(out, R=res.R, R_max=res.R_max, ok=res.ok, n=res.n_devices)
    jax.distributed.shutdown()
""")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _two_processes(tmp_path, cfg):
    port = str(_free_port())
    outs = [tmp_path / f"p{i}.npz" for i in range(2)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _DIST_SCRIPT, str(i), port, str(outs[i]), json.dumps(cfg)],
            env=_env(2),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        for i in range(2)
    ]
    logs = []
    for p in procs:
        try:
            logs.append(p.communicate(timeout=900)[0].decode(errors="replace"))
        except subprocess.TimeoutExpired:
            for q in procs:
                q.kill()
            raise
    for p, log in zip(procs, logs):
        assert p.returncode == 0, log[-3000:]
    return [np.load(out) for out in outs]


@pytest.mark.slow  # ~18 s: two processes under jax.distributed; sharding: the test above
def test_two_process_distributed_equals_single_process_small(tmp_path):
    """Two local CPU processes (2 devices each) share one sweep through jax.distributed;
    every process gets the whole result, equal to the single-process one."""
    ref = imrax.sweep.run(
        _bubble(),
        SMALL["t_end"],
        parameters={"shear_modulus": SMALL["G"]},
        chunk_size=4,
        devices=jax.devices()[:1],
        **SMALL["kw"],
    )
    for d in _two_processes(tmp_path, SMALL):
        assert int(d["n"]) == 4 and np.all(d["ok"])
        _assert_same_members(d["R"], d["R_max"], ref.R, ref.R_max)


@pytest.mark.slow
def test_two_process_distributed_equals_single_process(tmp_path, base_sweep):
    for d in _two_processes(tmp_path, FULL):
        assert int(d["n"]) == 4 and np.all(d["ok"])
        _assert_same_members(d["R"], d["R_max"], base_sweep.R, base_sweep.R_max)
