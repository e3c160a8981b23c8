"""What a one-line validation error adds from the schema: the keys a mapping allows, the length of a tuple.

Pydantic reports where an error is (its ``loc``: keys, list indices and, inside a union, the member's tag
or class name); these helpers walk a model's annotations along that location to the type that was
expected there, so that the message can say what is allowed (runner.config.validate).
"""

from __future__ import annotations

import collections.abc
import difflib
import types
import typing
from typing import Any

from pydantic import BaseModel


def _unwrap(tp: Any) -> Any:
    """``Annotated[X, ...]`` and ``X | None`` -> ``X``."""
    while True:
        origin = typing.get_origin(tp)
        if origin is typing.Annotated:
            tp = typing.get_args(tp)[0]
            continue
        if origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) == 1:
                tp = args[0]
                continue
        return tp


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _member_named(tp: Any, part: Any) -> bool:
    """True for the union member a location part names: by its class name or its ``type`` tag."""
    if not _is_model(tp):
        return False
    if tp.__name__ == part:
        return True
    field = tp.model_fields.get("type")
    return field is not None and part in typing.get_args(_unwrap(field.annotation))


def annotation_at(model: type[BaseModel], loc: tuple) -> Any:
    """The type expected at pydantic's error location ``loc`` in ``model`` (None where it cannot be told)."""
    tp: Any = model
    for part in loc:
        tp = _unwrap(tp)
        origin = typing.get_origin(tp)
        args = typing.get_args(tp)
        if _is_model(tp):
            field = tp.model_fields.get(part) if isinstance(part, str) else None
            tp = field.annotation if field is not None else None
        elif origin is tuple and isinstance(part, int):
            fixed = bool(args) and args[-1] is not Ellipsis
            tp = (args[part] if part < len(args) else None) if fixed else (args[0] if args else None)
        elif origin in (list, collections.abc.Sequence) and isinstance(part, int):
            tp = args[0] if args else None
        elif origin is dict:
            tp = args[1] if len(args) == 2 else None
        elif origin in (typing.Union, types.UnionType):
            tp = next((a for a in args if _member_named(a, part)), None)
        else:
            return None
        if tp is None:
            return None
    return _unwrap(tp)


def unknown_key_hint(model: type[BaseModel], loc: tuple) -> str:
    """For an unknown key at ``loc``: the closest allowed key (difflib), and the allowed keys when they are few
    (else the model's ``keys_hint``)."""
    parent = annotation_at(model, tuple(loc[:-1]))
    if not _is_model(parent):
        return ""
    names = sorted(parent.model_fields)
    close = difflib.get_close_matches(str(loc[-1]), names, n=1, cutoff=0.6)
    out = f"; did you mean {close[0]!r}?" if close else ""
    if len(names) <= 20:
        return out + ("; allowed: " if not close else " allowed: ") + ", ".join(names)
    hint = getattr(parent, "keys_hint", None)
    return out or (f"; allowed: {hint}" if hint else "")


def tuple_length(model: type[BaseModel], loc: tuple) -> tuple[int, str] | None:
    """``(n, 'numbers' or 'items')`` for a fixed-length tuple field at ``loc``; else None."""
    tp = annotation_at(model, loc)
    if typing.get_origin(tp) is not tuple:
        return None
    args = typing.get_args(tp)
    if not args or args[-1] is Ellipsis:
        return None
    numbers = all(_unwrap(a) in (float, int) for a in args)
    return len(args), "numbers" if numbers else "items"
