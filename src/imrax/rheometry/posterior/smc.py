r"""Adaptive tempered sequential Monte Carlo (blackjax) as an object with its settings:
particles carried from a Gaussian (mixture) reference to the posterior, the runs batched."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from ..._extras import require_sampler
from ..._progress import Progress

__all__ = ["SMC", "Particles"]


class Particles(eqx.Module):
    """What [`imrax.rheometry.posterior.SMC`][]`.run` returns (host arrays).

    - `z`: equal-weight draws at the target, shape `(runs, particles, p)`.
    - `lp`: their log densities, `(runs, particles)`.
    - `temperatures`: each run's tempering schedule (from 0, the reference, to 1).
    - `acceptance`, `jump_acceptance`: each run's mean acceptance per stage of the
      random-walk steps and of the jumps proposed from the reference.
    - `log_evidence`: each run's estimate of $\\ln \\int p$ (the reference is
      normalised): runs that disagree by much more than a few tenths found different
      parts of the target.
    - `evaluations`: log-density evaluations, all runs (batched over the particles).
    - `wall_time`: seconds, all runs; `compile_time`: seconds of the first stage
      (tracing and compiling, and that stage's run).
    """

    z: np.ndarray
    lp: np.ndarray
    temperatures: list
    acceptance: list
    jump_acceptance: list
    log_evidence: np.ndarray
    evaluations: int
    wall_time: float
    compile_time: float


def _log_normal(d, L):
    r"""$\ln N(d; 0, LL^T)$ less $\tfrac p2 \ln 2\pi$ ($L$ lower-triangular)."""
    w = jax.scipy.linalg.solve_triangular(L, d, lower=True)
    return -0.5 * jnp.sum(w**2) - jnp.sum(jnp.log(jnp.diag(L)))


class _Tempering(eqx.Module):
    r"""The tempering path of [`imrax.rheometry.posterior.SMC`][]: the reference
    $\ln q$ (a mixture of Gaussians $N(m_k, L_kL_k^T)$: the rows of `mean`, `chol`,
    with weights $e^{w_k}$, `log_weight`; padded components have weight 0, so that a
    number of centres compiles once for every count up to a multiple of 16) and the
    increment $\ln p - \ln q$."""

    logdensity: Callable
    mean: jnp.ndarray
    chol: jnp.ndarray
    log_weight: jnp.ndarray
    support: Callable | None = None
    log_inside: jnp.ndarray | float = 0.0

    def _inside(self, u):
        return jnp.asarray(True) if self.support is None else self.support(u)

    def reference(self, u):
        # the mixture truncated to the support (renormalised by the fraction inside)
        lk = self._responsibilities(u)
        lq = jax.scipy.special.logsumexp(lk) - 0.5 * self.mean.shape[1] * math.log(2 * math.pi)
        return jnp.where(self._inside(u), lq - self.log_inside, -1e150)

    def draw_reference(self, key):
        ka, kb = jax.random.split(key)
        k = jax.random.categorical(ka, self.log_weight)
        eps = jax.random.normal(kb, self.mean.shape[1:], dtype=self.mean.dtype)
        return self.mean[k] + self.chol[k] @ eps

    def _responsibilities(self, u):
        return jax.vmap(lambda m, L: _log_normal(u - m, L))(self.mean, self.chol) + self.log_weight

    def _local_chol(self, u, scale):
        """The local random walk's $cL_k$: $k$ the reference component nearest `u`
        (highest responsibility), $c$ = `scale`."""
        return scale * self.chol[jnp.argmax(self._responsibilities(u))]

    def _local_step(self, u, v, scale):
        r"""$\ln Q(v \mid u)$ of the local random walk, $N(u, c^2 L_k L_k^T)$."""
        return _log_normal(v - u, self._local_chol(u, scale))

    def move(self, rng_key, state, logdensity_fn, scale):
        """One move of a particle at the current temperature: an independence
        Metropolis-Hastings step proposing from the reference (a jump anywhere along the
        valley its centres cover), then a random-walk Metropolis step shaped by the
        reference component nearest the particle (the valley's local cross-section:
        a global covariance of particles spread along a curved valley proposes off it),
        `scale` times that component's covariance. Returns the state and both
        acceptances."""
        import blackjax

        rw = blackjax.mcmc.random_walk
        k1, k2 = jax.random.split(rng_key)
        # blackjax's energy of a -> b is -ln p(b) - f(b, a), its acceptance
        # exp(E(b -> a) - E(a -> b)): the Metropolis-Hastings ratio
        # p(b) Q(a | b) / (p(a) Q(b | a)) needs f(b, a) = ln Q(a | b)
        state, jump = rw.build_rmh()(
            k1,
            state,
            logdensity_fn,
            lambda key, u: self.draw_reference(key),
            lambda b, a: self.reference(a.position),
        )

        def local(key, u):
            return u + self._local_chol(u, scale) @ jax.random.normal(key, u.shape, dtype=u.dtype)

        state, walk = rw.build_rmh()(
            k2,
            state,
            logdensity_fn,
            local,
            lambda b, a: self._local_step(b.position, a.position, scale),
        )
        return state, (walk.acceptance_rate, jump.acceptance_rate)

    def increment(self, u):
        # zero density as a finite -1e150: the tempered density q^(1-b) p^b at b = 0 is
        # then q, where -inf would give 0 x -inf = NaN. Outside the support the model is
        # not solved at all (a point far outside, alpha = 130, can take a solver's every
        # step): it is evaluated at the first centre instead and the value discarded
        inside = self._inside(u)
        v = self.logdensity(jnp.where(inside, u, self.mean[0]))
        return jnp.where(inside & jnp.isfinite(v), v - self.reference(u), -1e150)


def _smc_kernel(path: _Tempering, target_ess: float):
    import blackjax
    from blackjax.smc import adaptive_tempered, resampling

    return adaptive_tempered.build_kernel(
        logprior_fn=path.reference,
        loglikelihood_fn=path.increment,
        mcmc_step_fn=path.move,
        mcmc_init_fn=blackjax.mcmc.random_walk.init,
        resampling_fn=resampling.systematic,
        target_ess=target_ess,
    )


@eqx.filter_jit
def _batched_logdensity(logdensity, u):
    return jax.vmap(logdensity)(u)


@eqx.filter_jit
def _batched_jacobian(residual_fn, z):
    return jax.vmap(jax.jacfwd(residual_fn))(z)


@eqx.filter_jit
def _smc_stage(path, keys, states, scales, mcmc_steps, target_ess):
    """One SMC stage of every run together (`jax.vmap` over the runs: one batch of all
    their particles per move): resample, `mcmc_steps` moves (`_Tempering.move`, the
    local walk's scale `scales`) at the current temperature, re-weight to the next (a run
    already at 1 stays there, its weights uniform). Returns the states, each run's mean
    acceptances (walk, jump) and log evidence increment."""

    def one(key, state, scale):
        new, info = _smc_kernel(path, target_ess)(key, state, mcmc_steps, {"scale": scale[None]})
        walk, jump = info.update_info
        return new, jnp.mean(walk), jnp.mean(jump), info.log_likelihood_increment

    return jax.vmap(one)(keys, states, scales)


class SMC(eqx.Module):
    r"""Adaptive tempered sequential Monte Carlo (blackjax) and its settings: give it as
    `sampler=` to [`imrax.rheometry.posterior.sample`][], or `run` it on any log density.

    Particles drawn from a Gaussian reference $q = N(\text{mean}, s^2\,\text{cov})$
    ($s$ = `reference_scale`; with several means, an equal mixture of such Gaussians,
    one at each: points along a valley) are carried along $\pi_\beta \propto q^{1-\beta}
    p^{\beta}$ from $\beta = 0$ to 1: each stage resamples them (systematic), moves
    each by `mcmc_steps` Metropolis steps at the current $\beta$ (a jump proposed from
    the reference, then a random walk shaped by the reference component nearest the
    particle, its scale adapted toward an acceptance of 0.3) and picks the next $\beta$
    so that the re-weighting keeps an effective sample size of `target_ess` x
    `particles`. Once at $\beta = 1$ a last stage resamples and moves them once more, so
    the draws have equal weights.

    Unlike a chain, the particles do not have to find their way along the target: they
    start spread over the reference and the re-weighting moves them to where the target
    is, in proportion to its mass, also between separate stretches of a valley that a
    chain started on one of them never leaves. The runs are `jax.vmap`ped together:
    each random-walk step is one batched evaluation of all `runs * particles` log
    densities (plus three a stage). On a CPU a batch of 256 solves of the 82-frame QLKV
    record cost 1.4 ms a solve, against 52 ms for one solve alone. No gradients are
    needed.

    **Arguments:**

    - `particles`, `runs`: particles per run (default 500); independent runs (default 4;
      their draws are reported as separate "chains", so that R-hat compares them).
    - `mcmc_steps`: Metropolis moves per stage (default 5).
    - `target_ess`: the fraction of particles kept effective at each re-weighting
      (smaller: fewer stages, each a bigger step in $\beta$; default 0.5).
    - `reference_scale`: $s$, the widening of the reference (default 2).
    - `reference_points`: for [`imrax.rheometry.posterior.sample`][] and
      `sample_least_squares`: more centres of the reference, `(k, p)` in the fit's
      unconstrained coordinates (e.g. a profile's re-fitted points, `Profile.z`, along a
      valley), each with its own regularised Laplace covariance (points outside a
      prior's support are left out); `"valley"` (default; `sample` only): the points of
      the least identified parameter's profile
      ([`imrax.rheometry.profile.valley_points`][]: one profile, seconds to a minute),
      because a valley longer than the Laplace approximation at the optimum is missed by
      a reference around the optimum alone; `None`: the optimum alone.
    - `max_stages`: a run still short of $\beta = 1$ after this many stages raises an
      error (the reference is too far from the target; default 60).
    """

    particles: int = 500
    runs: int = 4
    mcmc_steps: int = 5
    target_ess: float = 0.5
    reference_scale: float = 2.0
    reference_points: Literal["valley"] | ArrayLike | None = "valley"
    max_stages: int = 60

    def __check_init__(self):
        for name, v, lo in (
            ("particles", self.particles, 8),
            ("runs", self.runs, 1),
            ("mcmc_steps", self.mcmc_steps, 1),
            ("max_stages", self.max_stages, 1),
        ):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"`{name}` must be an integer >= {lo}, got {v!r}.")
        if not 0 < self.target_ess < 1:
            raise ValueError(f"`target_ess` must lie in (0, 1), got {self.target_ess!r}.")
        if not (math.isfinite(self.reference_scale) and self.reference_scale > 0):
            raise ValueError(f"`reference_scale` must be positive, got {self.reference_scale!r}.")
        if isinstance(self.reference_points, str) and self.reference_points != "valley":
            raise ValueError(
                "`reference_points` must be 'valley', None or an array, got "
                f"{self.reference_points!r}."
            )

    @property
    def chains(self) -> int:
        """The runs (reported as chains)."""
        return int(self.runs)

    def describe(self) -> str:
        """One line for a progress message, e.g. `tempered SMC, 4 runs x 500 particles`."""
        return f"tempered SMC, {self.runs} runs x {self.particles} particles"

    def run(
        self,
        logdensity: Callable[[jax.Array], jax.Array],
        mean: ArrayLike,
        cov: ArrayLike,
        *,
        seed: int = 0,
        support: Callable[[jax.Array], jax.Array] | None = None,
        progress: Progress | None = None,
    ) -> Particles:
        r"""Adaptive tempered SMC on any log density (see the class).

        **Arguments:**

        - `logdensity`: `u -> ln p(u)` (traceable; a non-finite value is zero density).
        - `mean`, `cov`: the reference's centre `(p,)` (or centres `(k, p)`) and
          covariance `(p, p)` (or one per centre, `(k, p, p)`; e.g. the Laplace
          approximation at each centre); it should cover the target: `reference_scale`
          widens it, and centres spread along a valley (the re-fitted points of a
          profile) lengthen it.
        - `seed`: the random seed.
        - `support`: `u -> bool`, cheap (no solve), false where the target is zero
          (outside the priors' supports). The reference is then truncated to it: the
          particles start inside (without it, a reference half outside a bound leaves
          every step in $\beta$ with half the particles at zero weight, below
          `target_ess`, and the tempering never starts), and the log density is never
          evaluated outside.
        - `progress`: reports each stage (its number, the tempering level reached,
          elapsed, time left) from the loop between the compiled stages.

        **Returns:** a [`imrax.rheometry.posterior.Particles`][].
        """
        require_sampler("tempered SMC")
        from blackjax.smc import tempered

        mean = jnp.asarray(mean, dtype=float)
        cov = jnp.asarray(cov, dtype=float)
        p = mean.shape[-1] if mean.ndim in (1, 2) else -1
        k = 1 if mean.ndim == 1 else mean.shape[0]
        if mean.ndim not in (1, 2) or k == 0 or cov.shape not in ((p, p), (k, p, p)):
            raise ValueError(
                "`mean` must have shape (p,) or (k, p) and `cov` (p, p) or (k, p, p), got "
                f"{mean.shape} and {cov.shape}."
            )
        if not bool(jnp.all(jnp.isfinite(mean))):
            raise ValueError("`mean` must be finite.")
        mean = jnp.atleast_2d(mean)
        particles, runs, mcmc_steps = self.particles, self.runs, self.mcmc_steps
        target_ess, reference_scale, max_stages = (
            self.target_ess,
            self.reference_scale,
            self.max_stages,
        )
        try:
            chol = np.broadcast_to(np.linalg.cholesky(np.asarray(cov)), (k, p, p))
        except np.linalg.LinAlgError:
            raise ValueError("`cov` must be symmetric positive definite.") from None
        pad = -k % 16 if k > 1 else 0
        path = _Tempering(
            support=support,
            logdensity=logdensity,
            mean=jnp.concatenate([mean, jnp.broadcast_to(mean[:1], (pad, p))]),
            chol=reference_scale
            * jnp.asarray(np.concatenate([chol, np.broadcast_to(chol[:1], (pad, p, p))])),
            log_weight=jnp.asarray(np.r_[np.full(k, -math.log(k)), np.full(pad, -np.inf)]),
        )
        n, m = int(runs), int(particles)
        key, k0 = jax.random.split(jax.random.key(int(seed)))
        # the starts: reference draws inside the support (8x as many drawn, the first kept)
        x0 = jax.vmap(jax.vmap(path.draw_reference))(jax.random.split(k0, (n, 8 * m)))
        if support is not None:
            ins = np.asarray(jax.vmap(jax.vmap(support))(x0))
            frac = float(ins.mean())
            if ins.sum(axis=1).min() < m:
                raise ValueError(
                    f"tempered SMC: only {100 * frac:.2g} % of the reference lies inside the "
                    "support; centre it inside (`mean`) or narrow it (`reference_scale`)."
                )
            order = np.argsort(~ins, axis=1, kind="stable")[:, :m]
            x0 = jnp.take_along_axis(x0, jnp.asarray(order)[..., None], axis=1)
            path = eqx.tree_at(lambda t: t.log_inside, path, jnp.asarray(math.log(frac)))
        else:
            x0 = x0[:, :m]
        states = jax.vmap(tempered.init)(x0)
        t_start = time.perf_counter()
        t_compile = 0.0
        # the local random walk's scale, in units of the reference components' own widths
        scales = np.full(n, 2.38 / math.sqrt(p) / float(reference_scale))
        beta = np.zeros(n)
        schedule, logz = [[0.0] for _ in range(n)], np.zeros(n)
        accept, jumps = [[] for _ in range(n)], [[] for _ in range(n)]
        evaluations, done = 0, np.zeros(n, dtype=bool)
        for stage in range(int(max_stages) + 1):
            final = beta >= 1.0  # runs at 1 before this stage: its moves are their last
            key, k = jax.random.split(key)
            t0 = time.perf_counter()
            states, acc, acc_jump, inc = _smc_stage(
                path,
                jax.random.split(k, n),
                states,
                jnp.asarray(scales),
                int(mcmc_steps),
                float(target_ess),
            )
            acc, acc_jump, inc = np.asarray(acc), np.asarray(acc_jump), np.asarray(inc)
            if stage == 0:
                t_compile = time.perf_counter() - t0  # the first call: tracing and compiling
            evaluations += n * m * (2 * int(mcmc_steps) + 3)
            beta_new = np.asarray(states.tempering_param, dtype=float)
            for r in range(n):
                if done[r]:
                    continue
                accept[r].append(float(acc[r]))
                jumps[r].append(float(acc_jump[r]))
                if final[r]:
                    done[r] = True
                else:
                    schedule[r].append(float(beta_new[r]))
                    logz[r] += float(inc[r])
            if progress is not None:
                level = float(np.min(np.where(done, 1.0, beta_new)))
                progress.update(
                    level,
                    f"stage {stage + 1}, tempering level {level:.3g} (the lowest of {n} runs)",
                    final=bool(done.all()),
                )
            if done.all():
                break
            beta = beta_new
            # each proposal's scale toward an acceptance of 0.3
            scales = scales * np.exp(2.0 * np.clip(acc - 0.3, -0.25, 0.25))
        else:
            raise ValueError(
                f"tempered SMC: a run reached beta = {beta.min():.3g} after {max_stages} "
                "stages; the reference does not cover the target (widen `reference_scale` "
                "or centre it better) or raise `max_stages`."
            )
        z = np.asarray(states.particles)
        lp = np.asarray(_batched_logdensity(path.logdensity, states.particles.reshape(n * m, p)))
        evaluations += n * m
        return Particles(
            z=z,
            lp=lp.reshape(n, m),
            temperatures=[np.asarray(t) for t in schedule],
            acceptance=[np.asarray(a) for a in accept],
            jump_acceptance=[np.asarray(a) for a in jumps],
            log_evidence=logz,
            evaluations=evaluations,
            wall_time=time.perf_counter() - t_start,
            compile_time=t_compile,
        )
