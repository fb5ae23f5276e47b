r"""The result of a posterior run: draws in physical units, diagnostics (ArviZ), the
JSON summary, the text table and the ArviZ `InferenceData` (netCDF) of the draws."""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import equinox as eqx
import numpy as np
from jax.typing import ArrayLike

from .priors import _LABELS, _UNITS, _base_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Posterior"]


def _arviz():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ArviZ 0.x announces its 1.0 refactor on import
        import arviz

    return arviz


def _arviz_major() -> int:
    """ArviZ's major version: 0 (`InferenceData`) or 1 and later (an xarray `DataTree`;
    Python >= 3.12)."""
    return int(str(_arviz().__version__).split(".")[0])


def _diagnostics(draws: Mapping[str, ArrayLike]) -> dict[str, tuple[float, float, float]]:
    """`{name: (rhat, ess_bulk, ess_tail)}` by ArviZ (rank-normalised split R-hat)."""
    az = _arviz()
    new = _arviz_major() >= 1
    out = {}
    for n, x in draws.items():
        x = np.asarray(x, dtype=np.float64)
        # ArviZ 1.x takes labelled data (its default sample dims are chain and draw)
        a = _labelled(x) if new else x
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            rh = float(az.rhat(a)) if x.shape[0] > 1 else math.nan
            eb = float(az.ess(a, method="bulk"))
            et = float(az.ess(a, method="tail"))
        out[n] = (rh, eb, et)
    return out


def _labelled(x: np.ndarray):
    import xarray as xr

    return xr.DataArray(
        x,
        dims=("chain", "draw"),
        coords={"chain": np.arange(x.shape[0]), "draw": np.arange(x.shape[1])},
    )


def _finite_or_none(v):
    v = float(v)
    return v if math.isfinite(v) else None


class Posterior(eqx.Module):
    """Posterior draws of a fit's parameters (host-side, SI units).

    **Fields:**

    - `names`: the parameters (as in the fit: flat names, `R0[trial_01]` for a record's).
    - `draws`: `{name: array (chains, draws)}` in physical units.
    - `z`: the draws in the fit's unconstrained coordinates, `(chains, draws, p)`.
    - `sample_stats`: `{"lp", "acceptance_rate", "diverging", "n_steps", "tree_depth",
      "energy"}`, each `(chains, draws)`.
    - `priors`: `{name: prior}`.
    - `diagnostics`: `{name: (rhat, ess_bulk, ess_tail)}` (ArviZ).
    - `laplace`: `{name: (value, lower, upper)}`: the fit's Laplace estimate and interval
      at `level`, for comparison.
    - `level`: the intervals' coverage.
    - `settings`: the sampler's settings and adapted step sizes.
    - `wall_time`, `compile_time`: seconds (the sampling program; compiling).
    - `gradients`, `gradient_rounds`: see [`imrax.rheometry.posterior.Chains`][].
    - `warmup_divergences`: divergent transitions during the warm-up (not in the draws).
    - `evaluations`: log-density evaluations (SMC; 0 for NUTS, which counts `gradients`).
    - `derived`: `{label: row}` of derived quantities (`with_derived`).
    - `runs`: SMC: each run's tempering schedule, mean acceptances per stage and log
      evidence (`{"temperatures": [[...], ...], "acceptance": ..., "jump_acceptance":
      ..., "log_evidence": [...]}`); empty for NUTS.

    For `sampler=SMC(...)` a "chain" is one independent SMC run and its "draws" are its
    equal-weight particles; `sample_stats` has `lp` and `diverging` (all false) only.
    """

    names: tuple
    draws: dict
    z: np.ndarray
    sample_stats: dict
    priors: dict
    diagnostics: dict
    laplace: dict
    level: float
    settings: dict
    wall_time: float
    compile_time: float
    gradients: int
    gradient_rounds: int
    warmup_divergences: int
    evaluations: int = 0
    derived: dict = eqx.field(default_factory=dict)
    runs: dict = eqx.field(default_factory=dict)

    def with_derived(self, label: str, values: ArrayLike, unit: str = "") -> Posterior:
        """The posterior with a derived quantity's summary added (`values`: the quantity at
        every draw, `(chains, draws)`): median and equal-tailed interval at `level`, in
        `summary()["derived"]` and `format()`."""
        x = np.ravel(np.asarray(values, dtype=np.float64))
        if x.size != self.n_chains * self.n_draws:
            raise ValueError(
                f"`values` must hold one value per draw ({self.n_chains} x {self.n_draws}), "
                f"got {np.shape(values)}."
            )
        lo, med, hi = np.quantile(x, [(1 - self.level) / 2, 0.5, (1 + self.level) / 2])
        row = {
            "label": label,
            "unit": unit,
            "median": float(med),
            "lower": float(lo),
            "upper": float(hi),
            "level": self.level,
        }
        return eqx.tree_at(lambda p: p.derived, self, {**self.derived, label: row})

    @property
    def sampler(self) -> str:
        """`"nuts"` or `"smc"`."""
        return self.settings.get("sampler", "nuts")

    @property
    def n_chains(self) -> int:
        return int(self.z.shape[0])

    @property
    def n_draws(self) -> int:
        return int(self.z.shape[1])

    @property
    def divergences(self) -> int:
        """Divergent transitions among the draws (a trajectory that hit a prior bound or a
        failed solve counts too)."""
        return int(np.sum(self.sample_stats["diverging"]))

    def interval(self, name: str, level: float | None = None) -> tuple[float, float]:
        """The equal-tailed `level` interval of `name` (default the posterior's level)."""
        x = np.ravel(self.draws[self._name(name)])
        lv = self.level if level is None else float(level)
        if not 0 < lv < 1:
            raise ValueError(f"`level` must lie in (0, 1), got {level!r}.")
        lo, hi = np.quantile(x, [(1 - lv) / 2, (1 + lv) / 2])
        return float(lo), float(hi)

    def _name(self, name: str) -> str:
        if name in self.names:
            return name
        for n in self.names:
            if _base_name(n) == _base_name(name) and "[" not in n:
                return n
        raise ValueError(f"{name!r} was not sampled; sampled: {self.names}.")

    def table(self) -> list[dict]:
        """One JSON-ready row per parameter: `name`, `label`, `unit`, `mean`, `sd`,
        `median`, `lower`, `upper` (equal-tailed, at `level`), `rhat`, `ess_bulk`,
        `ess_tail`, `prior`, and the Laplace `laplace_value`, `laplace_lower`,
        `laplace_upper`."""
        rows = []
        for n in self.names:
            x = np.ravel(self.draws[n])
            lo, hi = self.interval(n)
            rh, eb, et = self.diagnostics[n]
            lap = self.laplace.get(n)
            base = _base_name(n)
            rows.append(
                {
                    "name": n,
                    "label": _LABELS.get(base, base) + n[len(n.split("[")[0]) :],
                    "unit": _UNITS.get(base, ""),
                    "mean": float(np.mean(x)),
                    "sd": float(np.std(x, ddof=1)),
                    "median": float(np.median(x)),
                    "lower": lo,
                    "upper": hi,
                    "level": self.level,
                    "rhat": _finite_or_none(rh),
                    "ess_bulk": _finite_or_none(eb),
                    "ess_tail": _finite_or_none(et),
                    "prior": self.priors[n].to_dict(),
                    "laplace_value": None if lap is None else _finite_or_none(lap[0]),
                    "laplace_lower": None if lap is None else _finite_or_none(lap[1]),
                    "laplace_upper": None if lap is None else _finite_or_none(lap[2]),
                }
            )
        return rows

    def summary(self) -> dict:
        """A JSON-ready dict: the table, the sampler's settings and statistics (divergences,
        acceptance, tree depth), cost (gradients, wall time) and the worst R-hat / ESS."""
        st = self.sample_stats
        rh = [d[0] for d in self.diagnostics.values() if math.isfinite(d[0])]
        ess = [d[1] for d in self.diagnostics.values() if math.isfinite(d[1])]
        if self.sampler == "smc":
            return {
                "kind": "posterior",
                "sampler": "adaptive tempered SMC, random-walk moves (blackjax)",
                "chains": self.n_chains,
                "draws": self.n_draws,
                "level": self.level,
                "parameters": self.table(),
                "settings": dict(self.settings),
                "divergences": 0,
                "acceptance_rate_mean": self.settings["acceptance_rate_mean"],
                "evaluations": int(self.evaluations),
                "gradients": 0,
                "wall_time_s": float(self.wall_time),
                "compile_time_s": float(self.compile_time),
                "max_rhat": max(rh) if rh else None,
                "min_ess_bulk": min(ess) if ess else None,
                "derived": dict(self.derived),
            }
        return {
            "kind": "posterior",
            "sampler": "NUTS (blackjax)",
            "chains": self.n_chains,
            "draws": self.n_draws,
            "level": self.level,
            "parameters": self.table(),
            "settings": dict(self.settings),
            "divergences": self.divergences,
            "warmup_divergences": int(self.warmup_divergences),
            "acceptance_rate_mean": float(np.mean(st["acceptance_rate"])),
            "tree_depth_mean": float(np.mean(st["tree_depth"])),
            "hit_max_tree_depth": float(
                np.mean(st["tree_depth"] >= self.settings["max_tree_depth"])
            ),
            "leapfrog_steps_mean": float(np.mean(st["n_steps"])),
            "gradients": int(self.gradients),
            "gradient_rounds": int(self.gradient_rounds),
            "wall_time_s": float(self.wall_time),
            "compile_time_s": float(self.compile_time),
            "max_rhat": max(rh) if rh else None,
            "min_ess_bulk": min(ess) if ess else None,
            "derived": dict(self.derived),
        }

    def to_json(self, path: str | os.PathLike | None = None, indent: int = 2) -> str:
        """The summary as JSON text (written to `path` if given)."""
        text = json.dumps(self.summary(), indent=indent)
        if path is not None:
            with open(path, "w") as f:
                f.write(text + "\n")
        return text

    def format(self) -> str:
        """A plain-text table: median, interval, Laplace interval, R-hat and ESS per
        parameter, then divergences and cost."""
        pct = f"{100 * self.level:g} %"
        lines = [
            f"{'parameter':<12} {'median':>11}   {pct + ' posterior':<25} "
            f"{pct + ' Laplace':<25} {'R-hat':>6} {'ESS':>6}  prior"
        ]
        for r in self.table():
            lap = (
                ""
                if r["laplace_lower"] is None or r["laplace_upper"] is None
                else f"[{r['laplace_lower']:10.4g}, {r['laplace_upper']:10.4g}]"
            )
            rh = "  n/a" if r["rhat"] is None else f"{r['rhat']:6.3f}"
            es = "   n/a" if r["ess_bulk"] is None else f"{r['ess_bulk']:6.0f}"
            lines.append(
                f"{r['label']:<12} {r['median']:11.5g}   "
                f"[{r['lower']:10.4g}, {r['upper']:10.4g}] {lap:<25} {rh:>6} {es:>6}"
                f"  {self.priors[r['name']]}"
            )
        for d in self.derived.values():
            lines.append(
                f"{d['label']}: median {d['median']:.5g} {d['unit']}, {pct} posterior "
                f"[{d['lower']:.5g}, {d['upper']:.5g}]"
            )
        s = self.summary()
        if self.sampler == "smc":
            st = self.settings
            lines.append(
                f"tempered SMC: {self.n_chains} runs x {self.n_draws} particles, "
                f"{'/'.join(str(k) for k in st['stages'])} stages, {st['mcmc_steps']} "
                f"random-walk moves a stage (acceptance {st['acceptance_rate_mean']:.2f}); "
                "log evidence of the runs " + ", ".join(f"{v:.2f}" for v in st["log_evidence"])
            )
            lines.append(
                f"{self.evaluations} log-density evaluations (batched over the particles); "
                f"{self.wall_time:.1f} s ({self.compile_time:.1f} s in first calls)"
            )
            return "\n".join(lines)
        lines.append(
            f"{self.n_chains} chains x {self.n_draws} draws "
            f"(warm-up {self.settings['warmup']}); divergences {s['divergences']} "
            f"(warm-up {s['warmup_divergences']}); acceptance "
            f"{s['acceptance_rate_mean']:.2f}; tree depth {s['tree_depth_mean']:.2f} "
            f"(max {self.settings['max_tree_depth']} reached in "
            f"{100 * s['hit_max_tree_depth']:.0f} %)"
        )
        how = self.settings.get("chain_method", "sequential")
        rounds = f", {self.gradient_rounds} batched rounds" if how == "vectorized" else ""
        ndev = self.settings.get("devices", 1)
        on = f" on {ndev} devices" if ndev > 1 else ""
        lines.append(
            f"{self.gradients} gradients ({how} chains{on}{rounds}); "
            f"{self.wall_time:.1f} s ({self.compile_time:.1f} s compiling)"
        )
        return "\n".join(lines)

    def _attrs(self) -> dict[str, str | float]:
        """The file's attributes: priors, units, settings, diagnostics as JSON text."""
        summ = self.summary()
        stats = {k: v for k, v in summ.items() if k not in ("parameters", "settings", "derived")}
        diag = {
            n: {
                "rhat": _finite_or_none(rh),
                "ess_bulk": _finite_or_none(eb),
                "ess_tail": _finite_or_none(et),
            }
            for n, (rh, eb, et) in self.diagnostics.items()
        }
        attrs: dict[str, str | float] = {
            "inference_library": "blackjax",
            "sampler": "NUTS" if self.sampler == "nuts" else "adaptive tempered SMC",
            "priors": json.dumps({n: self.priors[n].to_dict() for n in self.names}),
            "units": json.dumps({n: _UNITS.get(_base_name(n), "") for n in self.names}),
            "settings": json.dumps(self.settings),
            "level": self.level,
            "diagnostics": json.dumps(diag),
            "sampler_statistics": json.dumps(stats),
        }
        if self.derived:
            attrs["derived"] = json.dumps(self.derived)
        if self.runs:
            attrs["smc_runs"] = json.dumps(self.runs)
        return attrs

    def to_inference_data(self) -> Any:
        """The draws as ArviZ data: an `InferenceData` (ArviZ 0.x) or an xarray
        `DataTree` of the same groups (ArviZ 1.x, Python >= 3.12).

        Groups: `posterior` (physical units, dims `chain`, `draw`; for SMC a chain is a
        run and a draw a particle), `sample_stats` (`lp`, the log posterior in the fit's
        $z$; `diverging`; NUTS also `acceptance_rate`, `n_steps`, `tree_depth`,
        `energy`). Attributes (of the data and of its `posterior` group), as JSON text:
        `priors`, `units`, `settings`, `diagnostics` (each parameter's R-hat and bulk and
        tail ESS, as printed), `sampler_statistics` (divergences, acceptance, tree depth,
        gradients, wall time, the worst R-hat and ESS), `derived` (e.g. the elastic
        pressure's interval) and, for SMC, `smc_runs` (each run's tempering schedule,
        acceptances per stage and log evidence); and `level`.
        """
        az = _arviz()
        attrs = self._attrs()
        post = {n: np.asarray(self.draws[n]) for n in self.names}
        stats = {k: np.asarray(v) for k, v in self.sample_stats.items()}
        if _arviz_major() >= 1:
            import xarray as xr

            def group(d):
                ds = xr.Dataset(
                    {k: _labelled(v) if v.ndim == 2 else xr.DataArray(v) for k, v in d.items()}
                )
                ds.attrs.update(attrs)
                return ds

            tree = xr.DataTree.from_dict({"posterior": group(post), "sample_stats": group(stats)})
            tree.attrs.update(attrs)
            return tree
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            idata = az.from_dict(posterior=post, sample_stats=stats, attrs=attrs)
        idata.posterior.attrs.update(attrs)  # pyright: ignore[reportAttributeAccessIssue] - arviz adds the groups at runtime
        return idata

    def to_netcdf(self, path: str | os.PathLike, *, overwrite: bool = False) -> str:
        """Write `to_inference_data()` as ArviZ's netCDF file (HDF5, through h5netcdf),
        the file ArviZ reads back with `arviz.from_netcdf(path)` (ArviZ 1.x: also
        `xarray.open_datatree(path)`).

        **Arguments:**

        - `path`: the file, e.g. `post.nc`.
        - `overwrite`: replace an existing file (default: refuse, naming it).

        **Returns:** the path written.
        """
        from ..._extras import require

        require("the posterior's netCDF file", "posterior", "h5netcdf")
        path = os.fspath(path)
        if os.path.exists(path) and not overwrite:
            raise FileExistsError(f"{path} exists; pass overwrite=True to replace it.")
        data = self.to_inference_data()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data.to_netcdf(path, engine="h5netcdf")
        return path

    def plot_corner(self, path: str | os.PathLike | None = None, **kwargs: Any) -> Figure:
        """[`imrax.rheometry.posterior.plot_corner`][] of these draws."""
        from .plots import plot_corner

        return plot_corner(self, path, **kwargs)
