"""The one msgpack codec for every Brooks message.

Each message is a dataclass registered with ``@message``; on the wire it is a msgpack map of its
fields plus ``"type": <class name>``. Decoding finds the class by that tag, checks every field's
type, that floats are finite, list lengths, and the class's own ``validate()``; anything wrong
raises ``DecodeError`` (one error type for all bad input). Construction runs the same checks, so
a bad message cannot be sent either.

The checks are compiled once per class from its type hints into small functions, because every
message on the control loop's hot path is built and decoded several times a tick.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable
from typing import Any, TypeVar

import msgpack

from brooks.logs import clip

MAX_LIST = 2_000_000
"""Longest list any field may hold (a flat list of 1M map points)."""

MAX_STR = 4096
"""Longest string any field may hold."""

MAX_NAME = 64
"""Longest robot id, behaviour name or state name (fields named ``robot`` everywhere)."""

MAX_FLOAT = 1e15
"""Largest magnitude of a float field (the sim time of tick 2**53 at 10 Hz fits): no real
value comes near, and the bound keeps arithmetic on outside numbers (squares, sums) finite."""

MAX_INT = 2**53
"""Largest magnitude of an integer field (exact as a float, so JSON and numpy agree)."""

MAX_BYTES = 64 << 10
"""Default largest encoded message, bytes; a class may set its own ``MAX_BYTES``. Checked before
decoding, so an oversized payload costs a length comparison, not a parse."""

NON_NEGATIVE = frozenset({"tick", "epoch"})
"""Integer fields that may not be negative, in every message."""

T = TypeVar("T")
Checker = Callable[[Any, str], Any]
"""Takes a value and its path (for the error message); returns it converted, or raises."""

_REGISTRY: dict[str, type] = {}
_SPECS: dict[type, tuple[tuple[str, Checker, Callable | None], ...]] = {}
_NAMES: dict[type, frozenset[str]] = {}


class DecodeError(ValueError):
    """Raised for any message that cannot be decoded or fails its checks."""


def message(cls: type[T]) -> type[T]:
    """Class decorator: make ``cls`` a checked dataclass and register it with the codec."""
    if cls.__name__ in _REGISTRY:
        raise TypeError(f"message type {cls.__name__} registered twice")
    user_validate = getattr(cls, "validate", None)

    def __post_init__(self):
        for name, check, _ in _spec(type(self)):
            value = getattr(self, name)
            checked = check(value, name)
            if checked is not value:
                setattr(self, name, checked)
        if user_validate is not None:
            user_validate(self)

    cls.__post_init__ = __post_init__  # before dataclass(), so its __init__ calls it
    cls = dataclasses.dataclass(cls)
    _REGISTRY[cls.__name__] = cls
    return cls


def registered() -> dict[str, type]:
    """All message classes by tag (for tests and docs)."""
    return dict(_REGISTRY)


def _spec(cls: type) -> tuple[tuple[str, Checker, Callable | None], ...]:
    """(field name, checker, to-plain converter or None) per field, compiled on first use."""
    spec = _SPECS.get(cls)
    if spec is None:
        hints = typing.get_type_hints(cls)
        spec = tuple(
            (f.name, _field_checker(f.name, hints[f.name]), _plainer(hints[f.name]))
            for f in dataclasses.fields(cls)
        )
        _SPECS[cls] = spec
    return spec


def _names(cls: type) -> frozenset[str]:
    names = _NAMES.get(cls)
    if names is None:
        names = _NAMES[cls] = frozenset(n for n, _, _ in _spec(cls)) | {"type"}
    return names


# checkers ------------------------------------------------------------------------------------
def _check_float(v: Any, path: str) -> float:
    if type(v) is not float:  # ints and numpy floats are welcome, bools are not
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise DecodeError(f"{path}: expected a number, got {type(v).__name__}")
        v = float(v)
    if not -MAX_FLOAT <= v <= MAX_FLOAT:  # NaN fails this too
        raise DecodeError(f"{path}: not finite or beyond +-1e15 ({v})")
    return v


def _check_int(v: Any, path: str) -> int:
    if type(v) is not int:
        raise DecodeError(f"{path}: expected an integer, got {type(v).__name__}")
    if not -MAX_INT <= v <= MAX_INT:
        raise DecodeError(f"{path}: integer beyond +-2**53")
    return v


def _check_count(v: Any, path: str) -> int:
    v = _check_int(v, path)
    if v < 0:
        raise DecodeError(f"{path}: must not be negative ({v})")
    return v


def _check_name(v: Any, path: str) -> str:
    v = _check_str(v, path)
    if len(v) > MAX_NAME:
        raise DecodeError(f"{path}: longer than {MAX_NAME} characters")
    return v


def _check_bool(v: Any, path: str) -> bool:
    if type(v) is not bool:
        raise DecodeError(f"{path}: expected a bool, got {type(v).__name__}")
    return v


def _check_str(v: Any, path: str) -> str:
    if type(v) is not str:
        raise DecodeError(f"{path}: expected a string, got {type(v).__name__}")
    if len(v) > MAX_STR:
        raise DecodeError(f"{path}: string longer than {MAX_STR}")
    return v


def _check_list_shell(v: Any, path: str) -> list:
    if type(v) is not list:
        if type(v) is not tuple:
            raise DecodeError(f"{path}: expected a list, got {type(v).__name__}")
        v = list(v)
    if len(v) > MAX_LIST:
        raise DecodeError(f"{path}: list longer than {MAX_LIST}")
    return v


def _check_float_list(v: Any, path: str) -> list[float]:
    v = _check_list_shell(v, path)
    if all(type(x) is float for x in v) and math.isfinite(sum(v)):
        if not v or (max(v) <= MAX_FLOAT and min(v) >= -MAX_FLOAT):
            return v  # the common case: already floats, all finite and in range, no copy
    return [_check_float(x, f"{path}[{i}]") for i, x in enumerate(v)]


def _field_checker(name: str, hint: Any) -> Checker:
    """The checker of one field: by its type, tightened for the names every message shares."""
    if hint is int and name in NON_NEGATIVE:
        return _check_count
    if hint is str and name == "robot":
        return _check_name
    return _checker(hint)


def max_bytes(cls: type) -> int:
    """The largest encoded size accepted for messages of ``cls``, bytes."""
    return getattr(cls, "MAX_BYTES", MAX_BYTES)


def _checker(hint: Any) -> Checker:
    simple = {float: _check_float, int: _check_int, bool: _check_bool, str: _check_str}
    if hint in simple:
        return simple[hint]
    origin = typing.get_origin(hint)
    if origin is types.UnionType or origin is typing.Union:
        (inner,) = [a for a in typing.get_args(hint) if a is not type(None)]
        check = _checker(inner)
        return lambda v, path: None if v is None else check(v, path)
    if origin is list:
        (item,) = typing.get_args(hint)
        if item is float:
            return _check_float_list
        check = _checker(item)

        def check_list(v, path):
            v = _check_list_shell(v, path)
            return [check(x, f"{path}[{i}]") for i, x in enumerate(v)]

        return check_list
    if dataclasses.is_dataclass(hint):

        def check_nested(v, path):
            if isinstance(v, hint):
                return v
            if not isinstance(v, dict):
                raise DecodeError(f"{path}: expected a {hint.__name__} map")
            return _build(hint, v, path)

        return check_nested
    raise TypeError(f"codec cannot handle field type {hint!r}")


# to plain msgpack-able values --------------------------------------------------------------
def _plainer(hint: Any) -> Callable | None:
    """A converter for fields holding messages; None where the value is already plain."""
    origin = typing.get_origin(hint)
    if origin is types.UnionType or origin is typing.Union:
        (inner,) = [a for a in typing.get_args(hint) if a is not type(None)]
        conv = _plainer(inner)
        return None if conv is None else (lambda v: None if v is None else conv(v))
    if origin is list:
        conv = _plainer(typing.get_args(hint)[0])
        return None if conv is None else (lambda v: [conv(x) for x in v])
    if dataclasses.is_dataclass(hint):
        return _to_plain
    return None


def _to_plain(msg: Any) -> dict:
    return {
        name: (value if conv is None else conv(value))
        for name, _, conv in _spec(type(msg))
        for value in (getattr(msg, name),)
    }


def _build(cls: type[T], fields: dict, path: str) -> T:
    unknown = fields.keys() - _names(cls)
    if unknown:
        names = ", ".join(sorted(clip(repr(k), 40) for k in unknown)[:5])
        raise DecodeError(f"{path}: {len(unknown)} unknown field(s): {names}")
    try:
        fields.pop("type", None)  # the dict is the decoder's own: safe to change
        return cls(**fields)
    except TypeError as exc:  # missing fields
        raise DecodeError(f"{path}: {exc}") from None
    except DecodeError as exc:
        raise DecodeError(f"{path}.{exc}" if path != cls.__name__ else str(exc)) from None


def _largest() -> int:
    return max(max_bytes(c) for c in _REGISTRY.values())


def encode(msg: Any) -> bytes:
    """Serialize a registered message to msgpack bytes."""
    cls = type(msg)
    if _REGISTRY.get(cls.__name__) is not cls:
        raise TypeError(f"{cls.__name__} is not a registered message")
    plain = _to_plain(msg)
    plain["type"] = cls.__name__
    return msgpack.packb(plain, use_bin_type=True)


def decode(data: bytes | bytearray | memoryview, expected: type[T] | None = None) -> T:
    """Parse bytes into a message, checking everything; ``expected`` restricts the type.

    The size is checked first: against ``expected``'s limit, or the largest of any class."""
    limit = max_bytes(expected) if expected is not None else _largest()
    if len(data) > limit:
        raise DecodeError(f"payload of {len(data)} bytes, limit {limit}")
    try:
        plain = msgpack.unpackb(data, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise DecodeError(f"not msgpack: {exc}") from None
    if type(plain) is not dict:
        raise DecodeError(f"expected a map, got {type(plain).__name__}")
    tag = plain.get("type")
    cls = _REGISTRY.get(tag) if type(tag) is str else None
    if cls is None:
        raise DecodeError(f"unknown message type {clip(repr(tag), 80)}")
    if expected is not None and cls is not expected:
        raise DecodeError(f"expected {expected.__name__}, got {clip(tag, 80)}")
    return _build(cls, plain, tag)
