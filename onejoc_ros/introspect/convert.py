"""Messages to plain data (YAML-ready) and back, for ``onejoc-ros``; duck-typed on rosidl's Python classes
(``get_fields_and_field_types``, ``SLOT_TYPES``), since the PyPI wheels bring no rosidl_runtime_py.

``msg_to_data``: nested dicts, lists, numbers, strings (bytes as lists of ints; arrays as lists).
``set_fields(msg, data)``: fill a message from a mapping, recursively; unknown fields are errors naming the
field and listing the known ones; numbers are converted to the field's type (int fields refuse 1.5).
"""
from __future__ import annotations

import importlib
import math
from typing import Any, Mapping

_INT = ("int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "byte", "char", "octet")
_FLOAT = ("float", "double", "float32", "float64")


class ConversionError(ValueError):
    """Data that does not fit a message; the message names the field."""


def type_class(name: str) -> Any:
    """The class of ``pkg/msg/Name``, ``pkg/srv/Name`` or ``pkg/action/Name`` (``pkg/Name``: a msg)."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ConversionError(f"type {name!r} must look like pkg/msg/Name")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError):
        raise ConversionError(f"unknown type {name!r} (not importable as {parts[0]}.{parts[1]}.{parts[2]})") from None


def msg_to_data(msg: Any) -> Any:
    if hasattr(msg, "get_fields_and_field_types"):
        return {f: msg_to_data(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if isinstance(msg, (list, tuple)) or type(msg).__name__ in ("ndarray", "array"):
        return [msg_to_data(v) for v in msg]
    if isinstance(msg, float) and not math.isfinite(msg):
        return str(msg)
    if hasattr(msg, "item"):   # numpy scalars
        return msg.item()
    return msg


def _scalar(value: Any, ftype: str, where: str) -> Any:
    base = ftype.split("<")[0]
    if base == "boolean":
        if not isinstance(value, bool):
            raise ConversionError(f"{where} must be true or false, got {value!r}")
        return value
    if base in _INT:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConversionError(f"{where} must be an integer, got {value!r}")
        return value
    if base in _FLOAT:
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise ConversionError(f"{where} must be a number, got {value!r}")
        try:
            return float(value)
        except ValueError:
            raise ConversionError(f"{where} must be a number, got {value!r}") from None
    if base in ("string", "wstring"):
        return str(value)
    return value


def set_fields(msg: Any, data: Any, where: str = "") -> Any:
    """Fill ``msg`` from ``data`` (a mapping; None or {} leaves the defaults). Returns ``msg``."""
    if data is None:
        return msg
    if not isinstance(data, Mapping):
        raise ConversionError(f"{where or type(msg).__name__} must be a mapping of fields, got {data!r}")
    fields = msg.get_fields_and_field_types()
    for key, value in data.items():
        name = f"{where}.{key}" if where else str(key)
        if key not in fields:
            raise ConversionError(f"{type(msg).__name__} has no field {name!r} (fields: {', '.join(fields)})")
        ftype = fields[key]
        current = getattr(msg, key)
        if hasattr(current, "get_fields_and_field_types"):
            set_fields(current, value, name)
            continue
        if ftype.startswith("sequence<") or ftype.endswith("]"):
            if not isinstance(value, (list, tuple)):
                raise ConversionError(f"{name} must be a list, got {value!r}")
            inner = ftype[len("sequence<"):].rsplit(">", 1)[0].split(",")[0] if ftype.startswith("sequence<") \
                else ftype.split("[")[0]
            if "/" in inner:   # a sequence of messages
                cls = type_class(inner)
                setattr(msg, key, [set_fields(cls(), v, f"{name}[{i}]") for i, v in enumerate(value)])
            else:
                setattr(msg, key, [_scalar(v, inner, f"{name}[{i}]") for i, v in enumerate(value)])
            continue
        try:
            setattr(msg, key, _scalar(value, ftype, name))
        except (AssertionError, TypeError, ValueError) as exc:
            raise ConversionError(f"{name}: {exc or 'out of range'}") from None
    return msg


__all__ = ["ConversionError", "msg_to_data", "set_fields", "type_class"]
