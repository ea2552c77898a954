"""Typed, validated, hashable configurations.

Every tunable value of a run is a field of a frozen dataclass derived from :class:`Config`,
declared with :func:`param` — its default, a one-line description and its admissible range or
choices. A config is validated once, when it is built (type, range, finiteness), sequences are
stored as tuples so configs hash (the cache key of a run), and :meth:`Config.to_dict` /
:meth:`Config.from_mapping` convert from and to JSON. The command line's ``--show-config``,
``--set KEY=VALUE`` and ``--config FILE`` are generated from these declarations
(:func:`parse_text`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import operator
import types
import typing
from collections.abc import Mapping
from typing import Any, ClassVar, Literal, TypeVar, Union, get_args, get_origin

C = TypeVar("C", bound="Config")

_BOUNDS = (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<"))
_OPS = {">=": operator.ge, ">": operator.gt, "<=": operator.le, "<": operator.lt}


def param(
    default: Any,
    doc: str,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
) -> Any:
    """A config field: ``default``, its description ``doc`` and an optional numeric range.

    ``ge``/``gt``/``le``/``lt`` bound a number (or every number of a sequence); choices of a string
    field come from its ``Literal[...]`` annotation.
    """
    meta = {"doc": doc, "ge": ge, "gt": gt, "le": le, "lt": lt}
    if isinstance(default, list):
        default = _freeze(default)
    return dataclasses.field(default=default, metadata=meta)


def _freeze(value: Any) -> Any:
    """Lists (nested) to tuples, so that the value hashes."""
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    """Tuples (nested) to lists, for JSON."""
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


def _is_union(tp: Any) -> bool:
    return get_origin(tp) in (Union, types.UnionType)


def describe_type(tp: Any) -> str:
    """A short human-readable name of an annotation (used in error messages)."""
    if tp is bool:
        return "true or false"
    if tp is int:
        return "an integer"
    if tp is float:
        return "a number"
    if tp is str:
        return "a string"
    if get_origin(tp) is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if _is_union(tp):
        return " or ".join(describe_type(a) for a in get_args(tp))
    if tp is type(None):
        return "null"
    if get_origin(tp) is tuple:
        inner = get_args(tp)[0]
        if get_origin(inner) is tuple:  # nested: "a list of lists of numbers"
            return "a list of lists" + describe_type(inner).removeprefix("a list")
        return f"a list of {describe_type(inner).removeprefix('a ').removeprefix('an ')}s"
    return getattr(tp, "__name__", str(tp))


def coerce(value: Any, tp: Any, key: str) -> Any:
    """``value`` (from JSON or Python) checked against the annotation ``tp``; lists to tuples."""
    if tp is Any:
        return value
    if _is_union(tp):
        for arm in get_args(tp):
            try:
                return coerce(value, arm, key)
            except ValueError:
                continue
        raise _type_error(value, tp, key)
    if tp is type(None):
        if value is None:
            return None
        raise _type_error(value, tp, key)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _type_error(value, tp, key)
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return int(value)
        raise _type_error(value, tp, key)
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(float(value)):
                raise ValueError(f"{key} must be finite, got {value!r}")
            return float(value)
        raise _type_error(value, tp, key)
    if tp is str:
        if isinstance(value, str):
            return value
        raise _type_error(value, tp, key)
    if get_origin(tp) is Literal:
        if value in get_args(tp) and type(value) is type(get_args(tp)[0]):
            return value
        raise ValueError(
            f"{key} must be one of {', '.join(repr(a) for a in get_args(tp))}, got {value!r}"
        )
    if get_origin(tp) is tuple:
        if not isinstance(value, (list, tuple)):
            raise _type_error(value, tp, key)
        inner = get_args(tp)[0]
        return tuple(coerce(v, inner, key) for v in value)
    if get_origin(tp) in (dict, Mapping) or tp is dict:
        if isinstance(value, Mapping):
            return dict(value)
        raise _type_error(value, tp, key)
    raise TypeError(f"unsupported config annotation {tp!r} for {key}")  # pragma: no cover


def _type_error(value: Any, tp: Any, key: str) -> ValueError:
    return ValueError(f"malformed value {value!r} for {key}: expected {describe_type(tp)}")


def _numbers(value: Any) -> list[float]:
    if isinstance(value, tuple):
        return [x for v in value for x in _numbers(v)]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return [float(value)]
    return []


def parse_text(text: str, tp: Any, key: str) -> Any:
    """Parse the command-line text of ``--set key=text`` into a value of annotation ``tp``.

    Booleans take true/false/1/0/yes/no/on/off; numbers the usual literals (no ``_`` separators,
    no nan/inf); sequences a JSON list or comma-separated values; ``null`` or ``none`` sets an
    optional field to ``None``; strings are taken as written.
    """
    body = text.strip()
    arms = list(get_args(tp)) if _is_union(tp) else [tp]
    if type(None) in arms and body.lower() in ("null", "none"):
        return None
    for arm in (a for a in arms if a is not type(None)):
        try:
            return coerce(_parse_arm(body, arm), arm, key)
        except ValueError:
            continue
    raise ValueError(f"malformed value {text!r} for {key}: expected {describe_type(tp)}")


def _parse_arm(body: str, tp: Any) -> Any:
    if tp is Any:  # an untyped option: JSON when it parses, else the text itself
        try:
            return json.loads(body)
        except json.JSONDecodeError:
            return body
    if tp is bool:
        low = body.lower()
        if low in ("true", "1", "yes", "on"):
            return True
        if low in ("false", "0", "no", "off"):
            return False
        raise ValueError(body)
    if tp is int:
        if "_" in body:
            raise ValueError(body)
        return int(body)
    if tp is float:
        if "_" in body:
            raise ValueError(body)
        return float(body)
    if tp is str or get_origin(tp) is Literal:
        return body
    if get_origin(tp) is tuple:
        text = body if body.startswith("[") else f"[{body}]"
        return json.loads(text)
    return json.loads(body)


@dataclasses.dataclass(frozen=True)
class Config:
    """Base of every typed configuration (see the module docstring)."""

    #: Short name of the section, used in messages.
    section: ClassVar[str] = "config"

    def __post_init__(self) -> None:
        hints = self.field_types()
        for f in dataclasses.fields(self):
            key = f.name
            value = coerce(_freeze(getattr(self, key)), hints[key], key)
            object.__setattr__(self, key, value)
            meta = f.metadata
            for x in _numbers(value):
                if not math.isfinite(x):
                    raise ValueError(f"{key} must be finite, got {_thaw(value)!r}")
                for name, op in _BOUNDS:
                    bound = meta.get(name)
                    if bound is not None and not _OPS[op](x, bound):
                        raise ValueError(f"{key} must be {op} {bound:g}, got {_thaw(value)!r}")
        for klass in reversed(type(self).__mro__):
            check = klass.__dict__.get("check")
            if check is not None:
                check(self)

    @classmethod
    def field_types(cls) -> dict[str, Any]:
        """The resolved annotation of every field."""
        return typing.get_type_hints(cls)

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def docs(cls) -> dict[str, str]:
        """``{field: description}`` of every field."""
        return {f.name: f.metadata.get("doc", "") for f in dataclasses.fields(cls)}

    @classmethod
    def from_mapping(cls: type[C], data: Mapping[str, Any], *, where: str = "") -> C:
        """Build from a mapping of field values; unknown keys are refused with the valid ones."""
        unknown = sorted(set(data) - set(cls.keys()))
        if unknown:
            prefix = f"{where}." if where else ""
            raise ValueError(
                f"unknown config key {prefix}{unknown[0]}; valid keys: "
                + ", ".join(f"{prefix}{k}" for k in cls.keys())
            )
        return cls(**dict(data))

    def replace(self: C, **changes: Any) -> C:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{field: value}`` (tuples as lists)."""
        return {f.name: _thaw(getattr(self, f.name)) for f in dataclasses.fields(self)}


def combine(name: str, *bases: type[Config]) -> type[Config]:
    """A config class whose fields are those of ``bases`` (first base's fields first)."""
    return dataclasses.make_dataclass(name, [], bases=tuple(reversed(bases)), frozen=True)
