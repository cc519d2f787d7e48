"""Number checks of spec fields, one wording for every spec: SpecError naming the field, its range and the value.

* :func:`number` — a finite real number in ``[lo, hi]`` (or ``[lo, hi)``) -> float;
* :func:`integer` — an integer in ``[lo, hi]`` -> int.

Booleans are refused (``True`` is an ``int`` in Python, never a count or a length here). By default any
``numbers.Real`` / ``numbers.Integral`` is taken, numpy scalars too, and the returned value is a Python
float / int. ``plain=True`` takes only Python's ``int`` and ``float`` (and their subclasses): for fields a
spec stores and hashes exactly as given, where a numpy integer would not serialise and converting an
``int`` to a ``float`` would change the hash. Bounds read as ``{:g}`` (reals) and ``{:,}`` (integers).
"""

from __future__ import annotations

import math
import numbers
from typing import Any, cast

from graspgrid.errors import SpecError

__all__ = ["integer", "number"]


def number(name: str, v: Any, lo: float, hi: float, *, hi_open: bool = False, plain: bool = False, unit: str = "") -> float:
    """``v`` as a float if it is a finite number in ``[lo, hi]`` (``[lo, hi)`` with ``hi_open``); SpecError otherwise.

    ``unit`` (e.g. "m") is named after the range in the message.
    """
    kinds = (int, float) if plain else numbers.Real
    if isinstance(v, bool) or not isinstance(v, kinds) or not math.isfinite(v):
        raise SpecError(f"{name} must be a finite number{f' [{unit}]' if unit else ''}, got {v!r}")
    x = cast(float, v)  # any Real (numpy scalars too) compares with floats
    if not (lo <= x < hi if hi_open else lo <= x <= hi):
        raise SpecError(f"{name} must be in [{lo:g}, {hi:g}{')' if hi_open else ']'}{f' {unit}' if unit else ''}, got {v}")
    return float(v)


def integer(name: str, v: Any, lo: int, hi: int, *, plain: bool = False) -> int:
    """``v`` as an int if it is an integer in ``[lo, hi]``; SpecError otherwise."""
    kinds = int if plain else numbers.Integral
    if isinstance(v, bool) or not isinstance(v, kinds):
        raise SpecError(f"{name} must be an integer, got {v!r}")
    if not lo <= cast(int, v) <= hi:  # any Integral (numpy integers too) compares with ints
        raise SpecError(f"{name} must be in [{lo:,}, {hi:,}], got {v}")
    return int(v)
