r"""Experiment design: what a proposed series of camera records can identify, before any data
exist.

For a model at given parameter values and a design (pulse amplitudes, records per amplitude,
frame rate, noise, window), the Cramer-Rao bound gives the smallest standard error any
unbiased fit can reach. With residuals in units of the noise,
$r_{kj} = (R_k(t_j; \theta, \phi_k) - R_{kj})/\sigma_k$, the Fisher information of record
$k$ is $F_k = J_k^\top J_k$ (the Gauss-Newton matrix at the truth, $J_k = \partial r_k/\partial z$
from one forward-mode solve), over the shared parameters $\theta$ (the gel) and the record's
own $\phi_k$ (its nucleus $R_0$ and camera offset). The records' informations add, each
record with its own $\phi_k$, so the shared block of the covariance is
$$C_\theta = \Big(\sum_k A_k - B_k D_k^{-1} B_k^\top\Big)^{-1},\qquad
F_k = \begin{pmatrix}A_k & B_k\\ B_k^\top & D_k\end{pmatrix}.$$
Positive parameters are fitted as logarithms, so the standard error of $z = \ln x$ is the
relative standard error of $x$ (first order). The eigenvectors of $C_\theta$ are the
combinations $\prod_i x_i^{v_i}$ the design identifies best and worst.

```python
import jax; jax.config.update("jax_enable_x64", True)
import imrax
from imrax.rheometry import design
bubble = imrax.preset("agarose-1.0-qlkv", gas="reduced")
report = design.cramer_rao(bubble, [-20e6, -24e6, -30e6], frame_rate=4e6, noise=0.015)
print(report.table())
```
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._bubble import Bubble
from .._cache import cached
from .._checks import _concrete
from .._parameters import parameter_names, with_parameters
from .._solve import simulate
from .problem import default_parameters, make_misfit, value_and_jacobian
from .records import from_arrays
from .transforms import LABELS, LogTransform, canonical_name

#: Parameters each record has for itself unless told otherwise.
LOCAL = ("R0", "t_offset")

#: A parameter whose relative standard error exceeds this is reported as not identified.
UNIDENTIFIED_REL_SE = 1.0


#: Records are padded to a multiple of this many frames, so that designs of other lengths
#: reuse one compiled Jacobian (one program per model and bucket).
_BUCKET = 64


@cached(name="imrax.rheometry.design.jacobian")
def _jacobian(z, misfit):
    return value_and_jacobian(z, misfit)[1]


@dataclasses.dataclass(frozen=True)
class Record:
    """One planned record of a design (host-side values, SI units)."""

    amplitude: float  #: pulse amplitude [Pa]
    copies: int  #: records filmed at this amplitude
    n_frames: int  #: frames inside the window
    R_max: float  #: the model's maximum radius [m]
    t_window: float  #: end of the window on the model's clock [s]
    window_rule: str  #: what ended it: "collapse", "relaxed" (no collapse) or "time"
    noise: float  #: radius noise [m]
    local_se: dict  #: s.e. of each own parameter (log-fitted: relative; offset: seconds)


@dataclasses.dataclass(frozen=True)
class DesignReport:
    r"""The Cramer-Rao standard errors of a design; see [`imrax.rheometry.design.cramer_rao`][].

    - `shared`: names of the shared (material) parameters; `values`: their true values.
    - `se`: standard error of each shared parameter in its fitted coordinate (for a
      log-transformed one, its relative standard error); `log`: which are logarithmic;
      `se_physical`: the standard error in SI units (first order).
    - `covariance`: $C_\theta$ in fitted coordinates; `correlation`: its correlation matrix.
    - `combinations`: `(exponents, se)` from best to worst identified: the product
      $\prod_i x_i^{e_i}$ (log-transformed parameters only, largest exponent 1) and the
      relative standard error of that product.
    - `records`: one [`imrax.rheometry.design.Record`][] per amplitude.
    - `settings`: the design (frame rate, relative noise, window, gas model, ...).
    """

    shared: tuple
    values: tuple
    se: tuple
    log: tuple
    se_physical: tuple
    covariance: np.ndarray
    correlation: np.ndarray
    combinations: tuple
    records: tuple
    settings: dict

    def rel_se(self, name: str) -> float:
        """Relative standard error of shared parameter `name` (alias `G`, `alpha`, `mu`)."""
        i = self.shared.index(canonical_name(name))
        if self.log[i]:
            return float(self.se[i])
        return float(self.se_physical[i] / abs(self.values[i])) if self.values[i] else math.inf

    def unidentified(self) -> list[str]:
        """Shared parameters whose relative standard error exceeds 100 %."""
        return [n for n in self.shared if not self.rel_se(n) <= UNIDENTIFIED_REL_SE]

    def to_json(self) -> dict:
        """A JSON-ready dict (numbers as floats; inf as None)."""

        def num(x):
            x = float(x)
            return x if math.isfinite(x) else None

        return {
            "method": "cramer-rao",
            "settings": self.settings,
            "parameters": [
                {
                    "name": n,
                    "value": num(v),
                    "se": num(sp),
                    "rel_se": num(self.rel_se(n)),
                    "se_fitted_coordinate": num(s),
                    "coordinate": "log" if lg else "linear",
                }
                for n, v, s, lg, sp in zip(
                    self.shared, self.values, self.se, self.log, self.se_physical
                )
            ],
            "correlation": [[num(c) for c in row] for row in self.correlation],
            "combinations": [
                {
                    "exponents": {n: num(e) for n, e in zip(self.shared, ex) if e != 0.0},
                    "rel_se": num(s),
                }
                for ex, s in self.combinations
            ],
            "unidentified": self.unidentified(),
            "records": [
                {**dataclasses.asdict(r), "local_se": {k: num(v) for k, v in r.local_se.items()}}
                for r in self.records
            ],
        }

    def table(self) -> str:
        """The report as text: settings, shared parameters, combinations, records."""
        s = self.settings
        amps = ", ".join(f"{r.amplitude / 1e6:g}" for r in self.records)
        n_rec = sum(r.copies for r in self.records)
        per = ", ".join(str(r.copies) for r in self.records)
        lines = [
            f"design: {n_rec} record(s) at {amps} MPa ({per} per amplitude), "
            f"{s['frame_rate'] / 1e6:g} Mfps, noise {s['noise'] * 100:g} % of R_max, "
            f"window {s['window']}, gas {s['gas']}",
            f"each record's own parameters: {', '.join(_label(k) for k in s['local'])}",
            "",
            f"{'parameter':<10}{'truth':>12}{'s.e.':>12}{'rel. s.e.':>11}  identified",
        ]
        for n, v, sp in zip(self.shared, self.values, self.se_physical):
            rel = self.rel_se(n)
            ok = "yes" if rel <= 0.1 else ("weakly" if rel <= UNIDENTIFIED_REL_SE else "NO")
            lines.append(f"{_label(n):<10}{v:>12.4g}{sp:>12.3g}{_pct(rel):>11}  {ok}")
        if self.combinations:
            lines += ["", "combinations, best identified first (relative s.e.):"]
            for ex, se in self.combinations:
                lines.append(f"  {_product(self.shared, ex):<36}{_pct(se):>10}")
        lines += [
            "",
            f"{'amplitude [MPa]':<17}{'copies':>7}{'frames':>8}{'R_max [um]':>12}"
            f"{'window ends':>22}" + "".join(f"{'s.e. ' + _label(k):>15}" for k in s["local"]),
        ]
        for r in self.records:
            end = f"{r.t_window * 1e6:.2f} us ({r.window_rule})"
            row = (
                f"{r.amplitude / 1e6:<17g}{r.copies:>7d}{r.n_frames:>8d}"
                f"{r.R_max * 1e6:>12.2f}{end:>22}"
            )
            for k in s["local"]:
                v = r.local_se[k]
                row += f"{(f'{v * 1e9:.3g} ns' if k == 't_offset' else _pct(v)):>15}"
            lines.append(row)
        return "\n".join(lines)


def _label(name: str) -> str:
    return LABELS.get(name, name)


def _pct(x: float) -> str:
    if not math.isfinite(x):
        return "inf"
    return f"{100 * x:.3g} %"


def _product(names, exponents) -> str:
    parts = []
    for n, e in zip(names, exponents):
        if abs(e) < 5e-3:
            continue
        parts.append(_label(n) if abs(e - 1) < 5e-3 else f"{_label(n)}^{e:.2f}")
    return " * ".join(parts) or "1"


def _amplitudes(amplitudes) -> list[float]:
    a = np.atleast_1d(np.asarray(amplitudes, dtype=np.float64))
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(
            f"`amplitudes` must be a non-empty list of finite pressures [Pa], got {amplitudes!r}."
        )
    if len(set(a.tolist())) != a.size:
        raise ValueError(
            "`amplitudes` repeats a value: give each amplitude once and the "
            "number of records per amplitude in `copies`."
        )
    return a.tolist()


#: Where the radius relaxes to its nucleus without a collapse (an overdamped bubble, e.g. a
#: weak pulse in a stiff gel), the window ends when R is back within this fraction of the
#: way from R_max to R0.
RELAXED_FRACTION = 0.02


def _window_end(tr, window, R0) -> tuple[float, str]:
    """End of the window on the model clock, from a dense solve at the truth, and the rule
    that set it ("collapse", "relaxed" or "time")."""
    if isinstance(window, (int, float)) and not isinstance(window, bool) and window > 0:
        return float(window), "time"
    if window != "first_collapse":
        raise ValueError(f"`window` must be 'first_collapse' or an end time [s], got {window!r}.")
    t, R = np.asarray(tr.t), np.asarray(tr.R)
    t_c = float(tr.first_collapse()[1])
    if math.isfinite(t_c) and t_c < t[np.isfinite(R)][-1] * (1 - 1e-9):
        return t_c, "collapse"
    i = int(np.nanargmax(R))
    back = np.flatnonzero(R[i:] <= R0 + RELAXED_FRACTION * (R[i] - R0))
    if back.size == 0:
        raise ValueError(
            "`window`: the radius neither collapses nor relaxes back to R0 "
            "within `t_max`; give a longer `t_max` or a window end time [s]."
        )
    return float(t[i + back[0]]), "relaxed"


def cramer_rao(
    model: Bubble,
    amplitudes: Any,
    *,
    copies: int | Sequence[int] = 1,
    frame_rate: float = 4e6,
    noise: float = 0.015,
    window: str | float = "first_collapse",
    shared: Sequence[str] | None = None,
    local: Sequence[str] = LOCAL,
    t_max: float = 80e-6,
    rtol: float = 1e-7,
    atol: float = 1e-9,
    max_steps: int = 50_000,
    solver: Any = None,
) -> DesignReport:
    r"""The Cramer-Rao standard errors of a histotripsy series before it is filmed.

    **Arguments:**

    - `model`: the [`imrax.Bubble`][] at the parameter values to plan for (e.g.
      `imrax.preset("agarose-1.0-qlkv")`); its pulse amplitude is replaced per record.
    - `amplitudes`: pulse amplitudes [Pa] (negative: tension), each once.
    - `copies`: records filmed at each amplitude (a number, or one per amplitude); each has
      its own nucleus and offset.
    - `frame_rate`: camera frames per second; frames at $t = j/f$ on the model's clock.
    - `noise`: radius noise, as a fraction of each record's $R_\max$ (e.g. 0.015).
    - `window`: `"first_collapse"` (growth and first collapse; for a bubble that relaxes
      back without collapsing, until R is back within 2 % of the way from R_max to R0), or
      an end time [s].
    - `shared`: the material parameters fitted in common; default the gel's ($G$,
      $\alpha$ for QLKV, $\mu$).
    - `local`: each record's own parameters (default `R0`, `t_offset`).
    - `t_max`: how long the truth is simulated to find the window.
    - `rtol`, `atol`, `max_steps`, `solver`: of the solves (tighter than a fit's: the
      Jacobian is the product here).

    **Returns:** a [`imrax.rheometry.design.DesignReport`][].
    """
    if not isinstance(model, Bubble):
        raise ValueError(f"`model` must be an imrax.Bubble, got {type(model).__name__}.")
    amps = _amplitudes(amplitudes)
    cp = np.broadcast_to(np.asarray(copies), (len(amps),))
    if not (np.issubdtype(cp.dtype, np.integer) and np.all(cp >= 1)):
        raise ValueError(
            f"`copies` must be a positive integer (or one per amplitude), got {copies!r}."
        )
    for name, v in (("frame_rate", frame_rate), ("noise", noise)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"`{name}` must be a positive number, got {v!r}.")
    if "amplitude" not in parameter_names(model):
        raise ValueError(
            "`model` has no pulse amplitude: the design tool plans histotripsy "
            "series (a bubble driven by `imrax.HistotripsyPulse`)."
        )
    gel_names = tuple(n for n in default_parameters(model) if n not in ("R0", "t_offset"))
    shared = gel_names if shared is None else tuple(canonical_name(n) for n in shared)
    local = tuple(canonical_name(n) for n in local)
    names = shared + local
    valid = set(parameter_names(model)) | {"t_offset"}
    bad = [n for n in names if n not in valid]
    if bad:
        raise ValueError(f"cannot plan for {bad}: valid names for this model are {sorted(valid)}.")
    truth = {n: _value(model, n) for n in names if n != "t_offset"}
    truth["t_offset"] = 0.0

    runs, J = [], []
    last = None
    for a in amps:
        b = with_parameters(model, amplitude=a)
        dense = simulate(
            b,
            t_max,
            n_save=4001,
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            solver=solver,
            save_steps=True,
        )
        t_end, rule = _window_end(dense, window, _value(b, "R0"))
        R_max = float(dense.max_radius()[0])
        # Frames up to the window's end (a frame just after a collapse, in the rebound,
        # would carry most of the information and depend on the trigger phase alone).
        t = np.arange(0.0, t_end * (1 + 1e-12), 1.0 / frame_rate)
        # The frames' radii do not enter the information (only the Jacobian does); the
        # dense solve's, interpolated, keep the record valid and the residuals near zero.
        R = np.interp(t, np.asarray(dense.t), np.asarray(dense.R))
        sigma = noise * R_max
        m = make_misfit(
            from_arrays(t, R),
            b,
            fit=names,
            window="all",
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            solver=solver,
            pad_to=_BUCKET * math.ceil(t.size / _BUCKET),
        )
        # Residuals in units of the noise: sqrt(w) (R - R_data) / R_scale with
        # w = (R_scale / sigma)^2 on the frames (0 on the padding).
        m = m.replace(weights=jnp.where(m.weights > 0, (m.R_scale / sigma) ** 2, 0.0))
        z = np.asarray(m.space.to_unconstrained(truth))
        J.append(np.asarray(_jacobian(jnp.asarray(z), m)))
        runs.append((t.size, sigma, R_max, t_end, rule))
        last = (m, z)
    s = len(shared)
    info = np.zeros((s, s))
    schur = []
    for k in range(len(amps)):
        A = J[k][:, :s].T @ J[k][:, :s]
        B = J[k][:, :s].T @ J[k][:, s:]
        D = J[k][:, s:].T @ J[k][:, s:]
        Dinv = np.linalg.pinv(D)
        schur.append((A, B, D, Dinv))
        info += cp[k] * (A - B @ Dinv @ B.T)
    cov = _inverse(info)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    assert last is not None  # `_amplitudes` gives at least one
    m, z = last  # the last record's misfit and truth (the transforms are every record's)
    trs = {nm: m.space.transforms[m.space.index(nm)] for nm in names}
    log = tuple(isinstance(trs[nm], LogTransform) for nm in shared)
    # dx/dz at the truth: standard errors in SI units (first order)
    dxdz = {nm: abs(float(trs[nm].derivative(z[i]))) for i, nm in enumerate(names)}
    corr = (
        cov / np.outer(se, se)
        if np.all(se > 0) and np.all(np.isfinite(se))
        else np.full_like(cov, np.nan)
    )
    records = []
    for k, (_A, B, _D, Dinv) in enumerate(schur):
        # A record's local block: D^-1 + D^-1 B' C B D^-1 (its own information plus what
        # the shared uncertainty leaves it).
        cl = Dinv + Dinv @ B.T @ cov @ B @ Dinv
        n_frames, sigma, R_max, t_end, rule = runs[k]
        records.append(
            Record(
                amplitude=amps[k],
                copies=int(cp[k]),
                n_frames=int(n_frames),
                R_max=R_max,
                t_window=t_end,
                window_rule=rule,
                noise=sigma,
                local_se={
                    nm: float(np.sqrt(max(cl[i, i], 0.0)))
                    * (1.0 if isinstance(trs[nm], LogTransform) else dxdz[nm])
                    for i, nm in enumerate(local)
                },
            )
        )
    settings = dict(
        frame_rate=float(frame_rate),
        noise=float(noise),
        window=str(window),
        gas=type(model.gas).__name__,
        local=list(local),
        shared=list(shared),
        rtol=rtol,
        atol=atol,
        solver=str(solver or "Kvaerno5"),
        amplitudes=amps,
        copies=[int(c) for c in cp],
    )
    return DesignReport(
        shared=shared,
        values=tuple(truth[nm] for nm in shared),
        se=tuple(float(x) for x in se),
        log=log,
        se_physical=tuple(float(x) * dxdz[nm] for x, nm in zip(se, shared)),
        covariance=cov,
        correlation=corr,
        combinations=_combinations(cov, log),
        records=tuple(records),
        settings=settings,
    )


def _value(bubble: Bubble, name: str) -> float:
    """The value of flat parameter `name` of `bubble`."""
    comp, field = parameter_names(bubble)[name]
    value = _concrete(getattr(bubble if comp is None else getattr(bubble, comp), field))
    assert value is not None  # a concrete model (None only for a tracer)
    return float(value)


def _inverse(info):
    """Covariance from the Fisher information; directions it does not inform get inf."""
    w, V = np.linalg.eigh(info)
    floor = max(w.max(), 0.0) * 1e-14 if w.size else 0.0
    with np.errstate(divide="ignore"):
        inv_w = np.where(w > floor, 1.0 / np.where(w > floor, w, 1.0), np.inf)
    if np.all(np.isfinite(inv_w)):
        return (V * inv_w) @ V.T
    cov = (V * np.where(np.isfinite(inv_w), inv_w, 0.0)) @ V.T
    bad = V[:, ~np.isfinite(inv_w)]
    touched = np.any(np.abs(bad) > 1e-8, axis=1)
    cov[touched, :] = np.inf
    cov[:, touched] = np.inf
    return cov


def _combinations(cov, log):
    """Eigen-combinations of the log-fitted block of `cov`, best identified first."""
    idx = [i for i, lg in enumerate(log) if lg]
    if not idx or not np.all(np.isfinite(cov[np.ix_(idx, idx)])):
        return ()
    w, V = np.linalg.eigh(cov[np.ix_(idx, idx)])
    out = []
    for j in range(len(idx)):
        top = V[np.argmax(np.abs(V[:, j])), j]
        ex = np.zeros(len(log))
        ex[idx] = V[:, j] / top
        # var(e' z) = lambda / top^2 for the unit eigenvector scaled by 1/top.
        out.append((tuple(float(e) for e in ex), float(np.sqrt(max(w[j], 0.0)) / abs(top))))
    return tuple(out)
