"""Primitive parameters: frozen dataclasses with documented defaults and ranges.

A request's ``params`` map is checked against the dataclass: unknown keys,
wrong types, non-finite numbers and out-of-range values are refused with a
message naming the field and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, TypeVar

T = TypeVar("T")


class ParamError(ValueError):
    """A request parameter is wrong; the message names it."""


def param(default: Any, lo: float | None = None, hi: float | None = None,
          doc: str = "", choices: tuple[str, ...] | None = None, size: int | None = None) -> Any:
    """A dataclass field with range metadata."""
    meta = {"lo": lo, "hi": hi, "doc": doc, "choices": choices, "size": size}
    if isinstance(default, (list, tuple)):
        return dataclasses.field(default_factory=lambda: tuple(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _check_number(name: str, v: Any, lo: float | None, hi: float | None, prefix: str = "params") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParamError(f"{prefix}.{name}: expected a number, got {type(v).__name__} {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise ParamError(f"{prefix}.{name}: must be finite, got {v!r}")
    if (lo is not None and f < lo) or (hi is not None and f > hi):
        raise ParamError(f"{prefix}.{name}: {f:g} outside the allowed range [{lo}, {hi}]")
    return f


def parse(cls: type[T], raw: Any, prefix: str = "params") -> T:
    """Build `cls` from a request map, checking every field."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ParamError(f"{prefix}: expected a map, got {type(raw).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise ParamError(f"{prefix}: unknown parameter(s) {unknown}; allowed: {sorted(fields)}")
    out: dict[str, Any] = {}
    for name, v in raw.items():
        f = fields[name]
        md = f.metadata
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        if md.get("choices"):
            if v not in md["choices"]:
                raise ParamError(f"{prefix}.{name}: {v!r} is not one of {list(md['choices'])}")
            out[name] = v
        elif isinstance(default, bool):
            if not isinstance(v, bool):
                raise ParamError(f"{prefix}.{name}: expected true or false, got {v!r}")
            out[name] = v
        elif isinstance(default, tuple) or md.get("size"):
            n = md.get("size") or len(default)
            if not isinstance(v, (list, tuple)) or len(v) != n:
                raise ParamError(f"{prefix}.{name}: expected a list of {n} numbers, got {v!r}")
            out[name] = tuple(_check_number(f"{name}[{i}]", x, md["lo"], md["hi"], prefix) for i, x in enumerate(v))
        elif isinstance(default, int):  # a count: an integer (10 or 10.0), not 10.5
            x = _check_number(name, v, md.get("lo"), md.get("hi"), prefix)
            if x != int(x):
                raise ParamError(f"{prefix}.{name}: expected a whole number, got {v!r}")
            out[name] = int(x)
        elif isinstance(default, float) or default is None:
            out[name] = _check_number(name, v, md.get("lo"), md.get("hi"), prefix)
        elif isinstance(default, str):
            if not isinstance(v, str):
                raise ParamError(f"{prefix}.{name}: expected a string, got {v!r}")
            out[name] = v
        else:
            out[name] = v
    return cls(**out)


def describe(cls: type) -> list[dict[str, Any]]:
    """Each field with its default, range and doc, for documentation and `--help`."""
    rows = []
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        rows.append({"name": f.name, "default": default, "lo": f.metadata.get("lo"),
                     "hi": f.metadata.get("hi"), "doc": f.metadata.get("doc", ""),
                     "choices": f.metadata.get("choices")})
    return rows
