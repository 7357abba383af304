"""Graspable objects as data: a rigid body of primitive parts (box, capsule, cylinder, ellipsoid,
sphere) in the object frame, validated, with its exact bounding box.

Convention: each object is defined so that its natural rest pose on a table has the
object frame's z axis up (long objects lie along x). Objects and parts are numbered
from 0 in error messages.
"""

from __future__ import annotations

import functools
import math
import numbers
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from grasp_hal.robot_model.rotations import euler_deg_to_quat, quat_to_mat, unit_quat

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

NAME_PATTERN = "[A-Za-z0-9_-]+"
_NAME_RE = re.compile(NAME_PATTERN)

_OBJECT_KEYS = ("description", "name", "parts")
_PART_KEYS = ("euler_deg", "friction", "mass", "pos", "rgba", "size", "type")
_PART_REQUIRED = ("type", "size", "mass")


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


def refuse_unknown_keys(where: str, data: Mapping[str, Any], allowed: Sequence[str]) -> None:
    for key in data:
        if key not in allowed:
            raise ObjectSpecError(where, f"unknown field {key!r}; allowed: {', '.join(allowed)}")


def expect_mapping(where: str, value: object, what: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ObjectSpecError(where, f"{what} must be a table/dict, got {value!r}")
    return value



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
            data: the part's fields (see `object_files`).
            where: context for error messages, e.g. ``"object 'pen' part 0"``.

        Raises:
            ObjectSpecError: naming ``where`` and the field.
        """
        data = expect_mapping(where, data, "a part")
        refuse_unknown_keys(where, data, _PART_KEYS)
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
        data = expect_mapping(where, data, "an object")
        if "name" not in data:
            raise ObjectSpecError(where, "missing field 'name'")
        name = data["name"]
        if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
            raise ObjectSpecError(where, f"name must match {NAME_PATTERN}, got {name!r}")
        where = f"{pre}object {name!r}"
        refuse_unknown_keys(where, data, _OBJECT_KEYS)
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
        rot = quat_to_mat(unit_quat(quat))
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
