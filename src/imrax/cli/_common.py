"""What every `imrax` command shares: its user errors and option parsers."""

from __future__ import annotations

import os


class UserError(Exception):
    """An error in what the user asked for: printed as one line, exit status 2."""


def parse_assignments(items, option: str, example: str) -> dict:
    """`NAME=VALUE` options (`--set`, `--init`) as `{name: float}`; a malformed item is a
    `UserError` naming the option and the item."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise UserError(f"{option} expects NAME=VALUE, got {item!r} (e.g. {option} {example})")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise UserError(f"{option} {k}: {v!r} is not a number") from None
    return out


def parse_set(items):
    return parse_assignments(items, "--set", "shear_modulus=100e3")


def check_outputs(force: bool, *paths: str | None) -> None:
    """The one output-file check of every command: an output file that exists is only
    overwritten with `--force` (checked before the command's work starts)."""
    for path in paths:
        if path and os.path.exists(path) and not force:
            raise UserError(f"{path} exists; pass --force to overwrite it")
