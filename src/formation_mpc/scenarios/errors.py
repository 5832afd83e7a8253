"""Pydantic's validation errors as ``(dotted field, message)`` problems, with suggestions.

Locations become dotted paths into the file (``followers[1].pose``, ``leader.radius``); a
validator's :func:`~formation_mpc.scenarios.fields.problem_error` expands to its own problems,
an unknown key or value is answered with the closest valid one and the allowed list.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping
from typing import Any, Literal, get_args, get_origin

from pydantic import BaseModel, ValidationError

from formation_mpc.scenarios.fields import PROBLEMS_KIND, describe
from formation_mpc.scenarios.leader import LEADER_PATHS

__all__ = ["problems_from_validation_error", "type_message"]


def type_message(kind: str, value: object) -> str | None:
    """Pydantic's error of a value of the wrong type in plain words (``None``: not one).

    ``kind`` is the error's ``type``; the value is shown cut short (:func:`describe`).
    """
    expected = {
        "tuple_type": "a list",
        "list_type": "a list",
        "string_type": "text",
        "bool_type": "true or false",
    }.get(kind)
    return None if expected is None else f"expected {expected}, got {describe(value)}"


def _suggest(word: str, choices: tuple[str, ...] | list[str]) -> str:
    """``"; did you mean 'x'? allowed: ..."`` (the hint only if a choice is close)."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ";"
    return f"{hint} allowed: {', '.join(choices)}"


def _child(cls: Any, name: str) -> Any:
    """The section model (or tuple of union members) a field of ``cls`` holds, else None."""
    if not (isinstance(cls, type) and issubclass(cls, BaseModel)) or name not in cls.model_fields:
        return None
    found: list[type[BaseModel]] = []

    def walk(tp: Any) -> None:
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            found.append(tp)
        for arg in get_args(tp):
            walk(arg)

    walk(cls.model_fields[name].annotation)
    if not found:
        return None
    return found[0] if len(found) == 1 else tuple(found)


def _union_member(members: tuple[type[BaseModel], ...], tag: object) -> type[BaseModel] | None:
    for member in members:
        for field in member.model_fields.values():
            if get_origin(field.annotation) is Literal and tag in get_args(field.annotation):
                return member
    return None


def _join(base: str, sub: str) -> str:
    if not sub:
        return base or "scenario"
    if not base:
        return sub
    return f"{base}{sub}" if sub.startswith("[") else f"{base}.{sub}"


_PLAIN_KEY = re.compile(r"^[\w-]+$")


def _locate(root: type[BaseModel], loc: tuple[str | int, ...]) -> tuple[str, Any]:
    """Dotted path of a pydantic location, and the model class holding its last key."""
    cls: Any = root
    parent: Any = None
    text = ""
    for elem in loc:
        if isinstance(elem, int):
            text += f"[{elem}]"
            parent = None
            continue
        if isinstance(cls, tuple):
            member = _union_member(cls, elem)
            if member is not None:
                cls = member
                continue
            cls = None
        key = elem if _PLAIN_KEY.match(elem) else repr(elem)
        text = f"{text}.{key}" if text else key
        parent = cls
        cls = _child(cls, elem)
    return text, parent


def _settable_keys(parent: Any) -> tuple[str, ...]:
    """Keys of a section, leaving out a tag already given (a leader's ``path``)."""
    if not (isinstance(parent, type) and issubclass(parent, BaseModel)):
        return ()
    return tuple(
        name
        for name, field in parent.model_fields.items()
        if not (get_origin(field.annotation) is Literal and len(get_args(field.annotation)) == 1)
    )


def _field_choices(parent: Any, name: str) -> tuple[str, ...]:
    if not (isinstance(parent, type) and issubclass(parent, BaseModel)):
        return ()
    field = parent.model_fields.get(name)
    if field is None:
        return ()
    return tuple(str(a) for a in get_args(field.annotation) if isinstance(a, str))


def _convert(root: type[BaseModel], err: Mapping[str, Any]) -> list[tuple[str, str]]:
    """``(dotted field, message)`` problems of one pydantic error."""
    kind = err["type"]
    loc = tuple(err.get("loc", ()))
    ctx = err.get("ctx") or {}
    value = err.get("input")
    if kind == "invalid_key":
        base, _ = _locate(root, loc[:-1])
        return [
            (
                _join(base, repr(loc[-1]) if loc else ""),
                f"keys must be text, got {describe(value)}",
            )
        ]
    if kind == "missing" and loc and isinstance(loc[-1], int):  # a fixed-length list
        base, _ = _locate(root, loc[:-1])
        return [(base or "scenario", f"too few values: item [{loc[-1]}] is missing")]
    field, parent = _locate(root, loc)
    if kind == PROBLEMS_KIND:
        return [(_join(field, sub), msg) for sub, msg in ctx.get("problems", ())]
    if kind == "extra_forbidden":
        key = str(loc[-1]) if loc else "?"
        valid = _settable_keys(parent)
        hint = _suggest(key, valid) if valid else ""
        return [(field, f"unknown key {key!r}{hint}")]
    if kind in ("union_tag_not_found", "union_tag_invalid"):
        tag = value.get("path") if isinstance(value, Mapping) else None
        choices = ", ".join(LEADER_PATHS)
        path_field = _join(field, "path")
        if kind == "union_tag_not_found":
            return [(path_field, f"missing required key; choose one of {choices}")]
        if isinstance(tag, str):
            close = difflib.get_close_matches(tag, LEADER_PATHS, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            return [(path_field, f"unknown path {tag!r}{hint} (choose one of {choices})")]
        return [(path_field, f"expected one of {choices}, got {describe(tag)}")]
    if kind == "literal_error":
        name = str(loc[-1]) if loc else ""
        choices_t = _field_choices(parent, name)
        listed = ", ".join(choices_t) or str(ctx.get("expected", ""))
        hint = ""
        if isinstance(value, str) and choices_t:
            close = difflib.get_close_matches(value, list(choices_t), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
        shown = repr(value) if isinstance(value, str) else describe(value)
        return [(field, f"unknown value {shown}{hint} (choose one of {listed})")]
    messages = {
        "missing": "missing required key",
        "model_type": f"expected a mapping of keys to values, got {describe(value)}",
        "model_attributes_type": f"expected a mapping of keys to values, got {describe(value)}",
        "dict_type": f"expected a mapping of keys to values, got {describe(value)}",
        "too_long": f"expected at most {ctx.get('max_length')} values, "
        f"got {ctx.get('actual_length')}",
        "too_short": f"expected at least {ctx.get('min_length')} values, "
        f"got {ctx.get('actual_length')}",
    }
    message = messages.get(kind) or type_message(kind, value)
    if message is not None:
        return [(field or "scenario", message)]
    if kind in ("value_error", "assertion_error") and "error" in ctx:
        return [(field or "scenario", str(ctx["error"]))]
    return [(field or "scenario", str(err.get("msg", kind)))]


def problems_from_validation_error(
    exc: ValidationError, root: type[BaseModel]
) -> list[tuple[str, str]]:
    """Turn pydantic's error into ``(dotted field, message)`` pairs, in document order.

    Args:
        exc: The error of validating a document with ``root``.
        root: The model the document was validated with (the scenario).
    """
    problems: list[tuple[str, str]] = []
    for err in exc.errors(include_url=False):
        for problem in _convert(root, err):
            if problem not in problems:
                problems.append(problem)
    return problems
