"""sampler_params / make_sampler: parameter names checked first, then values parsed (graspgrid.samplers.params grammar)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.samplers import PARAM_NAMES, SAMPLERS, make_sampler, parse_param, sampler_params


def test_values_are_parsed_and_words_kept():
    got = sampler_params("approach", {"alpha": "pi/6", "beta": 0, "qmc": " sobol "})
    assert got == {"alpha": math.pi / 6, "beta": 0.0, "qmc": "sobol"}
    assert sampler_params("antipodal", {"alpha": np.float64(0.5), "s_min": np.int64(0)}) == {"alpha": 0.5, "s_min": 0.0}
    assert sampler_params("uniform", None) == {}


def test_unknown_names_before_values():
    with pytest.raises(SpecError, match=r"sampler 'approach' has no parameter\(s\) \['s_min'\]"):
        sampler_params("approach", {"s_min": "9**9**9"})
    with pytest.raises(SpecError, match="unknown sampler 'gpd'"):
        sampler_params("gpd", {})


@pytest.mark.parametrize(
    "value, reason",
    [
        ("pi*9**9**9", "power"),
        (True, "expected a number"),
        (None, "expected a number"),
        ([1], "expected a number"),
        (math.nan, "not finite"),
        ("sobol", "not allowed"),
    ],
)
def test_bad_numeric_values(value, reason):
    with pytest.raises(SpecError, match=rf"parameter 'alpha': .*{reason}"):
        parse_param("alpha", value)


def test_make_sampler_takes_expressions(box, panda):
    s = make_sampler("approach", box, panda, seed=1, params={"alpha": "-pi/4+pi/2", "beta": "pi"})
    assert s.params["alpha"] == -math.pi / 4 + math.pi / 2 and s.params["beta"] == math.pi
    with pytest.raises(SpecError, match="parameter 'alpha': '\\*\\*'"):
        make_sampler("approach", box, panda, params={"alpha": "pi*9**9**9", "beta": 0})


def test_param_names_are_every_sampler_s():
    assert set(PARAM_NAMES) == {p for cls in SAMPLERS.values() for p in cls.PARAMS}
