"""graspgrid.samplers.params: the bounded arithmetic grammar of sampler parameter strings (property-based, hypothesis).

Properties: expression trees of the grammar evaluate to what Python computes for the same
text, or raise SpecError exactly when a bound is broken; any string at all gives a float or
a SpecError, fast; power, names, calls, attributes and non-ASCII digits always give SpecError.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import timedelta

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspgrid.errors import SpecError
from graspgrid.samplers.params import MAX_ABS, MAX_DEPTH, MAX_TEXT, check_number, parse_number

# deadline: a value that took long to parse fails the example; database=None: no .hypothesis/ in the checkout
FAST = settings(deadline=timedelta(milliseconds=500), max_examples=300, database=None, suppress_health_check=[HealthCheck.too_slow])


@dataclass(frozen=True)
class Expr:
    """A generated expression: its text, and the float a reference walk computes (None: a bound is broken)."""

    text: str
    value: float | None
    depth: int  # operations on the longest root-to-leaf path


def _in_bounds(x: float) -> bool:
    return math.isfinite(x) and abs(x) <= MAX_ABS


def _leaf(text: str) -> Expr:
    v = math.pi if text in ("pi", "π") else float(text)
    return Expr(text, v if _in_bounds(v) else None, 0)


def _unary(op: str, e: Expr) -> Expr:
    inner = e.text if e.text[0] not in "+-" else f"({e.text})"  # '--1' parses too, but keep it readable
    v = None if e.value is None else (-e.value if op == "-" else e.value)
    return Expr(op + inner, v, e.depth + 1)


def _binary(op: str, a: Expr, b: Expr) -> Expr:
    v = None
    if a.value is not None and b.value is not None and not (op == "/" and b.value == 0.0):
        r = {"+": a.value + b.value, "-": a.value - b.value, "*": a.value * b.value, "/": a.value / b.value if b.value else math.nan}[op]
        v = r if _in_bounds(r) else None
    return Expr(f"({a.text}{op}{b.text})", v, max(a.depth, b.depth) + 1)


literals = st.one_of(
    st.integers(0, 10**8).map(str),
    st.floats(0, 1e8, allow_nan=False, allow_infinity=False).map(repr),  # '1e-05', '12.5', '0.0'
    st.sampled_from(["pi", "π", "0", "1", "2", "6", ".5", "1.", "1e3", "1e7"]),
).map(_leaf)

expressions = st.recursive(
    literals,
    lambda sub: st.one_of(
        st.builds(_unary, st.sampled_from("+-"), sub),
        st.builds(_binary, st.sampled_from("+-*/"), sub, sub),
    ),
    max_leaves=12,
)


@FAST
@given(expressions)
def test_grammar_trees_match_the_reference_or_break_a_bound(e):
    ok = e.value is not None and len(e.text) <= MAX_TEXT and e.depth <= MAX_DEPTH
    if not ok:
        with pytest.raises(SpecError, match="parameter 'alpha': "):
            parse_number("alpha", e.text)
        return
    got = parse_number("alpha", e.text)
    assert type(got) is float and got == e.value
    # Python itself, on the same text (safe here: the grammar has no power, names other than pi, or calls)
    assert got == eval(e.text.replace("π", "pi"), {"__builtins__": {}}, {"pi": math.pi})


@FAST
@given(st.text(max_size=100))
def test_any_string_gives_a_float_or_a_spec_error(text):
    try:
        v = parse_number("beta", text)
    except SpecError as err:
        assert str(err).startswith("parameter 'beta': ")
    else:
        assert type(v) is float and math.isfinite(v) and abs(v) <= MAX_ABS


@FAST
@given(st.text(alphabet="0123456789.eE+-*/() piπ", max_size=80))
def test_strings_of_grammar_characters_give_a_float_or_a_spec_error(text):
    try:
        v = parse_number("beta", text)
    except SpecError as err:
        assert str(err).startswith("parameter 'beta': ")
    else:
        assert type(v) is float and math.isfinite(v) and abs(v) <= MAX_ABS


small = expressions.filter(lambda e: len(e.text) <= 20).map(lambda e: e.text)
identifiers = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,8}", fullmatch=True).filter(lambda s: s != "pi")
non_ascii_digits = st.characters(categories=["Nd"]).filter(lambda c: not c.isascii())

forbidden = st.one_of(
    st.builds(lambda a, b: f"{a}**{b}", small, small),  # power, towers included
    st.builds(lambda a, b, c: f"{a}**{b}**{c}", small, small, small),
    identifiers,  # names
    st.builds(lambda n, a: f"{n}*{a}", identifiers, small),
    st.builds(lambda n, a: f"{n}({a})", identifiers, small),  # calls
    st.builds(lambda a, n: f"({a}).{n}", small, identifiers),  # attribute access
    st.builds(lambda n: f"pi.{n}", identifiers),
    st.builds(lambda a, d, i: a[:i] + d + a[i:], small, non_ascii_digits, st.integers(0, 20)),  # unicode digits
    st.builds(lambda d: d * 3, non_ascii_digits),
)


@FAST
@given(forbidden)
def test_power_names_calls_attributes_and_unicode_digits_are_rejected(text):
    with pytest.raises(SpecError, match="parameter 's_min': "):
        parse_number("s_min", text)


@pytest.mark.parametrize(
    "text, reason",
    [
        ("pi*9**9**9", "power"),
        ("9**9**9**9", "power"),
        ("1" * 60, "exceeds"),
        ("1e400", "exceeds"),
        ("1e309", "exceeds"),
        ("1e6*2", "exceeds"),
        ("(" * 30 + "1" + ")" * 30, "parentheses nested deeper"),
        ("-" * 40 + "1", "nested deeper"),
        ("1" * 65, "longer than 64"),
        ("١", "not allowed"),
        ("1٢", "not allowed"),
        ("nan", "not a finite number"),
        ("-inf", "not a finite number"),
        ("Infinity", "not a finite number"),
        ("1/0", "division by zero"),
        ("pi/(pi-pi)", "division by zero"),
        ("", "empty"),
        ("   ", "empty"),
        ("e", "unknown name"),
        ("0x10", "not allowed"),
        ("1_000", "not allowed"),
        ("2pi", "not an arithmetic expression"),
        ("__import__('os')", "not allowed"),
        ("pi.real", "not allowed"),
    ],
)
def test_bad_values_name_the_parameter_and_the_reason(text, reason):
    with pytest.raises(SpecError, match=rf"^parameter 'alpha': .*({reason})"):
        parse_number("alpha", text)


@pytest.mark.parametrize(
    "text, value",
    [
        ("pi/6", math.pi / 6),
        ("0", 0.0),
        ("1.5", 1.5),
        ("-pi/4", -math.pi / 4),
        ("π/2", math.pi / 2),
        ("2*pi", 2 * math.pi),
        (" 0.5 ", 0.5),
        ("1e-3", 0.001),
        ("-.5", -0.5),
        ("007", 7.0),
        ("(pi)/(2)", math.pi / 2),
        ("+1", 1.0),
        ("1e6", 1e6),
        ("-1e6", -1e6),
    ],
)
def test_the_paper_s_values_read_as_before(text, value):
    got = parse_number("alpha", text)
    assert type(got) is float and got == value


def test_numbers_are_checked_too():
    assert check_number("alpha", 3) == 3.0 and type(check_number("alpha", 3)) is float
    for bad in (math.inf, -math.inf, math.nan, 1e7, 10**400):
        with pytest.raises(SpecError, match=r"parameter 'alpha': .*exceeds"):
            check_number("alpha", bad)
