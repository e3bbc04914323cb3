"""The machinery of a law's parameters: the rules as data, their check, the flat vector.

A parameter set is a frozen dataclass (a `LawParams`) whose fields are scalars or per-joint
tuples. It flattens to a vector `theta` (the last input of every step function) with names
such as `Gamma[2]`, the FMI structured names. The rules are data (`Rule` objects), so the
Python dataclasses and the FMU's C code (`fmus/`) check exactly the same conditions; the
kinds are listed in controllers/params.py, where the laws' sets are.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar


class ParameterError(ValueError):
    """A parameter value that makes the law meaningless; the message names it and the rule."""


class ParameterWarning(UserWarning):
    """A parameter value outside a sufficient condition of the paper (e.g. Eq. 28)."""


@dataclass(frozen=True)
class Rule:
    kind: str
    names: tuple[str, ...]  # field names the rule reads (per-joint fields apply per joint)
    lo: float = 0.0
    hi: float = 0.0
    text: str = ""

    def describe(self) -> str:
        return self.text


def _sym(kind: str, *names: str, lo: float = 0.0, hi: float = 0.0, text: str) -> Rule:
    return Rule(kind, tuple(names), lo, hi, text)


def eq28_holds(kappa1: float, kappa2: float, lam: float) -> bool:
    """Eq. 28: (kappa1, kappa2) with 0 < kappa1 <= 2 sqrt(lam) and
    kappa2 > kappa1^2/4 + 4 lam^2/kappa1^2, or kappa1 > 2 sqrt(lam) and kappa2 > 2 lam."""
    if kappa1 <= 0.0:
        return False
    if kappa1 <= 2.0 * math.sqrt(lam):
        try:
            bound = kappa1**2 / 4.0 + 4.0 * lam**2 / kappa1**2
        except (OverflowError, ZeroDivisionError):
            # IEEE arithmetic, as the FMU's C: kappa1**2 that underflows to 0 or lam**2 that
            # overflows makes the bound inf (Python's floats raise instead)
            bound = math.inf
        return kappa2 > bound
    return kappa2 > 2.0 * lam


class LawParams:
    """Mixin: flattening, naming and rule checking for the parameter dataclasses."""

    law: ClassVar[str]
    module: ClassVar[str]  # the module whose build(nominal) -> LawFunctions makes the law
    rules: ClassVar[tuple[Rule, ...]]
    per_joint: ClassVar[tuple[str, ...]]
    units: ClassVar[dict[str, str]]
    descriptions: ClassVar[dict[str, str]]

    # -- shape ---------------------------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return len(getattr(self, self.per_joint[0])) if self.per_joint else 0

    def for_n_dof(self, n: int):
        """The same values with every per-joint field broadcast from its first entry to n."""
        changes = {}
        for name in self.per_joint:
            vals = getattr(self, name)
            if len(set(vals)) != 1:
                raise ParameterError(
                    f"{name} = {vals} differs per joint; cannot broadcast it to {n} joints"
                )
            changes[name] = (vals[0],) * n
        return replace(self, **changes)

    def names(self) -> list[str]:
        out = []
        for f in fields(self):  # type: ignore[arg-type]
            if f.name in self.per_joint:
                out += [f"{f.name}[{i + 1}]" for i in range(self.n_dof)]
            else:
                out.append(f.name)
        return out

    def to_vector(self) -> list[float]:
        out: list[float] = []
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            out += [float(x) for x in v] if f.name in self.per_joint else [float(v)]
        return out

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_vector(cls, values, n_dof: int):
        values = list(values)
        kwargs, i = {}, 0
        for f in fields(cls):  # type: ignore[arg-type]
            if f.name in cls.per_joint:
                kwargs[f.name] = tuple(values[i:i + n_dof])
                i += n_dof
            else:
                kwargs[f.name] = values[i]
                i += 1
        if i != len(values):
            raise ParameterError(f"{cls.law}: {len(values)} values given, {i} expected")
        return cls(**kwargs)

    # -- checking ------------------------------------------------------------------------
    def _normalise(self) -> None:
        n = None
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if f.name in self.per_joint:
                if isinstance(v, int | float):
                    raise ParameterError(
                        f"{self.law}.{f.name} must be one value per joint (a tuple), got {v!r}"
                    )
                vals = tuple(_number(self.law, f.name, x) for x in v)
                if n is None:
                    n = len(vals)
                if len(vals) != n or n == 0:
                    raise ParameterError(
                        f"{self.law}.{f.name} has {len(vals)} entries; every per-joint "
                        f"parameter needs the same number (>= 1), here {n}"
                    )
                object.__setattr__(self, f.name, vals)
            else:
                object.__setattr__(self, f.name, _number(self.law, f.name, v))

    def check(self) -> list[str]:
        """Validate; raise ParameterError for the first error, return warning texts."""
        self._normalise()
        problems, warns = violations(self)
        if problems:
            raise ParameterError(problems[0] if len(problems) == 1 else
                                 "; ".join(problems))
        for w in warns:
            warnings.warn(w, ParameterWarning, stacklevel=3)
        return warns


def _number(law: str, name: str, x) -> float:
    if isinstance(x, bool):
        raise ParameterError(f"{law}.{name} must be a number, got {x!r}")
    try:
        v = float(x)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{law}.{name} must be a number, got {x!r}") from exc
    if not math.isfinite(v):
        raise ParameterError(f"{law}.{name} must be finite, got {v}")
    return v


def _values(p: LawParams, name: str) -> list[tuple[str, float]]:
    v = getattr(p, name)
    if name in p.per_joint:
        return [(f"{name}[{i + 1}]", float(x)) for i, x in enumerate(v)]
    return [(name, float(v))]


def violations(p: LawParams) -> tuple[list[str], list[str]]:
    """All (errors, warnings) of a parameter set, one message per problem."""
    errors: list[str] = []
    warns: list[str] = []
    for r in p.rules:
        if r.kind in ("positive", "greater", "interval", "scale", "odd"):
            for label, x in _values(p, r.names[0]):
                ok = {
                    "positive": lambda x: x > 0.0,
                    "greater": lambda x, r=r: x > r.lo,
                    "interval": lambda x, r=r: r.lo < x < r.hi,
                    "scale": lambda x: 0.0 <= x < 1.0,
                    "odd": lambda x: x > 0.0 and x == math.floor(x) and int(x) % 2 == 1,
                }[r.kind](x)
                if not ok:
                    errors.append(f"{p.law}.{label} = {x:g} violates the rule: {r.text}")
        elif r.kind == "ratio":
            num, den = float(getattr(p, r.names[0])), float(getattr(p, r.names[1]))
            ratio = num / den if den != 0.0 else math.inf
            if not (r.lo < ratio < r.hi):
                errors.append(
                    f"{p.law}.{r.names[0]}/{r.names[1]} = {num:g}/{den:g} violates the rule: "
                    f"{r.text}"
                )
        elif r.kind == "eq28":
            lam = float(getattr(p, r.names[2]))
            if lam <= 0.0:
                continue  # lambda's own rule (positive) reports it; Eq. 28 needs lambda > 0
            k1s, k2s = _values(p, r.names[0]), _values(p, r.names[1])
            for (l1, k1), (l2, k2) in zip(k1s, k2s, strict=True):
                if not eq28_holds(k1, k2, lam):
                    warns.append(
                        f"{p.law}: ({l1}, {l2}) = ({k1:g}, {k2:g}) lies outside the set of "
                        f"Eq. 28 for lambda = {lam:g} ({r.text}); the observer's fixed-time "
                        f"convergence is not guaranteed"
                    )
        else:  # pragma: no cover - a rule table typo
            raise AssertionError(f"unknown rule kind {r.kind}")
    return errors, warns
