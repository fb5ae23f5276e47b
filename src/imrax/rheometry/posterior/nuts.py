r"""The No-U-Turn sampler (blackjax) as an object with its settings: every chain and the
warm-up in one compiled program, the chains split over the local devices."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from ..._progress import Progress
from .density import _guarded

__all__ = ["NUTS", "Chains"]


def _report_iteration(progress: Progress, n_warm: int, total: int, i) -> None:
    """Host side of the sampling program's progress callback: iteration `i` is done."""
    i = int(i) + 1
    if i <= n_warm:
        what = f"warm-up {i}/{n_warm}"
    else:
        what = f"warm-up {n_warm}/{n_warm}, draws {i - n_warm}/{total - n_warm}"
    progress.update(i / total, what, final=i == total)


def _count(name: str, v, lo: int) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise ValueError(f"`{name}` must be an integer >= {lo}, got {v!r}.")


def _where_chain(ok, a, b):
    ok = jnp.reshape(ok, ok.shape + (1,) * (a.ndim - ok.ndim))
    return jnp.where(ok, a, b)


def _pooled_metric(s1, s2, cnt, inv_mass):
    """The pooled covariance of the chains' stage-1 positions (sums `s1`, `s2` of `cnt`
    draws), shrunk toward the regularised Laplace covariance `inv_mass` (Stan's shrinkage,
    toward a better target), and whether it is a usable metric."""
    mean = s1 / jnp.maximum(cnt, 1)
    S = (s2 - cnt * jnp.outer(mean, mean)) / jnp.maximum(cnt - 1, 1)
    S = 0.5 * (S + S.T)
    S = (cnt / (cnt + 5.0)) * S + (5.0 / (cnt + 5.0)) * inv_mass
    return S, jnp.all(jnp.isfinite(S)) & jnp.all(jnp.linalg.eigvalsh(S) > 0)


def _run(
    logdensity,
    z_init,
    z_fallback,
    inv_mass,
    step0,
    key,
    n_warm1,
    n_warm2,
    n_draws,
    max_depth,
    target,
    vectorized,
    segment=None,
    carry_in=None,
    chain_slice=None,
    progress=None,
):
    """The whole sampling program: one `lax.scan` over warm-up and draws, the chains
    advanced inside each iteration (`vmap` or `lax.map`), so that the NUTS kernel is
    traced once and the warm-up can pool the chains to estimate the metric.

    Chains split over devices run it in two segments, so that the metric pools every
    device's chains: `segment="stage1"` (the first `n_warm1` iterations from the starts;
    returns the carry with the pooling sums, no metric switch) and `segment="rest"` (from
    `carry_in`, whose sums the host has replaced by the pooled ones: the switch first, then
    the remaining iterations). `chain_slice = (first, total)`: these chains are
    `first, first + 1, ...` of `total` (their random keys are those chains' keys).
    `progress`: an `imrax._progress.Progress` told of each iteration by a host callback
    (only the program of the first chains reports; none is compiled without it)."""
    import blackjax
    from blackjax.adaptation.step_size import dual_averaging_adaptation

    def ld(z):
        return _guarded(z, logdensity)

    kernel = blackjax.nuts.build_kernel()
    n_chains, p = z_init.shape
    n_warm = n_warm1 + n_warm2
    total = n_warm + n_draws
    first = n_warm1 // 2  # the stage-1 iterations pooled for the metric: [first, n_warm1)
    da_init, da_update, da_final = dual_averaging_adaptation(target)
    da_init, da_update, da_final = jax.vmap(da_init), jax.vmap(da_update), jax.vmap(da_final)

    def select(c, a, b):
        return jax.tree_util.tree_map(lambda u, v: jnp.where(c, u, v), a, b)

    def switch_metric(da, metric, s1, s2, cnt):
        # end of stage 1: the pooled metric; the step sizes restart
        S, good = _pooled_metric(s1, s2, cnt, inv_mass)
        return da_init(da_final(da)), jnp.where(good, S, metric)

    local_switch = segment is None and bool(n_warm1 and n_warm2)

    def body(carry, inp):
        i, k = inp
        states, da, metric, eps_fixed, s1, s2, cnt = carry
        warm = i < n_warm
        eps = jnp.where(warm, jnp.exp(da.log_step_size), eps_fixed)

        def step(args):
            kk, st, e = args
            return kernel(kk, st, ld, e, metric, max_num_doublings=max_depth)

        c0, c_all = (0, n_chains) if chain_slice is None else chain_slice
        chain_args = (jax.random.split(k, c_all)[c0 : c0 + n_chains], states, eps)
        # vectorized: one batched trajectory (each leapfrog step is one batched gradient,
        # as long as the longest chain's); sequential: each chain its own
        states, info = jax.vmap(step)(chain_args) if vectorized else jax.lax.map(step, chain_args)
        acc = jnp.where(jnp.isfinite(info.acceptance_rate), info.acceptance_rate, 0.0)
        da = select(warm, da_update(da, acc), da)
        # pool the chains' positions of stage 1's second half
        take = (i >= first) & (i < n_warm1)
        x = states.position
        s1 = s1 + jnp.where(take, jnp.sum(x, axis=0), 0.0)
        s2 = s2 + jnp.where(take, x.T @ x, 0.0)
        cnt = cnt + jnp.where(take, n_chains, 0)
        if local_switch:
            da_s, metric_s = switch_metric(da, metric, s1, s2, cnt)
            sw = i == n_warm1 - 1
            da = select(sw, da_s, da)
            metric = jnp.where(sw, metric_s, metric)
        eps_fixed = jnp.where(i == n_warm - 1, da_final(da), eps_fixed)
        if progress is not None and (chain_slice is None or chain_slice[0] == 0):
            jax.debug.callback(partial(_report_iteration, progress, n_warm, total), i)
        out = {
            "position": x,
            "lp": states.logdensity,
            "acceptance_rate": info.acceptance_rate,
            "diverging": info.is_divergent,
            "n_steps": info.num_integration_steps,
            "tree_depth": info.num_trajectory_expansions,
            "energy": info.energy,
        }
        return (states, da, metric, eps_fixed, s1, s2, cnt), out

    if carry_in is None:
        # the starts and the fallback in one batched evaluation (one copy of the gradient's
        # program besides the kernel's: compiling it is most of the compile time)
        both = jax.vmap(lambda z: blackjax.nuts.init(z, ld))(
            jnp.concatenate([z_init, z_fallback[None]], axis=0)
        )
        states = jax.tree_util.tree_map(lambda a: a[:n_chains], both)
        fb = jax.tree_util.tree_map(lambda a: a[n_chains], both)
        ok = jnp.isfinite(states.logdensity)
        fb_ok = jnp.isfinite(fb.logdensity)
        states = jax.tree_util.tree_map(lambda a, b: _where_chain(ok, a, b), states, fb)
        carry = (
            states,
            da_init(step0),
            inv_mass,
            step0,
            jnp.zeros(p),
            jnp.zeros((p, p)),
            jnp.asarray(0),
        )
    else:
        carry, ok, fb_ok = carry_in
        states, da, metric, eps_fixed, s1, s2, cnt = carry
        if n_warm1 and n_warm2:
            da, metric = switch_metric(da, metric, s1, s2, cnt)
        carry = (states, da, metric, eps_fixed, s1, s2, cnt)
    i0, i1 = {None: (0, total), "stage1": (0, n_warm1), "rest": (n_warm1, total)}[segment]
    inputs = (jnp.arange(i0, i1), jax.random.split(key, total)[i0:i1])
    carry, trace = jax.lax.scan(body, carry, inputs)
    # (iterations, chains, ...) -> (chains, iterations, ...)
    trace = jax.tree_util.tree_map(lambda a: jnp.swapaxes(a, 0, 1), trace)
    _, _, metric, eps, *_ = carry
    return trace, eps, metric, ok, fb_ok, (carry, ok, fb_ok)


class Chains(eqx.Module):
    """What [`imrax.rheometry.posterior.NUTS`][]`.run` returns (host arrays).

    - `z`: draws, shape `(chains, draws, p)`.
    - `stats`: `{"lp", "acceptance_rate", "diverging", "n_steps", "tree_depth", "energy"}`,
      each `(chains, draws)`.
    - `step_size`: the adapted step size of each chain; `metric`: the inverse mass matrix
      used for the draws (`(p, p)`).
    - `warmup_steps`, `warmup_divergences`: leapfrog steps and divergences per warm-up
      iteration, `(chains, warmup)`.
    - `started_at_fallback`: chains whose start had a non-finite density (started at the
      fallback point instead).
    - `wall_time`, `compile_time`: seconds (all; tracing and compiling).
    - `chain_method`: `"vectorized"` or `"sequential"`; `n_devices`: the devices the
      chains were split over.
    """

    z: np.ndarray
    stats: dict
    step_size: np.ndarray
    metric: np.ndarray
    warmup_steps: np.ndarray
    warmup_divergences: np.ndarray
    started_at_fallback: np.ndarray
    wall_time: float
    compile_time: float
    chain_method: str
    n_devices: int = 1

    @property
    def gradients(self) -> int:
        """Log-density gradients evaluated, all chains, warm-up included (one per leapfrog
        step, plus one per chain at the start)."""
        return int(np.sum(self.stats["n_steps"]) + np.sum(self.warmup_steps) + self.z.shape[0] + 1)

    @property
    def gradient_rounds(self) -> int:
        """For `"vectorized"` chains: the batched gradient evaluations run in sequence, at
        least the longest chain's steps per iteration (a lower bound: the batched tree
        doublings each run as long as the longest chain's). For `"sequential"` chains the
        cost is `gradients` instead."""
        return int(
            np.sum(np.max(self.stats["n_steps"], axis=0))
            + np.sum(np.max(self.warmup_steps, axis=0, initial=0))
            + 2
        )


class NUTS(eqx.Module):
    r"""The No-U-Turn sampler (blackjax) and its settings: give it as `sampler=` to
    [`imrax.rheometry.posterior.sample`][], or `run` it on any log density.

    The warm-up adapts each chain's step size by dual averaging (target acceptance
    `target_accept`). With `adapt_metric`, it runs in two stages: 40 % with the given
    inverse mass matrix (the fits use the regularised Laplace covariance), then 60 % with
    the covariance of the pooled draws of the first stage's second half (shrunk toward
    it), step sizes re-adapted. Draws then use the final step sizes and metric. The cost
    is about `(warmup + draws)` times the mean leapfrog steps (at most $2^d - 1$, $d$ =
    `max_tree_depth`) gradients of the log density per chain.

    **Arguments:**

    - `chains`: independent chains (default 4).
    - `warmup`, `draws`: iterations of each chain (default 300 and 500).
    - `max_tree_depth`: $d$, the cap on NUTS doublings (default 5: at most 31 leapfrog
      steps a draw; the whitened posterior rarely needs more than 7).
    - `target_accept`: dual averaging's target mean acceptance (default 0.8).
    - `adapt_metric`: re-estimate the metric from the warm-up (see above; default true).
    - `init_scale`: the spread of the starts around the optimum, in Laplace standard
      deviations ([`imrax.rheometry.posterior.sample`][]; default 1).
    - `step_size`: the initial step size (in whitened units, ~0.5 suits an $O(1)$ problem).
    - `chain_method`: `"vectorized"` (`jax.vmap` over the chains: one batched trajectory,
      each leapfrog step one batched gradient; the default on a GPU) or `"sequential"`
      (`jax.lax.map`: each chain its own trajectory; the default on a CPU, where a
      batched solve costs nearly as much as the solves one after another).
    - `devices`: the devices the chains are split over, a number or a sequence of
      devices; default as many of `jax.local_devices()` as divide the number of chains.
      Each device runs its share of the chains (by `chain_method`) in its own program and
      thread; the warm-up's metric pools every device's chains (the program runs in two
      segments, the pooled sums passed between them) and every chain keeps its random
      keys: the same algorithm as on one device (the pooled sums are added in another
      order, and that rounding can make long chains part ways). On a CPU with
      several cores, start Python with `XLA_FLAGS=--xla_force_host_platform_device_count=N`
      (or call `jax.config.update("jax_num_cpu_devices", N)` before any computation) to
      get N host devices: 4 chains on 2 devices sampled 1.03-1.98x faster than on one in
      three runs on a 2-core VM (whose timings vary by ~30 %), compiling took 2-3x longer
      (`benchmarks/posterior_devices.py`, `docs/posterior.md`).
    """

    chains: int = 4
    warmup: int = 300
    draws: int = 500
    max_tree_depth: int = 5
    target_accept: float = 0.8
    adapt_metric: bool = True
    init_scale: float = 1.0
    step_size: float = 0.5
    chain_method: str | None = None
    devices: int | Sequence | None = None

    def __check_init__(self):
        if (
            isinstance(self.chains, bool)
            or not isinstance(self.chains, (int, np.integer))
            or self.chains < 1
        ):
            raise ValueError(f"`chains` must be a positive integer, got {self.chains!r}.")
        _count("warmup", self.warmup, 0)
        _count("draws", self.draws, 1)
        _count("max_tree_depth", self.max_tree_depth, 1)
        if not 0 < self.target_accept < 1:
            raise ValueError(f"`target_accept` must lie in (0, 1), got {self.target_accept!r}.")
        if not (math.isfinite(self.step_size) and self.step_size > 0):
            raise ValueError(f"`step_size` must be positive, got {self.step_size!r}.")
        if not (math.isfinite(self.init_scale) and self.init_scale >= 0):
            raise ValueError(f"`init_scale` must be >= 0, got {self.init_scale!r}.")
        if self.chain_method not in (None, "vectorized", "sequential"):
            raise ValueError(
                f"`chain_method` must be 'vectorized' or 'sequential', got {self.chain_method!r}."
            )

    def resolved_chain_method(self) -> str:
        """`chain_method`, or its default for the backend (sequential on a CPU)."""
        if self.chain_method is not None:
            return self.chain_method
        return "sequential" if jax.default_backend() == "cpu" else "vectorized"

    def describe(self) -> str:
        """One line for a progress message, e.g. `4 chains x 300 warm-up + 500 draws`."""
        return f"{self.chains} chains x {self.warmup} warm-up + {self.draws} draws"

    def run(
        self,
        logdensity: Callable[[jax.Array], jax.Array],
        z_init: ArrayLike,
        *,
        inverse_mass_matrix: ArrayLike,
        seed: int = 0,
        z_fallback: ArrayLike | None = None,
        progress: Progress | None = None,
    ) -> Chains:
        r"""NUTS on any log density, every chain and the warm-up in one compiled program.

        **Arguments:**

        - `logdensity`: `z -> ln p(z)` (traceable; a non-finite value is a rejected point).
        - `z_init`: starts, shape `(chains, p)`.
        - `inverse_mass_matrix`: `(p, p)`, e.g. the Laplace covariance (whitening).
        - `seed`: the random seed.
        - `z_fallback`: the start (`(p,)`) of a chain whose `z_init` has a non-finite
          density (default the first start).
        - `progress`: reports each iteration (warm-up and draws, elapsed, time left)
          through a host callback; `None` (default): no callback is compiled.

        **Returns:** a [`imrax.rheometry.posterior.Chains`][].
        """
        z_init = jnp.asarray(z_init, dtype=float)
        if z_init.ndim != 2:
            raise ValueError(f"`z_init` must have shape (chains, p), got {z_init.shape}.")
        chains, p = z_init.shape
        M = jnp.asarray(inverse_mass_matrix, dtype=float)
        if M.shape != (p, p):
            raise ValueError(f"`inverse_mass_matrix` must have shape ({p}, {p}), got {M.shape}.")
        if chains != self.chains:
            raise ValueError(f"`z_init` has {chains} starts for NUTS(chains={self.chains}).")
        warmup, draws, max_tree_depth = self.warmup, self.draws, self.max_tree_depth
        target_accept, adapt_metric, step_size = (
            self.target_accept,
            self.adapt_metric,
            self.step_size,
        )
        chain_method = self.resolved_chain_method()
        vectorized = chain_method == "vectorized"
        devs = _chain_devices(self.devices, chains)
        n1 = int(round(0.4 * warmup)) if (adapt_metric and warmup >= 20) else 0
        n2 = int(warmup) - n1
        zf = z_init[0] if z_fallback is None else jnp.asarray(z_fallback, dtype=float)
        eps0 = jnp.full((chains,), float(step_size))
        key = jax.random.key(int(seed))
        per = chains // len(devs)
        # one program per device, each with its share of the chains (device 0 the first ones,
        # with the seed's key, so that its chains are those of a one-device run of them)
        parts = []
        for d, dev in enumerate(devs):
            sl = slice(d * per, (d + 1) * per)
            dyn = (
                logdensity,
                z_init[sl],
                zf,
                M,
                eps0[sl],
                key,
            )
            if len(devs) > 1:
                dyn = jax.tree_util.tree_map(
                    lambda x, dev=dev: jax.device_put(x, dev) if eqx.is_array(x) else x, dyn
                )
            parts.append(
                (*dyn, n1, n2, int(draws), int(max_tree_depth), float(target_accept), vectorized)
            )
        where = [(d * per, chains) for d in range(len(devs))]
        t0 = time.perf_counter()
        program = eqx.filter_jit(_run)
        if len(devs) == 1 or not (n1 and n2):
            compiled = _on_devices(
                lambda aw: program.lower(*aw[0], chain_slice=aw[1], progress=progress).compile(),
                list(zip(parts, where)),
            )
            t_compile = time.perf_counter() - t0
            outs = _on_devices(
                lambda caw: jax.block_until_ready(
                    caw[0](*caw[1], chain_slice=caw[2], progress=progress)
                ),
                list(zip(compiled, parts, where)),
            )
        else:
            # stage 1 on every device, the pooled sums of all chains, then the rest: the
            # same adaptation as on one device
            def first(aw):
                a, w = aw
                c = program.lower(*a, "stage1", chain_slice=w, progress=progress).compile()
                t = time.perf_counter()
                return jax.block_until_ready(
                    c(*a, "stage1", chain_slice=w, progress=progress)
                ), time.perf_counter() - t

            res1 = _on_devices(first, list(zip(parts, where)))
            t_compile = time.perf_counter() - t0 - max(t for _, t in res1)
            outs1 = [o for o, _ in res1]
            carries = [o[5][0] for o in outs1]
            pooled = [sum(np.asarray(c[k]) for c in carries) for k in (4, 5, 6)]

            def rest(arg):
                a, o, dev, w = arg
                carry, ok1, fb1 = o[5]
                cin = ((*carry[:4], *(jax.device_put(v, dev) for v in pooled)), ok1, fb1)
                t = time.perf_counter()
                c = program.lower(*a, "rest", cin, chain_slice=w, progress=progress).compile()
                dt = time.perf_counter() - t
                return jax.block_until_ready(
                    c(*a, "rest", cin, chain_slice=w, progress=progress)
                ), dt

            res2 = _on_devices(rest, list(zip(parts, outs1, devs, where)))
            t_compile += max(t for _, t in res2)
            outs = [
                (
                    jax.tree_util.tree_map(
                        lambda u, v: np.concatenate([u, v], axis=1), o1[0], o2[0]
                    ),
                    *o2[1:3],
                    o1[3],
                    o1[4],
                )
                for o1, (o2, _) in zip(outs1, res2, strict=True)
            ]
        if not bool(outs[0][4]) and not all(bool(np.all(o[3])) for o in outs):
            raise ValueError(
                "the log density is not finite at `z_fallback` nor at some start "
                "(a failed solve, or a start outside a prior's support)."
            )
        trace = {k: np.concatenate([np.asarray(o[0][k]) for o in outs], axis=0) for k in outs[0][0]}
        eps = np.concatenate([np.asarray(o[1]) for o in outs])
        metric = np.asarray(outs[0][2])
        ok = np.concatenate([np.asarray(o[3]) for o in outs])
        n_warm = n1 + n2
        warm = {k: v[:, :n_warm] for k, v in trace.items()}
        trace = {k: v[:, n_warm:] for k, v in trace.items()}
        z = trace.pop("position")
        return Chains(
            z=z,
            stats=trace,
            step_size=eps,
            metric=metric,
            warmup_steps=warm["n_steps"],
            warmup_divergences=warm["diverging"],
            started_at_fallback=~ok,
            wall_time=time.perf_counter() - t0,
            compile_time=t_compile,
            chain_method=chain_method,
            n_devices=len(devs),
        )


def _on_devices(fn, items):
    """`[fn(x) for x in items]`, each in its own thread when there are several (XLA
    releases the GIL while it compiles and runs, and a CPU device runs a program on the
    calling thread: one thread per device is what puts each device on its own core)."""
    if len(items) == 1:
        return [fn(items[0])]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(len(items)) as pool:
        return list(pool.map(fn, items))


def _chain_devices(devices, chains: int) -> list:
    """The devices the chains are split over (in equal shares)."""
    local = jax.local_devices()
    if devices is None:
        n = max(d for d in range(1, len(local) + 1) if chains % d == 0)
        devs = local[:n]
    elif isinstance(devices, bool):
        raise ValueError(f"`devices` must be a number of devices or a sequence, got {devices}.")
    elif isinstance(devices, (int, np.integer)):
        if not 1 <= devices <= len(local):
            raise ValueError(
                f"`devices` must lie in [1, {len(local)}] (the local devices), got {devices}; "
                "for more host devices set XLA_FLAGS=--xla_force_host_platform_device_count=N "
                "before jax starts."
            )
        devs = local[: int(devices)]
    else:
        devs = list(devices)
        if not devs:
            raise ValueError("`devices` must name at least one device.")
    if chains % len(devs):
        raise ValueError(
            f"`chains` ({chains}) must be a multiple of the number of devices ({len(devs)}): "
            "change `chains` or `devices`."
        )
    return devs
