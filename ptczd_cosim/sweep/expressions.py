"""The arithmetic expressions of a sweep's derived parameters (:func:`evaluate_expression`)."""

from __future__ import annotations

import ast
import math
import operator
import re
from collections.abc import Mapping

__all__ = ["evaluate_expression"]

_PARAM = re.compile(r"(?<![\w.])[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+(?:\[\d+(?:,\d+)*\])?")
_BINOPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_FUNCS = {
    "sqrt": math.sqrt,
    "exp": math.exp,
    "log": math.log,
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "abs": abs,
    "min": min,
    "max": max,
}
_CONSTS = {"pi": math.pi}


def evaluate_expression(expr: str, values: Mapping[str, float]) -> float:
    """Evaluate an arithmetic expression of parameters.

    Parameters are written by name (``controller.t_conv``, ``plant.phi0[1]``); allowed are
    numbers, ``+ - * / **``, parentheses, ``pi`` and ``sqrt exp log sin cos tan abs min max``.

    Raises
    ------
    ValueError
        For another construct, an unknown parameter, or a result that is not finite.
    """
    names: dict[str, str] = {}

    def substitute(m: re.Match) -> str:
        key = f"_p{len(names)}"
        names[key] = m.group(0)
        return key

    try:
        tree = ast.parse(_PARAM.sub(substitute, expr), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"expression {expr!r}: {exc.msg}") from None

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
            return float(node.value)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            return _UNARY[type(node.op)](ev(node.operand))
        if isinstance(node, ast.Name):
            if node.id in names:
                name = names[node.id]
                if name not in values:
                    raise ValueError(f"expression {expr!r}: no parameter {name!r}")
                return float(values[name])
            if node.id in _CONSTS:
                return _CONSTS[node.id]
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in _FUNCS
            and not node.keywords
        ):
            return float(_FUNCS[node.func.id](*[ev(a) for a in node.args]))
        raise ValueError(
            f"expression {expr!r}: {ast.unparse(node)!r} is not allowed (numbers, parameters, "
            f"+ - * / **, pi and {sorted(_FUNCS)})"
        )

    try:
        value = ev(tree)
    except (ZeroDivisionError, OverflowError, TypeError) as exc:
        raise ValueError(f"expression {expr!r}: {exc}") from None
    if not math.isfinite(value):
        raise ValueError(f"expression {expr!r} = {value}; expected a finite number")
    return value
