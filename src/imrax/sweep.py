"""`imrax.sweep`: ensembles of bubbles, run batched, chunked and sharded over every device.

An ensemble is one base [`imrax.Bubble`][] and a batch of flat-named parameter values
(see [`imrax.parameter_names`][]) and/or nucleus sizes $R_0$:

```python
import numpy as np
import imrax

bubble = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
out = imrax.sweep.run(bubble, 40e-6,
                      parameters={"shear_modulus": np.linspace(200.0, 2000.0, 64)},
                      nuclei=np.array([0.15e-6, 0.21e-6, 0.3e-6]))
out.R.shape          # (64 * 3, n_save); out.shape == (64, 3)
out.R_max[out.ok]    # members that failed are masked, never raised
```

Members are solved with `jax.vmap` in chunks of `chunk_size` (one compiled program, reused by
every chunk, so memory stays bounded), and each chunk is split over all devices with
`jax.shard_map` (several CPU devices, GPUs, or the devices of several processes started with
`jax.distributed.initialize`: every process calls `run` with the same arguments and receives the
whole result). A new parameter value never recompiles.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from collections.abc import Mapping
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P
from jax.typing import ArrayLike

from ._bubble import Bubble
from ._parameters import parameter_names, with_parameters
from ._results import NAMES, code_of, describe
from ._solve import simulate

__all__ = ["SweepResult", "run", "grid"]


class SweepResult(eqx.Module):
    r"""The outcome of [`imrax.sweep.run`][]: host (NumPy) arrays, one row per member.

    Members are ordered with the parameter index slowest and the nucleus index fastest:
    member `i * n_nuclei + j` has parameter set `i` and nucleus `j` (`shape` gives
    `(n_parameter_sets, n_nuclei)`, or one entry when only one of the two is swept).

    **Fields:**

    - `parameters`: flat name -> values [SI], each shape `(B,)` (includes `"R0"` when
      `nuclei` was swept).
    - `t`: save times [s], shape `(n_save,)`.
    - `R`, `Rdot`, `p_b`: shape `(B, n_save)` [m, m/s, Pa]; NaN after a member's failure.
    - `T`: gas temperature `(B, n_save, n_nodes)` [K] when `save_temperature=True` and the gas
      resolves one, else `None`.
    - `result`: integer [`imrax.RESULTS`][] codes, shape `(B,)`; `-1` marks an invalid input
      (a non-finite or out-of-range value) that was not run.
    - `ok`: `result == RESULTS.successful`, shape `(B,)`.
    - `t_final`: time each member reached [s]; `num_steps`: solver steps.
    - `R_max`, `t_Rmax`, `R_collapse`, `t_collapse`: as [`imrax.Trajectory.max_radius`][] and
      [`imrax.Trajectory.first_collapse`][], NaN for failed members.
    - `shape`: the sweep's shape (see above).
    - `wall_time`: seconds spent in the batched solves (host clock).
    - `n_devices`: number of devices each chunk was sharded over (all processes).
    """

    parameters: dict
    t: np.ndarray
    R: np.ndarray
    Rdot: np.ndarray
    p_b: np.ndarray
    T: np.ndarray | None
    result: np.ndarray
    ok: np.ndarray
    t_final: np.ndarray
    num_steps: np.ndarray
    R_max: np.ndarray
    t_Rmax: np.ndarray
    R_collapse: np.ndarray
    t_collapse: np.ndarray
    shape: tuple = eqx.field(static=True)
    wall_time: float = eqx.field(static=True)
    n_devices: int = eqx.field(static=True, default=1)

    def __len__(self):
        return int(self.result.shape[0])

    def message(self, i: int) -> str:
        """Human-readable outcome of member `i`."""
        code = int(self.result[i])
        if code < 0:
            return "invalid input: a parameter value was not finite or out of range"
        return describe(code)

    def reshaped(self, name: str) -> np.ndarray:
        """Field `name` with the member axis unfolded into `shape`."""
        arr = getattr(self, name) if name not in self.parameters else self.parameters[name]
        return np.reshape(arr, self.shape + np.shape(arr)[1:])


def grid(**axes: ArrayLike) -> dict:
    """Cartesian product of 1-D value lists, flattened into a `parameters` mapping for
    [`imrax.sweep.run`][] (the last axis varies fastest).

    ```python
    imrax.sweep.grid(shear_modulus=[300.0, 600.0], viscosity=[0.05, 0.1, 0.2])  # 6 members
    ```
    """
    names = list(axes)
    vals = [np.asarray(axes[k], dtype=float).reshape(-1) for k in names]
    mesh = np.meshgrid(*vals, indexing="ij")
    return {k: m.reshape(-1) for k, m in zip(names, mesh)}


def _progress(done, total, t0, enabled):
    if not enabled:
        return
    frac = done / total
    width = 30
    bar = "#" * int(round(frac * width))
    elapsed = time.perf_counter() - t0
    eta = elapsed / frac - elapsed if frac > 0 else float("nan")
    sys.stderr.write(
        f"\rimrax.sweep [{bar:<{width}}] {done}/{total}  {elapsed:6.1f}s (eta {eta:5.1f}s)"
    )
    if done >= total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def _member_fn(bubble, t_end, ts, values, *, n_save, save_temperature, kwargs):
    """Solve one member (all arguments may be tracers); returns a dict of outputs."""
    b = with_parameters(bubble, **values) if values else bubble
    tr = simulate(b, t_end, ts=ts, n_save=n_save, throw=False, **dict(kwargs))
    R_max, t_Rmax, R_min, t_c = tr._extrema()  # one search for the maximum
    ok = tr.ok
    nan = jnp.nan
    out = dict(
        R=tr.R,
        Rdot=tr.Rdot,
        p_b=tr.p_b,
        result=code_of(tr.result),
        t_final=tr.t_final,
        num_steps=jnp.asarray(tr.stats["num_steps"], jnp.int32),
        R_max=jnp.where(ok, R_max, nan),
        t_Rmax=jnp.where(ok, t_Rmax, nan),
        R_collapse=jnp.where(ok, R_min, nan),
        t_collapse=jnp.where(ok, t_c, nan),
    )
    if save_temperature and tr.T is not None:
        out["T"] = tr.T
    return out


@functools.lru_cache(maxsize=32)
def _batched(mesh, n_save, save_temperature, kwargs):
    """The jitted (and, over several devices, shard-mapped) batch solve; cached so that a
    second sweep with the same static configuration reuses the compiled program."""
    member = functools.partial(
        _member_fn, n_save=n_save, save_temperature=save_temperature, kwargs=kwargs
    )
    batch = jax.vmap(member, in_axes=(None, None, None, 0))
    if mesh is None:
        return eqx.filter_jit(batch)

    def sharded(bubble, t_end, ts, values):
        fn = jax.shard_map(
            batch,
            mesh=mesh,
            in_specs=(P(), P(), P(), P("batch")),
            out_specs=P("batch"),
            check_vma=False,
        )
        return fn(bubble, t_end, ts, values)

    return eqx.filter_jit(sharded)


def _as_hashable(kwargs):
    items = []
    for k in sorted(kwargs):
        v = kwargs[k]
        try:
            hash(v)
        except TypeError as e:
            raise ValueError(
                f"`{k}` must be hashable to be passed through imrax.sweep.run "
                f"(got {type(v).__name__})."
            ) from e
        items.append((k, v))
    return tuple(items)


def _validate_members(bubble, values):
    """Boolean mask of members whose values pass the model's constructor checks."""
    B = next(iter(values.values())).shape[0] if values else 0
    good = np.ones(B, dtype=bool)
    for v in values.values():
        good &= np.isfinite(v)
    if not values:
        return good
    idx = np.flatnonzero(good)
    if idx.size == 0:
        return good
    try:  # fast path: every finite value at once (the checks are elementwise)
        with_parameters(bubble, **{k: v[idx] for k, v in values.items()})
        return good
    except ValueError:
        pass
    for i in idx:  # slow path: find the offending members
        try:
            with_parameters(bubble, **{k: float(v[i]) for k, v in values.items()})
        except ValueError:
            good[i] = False
    return good


def run(
    bubble: Bubble,
    t_end: float,
    *,
    parameters: Mapping[str, np.ndarray] | None = None,
    nuclei: Any = None,
    ts: ArrayLike | None = None,
    n_save: int = 201,
    chunk_size: int | None = None,
    devices: Any = None,
    progress: bool | None = None,
    save_temperature: bool = False,
    **simulate_kwargs: Any,
) -> SweepResult:
    r"""Solve an ensemble of bubbles and return a [`imrax.sweep.SweepResult`][].

    **Arguments:**

    - `bubble`: the base [`imrax.Bubble`][]; every member is `bubble` with some parameters
      replaced ([`imrax.with_parameters`][]).
    - `t_end`: end time [s], shared by all members.
    - `parameters`: flat parameter name -> 1-D array of values [SI], all of one length
      (members are the zipped rows; use [`imrax.sweep.grid`][] for a Cartesian product).
    - `nuclei`: 1-D array of stress-free radii $R_0$ [m]. With `parameters` as well, every
      parameter set is run at every nucleus size.
    - `ts`, `n_save`: save times, as [`imrax.simulate`][] (default 201 points).
    - `chunk_size`: members per compiled batch (rounded up to a multiple of the device
      count). Bounds memory; default `min(B, 64 * n_devices)`.
    - `devices`: devices to shard each chunk over; default `jax.devices()` (all devices of
      all processes). Pass `jax.devices()[:1]` for a single device.
    - `progress`: show a progress bar on stderr; default: when stderr is a terminal and
      there is more than one chunk. Only process 0 prints.
    - `save_temperature`: keep the gas temperature field (memory: `B * n_save * nodes`).
    - `**simulate_kwargs`: passed to [`imrax.simulate`][] (`solver`, `rtol`, `atol`,
      `max_steps`, ...); `throw` is always `False` here. R_max and the collapse are
      located on each member's accepted steps, a buffer of `max_steps` entries: keep
      `max_steps` near what the runs need (measured, 64 polytropic members on one CPU core:
      2.4 ms per member at `max_steps=16384`, 6.7 ms at 2e5, 1.9 ms for the solve alone),
      or pass `save_steps=False` to locate them on the save times instead.

    **Returns:** a [`imrax.sweep.SweepResult`][]. Failed members (a solver failure, or an
    invalid value such as a negative modulus or NaN) are flagged in `ok`/`result` and
    their samples are NaN; the sweep itself never raises for them.
    """
    if not isinstance(bubble, Bubble):
        raise ValueError(f"`bubble` must be an imrax.Bubble, got {type(bubble).__name__}.")
    if "throw" in simulate_kwargs:
        raise ValueError(
            "`throw` is not supported by imrax.sweep.run: failed members are "
            "reported in `ok` and `result`."
        )
    names = parameter_names(bubble)
    values = {}
    for k, v in dict(parameters or {}).items():
        if k not in names:
            raise ValueError(f"unknown parameter {k!r}; valid names: {', '.join(sorted(names))}.")
        arr = np.asarray(v, dtype=float)
        if arr.ndim != 1 or arr.size == 0:
            raise ValueError(
                f"`parameters[{k!r}]` must be a non-empty 1-D array, got shape {arr.shape}."
            )
        values[k] = arr
    lengths = {k: v.size for k, v in values.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"all `parameters` arrays must have one length, got {lengths}.")
    n_sets = next(iter(lengths.values())) if values else 1
    shape: tuple = (n_sets,) if values else ()
    if nuclei is not None:
        if "R0" in values:
            raise ValueError(
                "pass the nucleus sizes either as `nuclei` or as `parameters['R0']`, not both."
            )
        r0 = np.asarray(nuclei, dtype=float)
        if r0.ndim != 1 or r0.size == 0:
            raise ValueError(f"`nuclei` must be a non-empty 1-D array, got shape {r0.shape}.")
        values = {k: np.repeat(v, r0.size) for k, v in values.items()}
        values["R0"] = np.tile(r0, n_sets)
        shape = shape + (r0.size,)
    if not values:
        raise ValueError("give `parameters` and/or `nuclei`: the sweep has no members.")
    B = next(iter(values.values())).size

    devices = list(jax.devices() if devices is None else devices)
    n_dev = len(devices)
    if chunk_size is None:
        chunk_size = min(B, 64 * n_dev)
    if not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")
    chunk_size = int(math.ceil(chunk_size / n_dev) * n_dev)
    n_chunks = int(math.ceil(B / chunk_size))

    good = _validate_members(bubble, values)
    # Invalid members are run with the base bubble's values (then masked): the batch keeps
    # its shape, so nothing recompiles and nothing raises.
    base = {k: float(np.asarray(_get(bubble, names[k]))) for k in values}
    run_vals = {k: np.where(good, v, base[k]) for k, v in values.items()}

    mesh = Mesh(np.asarray(devices), ("batch",)) if n_dev > 1 else None
    fn = _batched(mesh, int(n_save), bool(save_temperature), _as_hashable(simulate_kwargs))
    t_end_a = jnp.asarray(t_end, dtype=float)
    ts_a = None if ts is None else jnp.asarray(ts, dtype=float)
    show = (sys.stderr.isatty() and n_chunks > 1) if progress is None else bool(progress)
    show = show and jax.process_index() == 0

    outs = []
    t0 = time.perf_counter()
    _progress(0, B, t0, show)
    for c in range(n_chunks):
        lo, hi = c * chunk_size, min((c + 1) * chunk_size, B)
        idx = np.arange(lo, lo + chunk_size)
        idx = np.minimum(idx, hi - 1)  # pad the last chunk by repeating its last member
        chunk = {k: v[idx] for k, v in run_vals.items()}
        if mesh is None:
            args = {k: jnp.asarray(v) for k, v in chunk.items()}
        else:
            sh = NamedSharding(mesh, P("batch"))
            args = {
                k: jax.make_array_from_callback(v.shape, sh, lambda i, v=v: v[i])
                for k, v in chunk.items()
            }
        out = fn(bubble, t_end_a, ts_a, args)
        out = _to_host(out)
        outs.append({k: v[: hi - lo] for k, v in out.items()})
        _progress(hi, B, t0, show)
    wall = time.perf_counter() - t0

    cat = {k: np.concatenate([o[k] for o in outs], axis=0) for k in outs[0]}
    result = np.where(good, cat["result"], -1).astype(np.int32)
    ok = result == NAMES.index("successful")
    nanify = lambda a: np.where(good.reshape((-1,) + (1,) * (a.ndim - 1)), a, np.nan)
    if ts is None:
        t = np.linspace(0.0, float(t_end), int(n_save))
    else:
        t = np.asarray(ts, dtype=float)
    return SweepResult(
        parameters={k: v.copy() for k, v in values.items()},
        t=t,
        R=nanify(cat["R"]),
        Rdot=nanify(cat["Rdot"]),
        p_b=nanify(cat["p_b"]),
        T=nanify(cat["T"]) if "T" in cat else None,
        result=result,
        ok=ok,
        t_final=nanify(cat["t_final"]),
        num_steps=np.where(good, cat["num_steps"], 0),
        R_max=nanify(cat["R_max"]),
        t_Rmax=nanify(cat["t_Rmax"]),
        R_collapse=nanify(cat["R_collapse"]),
        t_collapse=nanify(cat["t_collapse"]),
        shape=tuple(int(s) for s in shape),
        wall_time=float(wall),
        n_devices=n_dev,
    )


def _get(bubble, where):
    comp, field = where
    obj = bubble if comp is None else getattr(bubble, comp)
    return getattr(obj, field)


def _to_host(tree):
    """Gather a (possibly multi-process) sharded pytree onto every host as NumPy arrays."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return jax.tree_util.tree_map(
            np.asarray, multihost_utils.process_allgather(tree, tiled=True)
        )
    return jax.tree_util.tree_map(np.asarray, tree)
