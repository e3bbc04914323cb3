"""What every `fxsmc` command shares for bad input: the one-line, exit-2 error and the
parsing of comma-separated numbers (`--q0 a,b,c`, `--set NAME=VALUE`, `--window T0,T1`)."""

from __future__ import annotations

import math


class UsageError(Exception):
    """Bad input the user can fix; printed as one line, exit code 2."""


def _floats(option: str, text: str, n: int | None = None) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{option} {text!r}: expected comma-separated numbers") from None
    if n is not None and len(vals) != n:
        raise UsageError(f"{option} {text!r}: expected {n} numbers, got {len(vals)}")
    if not all(math.isfinite(v) for v in vals):
        raise UsageError(f"{option} {text!r}: every value must be finite")
    return vals
