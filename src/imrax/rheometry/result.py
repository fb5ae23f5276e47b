r"""The one result of every fit: [`imrax.rheometry.FitResult`][].

A fit of one record and a fit of a series of $K$ records (a pressure series, several laser
records of one material) return the same type, with the same sections:

- `shared`: the material's parameters, the same for every record (the gel's declared
  parameters: $G$, $\alpha$, $\mu$);
- `records`: one `{name: value}` per record of its own parameters ($R_0$ or $R_{eq}$ /
  $R_\max$, the time offset);
- `table()`: one row per fitted parameter (value, standard error, interval; `record` None
  for a shared one), `uncertainty()`: the Laplace / Gauss-Newton covariance of all of them
  (one path, [`imrax.rheometry.laplace`][]), `summary()`: a JSON-ready dict.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .events import window_label
from .problem import Misfit, gel_parameters
from .transforms import LABELS, UNITS, ParameterSpace

if TYPE_CHECKING:
    from .._bubble import Bubble
    from .uncertainty import Uncertainty

if TYPE_CHECKING:
    from .problem import JointMisfit

__all__ = ["FitResult"]


class FitResult(eqx.Module):
    """The outcome of a fit (host-side values, SI units), of one record or of several.

    **Fields:**

    - `misfit`: what was minimised: the [`imrax.rheometry.Misfit`][] of one record, or the
      [`imrax.rheometry.problem.JointMisfit`][] of several.
    - `z`: the optimum in unconstrained coordinates, shape `(p,)`.
    - `params`: `{name: value}` at the optimum (physical units; includes `t_offset`); for
      several records the shared names as they are and each record's own suffixed with
      the record, e.g. `R0[trial_01]`.
    - `residuals`: at the optimum (units of each record's `R_scale`, or of its noise):
      shape `(n,)` for one record, `(K, n)` for several (padded frames are 0).
    - `jacobian`: $\\partial r/\\partial z$ at the optimum, shape `(N, p)` (block sparse
      for several records).
    - `loss`: $\\tfrac12\\sum r_i^2$ at the optimum.
    - `n_steps`: optimiser iterations.
    - `converged`: a stopping test (not the budget) ended the fit (for several records:
      the Gauss-Newton step left is below 0.5 standard errors) and every solve at the
      optimum reached the end of its window.
    - `gn_decrement`: the Gauss-Newton step still left at the optimum, in standard errors.
    - `method`: the optimiser (`"lm"`, `"optax-..."`, a schedule or strategy).
    - `wall_time`, `compile_time`: seconds for the whole fit, and the part spent tracing and
      compiling (or loading the program).
    - `evaluations`: `{"solves", "jacobians", "gradients"}` executed (per record).
    - `history`: the loss per iteration where recorded, or `None`.
    - `message`: outcome in words (names a record whose solve failed).
    - `start`: for a laser fit whose start is fixed by the frames, what fixed it (the
      rule, each record's peak and the parameters held at it), else `None`.
    - `extra_cov_z`: covariance added to the Laplace one in $z$ (the uncertainty of the
      values held fixed, propagated through the fit's sensitivity to them), or `None`.
    - `systematic_z`: the shift of $z$ that the start's systematic error causes (first
      order), or `None`.
    """

    misfit: Misfit | JointMisfit
    z: np.ndarray
    params: dict
    residuals: np.ndarray
    jacobian: np.ndarray
    loss: float
    n_steps: int
    converged: bool
    gn_decrement: float
    method: str
    wall_time: float
    compile_time: float
    evaluations: dict
    history: list | None
    message: str
    start: dict | None = None
    extra_cov_z: np.ndarray | None = None
    systematic_z: np.ndarray | None = None

    # ----------------------------------------------------------------------------------
    # Shape

    @property
    def n_records(self) -> int:
        """$K$: 1 for a single record."""
        return 1 if isinstance(self.misfit, Misfit) else int(self.misfit.n_records)

    @property
    def record_names(self) -> tuple[str, ...]:
        if isinstance(self.misfit, Misfit):
            return (self.misfit.data.name or "record",)
        return tuple(self.misfit.names)

    @property
    def space(self) -> ParameterSpace:
        """The [`imrax.rheometry.ParameterSpace`][] of `z` (for several records: shared
        names as they are, local ones suffixed with the record, e.g. `R0[trial_01]`)."""
        if isinstance(self.misfit, Misfit):
            return self.misfit.space
        names, trs = [], []
        for name, k in self.misfit.full_names():
            names.append(name if k is None else f"{name}[{self.misfit.names[k]}]")
            trs.append(self.misfit.transform(name, k))
        return ParameterSpace(tuple(names), tuple(trs))

    @property
    def names(self) -> tuple[str, ...]:
        return self.space.names

    @property
    def n_frames(self) -> int:
        """Frames with a positive weight, all records together."""
        return self.misfit.n_frames

    @property
    def dof(self) -> int:
        return max(self.n_frames - len(self.names), 1)

    @property
    def sigma(self) -> float:
        r"""Residual standard deviation, $\sqrt{\sum r^2/(N - p)}$, in the residuals'
        units."""
        return float(np.sqrt(2 * self.loss / self.dof))

    def _split(self):
        """`(shared names, local names)` of the fit."""
        if isinstance(self.misfit, Misfit):
            names = self.misfit.space.names
            try:
                gel = set(gel_parameters(self.misfit.bubble))
            except ValueError:
                gel = set()
            return (tuple(n for n in names if n in gel), tuple(n for n in names if n not in gel))
        return self.misfit.shared, self.misfit.local

    # ----------------------------------------------------------------------------------
    # Sections

    @property
    def shared(self) -> dict:
        """`{name: value}` of the shared (material) parameters."""
        shared, _ = self._split()
        return {n: self.params[n] for n in shared}

    @property
    def records(self) -> list[dict]:
        """One `{name: value}` per record of its own parameters."""
        _, local = self._split()
        if isinstance(self.misfit, Misfit):
            return [{n: self.params[n] for n in local}]
        return [{n: self.params[f"{n}[{rec}]"] for n in local} for rec in self.misfit.names]

    def sections(self) -> dict:
        """`{"shared": self.shared, "records": self.records}`."""
        return {"shared": self.shared, "records": self.records}

    def record_sigma(self) -> np.ndarray:
        """The residual RMS of each record, in the residuals' units (shape `(K,)`)."""
        r = np.atleast_2d(np.asarray(self.residuals))
        w = np.atleast_2d(np.asarray(self._weights())) > 0
        return np.sqrt(np.sum(r**2, axis=1) / np.maximum(w.sum(axis=1), 1))

    def _weights(self):
        if isinstance(self.misfit, Misfit):
            return self.misfit.weights
        return self.misfit.stacked.weights

    def record(self, k: int) -> Misfit:
        """The misfit of record `k`."""
        if isinstance(self.misfit, Misfit):
            if k != 0:
                raise IndexError(f"a single-record fit has record 0 only, not {k}.")
            return self.misfit
        return self.misfit.record(k)

    def record_z(self, k: int) -> np.ndarray:
        """Record `k`'s unconstrained vector (the coordinates of `record(k).space`)."""
        if isinstance(self.misfit, Misfit):
            return np.asarray(self.z)
        return np.asarray(self.misfit.per_record(jnp.asarray(self.z)))[k]

    # ----------------------------------------------------------------------------------
    # Uncertainty

    def uncertainty(self, level: float = 0.95) -> Uncertainty:
        """The Laplace / Gauss-Newton [`imrax.rheometry.Uncertainty`][] of every fitted
        parameter at the optimum ([`imrax.rheometry.laplace`][])."""
        from .uncertainty import laplace

        return laplace(self, level=level)

    def correlation(self) -> np.ndarray:
        """The correlation matrix of all fitted parameters."""
        return np.asarray(self.uncertainty().corr)

    def table(self, level: float = 0.95) -> list[dict]:
        """One row per fitted parameter: `name`, `label`, `record` (None for a shared
        one), `value`, `se` (delta method), `lower`, `upper` (the `level` interval mapped
        through the transform), `unit`, `identified`."""
        unc = self.uncertainty(level)
        shared, local = self._split()
        rows = []
        if isinstance(self.misfit, Misfit):
            keys = [(n, None if n in shared else self.record_names[0]) for n in self.names]
        else:
            keys = [
                (n, None if k is None else self.misfit.names[k])
                for n, k in self.misfit.full_names()
            ]
        for i, (name, rec) in enumerate(keys):
            label = LABELS.get(name, name)
            if name == "R0" and not isinstance(self.misfit, Misfit) and "start_radius" in local:
                label = "R_eq"
            rows.append(
                {
                    "name": name,
                    "label": label,
                    "record": rec,
                    "value": float(unc.estimate[i]),
                    "se": float(unc.se[i]),
                    "lower": float(unc.lower[i]),
                    "upper": float(unc.upper[i]),
                    "unit": UNITS.get(name, ""),
                    "identified": unc.identified(unc.names[i]),
                }
            )
        return rows

    # ----------------------------------------------------------------------------------
    # Output

    def bubble(self, k: int = 0) -> Bubble:
        """The fitted [`imrax.Bubble`][] of record `k`."""
        return self.record(k).bubble_and_offset(jnp.asarray(self.record_z(k)))[0]

    def summary(self, level: float = 0.95) -> dict:
        """A JSON-ready dict: every parameter's value, standard error and interval, the
        loss, iterations, wall time and the converged flag (for one record also the time
        offset and the identified combinations; for several the records' names and each
        record's residual)."""
        unc = self.uncertainty(level)
        common = {
            "n_frames": self.n_frames,
            "loss": float(self.loss),
            "iterations": int(self.n_steps),
            "converged": bool(self.converged),
            "gn_decrement": float(self.gn_decrement),
            "wall_time_s": float(self.wall_time),
            "compile_time_s": float(self.compile_time),
            "evaluations": dict(self.evaluations),
            "message": self.message,
            "best_elastic_combination": _safe(unc.best_elastic_combination),
        }
        if isinstance(self.misfit, Misfit):
            return {
                "model": self.misfit.model,
                "method": self.method,
                "window": window_label(self.misfit),
                "parameters": unc.table(),
                "t_offset_s": float(self.params.get("t_offset", float(self.misfit.offset))),
                "sigma_rel": self.sigma,
                "sigma_m": self.sigma * float(self.misfit.R_scale),
                **common,
                "correlation": {
                    "names": [LABELS.get(n, n) for n in self.names],
                    "matrix": np.round(unc.corr, 6).tolist(),
                },
                "elastic_pressure_at_max": unc.elastic_pressure_at_max(),
                "best_viscous_combination": unc.best_viscous_combination(),
            }
        shared, local = self._split()
        parameters = self.table(level)
        start = None
        if self.start is not None:
            start = dict(self.start)
            if self.systematic_z is not None:
                dxdz = np.abs(np.asarray(self.space.derivative(jnp.asarray(self.z))))
                sys_x = dxdz * np.asarray(self.systematic_z)
                for row, v in zip(parameters, sys_x):
                    row["start_systematic"] = float(v)
            if self.extra_cov_z is not None:
                import dataclasses

                bare = dataclasses.replace(self, extra_cov_z=None).table(level)
                for row, b in zip(parameters, bare):
                    row["se_without_start"] = b["se"]
        return {
            "start": start,
            "records": list(self.misfit.names),
            "shared": [LABELS.get(n, n) for n in shared],
            "local": [LABELS.get(n, n) for n in local],
            "method": self.method,
            "n_params": len(self.names),
            "parameters": parameters,
            "correlation": {"names": list(unc.names), "matrix": np.round(unc.corr, 6).tolist()},
            "sigma": self.sigma,
            "record_sigma": self.record_sigma().tolist(),
            **common,
        }

    def simulated(
        self, k: int = 0, t: ArrayLike | None = None, n: int = 1201
    ) -> tuple[np.ndarray, np.ndarray]:
        """`(t_record, R)` of the fitted model for record `k` on the record's clock, at
        `t` [s] (default `n` points over the window), for plots."""
        from .._solve import simulate

        m = self.record(k)
        # traced, so that a fitted value outside a constructor's range (e.g. a G < 0 fitted
        # on a linear scale) is evaluated as the fit did instead of rejected
        bubble, t0 = eqx.filter_jit(lambda mm, zz: mm.bubble_and_offset(zz))(
            m, jnp.asarray(self.record_z(k))
        )
        t0 = float(t0)
        if t is None:
            t = np.linspace(max(float(m.t[0]), -t0), float(m.t_window), n)
        t = np.asarray(t, dtype=np.float64)
        ts = np.clip(t + t0, 0.0, None)
        R = eqx.filter_jit(
            lambda bb, tt: (
                simulate(
                    bb, tt[-1], ts=tt, rtol=m.rtol, atol=m.atol, max_steps=max(m.max_steps, 50_000)
                ).R
            )
        )(bubble, jnp.asarray(ts))
        return t, np.asarray(R)


def _safe(fn):
    """`fn()`, or None when it overflows (an unbounded interval)."""
    try:
        return fn()
    except (OverflowError, ValueError, np.linalg.LinAlgError):
        return None
