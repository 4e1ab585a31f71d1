"""JSON Schemas of the wire messages, for MCAP recordings that a reader decodes without Brooks.

A Brooks recording (``brooks record``) stores each payload exactly as it was on the wire: a
msgpack map of the message's fields plus ``"type": "<ClassName>"`` (brooks/codec.py). MCAP's
registry names that ``message_encoding: msgpack``; the channel's schema is a JSON Schema
(``schema_encoding: jsonschema``) of the map that msgpack decodes to, generated here from the
message dataclass itself (field types, required fields, the ``type`` tag, units from the
field comments), so the schema cannot drift from the codec. Any msgpack library plus any JSON
Schema validator reads a recording (docs/protocol.md, "Recordings").
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import re
import types
import typing
from typing import Any

from brooks import codec

MESSAGE_ENCODING = "msgpack"
"""MCAP ``message_encoding`` of every Brooks channel (the MCAP registry's name)."""
SCHEMA_ENCODING = "jsonschema"
"""MCAP ``schema_encoding`` of every Brooks schema (the registry's name)."""
SCHEMA_PREFIX = "brooks."
"""Schema names are ``brooks.<ClassName>``, e.g. ``brooks.Odom``."""
DIALECT = "https://json-schema.org/draft/2020-12/schema"

_COMMENT = re.compile(r"^\s+(\w+)\s*:[^#\n]*#\s*(.+?)\s*$", re.MULTILINE)


def schema_name(cls: type) -> str:
    """The MCAP schema name of a message class: ``brooks.<ClassName>``."""
    return SCHEMA_PREFIX + cls.__name__


def class_of(name: str) -> type | None:
    """The registered message class a schema name (``brooks.Odom``) or tag (``Odom``) names."""
    tag = name[len(SCHEMA_PREFIX) :] if name.startswith(SCHEMA_PREFIX) else name
    return codec.registered().get(tag)


def _comments(cls: type) -> dict[str, str]:
    """Field name -> its source comment (the unit, mostly); empty when no source is at hand."""
    try:
        return dict(_COMMENT.findall(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}


def _number(kind: str, name: str) -> dict:
    """A float or int field's schema, with the codec's bounds (``brooks.codec``)."""
    if kind == "number":
        return {"type": "number", "minimum": -codec.MAX_FLOAT, "maximum": codec.MAX_FLOAT}
    low = 0 if name in codec.NON_NEGATIVE else -codec.MAX_INT
    return {"type": "integer", "minimum": low, "maximum": codec.MAX_INT}


def _field(hint: Any, name: str, defs: dict) -> dict:
    """The JSON Schema of one field of type ``hint`` (nested classes go into ``defs``)."""
    if hint is float:
        return _number("number", name)
    if hint is int:
        return _number("integer", name)
    if hint is bool:
        return {"type": "boolean"}
    if hint is str:
        limit = codec.MAX_NAME if name == "robot" else codec.MAX_STR
        return {"type": "string", "maxLength": limit}
    origin = typing.get_origin(hint)
    if origin is types.UnionType or origin is typing.Union:
        (inner,) = [a for a in typing.get_args(hint) if a is not type(None)]
        return {"anyOf": [_field(inner, name, defs), {"type": "null"}]}
    if origin is list:
        (item,) = typing.get_args(hint)
        return {"type": "array", "maxItems": codec.MAX_LIST, "items": _field(item, name, defs)}
    if dataclasses.is_dataclass(hint):
        if hint.__name__ not in defs:
            defs[hint.__name__] = {}  # a placeholder first: no endless recursion
            defs[hint.__name__] = _object(hint, defs, tagged=False)
        return {"$ref": f"#/$defs/{hint.__name__}"}
    raise TypeError(f"no JSON Schema for field type {hint!r}")


def _object(cls: type, defs: dict, tagged: bool) -> dict:
    """The schema of one message map; ``tagged``: a top-level message, with its ``type``."""
    hints = typing.get_type_hints(cls)
    notes = _comments(cls)
    props: dict[str, dict] = {}
    required = []
    for f in dataclasses.fields(cls):
        prop = _field(hints[f.name], f.name, defs)
        if f.name in notes:
            prop["description"] = notes[f.name]
        props[f.name] = prop
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            required.append(f.name)
    if tagged:
        props["type"] = {"const": cls.__name__}
        required.append("type")
    out = {
        "title": cls.__name__,
        "type": "object",
        "properties": props,
        "required": required,
        "additionalProperties": False,
    }
    doc = inspect.getdoc(cls)
    if doc:
        out["description"] = doc
    return out


def schema(cls: type) -> dict:
    """The JSON Schema (draft 2020-12) of the msgpack map a ``cls`` message decodes to.

    The codec is stricter than any schema can say (each class's ``validate()``, size limits):
    a payload the codec accepts always fits the schema, not necessarily the reverse."""
    defs: dict[str, dict] = {}
    out = {"$schema": DIALECT, "$id": schema_name(cls), **_object(cls, defs, tagged=True)}
    if defs:
        out["$defs"] = defs
    return out


def schema_bytes(cls: type) -> bytes:
    """``schema(cls)`` as the UTF-8 JSON an MCAP Schema record holds."""
    return json.dumps(schema(cls), indent=1, sort_keys=True).encode()


def sim_time_ns(msg: Any, dt: float | None = None) -> int | None:
    """A message's sim time in ns: its ``t`` (s), else ``tick * dt`` when it has a tick and
    ``dt`` (s) is known; None for messages outside sim time (requests, tables)."""
    t = getattr(msg, "t", None)
    if isinstance(t, float):
        return max(0, round(t * 1e9))
    tick = getattr(msg, "tick", None)
    if isinstance(tick, int) and dt:
        return max(0, round(tick * dt * 1e9))
    return None
