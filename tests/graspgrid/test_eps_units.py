"""ε with units (graspgrid.scoring.metrics.parse_eps): the one parser of the CLI's --eps and the REST eps fields."""

from __future__ import annotations

import math

import pytest

from graspgrid.errors import SpecError
from graspgrid.scoring.metrics import OMEGA_GRASPGRID_V1, OMEGA_PAPER, mm_deg, parse_eps


@pytest.mark.parametrize("text", ["20mm", "20 mm", "20mm-deg", "20 mm-deg", "20deg", " 20 MM ", "2e1 mm", "20 mmdeg"])
@pytest.mark.parametrize("omega", [OMEGA_PAPER, OMEGA_GRASPGRID_V1])
def test_mm_deg_spellings_are_the_rho_of_a_pure_translation(text, omega):
    assert parse_eps(text, omega) == mm_deg(20, omega)


def test_numbers_and_rad_are_rad_whatever_omega():
    for v in (0.25, "0.25", "0.25 rad", "0.25rad", 0.25e0):
        assert parse_eps(v, OMEGA_GRASPGRID_V1) == 0.25
    assert parse_eps(0) == 0.0 and parse_eps("20mm") == pytest.approx(20 * math.pi / 360)  # default ω: the paper's


@pytest.mark.parametrize("bad", ["20 furlongs", "twenty mm", "mm", "", "-1mm", "-0.1", "inf", "1e400", "nan", None, True, [0.1], "9" * 70])
def test_bad_radii_are_refused_with_the_reason(bad):
    with pytest.raises(SpecError, match="ε"):
        parse_eps(bad)
