"""`imrax fit --uncertainty posterior` and `--uncertainty profile` end to end: the draws'
netCDF file (`--draws-out`) read back with ArviZ gives the R-hat and ESS the command
printed; progress lines on stderr with the time left, none with `--quiet`."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest
from test_profile import START, _write_record

from imrax.cli import main

_TIME = r"(\d+ h \d\d min|\d+ min \d\d s|\d+ s)"
_PROGRESS = re.compile(
    rf"^imrax: (posterior|profile): .*; {_TIME} elapsed, "
    rf"(about {_TIME} left|done|time left not yet known)$"
)


def _fit_args(csv, *extra):
    return ["fit", str(csv), "--model", "nh", "--gas", "polytropic", *START, *extra]


def _printed_diagnostics(out: str) -> dict[str, tuple[str, str]]:
    """`{label: (R-hat, ESS)}` as the posterior table prints them."""
    rows = {}
    lines = out.splitlines()
    head = next(i for i, s in enumerate(lines) if s.startswith("parameter") and "R-hat" in s)
    for line in lines[head + 1 :]:
        m = re.match(r"^(\S+) .*\]\s+(\S+)\s+(\S+)  \S", line)
        if not m:
            break
        rows[m.group(1)] = (m.group(2), m.group(3))
    return rows


def test_draws_out_is_checked_before_the_fit(tmp_path, capsys):
    """`--draws-out` without a posterior, or onto an existing file without `--force`: one
    line, exit status 2, nothing fitted or written."""
    csv = _write_record(tmp_path)
    nc = tmp_path / "post.nc"
    assert main(_fit_args(csv, "--draws-out", str(nc))) == 2
    assert "--draws-out writes the posterior's draws" in capsys.readouterr().err
    nc.write_text("keep")
    out = tmp_path / "fit.json"
    args = _fit_args(csv, "--uncertainty", "posterior", "--draws-out", str(nc), "--out", str(out))
    assert main(args) == 2
    assert f"{nc} exists; pass --force" in capsys.readouterr().err
    assert nc.read_text() == "keep" and not out.exists()
    assert main([*args[:-4], "--progress-every", "-1"]) == 2
    assert "--progress-every" in capsys.readouterr().err


@pytest.mark.slow  # ~2-4 min on 2 cores: a fit and two short posterior runs
def test_cli_draws_out_round_trips_and_progress_is_reported(tmp_path, capsys):
    """NUTS, 2 chains x (20 + 20): the netCDF file read back with ArviZ holds the draws of
    the JSON's intervals, and the R-hat and ESS ArviZ recomputes from it are those the
    table printed; stderr has a progress line per iteration (`--progress-every 0`) with
    the time left. SMC with `--quiet`: nothing on stderr, and its file holds each run's
    tempering schedule."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import arviz as az
    csv = _write_record(tmp_path)
    nc, js = tmp_path / "post.nc", tmp_path / "fit.json"
    rc = main(
        _fit_args(
            csv,
            *("--uncertainty", "posterior", "--chains", "2", "--draws", "20", "--warmup", "20"),
            *("--draws-out", str(nc), "--progress-every", "0", "--out", str(js)),
        )
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    progress = [s for s in cap.err.splitlines() if s.startswith("imrax: posterior:")]
    assert len(progress) == 40 and all(_PROGRESS.match(s) for s in progress), progress[:3]
    assert "warm-up 20/20, draws 1/20" in progress[20] and "left" in progress[20]
    printed = _printed_diagnostics(cap.out)
    summary = json.loads(js.read_text())
    rows = {r["name"]: r for r in summary["posterior"]["parameters"]}
    idata = az.from_netcdf(nc) if int(az.__version__.split(".")[0]) < 1 else None
    if idata is None:  # ArviZ 1.x: an xarray DataTree
        import xarray as xr

        tree = xr.open_datatree(nc, engine="h5netcdf")
        posterior, attrs = tree["posterior"].to_dataset(), dict(tree.attrs)
    else:
        posterior, attrs = idata.posterior, dict(idata.attrs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rhat, ess = az.rhat(posterior), az.ess(posterior, method="bulk")
    labels = json.loads(attrs["units"])
    assert set(labels) == set(rows)
    for name, row in rows.items():
        assert posterior[name].shape == (2, 20)
        lo, hi = np.quantile(posterior[name].values, [0.025, 0.975])
        assert (lo, hi) == (row["lower"], row["upper"])
        assert printed[row["label"]] == (f"{float(rhat[name]):.3f}", f"{float(ess[name]):.0f}")
        assert row["rhat"] == float(rhat[name]) and row["ess_bulk"] == float(ess[name])
    assert json.loads(attrs["priors"])["viscosity"]["type"] == "LogUniform"
    # SMC, quiet: no progress (nor any other line) on stderr; the runs are in the file
    nc2 = tmp_path / "smc.nc"
    rc = main(
        _fit_args(
            csv,
            *("--uncertainty", "posterior", "--sampler", "smc", "--chains", "2"),
            *("--draws", "64", "--draws-out", str(nc2), "--quiet"),
        )
    )
    cap = capsys.readouterr()
    assert rc == 0 and cap.err == "", cap.err
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        attrs = (
            dict(az.from_netcdf(nc2).attrs)
            if idata is not None
            else dict(xr.open_datatree(nc2).attrs)
        )
    runs = json.loads(attrs["smc_runs"])
    assert len(runs["temperatures"]) == 2 and all(t[-1] == 1.0 for t in runs["temperatures"])


@pytest.mark.slow  # ~2 min on 2 cores: the profiles of every parameter
def test_cli_profile_reports_progress_with_the_time_left(tmp_path, capsys):
    """`--uncertainty profile`: progress lines name the quantity, its place among the
    profiles and the grid point, with the time left, and end with done."""
    csv = _write_record(tmp_path)
    rc = main(_fit_args(csv, "--uncertainty", "profile", "--progress-every", "0"))
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    lines = [s for s in cap.err.splitlines() if s.startswith("imrax: profile:")]
    assert len(lines) > 20 and all(_PROGRESS.match(s) for s in lines), lines[:3]
    assert re.search(r"\(1 of \d+\), grid point 1;", lines[0])
    assert all("left" in s for s in lines[1:-1]) and lines[-1].endswith("done")
