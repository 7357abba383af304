"""The objects by name: the shipped library (``sim_driver/objects/library.json``), or a spec given
as a dict, for a trial's scene."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from grasp_hal.sim_driver.object_files import load_object_file
from grasp_hal.sim_driver.object_spec import ObjectSpec, ObjectSpecError

LIBRARY_PATH = Path(__file__).resolve().parent / "objects" / "library.json"


@functools.cache
def _library() -> Mapping[str, ObjectSpec]:
    return {spec.name: spec for spec in load_object_file(LIBRARY_PATH)}


def library() -> dict[str, ObjectSpec]:
    """The shipped objects of ``sim_driver/objects/library.json`` by name.

    The file is read once; each call returns a new dict of the (frozen) specs.
    """
    return dict(_library())


def get_object(name_or_spec: str | Mapping[str, Any] | ObjectSpec) -> ObjectSpec:
    """Look up or build one object.

    Args:
        name_or_spec: the name of a library object, a dict spec of one object
            (``{"name": ..., "parts": [...]}``, validated) or an :class:`ObjectSpec`.

    Returns:
        The object spec.

    Raises:
        ObjectSpecError: for an unknown name (listing the available ones) or an
            invalid dict spec.
    """
    if isinstance(name_or_spec, ObjectSpec):
        return name_or_spec
    if isinstance(name_or_spec, str):
        lib = _library()
        if name_or_spec not in lib:
            raise ObjectSpecError(
                f"object {name_or_spec!r}",
                f"not in the library {LIBRARY_PATH.name}; available: {', '.join(sorted(lib))}"
                " (or pass a dict spec)",
            )
        return lib[name_or_spec]
    if isinstance(name_or_spec, Mapping):
        return ObjectSpec.from_dict(name_or_spec)
    raise ObjectSpecError(
        "object",
        f"expected a library name, a dict spec or an ObjectSpec, got {name_or_spec!r}",
    )
