"""The one number format of the tables, the report and the figures' labels (3 significant
digits; a column in one format). Apart from `reports.tables` so that what only formats numbers
(the figures) does not depend on the paper's values."""

from __future__ import annotations

import math


def fmt_number(x) -> str:
    """The one number format of the tables and the report: 3 significant digits,
    scientific below 1e-3 and from 1e5 up ("3.74e-4"), "—" for a missing value."""
    if x is None or isinstance(x, bool):
        return "—" if x is None else str(x)
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if math.isnan(v):
        return "—"
    if math.isinf(v):
        return "∞" if v > 0 else "−∞"
    v = float(f"{v:.3g}")  # round first: 0.0099996 is 0.0100, 999.6 is 1000
    if v == 0.0:
        return "0"
    a = abs(v)
    if a < 1e-3 or a >= 1e5:
        mantissa, exp = f"{v:.2e}".split("e")
        return f"{mantissa}e{int(exp)}"
    decimals = max(0, 2 - math.floor(math.log10(a)))
    return f"{v:.{decimals}f}"


def _finite(x) -> float | None:
    if x is None or isinstance(x, bool):
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def column_is_scientific(values) -> bool:
    """Whether a column of numbers is shown in scientific notation: when any of its finite,
    non-zero values (rounded to 3 significant digits) is below 1e-3 or from 1e5 up, i.e.
    when `fmt_number` alone would mix "9.00e-4" with "0.00110" in it."""
    for x in values:
        v = _finite(x)
        if v is not None and v != 0.0:
            a = abs(float(f"{v:.3g}"))
            if a < 1e-3 or a >= 1e5:
                return True
    return False


def fmt_column(values) -> list[str]:
    """One format for a whole column: every number with 3 significant digits, all in
    scientific notation ("9.00e-4", "1.10e-3") when the column needs it for any of them
    (`column_is_scientific`), else all as `fmt_number` gives them; text, missing (—) and
    infinite (∞) entries as `fmt_number` gives them."""
    values = list(values)
    if not column_is_scientific(values):
        return [fmt_number(x) for x in values]
    out = []
    for x in values:
        v = _finite(x)
        if v is None or v == 0.0:
            out.append(fmt_number(x))
        else:
            mantissa, exp = f"{v:.2e}".split("e")
            out.append(f"{mantissa}e{int(exp)}")
    return out


def fmt_columns(rows: list[list]) -> list[list[str]]:
    """`fmt_column` applied to each column of `rows` (a list of equally long rows)."""
    if not rows:
        return []
    cols = [fmt_column(c) for c in zip(*rows, strict=True)]
    return [list(r) for r in zip(*cols, strict=True)]
