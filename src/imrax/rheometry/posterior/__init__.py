r"""Posterior sampling of a fit: honest intervals where the likelihood is not a parabola.

The Laplace intervals of [`imrax.rheometry.laplace`][] read the curvature of the misfit at
its optimum. Where the misfit is curved in parameter space (QLKV's $G$-$\alpha$ valley, a
nucleus radius that trades off with viscosity) or a direction is not identified at all,
that parabola is wrong, and only the posterior

$$p(z \mid R) \propto L(z)\, \pi(x(z))\, \Bigl|\frac{dx}{dz}\Bigr|$$

says what the data and the physically admissible range allow together. This module draws
from it with the No-U-Turn sampler (NUTS, blackjax) on the *same* residual function the
fits minimise ([`imrax.rheometry.engine.problem_residuals`][]), in the fit's unconstrained
coordinates $z$ (log for $G$, $\mu$, $R_0$, $\alpha$; affine for the time offset):

- **Priors** are declared per parameter in physical units
  ([`imrax.rheometry.posterior.LogUniform`][], [`imrax.rheometry.posterior.Uniform`][],
  [`imrax.rheometry.posterior.Normal`][], [`imrax.rheometry.posterior.LogNormal`][],
  [`imrax.rheometry.posterior.Flat`][]), with physical defaults
  ([`imrax.rheometry.posterior.default_priors`][]); the Jacobian $\ln|dx/dz|$ of each
  transform is added.
- **Noise.** The residuals are in units of the record's noise or $R_\max$ and the noise
  level $\sigma$ is not known in advance, so by default it is a nuisance with Jeffreys'
  prior $p(\sigma) \propto 1/\sigma$, integrated out analytically:

  $$\int_0^\infty \sigma^{-N} e^{-S/2\sigma^2}\,\frac{d\sigma}{\sigma} \propto S^{-N/2},
  \qquad \ln L(z) = -\tfrac N2 \ln S(z),\quad S = \textstyle\sum_i r_i^2,$$

  ($N$ frames with a positive weight). For a linear model this gives Student-$t$ marginals
  with $N - p$ degrees of freedom, the same family as the Laplace intervals. A known
  $\sigma$ (`sigma=`) gives $\ln L = -S/2\sigma^2$ instead.
- **Cost.** One value and gradient of the log density is one forward-mode solve carrying
  $p$ tangents (the fits' Jacobian, transposed by reverse mode): measured 7 ms (polytropic
  gas, Tsit5, 82 frames) to 55-100 ms (reduced gas, QLKV, 126 frames) on a 2-core CPU
  (`docs/posterior.md`). The sampler is
  built to need few of them: the metric is the Laplace covariance regularised by the
  priors' widths (so that the whitened problem is $O(1)$ in every direction, also an
  unidentified one), re-estimated once from the pooled warm-up draws; the tree depth is
  capped; the step size is adapted by dual averaging in a short warm-up; the chains start
  from Laplace draws near the optimum, all inside one compiled program (`jax.lax.scan`),
  the chains `jax.vmap`ped on a GPU and one after another (`jax.lax.map`) on a CPU, where
  a batched solve of 4 chains cost as much as 3 single ones and the batched trees run as
  long as the longest chain's (measured: 3x slower).
- **Bounds.** A bounded prior would put a hard wall in $z$, where trajectories diverge and
  the adapted step size collapses; the sampler therefore works in coordinates $u$ that
  map each bounded $z$ interval smoothly onto $\mathbb{R}$ (a softened clamp whose scale
  is the coordinate's Laplace standard deviation: the identity away from the bounds, an
  exponential tail near one); draws are reported in $z$ and physical units.
- **Failed solves.** A non-finite log density or gradient becomes $-\infty$ with a zero
  gradient: NUTS treats it as a divergence and never accepts the point. A solve that
  stops early leaves the fits' penalty residuals, a very low (finite) density.

[`imrax.rheometry.posterior.sample`][] takes the sampler as an object with its settings,
[`imrax.rheometry.posterior.NUTS`][] or [`imrax.rheometry.posterior.SMC`][] (tempered
sequential Monte Carlo, for a long curved valley), and returns a
[`imrax.rheometry.posterior.Posterior`][]: draws in physical units, sampler statistics,
R-hat and effective sample sizes (ArviZ), an ArviZ `InferenceData` (and its netCDF file),
a JSON-ready summary and a corner plot.

The package keeps one concept a module: `priors` (the densities and the defaults),
`density` (the log posterior, the failed-solve guard, the bound map), `nuts` and `smc`
(the samplers), `result` (the `Posterior`), `plots` (the corner plot) and `sampling` (the
entry points).
"""

from __future__ import annotations

from .density import LogPosterior
from .nuts import NUTS, Chains
from .plots import plot_corner
from .priors import (
    DEFAULT_PRIORS,
    LASER_R0_PRIOR,
    AbstractPrior,
    Flat,
    LogNormal,
    LogUniform,
    Normal,
    Uniform,
    default_priors,
    resolve_priors,
)
from .result import Posterior
from .sampling import sample, sample_least_squares, start_inside_priors
from .smc import SMC, Particles

__all__ = [
    "DEFAULT_PRIORS",
    "LASER_R0_PRIOR",
    "NUTS",
    "SMC",
    "AbstractPrior",
    "Chains",
    "Flat",
    "LogNormal",
    "LogPosterior",
    "LogUniform",
    "Normal",
    "Particles",
    "Posterior",
    "Uniform",
    "default_priors",
    "plot_corner",
    "resolve_priors",
    "sample",
    "sample_least_squares",
    "start_inside_priors",
]
