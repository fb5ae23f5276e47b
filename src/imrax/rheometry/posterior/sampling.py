r"""The entry points: the posterior of a fit ([`imrax.rheometry.posterior.sample`][]) or of
any least-squares problem ([`imrax.rheometry.posterior.sample_least_squares`][]), by the
sampler object given (`NUTS(...)` or `SMC(...)`), and the start inside the priors' supports
of a fit whose optimum lies outside one."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from ..._extras import require_sampler
from ..._progress import Progress
from ..engine import Subspace, solve
from ..profile import _problem
from ..transforms import ParameterSpace
from .density import LogPosterior, _BoundMap, _InSamplerCoordinates, _InSupport, _ProblemResiduals
from .nuts import NUTS
from .priors import AbstractPrior, _ndtri, _z_precision, _z_support, resolve_priors
from .result import Posterior, _diagnostics
from .smc import SMC, _batched_jacobian

if TYPE_CHECKING:
    from ..result import FitResult

__all__ = ["sample", "sample_least_squares", "start_inside_priors"]


def _noise(sigma: float | None) -> str:
    return (
        "unknown (Jeffreys prior, marginalised)"
        if sigma is None
        else f"known sigma = {float(sigma):g}"
    )


def sample_least_squares(
    residual_fn: Callable[[jax.Array], jax.Array],
    z: ArrayLike,
    space: ParameterSpace,
    *,
    sampler: NUTS | SMC = NUTS(),
    n_frames: int | None = None,
    residuals: ArrayLike | None = None,
    jacobian: ArrayLike | None = None,
    priors: Mapping[str, AbstractPrior] | None = None,
    sigma: float | None = None,
    level: float = 0.95,
    seed: int = 0,
    laplace: Mapping[str, tuple[float, float, float]] | None = None,
    progress: Progress | None = None,
) -> Posterior:
    r"""Sample the posterior of a least-squares problem $r(z)$ around its optimum `z`.

    The engine of [`imrax.rheometry.posterior.sample`][], for any residual function.
    The metric is the Laplace covariance regularised by the priors:
    $(J^TJ/s^2 + \mathrm{diag}(1/w_k^2))^{-1}$, $s^2 = S/N$ (or $\sigma^2$), $w_k$ prior
    $k$'s width in $z$ (95 % range / 3.92; none for a `Flat` prior). NUTS's chains start
    at Laplace draws (scaled by `NUTS.init_scale`), coordinates outside a prior's
    support put back at the optimum; SMC's reference is the same Laplace approximation
    (widened by `SMC.reference_scale`) at the optimum and at `SMC.reference_points`.

    **Arguments:**

    - `residual_fn`: `z -> r` (traceable; reverse-mode differentiable).
    - `z`: the optimum, `(p,)`, inside every prior's support.
    - `space`: the [`imrax.rheometry.ParameterSpace`][] of `z` (names and transforms).
    - `sampler`: [`imrax.rheometry.posterior.NUTS`][] (default `NUTS()`) or
      [`imrax.rheometry.posterior.SMC`][] with its settings (`reference_points` an
      array or `None`: the `"valley"` needs a fit, `sample`).
    - `n_frames`: $N$ (default the length of $r$).
    - `residuals`, `jacobian`: $r$ and $\partial r/\partial z$ at `z` (default
      evaluated here, the Jacobian by forward-mode AD); a fit passes its own.
    - `priors`: `{name: prior}` overriding the defaults
      ([`imrax.rheometry.posterior.resolve_priors`][]).
    - `sigma`: the known noise level in the residuals' units; default unknown
      (Jeffreys prior, marginalised).
    - `level`: the coverage of the reported intervals.
    - `seed`: the random seed (starts and the sampler).
    - `laplace`: `{name: (value, lower, upper)}` to report beside the posterior (default
      computed from $J$: Student-$t$ intervals, as [`imrax.rheometry.laplace`][]).
    - `progress`: an `imrax._progress.Progress` told of the sampler's progress (NUTS's
      iterations, SMC's stages); `None` (default): nothing reported, nothing compiled
      for it.

    **Returns:** a [`imrax.rheometry.posterior.Posterior`][].
    """
    require_sampler("posterior sampling")
    if not isinstance(sampler, (NUTS, SMC)):
        raise ValueError(
            f"`sampler` must be imrax.rheometry.posterior.NUTS(...) or SMC(...), got {sampler!r}."
        )
    if isinstance(sampler, SMC) and isinstance(sampler.reference_points, str):
        raise ValueError(
            "SMC(reference_points='valley') needs a fit's profile: call "
            "imrax.rheometry.posterior.sample(fit, ...), or give the points (or None)."
        )
    if not 0 < level < 1:
        raise ValueError(f"`level` must lie in (0, 1), got {level!r}.")
    if sigma is not None and not (math.isfinite(float(sigma)) and float(sigma) > 0):
        raise ValueError(f"`sigma` must be a positive noise level, got {sigma!r}.")
    names = space.names
    z = np.asarray(z, dtype=np.float64)
    p = len(names)
    if z.shape != (p,):
        raise ValueError(f"`z` must have shape ({p},) for parameters {names}, got {z.shape}.")
    pri = resolve_priors(names, priors)
    if residuals is None:
        residuals = eqx.filter_jit(lambda f, zz: f(zz))(residual_fn, jnp.asarray(z))
    if jacobian is None:
        jacobian = eqx.filter_jit(lambda f, zz: jax.jacfwd(f)(zz))(residual_fn, jnp.asarray(z))
    r0 = np.asarray(residuals, dtype=np.float64).ravel()
    if not np.all(np.isfinite(r0)):
        raise ValueError("the residuals at the optimum `z` are not finite.")
    N = r0.size if n_frames is None else int(n_frames)
    if N <= p:
        raise ValueError(f"`n_frames` = {N} cannot determine {p} parameters.")
    J = np.asarray(jacobian, dtype=np.float64)
    if J.shape != (r0.size, p) or not np.all(np.isfinite(J)):
        raise ValueError(f"`jacobian` must be a finite ({r0.size}, {p}) array at `z`.")
    # the optimum must be admissible
    x_hat = {k: float(v) for k, v in space.to_physical(jnp.asarray(z)).items()}
    for n in names:
        if not np.isfinite(float(pri[n].log_prob(x_hat[n]))):
            raise ValueError(
                f"the optimum {n} = {x_hat[n]:.6g} lies outside its prior {pri[n]}; "
                f"widen it: `priors={{{n!r}: ...}}`."
            )
    S = float(r0 @ r0)
    s2 = S / N if sigma is None else float(sigma) ** 2
    prec = np.array(
        [_z_precision(pri[n], tr) for n, tr in zip(names, space.transforms, strict=True)]
    )
    H = J.T @ J / s2 + np.diag(prec)
    H = H + np.eye(p) * 1e-10 * max(float(np.max(np.diag(H))), 1e-300)
    cov = np.linalg.inv(H)
    cov = 0.5 * (cov + cov.T)
    L = np.linalg.cholesky(cov)
    zlh = np.array([_z_support(pri[n], tr) for n, tr in zip(names, space.transforms, strict=True)])
    logpost = LogPosterior(
        residual_fn=residual_fn,
        space=space,
        priors=tuple(pri[n] for n in names),
        n_frames=N,
        sigma=None if sigma is None else float(sigma),
    )
    if isinstance(sampler, SMC):
        # in z itself: a particle outside a support has zero weight and a random-walk
        # move there is rejected, no wall to diverge at; the bound map's u would stretch
        # the reference over its exponential tails instead (near a bound, where
        # dz/du ~ 0, a Laplace width in z is a very wide one in u)
        centres, covs = z[None], cov[None]
        if sampler.reference_points is not None:
            extra = np.asarray(sampler.reference_points, dtype=np.float64).reshape(-1, p)
            extra = extra[np.isfinite(np.asarray(jax.vmap(logpost.log_prior)(jnp.asarray(extra))))]
            if extra.size:
                # each centre's own regularised Laplace covariance (the valley's local
                # cross-section), the noise level of the optimum's
                # (padded to a multiple of 16 points: one compiled program for many counts)
                padded = np.concatenate([extra, np.broadcast_to(extra[:1], (-len(extra) % 16, p))])
                Js = np.asarray(_batched_jacobian(residual_fn, jnp.asarray(padded)))[: len(extra)]
                Hs = np.einsum("kni,knj->kij", Js, Js) / s2 + np.diag(prec)
                good = np.all(np.isfinite(Hs), axis=(1, 2))
                cs = np.linalg.inv(Hs[good] + np.eye(p) * 1e-10 * np.max(np.diag(H)))
                centres = np.concatenate([centres, extra[good]])
                covs = np.concatenate([covs, 0.5 * (cs + np.swapaxes(cs, 1, 2))])
        return _smc_posterior(
            logpost,
            centres,
            covs,
            space,
            pri,
            laplace
            if laplace is not None
            else _laplace_from_jacobian(z, r0, J, N, space, level, sigma),
            level=level,
            sampler=sampler,
            seed=seed,
            progress=progress,
            settings={"noise": _noise(sigma), "n_frames": N},
        )
    # starts: Laplace draws, coordinates outside a prior's support put back at the optimum
    rng = np.random.default_rng(int(seed))
    z0 = z + sampler.init_scale * rng.standard_normal((sampler.chains, p)) @ L.T
    out = (z0 <= zlh[:, 0]) | (z0 >= zlh[:, 1])
    z0 = np.where(out, z, z0)
    # the sampler's coordinates: the priors' bounds removed, the metric mapped to them
    # the bound map's scale: each coordinate's Laplace standard deviation (at most a
    # quarter of a two-sided support)
    width = np.where(np.isfinite(zlh).all(axis=1), zlh[:, 1] - zlh[:, 0], np.inf)
    scale = np.minimum(np.sqrt(np.diag(cov)), width / 4)
    bounds = _BoundMap(
        lo=jnp.asarray(zlh[:, 0]), hi=jnp.asarray(zlh[:, 1]), scale=jnp.asarray(scale)
    )
    u_hat = np.asarray(bounds.to_u(jnp.asarray(z)))
    D = np.asarray(bounds.derivative(jnp.asarray(u_hat)))
    cov_u = cov / np.outer(D, D)
    ch = sampler.run(
        _InSamplerCoordinates(logpost, bounds),
        np.asarray(bounds.to_u(jnp.asarray(z0))),
        inverse_mass_matrix=cov_u,
        seed=seed,
        z_fallback=u_hat,
        progress=progress,
    )
    zs = np.asarray(bounds.to_z(jnp.asarray(ch.z)))
    stats = dict(ch.stats)
    # the log posterior in z (the sampler's lp less the bound map's log Jacobian)
    stats["lp"] = stats["lp"] - np.asarray(bounds.log_jacobian(jnp.asarray(ch.z)))
    phys = space.to_physical(jnp.asarray(zs))
    draws_x = {n: np.asarray(phys[n], dtype=np.float64) for n in names}
    if laplace is None:
        laplace = _laplace_from_jacobian(z, r0, J, N, space, level, sigma)
    settings = {
        "chains": int(sampler.chains),
        "draws": int(sampler.draws),
        "warmup": int(sampler.warmup),
        "seed": int(seed),
        "max_tree_depth": int(sampler.max_tree_depth),
        "target_accept": float(sampler.target_accept),
        "adapt_metric": bool(sampler.adapt_metric),
        "init_scale": float(sampler.init_scale),
        "chain_method": ch.chain_method,
        "devices": ch.n_devices,
        "noise": _noise(sigma),
        "n_frames": N,
        "sampler": "nuts",
        "step_size": [float(e) for e in ch.step_size],
        "started_at_optimum": int(np.sum(ch.started_at_fallback)),
    }
    return Posterior(
        names=names,
        draws=draws_x,
        z=zs,
        sample_stats=stats,
        priors=pri,
        diagnostics=_diagnostics(draws_x),
        laplace=dict(laplace),
        level=float(level),
        settings=settings,
        wall_time=ch.wall_time,
        compile_time=ch.compile_time,
        gradients=ch.gradients,
        gradient_rounds=ch.gradient_rounds,
        warmup_divergences=int(np.sum(ch.warmup_divergences)),
    )


def _smc_posterior(
    logdensity, z_hat, cov, space, pri, laplace, *, level, sampler, seed, progress, settings
) -> Posterior:
    """`sample_least_squares(..., sampler=SMC(...))`: the SMC draws as a `Posterior`."""
    pt = sampler.run(
        logdensity, z_hat, cov, support=_InSupport(logdensity), seed=seed, progress=progress
    )
    zs, lp = pt.z, pt.lp
    phys = space.to_physical(jnp.asarray(zs))
    names = space.names
    draws_x = {n: np.asarray(phys[n], dtype=np.float64) for n in names}
    acc = np.concatenate(pt.acceptance)
    jump = np.concatenate(pt.jump_acceptance)
    return Posterior(
        names=names,
        draws=draws_x,
        z=zs,
        sample_stats={"lp": lp, "diverging": np.zeros(lp.shape, dtype=bool)},
        priors=pri,
        diagnostics=_diagnostics(draws_x),
        laplace=laplace,
        level=float(level),
        settings={
            "sampler": "smc",
            "runs": int(sampler.runs),
            "particles": int(sampler.particles),
            "mcmc_steps": int(sampler.mcmc_steps),
            "target_ess": float(sampler.target_ess),
            "reference_scale": float(sampler.reference_scale),
            "reference_centres": int(np.shape(z_hat)[0]),
            "seed": int(seed),
            **settings,
            "stages": [int(t.size) - 1 for t in pt.temperatures],
            "acceptance_rate_mean": float(np.mean(acc)),
            "jump_acceptance_rate_mean": float(np.mean(jump)),
            "log_evidence": [float(v) for v in pt.log_evidence],
        },
        wall_time=pt.wall_time,
        compile_time=pt.compile_time,
        gradients=0,
        gradient_rounds=0,
        warmup_divergences=0,
        evaluations=pt.evaluations,
        runs={
            "temperatures": [[float(v) for v in t] for t in pt.temperatures],
            "acceptance": [[float(v) for v in a] for a in pt.acceptance],
            "jump_acceptance": [[float(v) for v in a] for a in pt.jump_acceptance],
            "log_evidence": [float(v) for v in pt.log_evidence],
        },
    )


def _laplace_from_jacobian(z, r, J, N, space, level, sigma):
    from ..uncertainty import student_t_quantile

    p = z.size
    dof = max(N - p, 1)
    s2 = float(r @ r) / dof if sigma is None else float(sigma) ** 2
    q = student_t_quantile(0.5 + level / 2, dof) if sigma is None else _ndtri(0.5 + level / 2)
    with np.errstate(all="ignore"):
        cov = s2 * np.linalg.pinv(J.T @ J)
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    mid = space.to_physical(jnp.asarray(z))
    lo = space.to_physical(jnp.asarray(z - q * se))
    hi = space.to_physical(jnp.asarray(z + q * se))
    return {n: (float(mid[n]), float(lo[n]), float(hi[n])) for n in space.names}


def start_inside_priors(
    fit: FitResult, priors: Mapping[str, AbstractPrior] | None = None, *, max_iterations: int = 100
) -> tuple[np.ndarray, dict[str, float]]:
    r"""A start inside every prior's support for a fit whose optimum lies outside one.

    On a weakly identified record a noise draw can put the least-squares optimum outside
    a prior (QLKV's $\alpha = 66$ on a 5 Mfps, 1 % record against `Uniform(0, 1)`), yet
    its posterior is as well defined as any other. Each coordinate outside its prior is
    moved to the prior's 1 % (or 99 %) quantile and held there, and the others are
    re-fitted (Levenberg-Marquardt on that subspace): the start lies on the misfit's
    valley inside the supports (moving one coordinate alone, $\alpha = 66 \to 0.99$ with
    $G$ kept at 4 Pa, started chains far off it, where they stayed).

    **Arguments:**

    - `fit`: a [`imrax.rheometry.FitResult`][].
    - `priors`: as [`imrax.rheometry.posterior.sample`][].
    - `max_iterations`: the re-fit's iteration budget.

    **Returns:** `(z, moved)`: the start in the fit's unconstrained coordinates, and
    `{name: value}` of the coordinates moved (empty, and `z` the optimum, when the
    optimum lies inside every support).
    """
    names = fit.space.names
    pri = resolve_priors(names, priors)
    x = {k: float(v) for k, v in fit.space.to_physical(fit.z).items()}
    moved = {}
    for n in names:
        lo, hi = pri[n].support()
        if not lo < x[n] < hi:
            moved[n] = pri[n].quantile(0.01 if x[n] <= lo else 0.99)
    if not moved:
        return np.asarray(fit.z, dtype=np.float64), {}
    z = np.asarray(fit.space.to_unconstrained({**x, **moved}))
    free = [i for i, n in enumerate(names) if n not in moved]
    B = np.eye(len(names))[:, free]
    sol = solve(
        Subspace(problem=_problem(fit), origin=jnp.asarray(z), basis=jnp.asarray(B)),
        jnp.zeros(len(free)),
        max_iterations=max_iterations,
    )
    return z + B @ np.asarray(sol.z), moved


def sample(
    fit: FitResult,
    *,
    sampler: NUTS | SMC = NUTS(),
    priors: Mapping[str, AbstractPrior] | None = None,
    sigma: float | None = None,
    level: float = 0.95,
    seed: int = 0,
    start: Literal["optimum", "inside"] = "optimum",
    progress: Progress | None = None,
) -> Posterior:
    r"""Sample the posterior of a fit's parameters with NUTS or tempered SMC.

    The likelihood is the fit's own residual function
    ([`imrax.rheometry.engine.problem_residuals`][], one record or several) with the
    noise level unknown and marginalised (Jeffreys prior; `sigma=` for a known one); the
    priors are [`imrax.rheometry.posterior.default_priors`][] overridden by `priors`.
    The chains start near the optimum `fit.z`, with the metric from `fit.jacobian`.

    ```python
    from imrax.rheometry.posterior import NUTS, SMC, sample
    post = sample(fit)                                        # NUTS(), 4 chains
    post = sample(fit, sampler=NUTS(chains=4, warmup=300, draws=500))
    post = sample(fit, sampler=SMC(runs=4, particles=500))    # a long curved valley
    print(post.format()); post.to_netcdf("post.nc")
    ```

    **Arguments:**

    - `fit`: a [`imrax.rheometry.FitResult`][].
    - `sampler`: [`imrax.rheometry.posterior.NUTS`][] (default; chains started at the
      optimum) or [`imrax.rheometry.posterior.SMC`][] (runs of particles spread from a
      widened Laplace approximation along the least identified parameter's valley).
      Choose SMC where chains started near the optimum stay on one stretch of a long
      curved valley (QLKV's $G$-$\alpha$ valley on one weakly informative record:
      NUTS's R-hat 2.3-3.3, where SMC's runs agree; `docs/rheometry.md`).
    - `priors`: `{name: prior}`, e.g. `{"mu": Flat(), "G": LogUniform(100, 1e5)}`.
    - `sigma`: the known noise level in the residuals' units (those of the record's
      `R_scale`, or its noise); default unknown.
    - `level`: the coverage of the reported intervals.
    - `seed`: the random seed (starts and the sampler).
    - `start`: `"optimum"` (default): an optimum outside a prior's support is refused
      (a conflict a user should hear of); `"inside"`: the sampler starts from
      [`imrax.rheometry.posterior.start_inside_priors`][] instead (the target is the
      same; the moved coordinates are in `settings["start_moved_inside_priors"]`), as
      a coverage study needs for every noise draw.
    - `progress`: an `imrax._progress.Progress` (the CLI's, unless `--quiet`) told of
      the valley's profile (SMC) and the sampler's progress.

    **Returns:** a [`imrax.rheometry.posterior.Posterior`][], with the elastic pressure
    at the record's maximum radius among its derived quantities where the gel has one.
    """
    require_sampler("posterior sampling")
    if not isinstance(sampler, (NUTS, SMC)):
        raise ValueError(
            "`sampler` must be imrax.rheometry.posterior.NUTS(...) or SMC(...), got "
            f"{sampler!r} (the settings are the object's: SMC(runs=4, particles=500))."
        )
    chosen = sampler
    for attr in ("misfit", "z", "jacobian", "residuals"):
        if not hasattr(fit, attr):
            raise ValueError(f"`fit` must be an imrax.rheometry.FitResult, got {fit!r}.")
    if start not in ("optimum", "inside"):
        raise ValueError(f"`start` must be 'optimum' or 'inside', got {start!r}.")
    if isinstance(chosen, SMC) and isinstance(chosen.reference_points, str):
        from ..profile import valley_points

        chosen = eqx.tree_at(lambda s: s.reference_points, chosen, valley_points(fit))
    problem = _problem(fit)
    r = np.asarray(fit.residuals, dtype=np.float64).ravel()
    J = np.asarray(fit.jacobian, dtype=np.float64).reshape(r.size, -1)
    from ..profile import ElasticPressure, _fixed_params, _gel, _has_elastic_pressure

    gel = _gel(fit)
    priors = resolve_priors(fit.space.names, priors, gel)
    z, moved = (np.asarray(fit.z), {}) if start == "optimum" else start_inside_priors(fit, priors)
    unc = fit.uncertainty(level) if sigma is None else None
    if unc is not None:
        lap = {
            n: (float(unc.estimate[k]), float(unc.lower[k]), float(unc.upper[k]))
            for k, n in enumerate(unc.names)
        }
    else:
        lap = None
    post = sample_least_squares(
        _ProblemResiduals(problem),
        z,
        fit.space,
        sampler=chosen,
        n_frames=fit.n_frames,
        # at a moved start, r and J are evaluated there
        residuals=None if moved else r,
        jacobian=None if moved else J,
        priors=priors,
        sigma=sigma,
        level=level,
        seed=seed,
        laplace=lap,
        progress=progress,
    )
    if moved:
        settings = {**post.settings, "start_moved_inside_priors": moved}
        post = eqx.tree_at(lambda p: p.settings, post, settings)
    if _has_elastic_pressure(fit):  # the elastic quantity the record identifies
        pe = ElasticPressure()
        R = pe.resolve(fit)
        at = {n: np.asarray(v) for n, v in post.draws.items()}
        values = pe.value({**at, **(_fixed_params(fit) or {})}, R, gel=gel)
        post = post.with_derived(f"elastic pressure at R_max, {pe.label(R)}", values, "Pa")
    return post
