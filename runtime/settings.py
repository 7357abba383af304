"""Settings declared once: a dataclass field with its default, its allowed values and its doc.

`check_settings` checks every such field of a config in its ``__post_init__``; a
message starts with the field's name (``watchdog: expected seconds in [0.002, 1],
got 5``), so a file's loader can put the section's dotted path before it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np


def setting(default: Any, lo: float | None = None, hi: Any = None, unit: str = "a number", doc: str = "",
            choices: tuple[str, ...] | None = None, size: int | None = None) -> Any:
    """A dataclass field with its allowed values: a number (or None, when that is the
    default) in [lo, hi], a choice, a flag (a bool default), or `size` numbers each in
    [lo, hi] (`hi` may then give one bound a value)."""
    meta = {"setting": True, "lo": lo, "hi": hi, "unit": unit, "doc": doc, "choices": choices, "size": size,
            "optional": default is None}
    if isinstance(default, np.ndarray):
        frozen = default.copy()
        return dataclasses.field(default_factory=lambda: frozen.copy(), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _range(lo: Any, hi: Any) -> str:
    def fmt(x: Any) -> str:
        return "-inf" if x is None else (f"{x:g}" if np.ndim(x) == 0 else "[" + ", ".join(f"{y:g}" for y in x) + "]")

    return f"[{fmt(lo)}, {'inf' if hi is None else fmt(hi)}]"


def check_settings(config: Any) -> None:
    """Check every `setting` field of `config`; its vectors become read-only arrays.

    Raises:
        ValueError: ``<field>: expected ... got ...``.
    """
    for f in dataclasses.fields(config):
        md = f.metadata
        if not md.get("setting"):
            continue
        name, v = f.name, getattr(config, f.name)
        lo, hi, unit = md["lo"], md["hi"], md["unit"]
        if v is None and md["optional"]:
            continue
        if md["choices"]:
            if v not in md["choices"]:
                raise ValueError(f"{name}: {v!r} is not one of {list(md['choices'])}")
        elif isinstance(f.default, bool):
            if not isinstance(v, bool):
                raise ValueError(f"{name}: expected true or false, got {v!r}")
        elif md["size"]:
            n = md["size"]
            try:
                arr = np.array(v, dtype=float)
            except (TypeError, ValueError):
                arr = None
            bad = (arr is None or arr.shape != (n,) or not np.all(np.isfinite(arr))
                   or (lo is not None and np.any(arr < lo)) or (hi is not None and np.any(arr > np.asarray(hi))))
            if bad:
                raise ValueError(f"{name}: expected {n} {unit} each in {_range(lo, hi)}, got {_show(v)}")
            arr.setflags(write=False)
            object.__setattr__(config, name, arr)
        elif not _number(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
            null = " (or null)" if md["optional"] else ""
            raise ValueError(f"{name}: expected {unit} in {_range(lo, hi)}{null}, got {_show(v)}")


def _show(v: Any) -> str:
    return repr(v.tolist() if isinstance(v, np.ndarray) else v)

