"""Safe loading of YAML configuration with line numbers, and one-line validation errors.

Scenario and aircraft files are data: they are read with a safe composer (no tags that construct
objects), every mapping key is remembered with its line, and a pydantic validation error becomes one
line ``FILE:LINE: key.path: what is wrong (what is allowed)``.
"""

from __future__ import annotations

import copy
import datetime as _dt
import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from runner.config_hints import tuple_length, unknown_key_hint

MAX_FILE_BYTES = 1_000_000


class ConfigError(Exception):
    """A configuration file is malformed or out of range; ``str(err)`` is the one-line message."""

    exit_code = 2


def _path_str(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            text = str(part)
            if not text or not text.isprintable() or text != text.strip():  # a key that would break the line
                text = repr(text)
            out += ("." if out else "") + text
    return out or "(document)"


_TIMESTAMP = re.compile(r"^\d{4}-\d{2}-\d{2}$")
#: a YAML 1.2 core-schema float that YAML 1.1 (PyYAML) reads as text: ``6e2``, ``1.5e3``, ``1e-3``
_YAML12_NUMBER = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)[eE][-+]?[0-9]+$")


class Lines(dict):
    """``{key path: line}`` of a file, and ``number_text``: the paths of plain scalars that YAML 1.2 reads as
    numbers and PyYAML's YAML 1.1 as text (``duration_s: 6e2``); :func:`validate` gives a number field the
    number, any other field keeps the text."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.number_text: set[tuple] = set()


def _construct(node: yaml.Node, path: tuple, lines: dict[tuple, int], file: str) -> Any:
    """Build plain Python data from a composed YAML node, recording the line of every path."""
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)) and node.tag not in (
        "tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"
    ):
        raise ConfigError(
            f"{file}:{node.start_mark.line + 1}: {_path_str(path)}: tag {node.tag!r} is not allowed (data only)"
        )
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise ConfigError(f"{file}:{key_node.start_mark.line + 1}: {_path_str(path)}: keys must be plain names")
            key = key_node.value
            if key == "<<":
                raise ConfigError(
                    f"{file}:{key_node.start_mark.line + 1}: {_path_str(path)}: merge keys are not allowed"
                )
            if key in out:
                raise ConfigError(f"{file}:{key_node.start_mark.line + 1}: {_path_str(path + (key,))}: duplicate key")
            lines[path + (key,)] = key_node.start_mark.line + 1
            out[key] = _construct(value_node, path + (key,), lines, file)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, path + (i,), lines, file) for i, v in enumerate(node.value)]
    # scalars: only the standard YAML 1.1 core types, resolved by the safe loader's rules
    tag = node.tag
    if tag.startswith("tag:yaml.org,2002:") and tag.rsplit(":", 1)[1] in {
        "str",
        "int",
        "float",
        "bool",
        "null",
        "timestamp",
    }:
        kind = tag.rsplit(":", 1)[1]
        loader = yaml.SafeLoader("")
        try:
            value = loader.construct_object(node, deep=True)
        except (yaml.YAMLError, ValueError, OverflowError) as exc:
            raise ConfigError(f"{file}:{node.start_mark.line + 1}: {_path_str(path)}: unreadable {kind} value") from exc
        finally:
            loader.dispose()
        if isinstance(value, _dt.datetime):
            value = value.date() if _TIMESTAMP.match(node.value) else value
        if kind == "str" and node.style is None and _YAML12_NUMBER.match(value) and isinstance(lines, Lines):
            lines.number_text.add(path)
        return value
    raise ConfigError(f"{file}:{node.start_mark.line + 1}: {_path_str(path)}: tag {tag!r} is not allowed (data only)")


def load_yaml(path: str | Path, what: str = "a scenario") -> tuple[Any, dict[tuple, int]]:
    """Read a YAML file safely; returns (data, {key path: line number}).  ``what`` names the kind of file
    the caller expects, for the message about a file too large to be one (``"sensor metadata"``)."""
    path = Path(path)
    file = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError as exc:
        raise ConfigError(f"{file}: no such file") from exc
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read ({exc.strerror})") from exc
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(f"{file}: larger than {MAX_FILE_BYTES} bytes; allowed: {what}, a small YAML text file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{file}: not UTF-8 text") from exc
    try:
        nodes = list(yaml.compose_all(text, Loader=yaml.SafeLoader))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{file}{where}: malformed YAML: {problem}") from exc
    if len(nodes) != 1 or nodes[0] is None:
        raise ConfigError(f"{file}: expected exactly one YAML document, found {len(nodes)}")
    lines = Lines()
    data = _construct(nodes[0], (), lines, file)
    return data, lines


def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` on ``base`` key by key: a key that holds a mapping in both is merged the same way, anything else
    in ``over`` replaces ``base``'s value (a list is one value).  Neither input is changed.

    A ``--sensors`` file over a scenario's ``sensors:`` block: ``{gyro: {arw_deg_rthr: 0.05}}`` changes that
    one figure and keeps the block's other gyro keys."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def line_of(loc: tuple, lines: dict[tuple, int], *, document: bool = True) -> int | None:
    """The line of the key path ``loc`` (``("sensors", "mag", "rate_hz")``) in a file's ``lines``
    (:func:`load_yaml`): its own, else that of the nearest enclosing key the file has, else (with ``document``)
    the document's; None if none."""
    loc = tuple(loc)
    while loc:
        if loc in lines:
            return lines[loc]
        loc = loc[:-1]
    return lines.get(()) if document else None


def _describe(err: dict) -> str:
    kind = err.get("type", "")
    ctx = err.get("ctx") or {}
    inp = err.get("input")
    if type(inp).__module__ == "numpy" and hasattr(inp, "item"):  # np.float64(-300.0) reads as -300.0
        inp = inp.item()
    shown = repr(inp) if not isinstance(inp, (dict, list)) else type(inp).__name__
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "required key is missing"
    if kind in {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}:
        sym = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values())) if ctx else "?"
        return f"{shown} is out of range; allowed {sym} {bound}"
    if kind in {"literal_error", "enum"}:
        return f"{shown} is not allowed; allowed: {ctx.get('expected', '?')}"
    if kind == "union_tag_invalid":
        allowed = str(ctx.get("expected_tags", "?")).replace("'", "")
        return f"{ctx.get('tag', shown)!r} is not allowed; allowed: {allowed}"
    if kind == "union_tag_not_found":
        return f"missing the key {ctx.get('discriminator', 'type')} that says which kind of entry this is"
    msg = err.get("msg", "invalid")
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    return f"{shown}: {msg}" if kind.endswith("_type") or kind.endswith("_parsing") else msg


def validate(model: type[BaseModel], data: Any, lines: dict[tuple, int], file: str,
             prefix: tuple = (), strict_json: bool = False) -> BaseModel:
    """Validate ``data`` against ``model``; the first error becomes a one-line :class:`ConfigError`.

    ``prefix``: where ``data`` sits in the file (``("sensors",)`` for a scenario's ``sensors:`` block), for
    the key path and the line number of the message (``lines`` are those of the whole file).
    ``strict_json``: validate as strict JSON, for a model that is not strict itself: ``true`` or ``"200"`` is
    then no number, while a YAML list still fills a tuple field (strict Python mode would refuse it).
    A number field given a YAML 1.2 number that YAML 1.1 reads as text (``6e2``, :class:`Lines`) takes it."""
    if not isinstance(data, dict):
        line = line_of(prefix, lines) if prefix else 1
        raise ConfigError(f"{file}:{line}: {_path_str(prefix)}: expected a mapping of keys, got {type(data).__name__}")
    texts = getattr(lines, "number_text", None)
    while True:
        try:
            if strict_json:  # a YAML date or the like goes in as its text: a date field parses it, a number refuses it
                return model.model_validate_json(json.dumps(data, default=str), strict=True)
            return model.model_validate(data)
        except ValidationError as exc:
            errs = exc.errors(include_url=False)
            fixed = _numbers_from_text(data, errs, tuple(prefix), texts) if texts else None
            if fixed is None:
                raise ConfigError(_message(model, errs, lines, file, tuple(prefix))) from None
            data = fixed


_NUMBER_ERRORS = frozenset({"float_type", "float_parsing", "int_type", "int_parsing"})


def _data_loc(loc: tuple) -> tuple:
    """An error location as a key path of the file: without the union members' class names and tags."""
    loc = tuple(p for p in loc if not (isinstance(p, str) and p[:1].isupper() and "_" not in p))
    return tuple(p for p in loc if p not in _TAGS)


def _numbers_from_text(data: dict, errs: list, prefix: tuple, texts: set) -> dict | None:
    """A copy of ``data`` with the YAML 1.2 number texts that number fields refused as numbers; None if none."""
    out, changed = None, False
    for err in errs:
        loc = _data_loc(tuple(err.get("loc", ())))
        if err.get("type") not in _NUMBER_ERRORS or not loc or prefix + loc not in texts:
            continue
        out = copy.deepcopy(data) if out is None else out
        try:
            parent = out
            for part in loc[:-1]:
                parent = parent[part]
            text = parent[loc[-1]]
        except (KeyError, IndexError, TypeError):
            continue
        if not isinstance(text, str):
            continue
        number: float | int = float(text)
        if err["type"].startswith("int") and number.is_integer():
            number = int(number)
        parent[loc[-1]] = number
        changed = True
    return out if changed else None


def _message(model: type[BaseModel], errs: list, lines: dict, file: str, prefix: tuple) -> str:
    # the most specific (deepest) error first: it names the real key; at one depth an unknown key before the
    # missing one it was probably meant to be (``duraton_s`` for ``duration_s``)
    err = max(errs, key=lambda e: (len(e.get("loc", ())), e.get("type") == "extra_forbidden"))
    raw = tuple(err.get("loc", ()))
    loc = _data_loc(raw)
    kind = err.get("type")
    text = _describe(err)
    hint = ""
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        loc = loc + (str((err.get("ctx") or {}).get("discriminator", "type")).strip("'"),)
    elif kind == "extra_forbidden":
        hint = unknown_key_hint(model, raw)
    elif (kind == "missing" and raw and isinstance(raw[-1], int)) or kind == "too_long":
        tuple_loc = raw[:-1] if kind == "missing" else raw
        length = tuple_length(model, tuple_loc)
        if length is not None:  # a tuple with too few or too many items: say how many it takes
            loc = _data_loc(tuple_loc)
            given = err.get("input")
            n = len(given) if isinstance(given, (list, tuple)) else "?"
            text = f"{n} {length[1] if n != 1 else length[1][:-1]} given; allowed: exactly {length[0]} {length[1]}"
    loc = prefix + loc
    line = line_of(loc, lines)
    where = f":{line}" if line else ""
    return f"{file}{where}: {_path_str(loc)}: {text}{hint}"


# discriminator tags that pydantic inserts into error locations (the maneuver type names)
_TAGS: set[str] = set()


def register_tags(tags: set[str]) -> None:
    """Tell the error formatter which location parts are union tags, not keys of the file."""
    _TAGS.update(tags)
