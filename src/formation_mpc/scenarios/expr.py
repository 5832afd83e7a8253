"""Numbers in scenario files: plain numbers or small arithmetic expressions such as ``pi/2``.

An expression is parsed with :mod:`ast` and evaluated by walking the tree; only numbers, the
constants ``pi`` and ``e``, the operators ``+ - * / **`` (binary and unary), parentheses and
the functions listed in :data:`FUNCTIONS` are allowed. Nothing is ever passed to ``eval``.
All arithmetic is done in floats, so ``10**10**10`` overflows at once instead of building a
huge integer.
"""

from __future__ import annotations

import ast
import math
import numbers
from collections.abc import Callable
from types import MappingProxyType

__all__ = ["CONSTANTS", "FUNCTIONS", "MAX_EXPRESSION_LENGTH", "parse_number"]

#: Names an expression may use as numbers.
CONSTANTS = MappingProxyType({"pi": math.pi, "e": math.e})

#: Functions an expression may call, with their number of arguments.
FUNCTIONS: MappingProxyType[str, tuple[Callable[..., float], int]] = MappingProxyType(
    {
        "sqrt": (math.sqrt, 1),
        "sin": (math.sin, 1),
        "cos": (math.cos, 1),
        "tan": (math.tan, 1),
        "atan2": (math.atan2, 2),
        "radians": (math.radians, 1),
        "degrees": (math.degrees, 1),
    }
)

#: Longest expression string accepted (characters); scenario numbers are short.
MAX_EXPRESSION_LENGTH = 200

_BINARY: MappingProxyType[type, Callable[[float, float], float]] = MappingProxyType(
    {
        ast.Add: lambda a, b: a + b,
        ast.Sub: lambda a, b: a - b,
        ast.Mult: lambda a, b: a * b,
        ast.Div: lambda a, b: a / b,
        ast.Pow: lambda a, b: a**b,
    }
)
_UNARY: MappingProxyType[type, Callable[[float], float]] = MappingProxyType(
    {ast.USub: lambda a: -a, ast.UAdd: lambda a: +a}
)
_OP_SYMBOLS = MappingProxyType(
    {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
)
_NON_FINITE_NAMES = frozenset({"inf", "infinity", "nan"})


class _Refused(Exception):
    """An expression uses something outside the allowed grammar (message says what)."""


def _describe(value: object) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}"


def _fail(field: str | None, message: str) -> ValueError:
    return ValueError(f"{field}: {message}" if field else message)


def parse_number(value: object, field: str | None = None) -> float:
    """Read a finite number from a scenario value.

    Args:
        value: An ``int`` or ``float`` (not a ``bool``), or a string holding a number or an
            expression of numbers, ``pi``, ``e``, ``+ - * / **``, unary minus, parentheses
            and the functions ``sqrt, sin, cos, tan, atan2, radians, degrees``.
        field: Dotted name of the field, used as a prefix of the error message; leave it
            out when the caller adds the field itself (as the scenario schema does).

    Returns:
        The value as a finite float.

    Raises:
        ValueError: If the value is not a number or an allowed expression, or if the result
            is not finite (``inf``, ``nan``, overflow); the message says why.
    """
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        raise _fail(field, f"expected a number, got {_describe(value)}")
    if isinstance(value, numbers.Real):
        try:
            result = float(value)
        except (OverflowError, ValueError, TypeError):
            raise _fail(field, f"number out of range: {_describe(value)}") from None
        if not math.isfinite(result):
            raise _fail(field, f"must be a finite number, got {result}")
        return result
    if isinstance(value, str):
        return _parse_expression(value, field)
    if value is None:
        raise _fail(field, "expected a number, got nothing (null)")
    raise _fail(field, f"expected a number or an expression string, got {_describe(value)}")


def _parse_expression(text: str, field: str | None) -> float:
    source = text.strip()
    if not source:
        raise _fail(field, "expected a number, got an empty string")
    if len(source) > MAX_EXPRESSION_LENGTH:
        raise _fail(
            field, f"expression longer than {MAX_EXPRESSION_LENGTH} characters: {source[:40]!r}..."
        )
    shown = source if len(source) <= 60 else source[:57] + "..."
    try:
        tree = ast.parse(source, mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise _fail(
            field, f"invalid expression {shown!r}: not a number or arithmetic expression"
        ) from None
    try:
        result = _evaluate(tree.body)
    except _Refused as exc:
        raise _fail(field, f"invalid expression {shown!r}: {exc}") from None
    except OverflowError:
        raise _fail(field, f"invalid expression {shown!r}: result too large") from None
    except ZeroDivisionError:
        raise _fail(field, f"invalid expression {shown!r}: division by zero") from None
    except (ValueError, TypeError, ArithmeticError) as exc:
        raise _fail(field, f"invalid expression {shown!r}: {exc}") from None
    except RecursionError:
        raise _fail(field, f"invalid expression {shown!r}: nested too deeply") from None
    if isinstance(result, complex):
        raise _fail(field, f"invalid expression {shown!r}: result is not a real number")
    if not math.isfinite(result):
        raise _fail(field, f"invalid expression {shown!r}: result is not finite ({result})")
    return float(result)


def _evaluate(node: ast.AST) -> float:
    """Evaluate one node of an allowed expression tree (floats throughout)."""
    if isinstance(node, ast.Constant):
        value = node.value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _Refused(f"constant {value!r} is not a real number")
        return float(value)
    if isinstance(node, ast.Name):
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        if node.id.lower() in _NON_FINITE_NAMES:
            raise _Refused(f"{node.id!r}: numbers must be finite")
        raise _Refused(f"unknown name {node.id!r} (allowed: {', '.join(CONSTANTS)})")
    if isinstance(node, ast.BinOp):
        op = _BINARY.get(type(node.op))
        if op is None:
            raise _Refused(
                f"operator {type(node.op).__name__} is not allowed "
                f"(allowed: {' '.join(_OP_SYMBOLS.values())})"
            )
        left = _evaluate(node.left)
        right = _evaluate(node.right)
        result = op(left, right)
        if isinstance(result, complex):
            raise _Refused("result is not a real number")
        return result
    if isinstance(node, ast.UnaryOp):
        uop = _UNARY.get(type(node.op))
        if uop is None:
            raise _Refused(f"operator {type(node.op).__name__} is not allowed")
        return uop(_evaluate(node.operand))
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name):
            raise _Refused("only plain function calls such as sqrt(2) are allowed")
        name = node.func.id
        if name not in FUNCTIONS:
            raise _Refused(f"function {name!r} is not allowed (allowed: {', '.join(FUNCTIONS)})")
        if node.keywords or any(isinstance(arg, ast.Starred) for arg in node.args):
            raise _Refused(f"{name}() takes plain positional arguments only")
        func, n_args = FUNCTIONS[name]
        if len(node.args) != n_args:
            raise _Refused(f"{name}() takes {n_args} argument(s), got {len(node.args)}")
        return func(*(_evaluate(arg) for arg in node.args))
    if isinstance(node, ast.Attribute):
        raise _Refused("attribute access is not allowed")
    if isinstance(node, ast.Lambda):
        raise _Refused("lambda is not allowed")
    raise _Refused(f"{type(node).__name__} is not allowed in a number")
