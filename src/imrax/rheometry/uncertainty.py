r"""Uncertainty of a fit: Gauss-Newton / Laplace covariance, intervals, identifiability.

At the optimum $\hat z$ with residuals $r$ and Jacobian $J = \partial r/\partial z$
($n$ frames with a positive weight, $p$ parameters), the residual variance is estimated
from the fit, $\hat\sigma^2 = \sum_i r_i^2/(n - p)$, and the covariance of $\hat z$ is the
Gauss-Newton (Laplace) approximation

$$C_z = \hat\sigma^2 (J^T J)^{-1} = \hat\sigma^2\, V S^{-2} V^T \qquad (J = U S V^T).$$

The $100\,\ell$ % interval of parameter $k$ is $x_k(\hat z_k \pm t_{n-p}\,s_k)$ with
$s_k = \sqrt{(C_z)_{kk}}$ and $t_{n-p}$ the Student-$t$ quantile: for a log-transformed
parameter this is a multiplicative interval $[x e^{-t s}, x e^{t s}]$, always positive.
The standard error in physical units is the delta-method $|dx/dz|\,s_k$.

A direction that the data do not constrain has a tiny singular value and a huge variance:
its interval is honestly enormous. The correlation matrix shows which parameters trade off
(for QLKV at large stretch, $G$ and $\alpha$ at fixed $G\alpha$), and
[`imrax.rheometry.Uncertainty.best_combination`][] finds the log-linear combination
$x_a \prod_b x_b^{e_b}$ with the smallest variance, e.g. $G\alpha/R_0$.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.special as jsp
import numpy as np

from .._parameters import with_parameters
from .transforms import LABELS, UNITS, LogTransform, ParameterSpace, canonical_name

if TYPE_CHECKING:
    from .problem import Misfit


def student_t_quantile(p: float, dof: float) -> float:
    """The `p` quantile ($0.5 < p < 1$) of Student's t distribution with `dof` degrees of
    freedom (bisection on the regularised incomplete beta function)."""
    if not 0.5 < p < 1:
        raise ValueError(f"`p` must lie in (0.5, 1), got {p!r}.")
    if not dof > 0:
        raise ValueError(f"`dof` must be positive, got {dof!r}.")

    def cdf(x):
        return 1.0 - 0.5 * float(jsp.betainc(dof / 2, 0.5, dof / (dof + x * x)))

    lo, hi = 0.0, 1.0
    while cdf(hi) < p:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if cdf(mid) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-13 * hi:
            break
    return 0.5 * (lo + hi)


class Uncertainty(eqx.Module):
    """Gauss-Newton / Laplace uncertainty of a fit (host-side, SI units).

    **Fields:**

    - `names`: the fitted parameters (flat names; `t_offset` included when fitted).
    - `estimate`: their values at the optimum.
    - `z`, `cov_z`, `se_z`: the optimum, covariance and standard errors in the
      unconstrained coordinates.
    - `se`: delta-method standard errors in physical units.
    - `lower`, `upper`: the interval at `level` (mapped through each transform).
    - `corr`: the correlation matrix.
    - `sigma`: residual standard deviation (units of the misfit's `R_scale`).
    - `dof`: $n - p$; `quantile`: the Student-$t$ quantile used; `level`: e.g. 0.95.
    - `singular_values`: of the Jacobian, largest first.
    - `log_params`: which parameters are log-transformed (their `se_z` is a relative error).
    - `misfit`: the [`imrax.rheometry.Misfit`][] (for derived quantities).
    """

    names: tuple[str, ...]
    estimate: np.ndarray
    z: np.ndarray
    cov_z: np.ndarray
    se_z: np.ndarray
    se: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    corr: np.ndarray
    sigma: float
    dof: int
    quantile: float
    level: float
    singular_values: np.ndarray
    log_params: tuple[str, ...]
    misfit: Misfit | _SpaceView

    def index(self, name: str) -> int:
        name = canonical_name(name)
        if name not in self.names:
            raise ValueError(f"{name!r} was not fitted; fitted: {self.names}.")
        return self.names.index(name)

    def identified(self, name: str, threshold: float = 0.3) -> bool:
        """Whether `name` is identified: its standard error in $z$ is below `threshold`
        (relative error below 30 % for a log parameter, i.e. a 95 % interval narrower than
        a factor of about 3; 0.3 interframe times for the offset)."""
        return bool(self.se_z[self.index(name)] < threshold)

    def contains(self, name: str, value: float) -> bool:
        """Whether `value` lies inside the interval of `name`."""
        k = self.index(name)
        return bool(self.lower[k] <= value <= self.upper[k])

    def table(self) -> list:
        """One dict per parameter: name, label, unit, value, se, rel_se (log parameters),
        lower, upper, identified."""
        rows = []
        for k, n in enumerate(self.names):
            is_log = n in self.log_params
            rows.append(
                {
                    "name": n,
                    "label": LABELS.get(n, n),
                    "unit": UNITS.get(n, ""),
                    "value": float(self.estimate[k]),
                    "se": float(self.se[k]),
                    "rel_se": float(self.se_z[k]) if is_log else None,
                    "lower": float(self.lower[k]),
                    "upper": float(self.upper[k]),
                    "level": float(self.level),
                    "identified": self.identified(n),
                }
            )
        return rows

    def combination(self, exponents: dict) -> dict:
        r"""Value, relative standard error and interval of $\prod_k x_k^{e_k}$ over
        log-transformed parameters (`exponents`: `{name: e_k}`)."""
        a = np.zeros(len(self.names))
        for n, e in exponents.items():
            k = self.index(n)
            if self.names[k] not in self.log_params:
                raise ValueError(f"{n!r} is not log-transformed; combinations are log-linear.")
            a[k] = float(e)
        lz = float(a @ self.z)
        s = float(np.sqrt(max(a @ self.cov_z @ a, 0.0)))
        with np.errstate(over="ignore"):  # an unidentified combination: 0 or inf, not an error
            lower, value, upper = np.exp([lz - self.quantile * s, lz, lz + self.quantile * s])
        return {
            "exponents": {self.names[k]: float(a[k]) for k in np.flatnonzero(a)},
            "value": float(value),
            "rel_se": s,
            "lower": float(lower),
            "upper": float(upper),
        }

    def derived(self, fn: Callable[[dict], Any], label: str = "derived") -> dict:
        r"""Delta-method estimate of a derived quantity $q = f(x)$.

        **Arguments:**

        - `fn`: a JAX-traceable function of the dict of physical parameter values.
        - `label`: a name for reports.

        **Returns:** `{"label", "value", "se", "rel_se", "lower", "upper"}` (symmetric
        interval at `level`).
        """
        space = self.misfit.space
        z = jnp.asarray(self.z)

        def f(zz):
            return fn(space.to_physical(zz))

        val = float(f(z))
        g = np.asarray(jax.grad(f)(z))
        se = float(np.sqrt(max(g @ self.cov_z @ g, 0.0))) if np.all(np.isfinite(g)) else math.inf
        return {
            "label": label,
            "value": val,
            "se": se,
            "rel_se": se / abs(val) if val else math.inf,
            "lower": val - self.quantile * se,
            "upper": val + self.quantile * se,
        }

    def elastic_pressure_at_max(self, R_max: float | None = None) -> dict | None:
        r"""The elastic pressure at the maximum radius, $p_E = -J_E(R_\max)$ [Pa]: the
        gel's elastic resistance at maximum stretch, the elastic quantity a growth and
        collapse record determines best. For QLKV at large stretch
        $p_E \approx \tfrac52 G(1 - 3.54\alpha) + 4G\alpha R_\max/R_0$, a nonlinear
        combination that stays fixed along the whole $G$-$\alpha$ valley (a power law
        $G\alpha^a R_0^b$ only does so locally).

        **Arguments:**

        - `R_max`: the radius [m]; default the record's maximum radius.

        **Returns:** as [`imrax.rheometry.Uncertainty.derived`][], or `None` for a model
        without elasticity (or a fit whose misfit holds no bubble template).
        """
        m = self.misfit
        if "shear_modulus" not in self.names or not hasattr(m, "bubble"):
            return None
        m = cast("Misfit", m)  # the misfit with a bubble template
        R = float(m.R_scale) if R_max is None else float(R_max)

        def fn(x):
            vals = {k: v for k, v in x.items() if k != "t_offset"}
            b = with_parameters(m.bubble, **vals)
            return -b.gel.elastic_integral(jnp.asarray(R), b.R0)

        return self.derived(fn, "p_E = -J_E(R_max) [Pa]")

    def best_combination(self, target: str, among: Sequence[str]) -> dict:
        r"""The best-identified combination $x_\text{target}\prod_b x_b^{e_b}$ over `among`.

        The exponents minimise the variance of $\ln x_\text{target} + \sum_b e_b \ln x_b$:
        $e = -C_{bb}^{-1} C_{b,\text{target}}$, and the variance left is the conditional
        variance of $\ln x_\text{target}$ given the others.
        """
        t = self.index(target)
        others = [
            self.index(b)
            for b in among
            if canonical_name(b) in self.names and canonical_name(b) != self.names[t]
        ]
        others = [k for k in others if self.names[k] in self.log_params]
        exps = {self.names[t]: 1.0}
        if others:
            Cbb = self.cov_z[np.ix_(others, others)]
            Cbt = self.cov_z[others, t]
            e = -np.linalg.lstsq(Cbb, Cbt, rcond=None)[0]
            exps.update({self.names[k]: float(v) for k, v in zip(others, e)})
        out = self.combination(exps)
        exponents: dict[str, float] = out["exponents"]
        out["label"] = " ".join(
            LABELS.get(n, n) + ("" if abs(v - 1) < 1e-12 else f"^{v:.3f}")
            for n, v in exponents.items()
        )
        return out

    def best_elastic_combination(self) -> dict | None:
        """The best-identified combination of $G$ with $\\alpha$ and $R_0$ (the elastic
        integral depends on them through $G$, $\\alpha$ and $x = R_0/R$); `None` when $G$
        was not fitted."""
        if "shear_modulus" not in self.names:
            return None
        return self.best_combination("shear_modulus", ("stiffening", "R0"))

    def best_viscous_combination(self) -> dict | None:
        """The best-identified combination $\\mu R_0^{e}$ (viscosity and nucleus size trade
        off at collapse); `None` when $\\mu$ was not fitted."""
        if "viscosity" not in self.names:
            return None
        return self.best_combination("viscosity", ("R0",))

    def format(self) -> str:
        """A plain-text table of the parameters and the correlation matrix."""
        pct = f"{100 * self.level:g} %"
        lines = [
            f"{'parameter':<10} {'value':>12} {'std err':>11} {'rel':>8}   "
            f"{pct + ' Laplace interval':<27} identified"
        ]
        for row in self.table():
            rel = "" if row["rel_se"] is None else f"{100 * row['rel_se']:7.2f}%"
            lines.append(
                f"{row['label']:<10} {row['value']:12.5g} {row['se']:11.3g} {rel:>8}   "
                f"[{row['lower']:11.4g}, {row['upper']:11.4g}]  "
                f"{'yes' if row['identified'] else 'NO'}"
            )
        labels = [LABELS.get(n, n)[:8] for n in self.names]
        lines.append("correlation:")
        lines.append(" " * 10 + "".join(f"{lb:>9}" for lb in labels))
        for lb, row in zip(labels, self.corr):
            lines.append(f"{lb:<10}" + "".join(f"{v:9.3f}" for v in row))
        pe = self.elastic_pressure_at_max()
        if pe is not None:
            lines.append(
                f"elastic pressure at R_max, {pe['label']}: {pe['value']:.5g} "
                f"(rel. std err {100 * pe['rel_se']:.2f} %)"
            )
        for c in (self.best_elastic_combination(), self.best_viscous_combination()):
            if c is not None:
                lines.append(
                    f"best-identified (locally) {c['label']}: {c['value']:.5g} "
                    f"(rel. std err {100 * c['rel_se']:.2f} %)"
                )
        return "\n".join(lines)


def laplace(fit: Any, *, level: float = 0.95, sigma: float | None = None) -> Uncertainty:
    r"""Gauss-Newton / Laplace uncertainty at a fit's optimum.

    **Arguments:**

    - `fit`: a [`imrax.rheometry.FitResult`][] (its residuals and Jacobian are used).
    - `level`: the interval's coverage, e.g. 0.95.
    - `sigma`: the residual standard deviation (units of `R_scale`) if known; default the
      estimate $\sqrt{\sum r^2/(n-p)}$ from the fit, with Student-$t$ intervals.

    **Returns:** an [`imrax.rheometry.Uncertainty`][].
    """
    if not 0 < level < 1:
        raise ValueError(f"`level` must lie in (0, 1), got {level!r}.")
    # one record or several: the full parameter vector, every record's residuals
    space = getattr(fit, "space", None) or fit.misfit.space
    names = space.names
    r = np.asarray(fit.residuals, dtype=np.float64).ravel()
    J = np.asarray(fit.jacobian, dtype=np.float64)
    z = np.asarray(fit.z, dtype=np.float64)
    n = fit.misfit.n_frames
    misfit = fit.misfit if hasattr(fit.misfit, "space") else _SpaceView(space=space)
    p = len(names)
    dof = n - p
    if dof < 1:
        raise ValueError(f"{n} frames cannot determine {p} parameters: widen the window.")
    if not np.all(np.isfinite(J)):
        raise ValueError("the Jacobian at the optimum is not finite; no uncertainty.")
    if sigma is None:
        s2 = float(r @ r) / dof
        q = student_t_quantile(0.5 + level / 2, dof)
    else:
        s2 = float(sigma) ** 2
        # the noise known: the normal quantile (the t quantile's bisection at a huge dof
        # loses 4e-4 in the incomplete beta function)
        q = float(jsp.ndtri(0.5 + level / 2))
    _, sv, Vt = np.linalg.svd(J, full_matrices=False)
    with np.errstate(divide="ignore"):
        inv = np.where(sv > 0, 1.0 / sv**2, np.inf)
    cov = s2 * (Vt.T * inv) @ Vt
    extra = getattr(fit, "extra_cov_z", None)
    if extra is not None:
        # the values the fit held fixed (a laser fit's start), their uncertainty propagated
        cov = cov + np.asarray(extra, dtype=np.float64)
    se_z = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se_z, se_z)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    zj = jnp.asarray(z)
    est = np.array([float(v) for v in space.to_physical(zj).values()])
    dxdz = np.abs(np.asarray(space.derivative(zj)))
    lo_z = jnp.asarray(z - q * se_z)
    hi_z = jnp.asarray(z + q * se_z)
    with np.errstate(invalid="ignore", over="ignore"):
        lower = np.array([float(v) for v in space.to_physical(lo_z).values()])
        upper = np.array([float(v) for v in space.to_physical(hi_z).values()])
    log_params = tuple(
        nm for nm, tr in zip(names, space.transforms) if isinstance(tr, LogTransform)
    )
    return Uncertainty(
        names=names,
        estimate=est,
        z=z,
        cov_z=cov,
        se_z=se_z,
        se=dxdz * se_z,
        lower=lower,
        upper=upper,
        corr=corr,
        sigma=math.sqrt(s2),
        dof=int(dof),
        quantile=float(q),
        level=float(level),
        singular_values=sv,
        log_params=log_params,
        misfit=misfit,
    )


class _SpaceView(eqx.Module):
    """What an [`imrax.rheometry.Uncertainty`][] reads of a several-record fit's problem."""

    space: ParameterSpace
