"""Unit strings: SI base units for modelDescription.xml and display conversions."""
from __future__ import annotations

import math

import pytest

from cosim.core.units import UnitError, conversion_factor, parse_unit


def test_base_units():
    assert parse_unit("N.m").exponents == parse_unit("kg.m2/s2").exponents
    assert parse_unit("N.m.s/rad").exponents == (1, 2, -1, 0, 0, 0, 0, -1)
    assert parse_unit("N.m/(rad.s)").exponents == parse_unit("N.m.s-1/rad").exponents
    assert parse_unit("V").exponents == parse_unit("Ohm.A").exponents
    assert parse_unit("").exponents == (0,) * 8


def test_display_conversions():
    assert conversion_factor("rad", "deg") == pytest.approx(180 / math.pi)
    assert conversion_factor("m", "mm") == pytest.approx(1000)
    assert conversion_factor("rad/s", "deg/s") == pytest.approx(180 / math.pi)
    with pytest.raises(UnitError, match="cannot convert m to deg"):
        conversion_factor("m", "deg")
    with pytest.raises(UnitError, match="unknown factor"):
        parse_unit("furlong")
