"""Numeric sampler parameters written as text ('pi/6', '-pi/4', '0.5'): a small, bounded arithmetic grammar.

The CLI (``--param alpha=pi/6``) and the REST API (``"params": {"alpha": "pi/6"}``) both
parse values here. The grammar, parsed with :mod:`ast` in ``eval`` mode and evaluated by
walking the tree (nothing is ever executed)::

    expr    := number | "pi" | "π" | ("+" | "-") expr | expr ("+" | "-" | "*" | "/") expr | "(" expr ")"
    number  := decimal int or float literal, ASCII digits only, optional exponent (1e-3)

Bounds, each violation a :class:`~graspgrid.errors.SpecError` naming the parameter and
the reason: at most :data:`MAX_TEXT` characters, at most :data:`MAX_DEPTH` nested
operations and as many nested parentheses, every literal and every intermediate result finite with ``|x| <=``
:data:`MAX_ABS`, no division by zero. Evaluation uses floats only, so the work per value
is a few dozen float operations whatever the input.
"""

from __future__ import annotations

import ast
import math
import operator
import re
from collections.abc import Callable
from typing import SupportsFloat, cast

from graspgrid.errors import SpecError

MAX_TEXT = 64  # characters of one value after stripping surrounding whitespace
MAX_DEPTH = 16  # nested unary/binary operations, and nested parentheses
MAX_ABS = 1e6  # bound on |literal| and |intermediate result|; parameters are radians and metres

_CHARS = frozenset("0123456789.eE+-*/() pi")  # after 'π' -> 'pi'; rejects unicode digits, '_', 'x', 'j', ...
_LITERAL = re.compile(r"(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")  # what the grammar calls a number
_LEADING_ZEROS = re.compile(r"(?<![0-9.eE])0+(?=[0-9])")  # Python's grammar rejects '01'
_NOT_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_BINARY: dict[type[ast.operator], Callable[[float, float], float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
}
_UNARY: dict[type[ast.unaryop], Callable[[float], float]] = {ast.UAdd: operator.pos, ast.USub: operator.neg}
_NAMES = {"pi": math.pi}


def parse_number(name: str, text: str) -> float:
    """Value of parameter ``name`` written as ``text`` (grammar in the module docstring) -> float.

    Raises SpecError("parameter 'alpha': <reason>") for anything outside the grammar or its bounds.
    """
    t = str(text).strip()
    if not t:
        raise _error(name, "empty value")
    if len(t) > MAX_TEXT:
        raise _error(name, f"longer than {MAX_TEXT} characters")
    if _NOT_FINITE.fullmatch(t):
        raise _error(name, f"{t!r} is not a finite number")
    t = _LEADING_ZEROS.sub("", t.replace("π", "pi"))  # '007' is a number, as float() reads it
    bad = sorted(set(t) - _CHARS)
    if bad:
        raise _error(name, f"character(s) {''.join(bad)!r} not allowed; use digits, pi, + - * / and parentheses")
    if "**" in t:
        raise _error(name, "'**' (power) is not allowed")
    if _paren_depth(t) > MAX_DEPTH:
        raise _error(name, f"parentheses nested deeper than {MAX_DEPTH}")
    try:
        tree = ast.parse(t, mode="eval")
    except (SyntaxError, ValueError):
        raise _error(name, f"not an arithmetic expression: {text!r}") from None
    return _evaluate(name, t, tree.body, depth=0)


def _evaluate(name: str, text: str, node: ast.AST, depth: int) -> float:
    """Float value of one node of the allowed grammar; bounds checked after every step."""
    if depth > MAX_DEPTH:
        raise _error(name, f"nested deeper than {MAX_DEPTH} operations")
    if isinstance(node, ast.Constant):
        source = ast.get_source_segment(text, node) or ""
        if type(node.value) not in (int, float) or not _LITERAL.fullmatch(source):
            raise _error(name, f"{source or node.value!r} is not a decimal number")
        # An int literal has at most MAX_TEXT digits here, so float() of it is cheap; it may overflow to inf.
        try:
            value = float(cast("int | float", node.value))  # type() checked above
        except OverflowError:
            value = math.inf
        return _bounded(name, value, f"number {source}")
    if isinstance(node, ast.Name):
        if node.id not in _NAMES:
            raise _error(name, f"unknown name {node.id!r}; the only name is pi")
        return _NAMES[node.id]
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        return _UNARY[type(node.op)](_evaluate(name, text, node.operand, depth + 1))
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        left = _evaluate(name, text, node.left, depth + 1)
        right = _evaluate(name, text, node.right, depth + 1)
        if isinstance(node.op, ast.Div) and right == 0.0:
            raise _error(name, "division by zero")
        return _bounded(name, _BINARY[type(node.op)](left, right), "an intermediate result")
    what = type(node.op).__name__ if isinstance(node, (ast.BinOp, ast.UnaryOp)) else type(node).__name__
    raise _error(name, f"{what} is not allowed; use numbers, pi, + - * / and parentheses")


def _paren_depth(text: str) -> int:
    depth = deepest = 0
    for c in text:
        depth += (c == "(") - (c == ")")
        deepest = max(deepest, depth)
    return deepest


def _bounded(name: str, value: float, what: str) -> float:
    if not math.isfinite(value) or abs(value) > MAX_ABS:
        raise _error(name, f"{what} is not finite or exceeds {MAX_ABS:g} in magnitude")
    return value


def check_number(name: str, value: SupportsFloat) -> float:
    """A parameter given as a number (JSON, Python): finite, ``|x| <= MAX_ABS`` -> float."""
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    return _bounded(name, v, f"value {v:g}")  # v, not value: the repr of a huge int is itself expensive


def _error(name: str, reason: str) -> SpecError:
    return SpecError(f"parameter {name!r}: {reason}")


__all__ = ["MAX_ABS", "MAX_DEPTH", "MAX_TEXT", "check_number", "parse_number"]
