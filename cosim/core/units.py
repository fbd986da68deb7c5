"""Unit strings in the FMI/Modelica spelling, reduced to SI base units.

Two uses: ``<BaseUnit>`` elements of modelDescription.xml (so importing tools can check
and convert units), and converting recorded signals to the units a paper reports
(``rad`` -> ``deg``, ``m`` -> ``mm``).

Grammar (the subset the models use): factors joined by ``.``, an optional integer
exponent after a factor (``m2``, ``s-1``), one ``/`` separating numerator and denominator,
parentheses around a compound denominator: ``N.m.s/rad``, ``kg.m2``, ``1/s2``,
``N.m/(rad.s)``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

__all__ = ["Unit", "parse_unit", "conversion_factor", "UnitError"]

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class UnitError(ValueError):
    """A unit string that cannot be parsed, or two units that cannot be converted."""


@dataclass(frozen=True)
class Unit:
    """A unit as ``factor * kg^e0 m^e1 s^e2 A^e3 K^e4 mol^e5 cd^e6 rad^e7``."""

    exponents: tuple[int, ...]
    factor: float = 1.0

    def __mul__(self, other: "Unit") -> "Unit":
        return Unit(tuple(a + b for a, b in zip(self.exponents, other.exponents)),
                    self.factor * other.factor)

    def __pow__(self, n: int) -> "Unit":
        return Unit(tuple(a * n for a in self.exponents), self.factor**n)

    def base_unit_attributes(self) -> dict[str, str]:
        """Attributes of an FMI ``<BaseUnit>`` element."""
        attrs = {name: str(e) for name, e in zip(BASE, self.exponents) if e}
        if self.factor != 1.0:
            attrs["factor"] = repr(self.factor)
        return attrs


def _base(**exponents: int) -> Unit:
    return Unit(tuple(exponents.get(name, 0) for name in BASE))


_ATOMS: dict[str, Unit] = {
    "1": _base(),
    "kg": _base(kg=1), "g": Unit(_base(kg=1).exponents, 1e-3),
    "m": _base(m=1), "mm": Unit(_base(m=1).exponents, 1e-3),
    "s": _base(s=1), "ms": Unit(_base(s=1).exponents, 1e-3),
    "A": _base(A=1), "K": _base(K=1), "mol": _base(mol=1), "cd": _base(cd=1),
    "rad": _base(rad=1), "deg": Unit(_base(rad=1).exponents, math.pi / 180.0),
    "N": _base(kg=1, m=1, s=-2),
    "J": _base(kg=1, m=2, s=-2),
    "W": _base(kg=1, m=2, s=-3),
    "V": _base(kg=1, m=2, s=-3, A=-1),
    "Ohm": _base(kg=1, m=2, s=-3, A=-2),
    "H": _base(kg=1, m=2, s=-2, A=-2),
    "Hz": _base(s=-1),
}

_FACTOR = re.compile(r"^([A-Za-z]+|1)(-?[0-9]+)?$")


def _parse_product(text: str, whole: str) -> Unit:
    unit = _ATOMS["1"]
    for factor in text.split("."):
        match = _FACTOR.match(factor.strip())
        if match is None or match.group(1) not in _ATOMS:
            raise UnitError(f"cannot parse unit {whole!r} (unknown factor {factor!r})")
        unit = unit * _ATOMS[match.group(1)] ** int(match.group(2) or 1)
    return unit


def parse_unit(text: str) -> Unit:
    """Parse a unit string; ``""`` is dimensionless."""
    text = text.strip()
    if not text:
        return _ATOMS["1"]
    numerator, _, denominator = text.partition("/")
    unit = _parse_product(numerator, text)
    if denominator:
        denominator = denominator.strip()
        if denominator.startswith("(") and denominator.endswith(")"):
            denominator = denominator[1:-1]
        unit = unit * _parse_product(denominator, text) ** -1
    return unit


def conversion_factor(source: str, target: str) -> float:
    """Multiply a value in ``source`` units by this to express it in ``target`` units."""
    a, b = parse_unit(source), parse_unit(target)
    if a.exponents != b.exponents:
        raise UnitError(f"cannot convert {source or '1'} to {target or '1'}")
    return a.factor / b.factor
