"""Units: the FMUs' definitions and the one way they are written into a model description
(FMI 2.0, FMI 3.0, the system FMU's) or a system description (SSP's ssc:Unit).

    UNIT_DEFINITIONS["rad/s"]           # {"rad": 1, "s": -1}: SI base-unit exponents
    add_unit(ET.SubElement, units_el, "rad/s", UNIT_DEFINITIONS["rad/s"])
    add_unit(etree.SubElement, units_el, u.name, base_of(u), qualify=ssc_tag)

A unit read back from an FMU by fmpy (`base_of`) keeps everything its BaseUnit says, the
exponents and also `factor` and `offset`, so a copy (the system FMU, the SSP) states the
same unit as the FMU it came from.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

# FMI 2.0 units: name -> SI base-unit exponents.
UNIT_DEFINITIONS: dict[str, dict[str, int]] = {
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad/s3": {"rad": 1, "s": -3},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "1/s": {"s": -1},   # CTC's K_d (rad/s^2 per rad/s)
    "1/s2": {"s": -2},  # CTC's K_p (rad/s^2 per rad)
}

EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")  # BaseUnit's integer attributes


def base_of(unit) -> dict[str, float] | None:
    """The BaseUnit of a unit definition fmpy read (`model_description.unitDefinitions`):
    its non-zero exponents, and `factor` / `offset` unless 1 / 0; None without a BaseUnit."""
    b = getattr(unit, "baseUnit", None)
    if b is None:
        return None
    out: dict[str, float] = {k: int(getattr(b, k, 0)) for k in EXPONENTS if getattr(b, k, 0)}
    if float(getattr(b, "factor", 1.0)) != 1.0:
        out["factor"] = float(b.factor)
    if float(getattr(b, "offset", 0.0)) != 0.0:
        out["offset"] = float(b.offset)
    return out


def _text(key: str, value: float) -> str:
    return repr(float(value)) if key in ("factor", "offset") else str(int(value))


def add_unit(sub: Callable, parent, name: str, base: Mapping[str, float] | None, *,
             qualify: Callable[[str], str] = str,
             display: Mapping[str, str] | None = None):
    """Append `<Unit name=...><BaseUnit .../>[<DisplayUnit .../>]</Unit>` to `parent` with
    `sub` (xml.etree's or lxml's SubElement: both take (parent, tag, attrib)), each tag
    through `qualify` (SSP: its ssc namespace); no BaseUnit when `base` is None. Returns
    the unit element."""
    u = sub(parent, qualify("Unit"), {"name": name})
    if base is not None:
        sub(u, qualify("BaseUnit"), {k: _text(k, v) for k, v in base.items()})
    if display is not None:
        sub(u, qualify("DisplayUnit"), dict(display))
    return u
