"""The one msgpack codec for every Brooks message.

Each message is a dataclass registered with ``@message``; on the wire it is a msgpack map of its
fields plus ``"type": <class name>``. Decoding finds the class by that tag, checks every field's
type, that floats are finite, list lengths, and the class's own ``validate()``; anything wrong
raises ``DecodeError`` (one error type for all bad input). Construction runs the same checks, so
a bad message cannot be sent either.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, TypeVar

import msgpack

MAX_LIST = 2_000_000
"""Longest list any field may hold (a flat list of 1M map points)."""

MAX_STR = 4096

_REGISTRY: dict[str, type] = {}
_HINTS: dict[type, list[tuple[str, Any]]] = {}

T = TypeVar("T")


class DecodeError(ValueError):
    """Raised for any message that cannot be decoded or fails its checks."""


def message(cls: type[T]) -> type[T]:
    """Class decorator: make ``cls`` a checked dataclass and register it with the codec."""
    if cls.__name__ in _REGISTRY:
        raise TypeError(f"message type {cls.__name__} registered twice")
    user_post = getattr(cls, "validate", None)

    def __post_init__(self):
        for name, hint in _hints(type(self)):
            setattr(self, name, _check(getattr(self, name), hint, name))
        if user_post is not None:
            user_post(self)

    cls.__post_init__ = __post_init__  # before dataclass(), so its __init__ calls it
    cls = dataclasses.dataclass(cls)
    _REGISTRY[cls.__name__] = cls
    return cls


def registered() -> dict[str, type]:
    """All message classes by tag (for tests and docs)."""
    return dict(_REGISTRY)


def _hints(cls: type) -> list[tuple[str, Any]]:
    hints = _HINTS.get(cls)
    if hints is None:
        resolved = typing.get_type_hints(cls)
        hints = [(f.name, resolved[f.name]) for f in dataclasses.fields(cls)]
        _HINTS[cls] = hints
    return hints


def _check(value: Any, hint: Any, path: str) -> Any:
    """Return ``value`` converted to ``hint`` (lists, nested messages) or raise DecodeError."""
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DecodeError(f"{path}: expected a number, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise DecodeError(f"{path}: not finite ({value})")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise DecodeError(f"{path}: expected an integer, got {type(value).__name__}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise DecodeError(f"{path}: expected a bool, got {type(value).__name__}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise DecodeError(f"{path}: expected a string, got {type(value).__name__}")
        if len(value) > MAX_STR:
            raise DecodeError(f"{path}: string longer than {MAX_STR}")
        return value
    origin = typing.get_origin(hint)
    if origin is types.UnionType or origin is typing.Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None:
            return None
        return _check(value, args[0], path)
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise DecodeError(f"{path}: expected a list, got {type(value).__name__}")
        if len(value) > MAX_LIST:
            raise DecodeError(f"{path}: list longer than {MAX_LIST}")
        (item,) = typing.get_args(hint)
        if item is float:  # fast path for the big numeric lists
            try:
                out = [float(v) for v in value]
            except (TypeError, ValueError):
                raise DecodeError(f"{path}: expected a list of numbers") from None
            if any(isinstance(v, (bool, str, bytes)) for v in value):
                raise DecodeError(f"{path}: expected a list of numbers")
            if not all(math.isfinite(v) for v in out):
                raise DecodeError(f"{path}: holds a value that is not finite")
            return out
        return [_check(v, item, f"{path}[{i}]") for i, v in enumerate(value)]
    if dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return value
        if not isinstance(value, dict):
            raise DecodeError(f"{path}: expected a {hint.__name__} map")
        return _build(hint, value, path)
    raise TypeError(f"{path}: codec cannot handle field type {hint!r}")


def _build(cls: type[T], fields: dict, path: str) -> T:
    names = {n for n, _ in _hints(cls)}
    unknown = set(fields) - names - {"type"}
    if unknown:
        raise DecodeError(f"{path}: unknown field(s) {sorted(map(str, unknown))}")
    try:
        return cls(**{k: v for k, v in fields.items() if k != "type"})
    except TypeError as exc:  # missing fields
        raise DecodeError(f"{path}: {exc}") from None
    except DecodeError as exc:
        raise DecodeError(f"{path}.{exc}" if path != cls.__name__ else str(exc)) from None


def _to_plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: _to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, list):
        return [_to_plain(v) for v in value] if value and not isinstance(value[0], float) else value
    return value


def encode(msg: Any) -> bytes:
    """Serialize a registered message to msgpack bytes."""
    cls = type(msg)
    if _REGISTRY.get(cls.__name__) is not cls:
        raise TypeError(f"{cls.__name__} is not a registered message")
    plain = _to_plain(msg)
    plain["type"] = cls.__name__
    return msgpack.packb(plain, use_bin_type=True)


def decode(data: bytes | bytearray | memoryview, expected: type[T] | None = None) -> T:
    """Parse bytes into a message, checking everything; ``expected`` restricts the type."""
    try:
        plain = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise DecodeError(f"not msgpack: {exc}") from None
    if not isinstance(plain, dict):
        raise DecodeError(f"expected a map, got {type(plain).__name__}")
    tag = plain.get("type")
    cls = _REGISTRY.get(tag) if isinstance(tag, str) else None
    if cls is None:
        raise DecodeError(f"unknown message type {tag!r}")
    if expected is not None and cls is not expected:
        raise DecodeError(f"expected {expected.__name__}, got {tag}")
    return _build(cls, plain, tag)
