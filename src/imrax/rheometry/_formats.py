"""Telling file formats apart by their contents, without reading them as records (so that
the one record-loading entry point, `imrax.rheometry.datasets.load_record`, can refuse a file
of several traces without importing the series layer)."""

from __future__ import annotations

import os
import pathlib

__all__ = ["is_lab_ensemble"]


def _numbers(fields: list[str]) -> list[float] | None:
    try:
        return [float(s) for s in fields]
    except ValueError:
        return None


def is_lab_ensemble(path: str | os.PathLike) -> bool:
    """Whether the file at `path` is in the lab's ensemble format: no header, every line
    of the first ones 2 or 3 numbers (a record with a header line, or a manifest, is not).

    **Arguments:**

    - `path`: a CSV file.

    **Returns:** `True` for a headerless numeric file of 2 or 3 columns.
    """
    path = pathlib.Path(path)
    try:
        with open(path, encoding="utf-8-sig") as f:
            lines = []
            for line in f:
                if line.strip():
                    lines.append(line)
                if len(lines) >= 3:
                    break
    except (OSError, UnicodeDecodeError):
        return False
    if not lines:
        return False
    for line in lines:
        values = _numbers([s.strip() for s in line.split(",")])
        if values is None or len(values) not in (2, 3):
            return False
    return True
