"""Object files: graspable objects read from JSON or TOML, so a user adds one without touching code.

Put it in a ``.json`` or ``.toml`` file and call :func:`load_object_file` (or pass a dict to
`objects.get_object`). The shipped library is ``sim_driver/objects/library.json``.

File format (TOML: the same structure with ``[[objects]]`` and ``[[objects.parts]]``)::

    {"objects": [
      {"name": "pen", "description": "...",
       "parts": [{"type": "cylinder", "size": [0.0045, 0.07], "pos": [0, 0, 0],
                  "euler_deg": [0, 90, 0], "mass": 0.01,
                  "friction": [1.0, 0.02, 0.0005], "rgba": [0.1, 0.2, 0.8, 1]}]}]}

Part fields: ``type``, ``size`` (MuJoCo's conventions: box 3 half-sizes; cylinder and
capsule radius, half-length; sphere radius; ellipsoid 3 semi-axes, all in [m]) and
``mass`` [kg] are required; ``pos`` [m] and ``euler_deg`` [deg] (MuJoCo's default
intrinsic x-y-z sequence) default to zeros; ``friction`` (1 to 3 numbers: sliding,
torsional, rolling; missing ones take the defaults of :data:`DEFAULT_FRICTION`) and
``rgba`` are optional.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib as _tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 has no tomllib
    _tomllib = None  # type: ignore[assignment]

from grasp_hal.sim_driver.object_spec import ObjectSpec, ObjectSpecError, expect_mapping, refuse_unknown_keys

_TOP_KEYS = ("objects",)
_SUFFIXES = (".json", ".toml")


def parse_objects(data: Mapping[str, Any], source: str) -> list[ObjectSpec]:
    """Validate the contents of an object file.

    Args:
        data: ``{"objects": [{...}, ...]}`` as read from JSON or TOML.
        source: name of the origin (e.g. the file name), prefixed to error messages.

    Returns:
        The objects, in file order.

    Raises:
        ObjectSpecError: naming ``source``, the object, the part and the field.
    """
    data = expect_mapping(source, data, "the top level")
    refuse_unknown_keys(source, data, _TOP_KEYS)
    if "objects" not in data:
        raise ObjectSpecError(source, "missing field 'objects'")
    raw = data["objects"]
    if isinstance(raw, (str, bytes, Mapping)) or not isinstance(raw, Sequence) or not raw:
        raise ObjectSpecError(source, f"objects must be a non-empty list, got {raw!r}")
    pre = f"{source}: " if source else ""
    specs: list[ObjectSpec] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(raw):
        spec = ObjectSpec.from_dict(item, source, i)
        if spec.name in seen:
            raise ObjectSpecError(
                f"{pre}object #{i}",
                f"duplicate name {spec.name!r} (already used by object #{seen[spec.name]})",
            )
        seen[spec.name] = i
        specs.append(spec)
    return specs


def load_object_file(path: str | Path) -> list[ObjectSpec]:
    """Read and validate an object file.

    Args:
        path: a ``.json`` or ``.toml`` file in the format of the module docstring.

    Returns:
        The objects, in file order.

    Raises:
        ObjectSpecError: on an unsupported suffix, a parse error or an invalid spec,
            naming the file.
        OSError: if the file cannot be read.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _SUFFIXES:
        raise ObjectSpecError(
            str(path), f"unsupported file type {path.suffix!r}; allowed: {', '.join(_SUFFIXES)}"
        )
    if suffix == ".json":
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ObjectSpecError(str(path), f"invalid JSON: {exc}") from exc
    else:
        if _tomllib is None:  # pragma: no cover
            raise ObjectSpecError(str(path), "reading TOML needs Python >= 3.11 (tomllib)")
        try:
            with path.open("rb") as f:
                data = _tomllib.load(f)
        except (_tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ObjectSpecError(str(path), f"invalid TOML: {exc}") from exc
    return parse_objects(data, str(path))
