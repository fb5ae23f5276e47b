"""`imrax fit ENSEMBLE.csv`: a lab ensemble file (concatenated traces, no header) read as
the records of one series ([`imrax.rheometry.lab_ensembles.load_lab_ensemble`][]).

The reader's notes (rows dropped, frames merged, traces skipped, the units and how they
were found) go to stderr. `--amplitudes` with one value sets every trace's pulse amplitude
[Pa] (default the paper's nominal -24 MPa). `--time-unit` / `--radius-unit` other than
their SI defaults (`s`, `m`) are taken as given; the defaults leave the reader's unit rule
on (the lab's files are in us and um and carry no header).
"""

from __future__ import annotations

import argparse
import sys

from ._common import UserError


def ensemble_records(args: argparse.Namespace, files: list[str]) -> tuple[list, str]:
    """The series' `SeriesRecord`s of one lab ensemble file, and a label of it."""
    from ..rheometry.lab_ensembles import NOMINAL_AMPLITUDE, load_lab_ensemble
    from ._design import _numbers

    if len(files) > 1:
        raise UserError(
            f"{files[0]} is a lab ensemble file (traces separated by -1000 rows): give "
            "one ensemble file, not several files"
        )
    amplitude = NOMINAL_AMPLITUDE
    if args.amplitudes is not None:
        amps = _numbers(args.amplitudes, "--amplitudes")
        if len(amps) != 1:
            raise UserError(
                f"--amplitudes: {len(amps)} values for the ensemble file {files[0]}: give "
                "one pulse amplitude in Pa, shared by its traces (e.g. --amplitudes -24e6)"
            )
        amplitude = float(amps[0])
    ens = load_lab_ensemble(
        files[0],
        amplitude=amplitude,
        time_unit=None if args.time_unit == "s" else args.time_unit,
        radius_unit=None if args.radius_unit == "m" else args.radius_unit,
    )
    for note in ens.notes:
        print(f"imrax fit: {files[0]}: {note}", file=sys.stderr, flush=True)
    skipped = f", {len(ens.skipped)} skipped" if ens.skipped else ""
    return ens.records, f"{files[0]} (lab ensemble of {ens.n_traces} traces{skipped})"
