"""Graspable objects as data: specs read from JSON/TOML files and turned into MJCF bodies.

An object is a rigid body made of primitive parts (box, capsule, cylinder, ellipsoid,
sphere) placed in the object frame. Objects live in data files, so a user adds one
without touching code: put it in a ``.json`` or ``.toml`` file and call
:func:`load_object_file`, or pass a dict to :func:`get_object`. The shipped library is
``sim_driver/objects/library.json``.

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

Convention: each object is defined so that its natural rest pose on a table has the
object frame's z axis up (long objects lie along x). Objects and parts are numbered
from 0 in error messages.
"""

from __future__ import annotations

import functools
import json
import math
import numbers
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

try:  # Python >= 3.11
    import tomllib as _tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 has no tomllib
    _tomllib = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]

#: Part types and the number of ``size`` values each takes, with their meaning.
SIZE_FIELDS: Mapping[str, tuple[str, ...]] = {
    "box": ("half-x", "half-y", "half-z"),
    "capsule": ("radius", "half-length"),
    "cylinder": ("radius", "half-length"),
    "ellipsoid": ("semi-axis x", "semi-axis y", "semi-axis z"),
    "sphere": ("radius",),
}
PART_TYPES: tuple[str, ...] = tuple(sorted(SIZE_FIELDS))

#: Geom friction (sliding, torsional [m], rolling [m]) used for missing values: some
#: torsional and rolling friction so that cylinders do not spin or roll forever.
DEFAULT_FRICTION: tuple[float, float, float] = (1.0, 0.02, 0.0005)

#: Contact dimensionality written for object geoms (6: also resists rolling).
OBJECT_CONDIM = 6

NAME_PATTERN = "[A-Za-z0-9_-]+"
_NAME_RE = re.compile(NAME_PATTERN)
# MJCF names written by mjcf_body: the object-name characters plus '/', '.', ':'.
_PREFIX_RE = re.compile(r"[A-Za-z0-9_.:/-]+")

_TOP_KEYS = ("objects",)
_OBJECT_KEYS = ("description", "name", "parts")
_PART_KEYS = ("euler_deg", "friction", "mass", "pos", "rgba", "size", "type")
_PART_REQUIRED = ("type", "size", "mass")

LIBRARY_PATH = Path(__file__).resolve().parent / "objects" / "library.json"
_SUFFIXES = (".json", ".toml")


class ObjectSpecError(ValueError):
    """An object spec or object file is invalid.

    The message is ``"{where}: {detail}"``, where ``where`` names the file, the object
    and the part (e.g. ``"object 'pen' part 0"``) and ``detail`` names the field, the
    value and what would have been valid.

    Attributes:
        where: what the error is about, e.g. ``"lib.json: object 'pen' part 0"``.
        detail: what is wrong, e.g. ``"mass must be > 0, got -0.01"``.
    """

    def __init__(self, where: str, detail: str) -> None:
        super().__init__(f"{where}: {detail}" if where else detail)
        self.where = where
        self.detail = detail


# --------------------------------------------------------------------------- checks


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _number(where: str, name: str, value: object) -> float:
    """Return ``value`` as a finite float or raise naming the field ``name``."""
    if not _is_number(value):
        raise ObjectSpecError(where, f"{name} must be a number, got {value!r}")
    v = float(value)  # type: ignore[arg-type]
    if not math.isfinite(v):
        raise ObjectSpecError(where, f"{name} must be finite, got {value!r}")
    return v


def _vector(
    where: str, name: str, value: object, sizes: Sequence[int], what: str
) -> tuple[float, ...]:
    """Return ``value`` as a tuple of finite floats whose length is one of ``sizes``."""
    expect = str(sizes[0]) if len(sizes) == 1 else f"{sizes[0]} to {sizes[-1]}"
    expect += " number" if expect == "1" else " numbers"
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ObjectSpecError(where, f"{name} must be a list of {expect} ({what}), got {value!r}")
    if len(value) not in sizes:
        raise ObjectSpecError(
            where,
            f"{name} must have {expect} ({what}), got {len(value)}: {list(value)!r}",
        )
    return tuple(_number(where, f"{name}[{i}]", v) for i, v in enumerate(value))


def _unknown_keys(where: str, data: Mapping[str, Any], allowed: Sequence[str]) -> None:
    for key in data:
        if key not in allowed:
            raise ObjectSpecError(where, f"unknown field {key!r}; allowed: {', '.join(allowed)}")


def _mapping(where: str, value: object, what: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ObjectSpecError(where, f"{what} must be a table/dict, got {value!r}")
    return value


def _check_quat(quat: Sequence[float] | FloatArray | None) -> FloatArray:
    """Return ``quat`` (w, x, y, z) normalized, identity if None; ValueError otherwise."""
    if quat is None:
        return np.array([1.0, 0.0, 0.0, 0.0])
    q = np.asarray(quat, dtype=np.float64).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"quat must be 4 finite numbers (w, x, y, z), got {quat!r}")
    n = float(np.linalg.norm(q))
    if n < 1e-12:
        raise ValueError(f"quat must have a non-zero norm, got {quat!r}")
    return q / n


# ----------------------------------------------------------------------- rotations


def euler_deg_to_quat(euler_deg: Sequence[float]) -> tuple[float, float, float, float]:
    """Convert MuJoCo's default Euler angles to a unit quaternion.

    Args:
        euler_deg: rotations about x, then the new y, then the new z (intrinsic
            x-y-z, MuJoCo's ``eulerseq="xyz"``) in [deg].

    Returns:
        The quaternion (w, x, y, z), as ``mju_euler2Quat`` computes it.
    """
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for axis, angle in enumerate(euler_deg):
        half = math.radians(angle) / 2.0
        r = np.zeros(4)
        r[0] = math.cos(half)
        r[1 + axis] = math.sin(half)
        q = _quat_mul(q, r)  # intrinsic: rotate about the already-rotated axes
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def _quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_to_mat(quat: Sequence[float] | FloatArray) -> FloatArray:
    """Return the 3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


# --------------------------------------------------------------------------- specs


@dataclass(frozen=True, kw_only=True)
class PartSpec:
    """One primitive of an object, in the object frame.

    Lists are accepted and stored as tuples of floats; ``friction`` may be a number or
    1-3 numbers and is stored as 3 numbers, missing ones from :data:`DEFAULT_FRICTION`.

    Attributes:
        type: one of :data:`PART_TYPES`.
        size: MuJoCo geom size in [m] (see :data:`SIZE_FIELDS`), all > 0.
        mass: mass in [kg], > 0.
        pos: position of the part's centre in the object frame in [m].
        euler_deg: orientation in the object frame, intrinsic x-y-z, in [deg].
        friction: sliding [-], torsional [m], rolling [m] friction, all >= 0.
        rgba: colour (red, green, blue, alpha) in [0, 1], or None for MuJoCo's default.
    """

    type: str
    size: tuple[float, ...]
    mass: float
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    friction: tuple[float, float, float] = DEFAULT_FRICTION
    rgba: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        self._validate("part")

    def _validate(self, where: str) -> None:
        set_ = functools.partial(object.__setattr__, self)
        if not isinstance(self.type, str) or self.type not in SIZE_FIELDS:
            raise ObjectSpecError(
                where, f"unknown type {self.type!r}; allowed: {', '.join(PART_TYPES)}"
            )
        fields = SIZE_FIELDS[self.type]
        size = _vector(
            where, "size", self.size, (len(fields),), f"{', '.join(fields)} [m] for a {self.type}"
        )
        for i, v in enumerate(size):
            if v <= 0.0:
                raise ObjectSpecError(where, f"size[{i}] ({fields[i]}) must be > 0, got {v!r}")
        set_("size", size)
        mass = _number(where, "mass", self.mass)
        if mass <= 0.0:
            raise ObjectSpecError(where, f"mass must be > 0, got {self.mass!r}")
        set_("mass", mass)
        set_("pos", _vector(where, "pos", self.pos, (3,), "x, y, z [m]"))
        set_(
            "euler_deg",
            _vector(where, "euler_deg", self.euler_deg, (3,), "rotations about x, y', z'' [deg]"),
        )
        raw_friction = (self.friction,) if _is_number(self.friction) else self.friction
        friction = _vector(
            where, "friction", raw_friction, (1, 2, 3), "sliding, torsional, rolling"
        )
        for i, v in enumerate(friction):
            if v < 0.0:
                raise ObjectSpecError(where, f"friction[{i}] must be >= 0, got {v!r}")
        set_("friction", friction + DEFAULT_FRICTION[len(friction) :])
        if self.rgba is not None:
            rgba = _vector(where, "rgba", self.rgba, (4,), "red, green, blue, alpha in [0, 1]")
            for i, v in enumerate(rgba):
                if not 0.0 <= v <= 1.0:
                    raise ObjectSpecError(where, f"rgba[{i}] must be in [0, 1], got {v!r}")
            set_("rgba", rgba)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "part") -> PartSpec:
        """Build a part from its file representation.

        Args:
            data: the part's fields (see the module docstring).
            where: context for error messages, e.g. ``"object 'pen' part 0"``.

        Raises:
            ObjectSpecError: naming ``where`` and the field.
        """
        data = _mapping(where, data, "a part")
        _unknown_keys(where, data, _PART_KEYS)
        for key in _PART_REQUIRED:
            if key not in data:
                raise ObjectSpecError(where, f"missing field {key!r}")
        try:
            return cls(**data)
        except ObjectSpecError as exc:  # re-raise with the caller's context, not "part"
            raise ObjectSpecError(where, exc.detail) from None

    def to_dict(self) -> dict[str, Any]:
        """Return the file representation (JSON/TOML-ready) of this part."""
        out: dict[str, Any] = {
            "type": self.type,
            "size": list(self.size),
            "pos": list(self.pos),
            "euler_deg": list(self.euler_deg),
            "mass": self.mass,
            "friction": list(self.friction),
        }
        if self.rgba is not None:
            out["rgba"] = list(self.rgba)
        return out

    @property
    def quat(self) -> tuple[float, float, float, float]:
        """Orientation of the part in the object frame as a quaternion (w, x, y, z)."""
        return euler_deg_to_quat(self.euler_deg)

    def half_extent(self, rot: FloatArray) -> FloatArray:
        """Half-widths along the parent axes of the part's axis-aligned bounding box.

        Exact for every primitive (the support function of the shape).

        Args:
            rot: 3x3 rotation of the part frame in the parent frame.

        Returns:
            Half-widths along x, y, z of the parent frame in [m].
        """
        s = self.size
        size = np.asarray(s, dtype=np.float64)
        if self.type == "box":
            return np.asarray(np.abs(rot) @ size, dtype=np.float64)
        if self.type == "sphere":
            return np.full(3, s[0])
        if self.type == "ellipsoid":
            return np.asarray(np.sqrt(((rot * size) ** 2).sum(axis=1)), dtype=np.float64)
        axis = np.abs(rot[:, 2])  # cylinder and capsule: axis along the part's z
        if self.type == "capsule":
            return s[1] * axis + s[0]
        # Disc of radius r spanned by the part's x and y axes: r * sqrt(1 - axis_k^2),
        # written without the cancellation of 1 - axis_k^2.
        return s[1] * axis + s[0] * np.hypot(rot[:, 0], rot[:, 1])


@dataclass(frozen=True, kw_only=True)
class ObjectSpec:
    """A rigid graspable object made of primitive parts.

    Attributes:
        name: identifier matching :data:`NAME_PATTERN`.
        parts: at least one part, in the object frame.
        description: free text, e.g. the source of the sizes and masses.
    """

    name: str
    parts: tuple[PartSpec, ...]
    description: str = ""

    def __post_init__(self) -> None:
        where = f"object {self.name!r}" if isinstance(self.name, str) else "object"
        if not isinstance(self.name, str) or not _NAME_RE.fullmatch(self.name):
            raise ObjectSpecError(where, f"name must match {NAME_PATTERN}, got {self.name!r}")
        if isinstance(self.parts, (str, bytes, Mapping)) or not isinstance(self.parts, Sequence):
            raise ObjectSpecError(where, f"parts must be a non-empty list, got {self.parts!r}")
        if len(self.parts) == 0:
            raise ObjectSpecError(where, "parts must be a non-empty list, got []")
        for i, part in enumerate(self.parts):
            if not isinstance(part, PartSpec):
                raise ObjectSpecError(f"{where} part {i}", f"must be a PartSpec, got {part!r}")
        object.__setattr__(self, "parts", tuple(self.parts))
        if not isinstance(self.description, str):
            raise ObjectSpecError(where, f"description must be a string, got {self.description!r}")

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], source: str = "", index: int | None = None
    ) -> ObjectSpec:
        """Build an object from its file representation.

        Args:
            data: ``{"name": ..., "parts": [...], "description": ...}``.
            source: file name prefixed to error messages, or "".
            index: position of the object in its file, named in errors found before
                the name is known (``"object #2: missing field 'name'"``).

        Raises:
            ObjectSpecError: naming the object, the part and the field.
        """
        pre = f"{source}: " if source else ""
        where = f"{pre}object" if index is None else f"{pre}object #{index}"
        data = _mapping(where, data, "an object")
        if "name" not in data:
            raise ObjectSpecError(where, "missing field 'name'")
        name = data["name"]
        if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
            raise ObjectSpecError(where, f"name must match {NAME_PATTERN}, got {name!r}")
        where = f"{pre}object {name!r}"
        _unknown_keys(where, data, _OBJECT_KEYS)
        if "parts" not in data:
            raise ObjectSpecError(where, "missing field 'parts'")
        raw_parts = data["parts"]
        if (
            isinstance(raw_parts, (str, bytes, Mapping))
            or not isinstance(raw_parts, Sequence)
            or len(raw_parts) == 0
        ):
            raise ObjectSpecError(where, f"parts must be a non-empty list, got {raw_parts!r}")
        parts = tuple(PartSpec.from_dict(p, f"{where} part {i}") for i, p in enumerate(raw_parts))
        description = data.get("description", "")
        if not isinstance(description, str):
            raise ObjectSpecError(where, f"description must be a string, got {description!r}")
        return cls(name=name, parts=parts, description=description)

    def to_dict(self) -> dict[str, Any]:
        """Return the file representation (JSON/TOML-ready) of this object."""
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        out["parts"] = [p.to_dict() for p in self.parts]
        return out

    @property
    def total_mass(self) -> float:
        """Sum of the part masses in [kg]."""
        return math.fsum(p.mass for p in self.parts)

    def bounding_box(
        self, quat: Sequence[float] | FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned bounding box of all parts, exact for each primitive.

        Args:
            quat: orientation (w, x, y, z) of the object; None for the identity. The box
                is aligned with the axes of the frame the object is rotated in, with the
                origin at the object's origin.

        Returns:
            ``(lo, hi)``, the minimum and maximum corners in [m].
        """
        rot = quat_to_mat(_check_quat(quat))
        los, his = [], []
        for part in self.parts:
            center = rot @ np.asarray(part.pos)
            half = part.half_extent(rot @ quat_to_mat(part.quat))
            los.append(center - half)
            his.append(center + half)
        return np.min(los, axis=0), np.max(his, axis=0)

    def lowest_point_z(self, quat: Sequence[float] | FloatArray | None = None) -> float:
        """Height of the object's lowest point relative to its origin.

        The object touches a table top at height ``z_table`` when its origin is at
        ``z_table - lowest_point_z(quat)``.

        Args:
            quat: orientation (w, x, y, z) of the object in the world; None for identity.

        Returns:
            The z of the lowest point in [m] (negative when below the origin).
        """
        return float(self.bounding_box(quat)[0][2])

    def mjcf_body(
        self,
        prefix: str,
        pos: Sequence[float] = (0.0, 0.0, 0.0),
        quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    ) -> str:
        """MJCF of the object as a free body, for a ``<worldbody>``.

        The body is ``<body name="{prefix}">`` with ``<freejoint name="{prefix}/free"/>``
        and one geom ``{prefix}/g{i}`` per part carrying its ``mass`` (MuJoCo computes
        the inertia), its pose (as a quaternion, so independent of the compiler's
        ``angle`` and ``eulerseq``), friction, ``condim="6"`` and contype/conaffinity 1.

        Args:
            prefix: body name and prefix of the joint and geom names, e.g. ``"pen"``.
            pos: initial position of the object's origin in [m].
            quat: initial orientation (w, x, y, z).

        Returns:
            The ``<body>`` element as text.

        Raises:
            ValueError: if ``prefix``, ``pos`` or ``quat`` is invalid.
        """
        if not isinstance(prefix, str) or not _PREFIX_RE.fullmatch(prefix):
            raise ValueError(f"prefix must match {_PREFIX_RE.pattern}, got {prefix!r}")
        p = np.asarray(pos, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"pos must be 3 finite numbers [m], got {pos!r}")
        q = _check_quat(quat)
        lines = [
            f'<body name="{prefix}" pos="{_fmt(p)}" quat="{_fmt(q)}">',
            f'  <freejoint name="{prefix}/free"/>',
        ]
        for i, part in enumerate(self.parts):
            attrs = [
                f'name="{prefix}/g{i}"',
                f'type="{part.type}"',
                f'size="{_fmt(part.size)}"',
                f'pos="{_fmt(part.pos)}"',
            ]
            if any(a != 0.0 for a in part.euler_deg):
                attrs.append(f'quat="{_fmt(part.quat)}"')
            attrs += [
                f'mass="{_fmt([part.mass])}"',
                f'friction="{_fmt(part.friction)}"',
                f'condim="{OBJECT_CONDIM}"',
                'contype="1"',
                'conaffinity="1"',
            ]
            if part.rgba is not None:
                attrs.append(f'rgba="{_fmt(part.rgba)}"')
            lines.append(f"  <geom {' '.join(attrs)}/>")
        lines.append("</body>")
        return "\n".join(lines)


def _fmt(values: Sequence[float] | FloatArray) -> str:
    """Numbers as MJCF text; ``repr`` round-trips a float exactly."""
    return " ".join(repr(float(v) + 0.0) for v in values)  # + 0.0 turns -0.0 into 0.0


# ------------------------------------------------------------------------- loading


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
    data = _mapping(source, data, "the top level")
    _unknown_keys(source, data, _TOP_KEYS)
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


__all__ = [
    "DEFAULT_FRICTION",
    "LIBRARY_PATH",
    "NAME_PATTERN",
    "PART_TYPES",
    "SIZE_FIELDS",
    "ObjectSpec",
    "ObjectSpecError",
    "PartSpec",
    "euler_deg_to_quat",
    "get_object",
    "library",
    "load_object_file",
    "parse_objects",
    "quat_to_mat",
]
