"""An object spec written as an MJCF free body, for a scene's ``<worldbody>``."""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from grasp_hal.robot_model.rotations import FloatArray, unit_quat
from grasp_hal.sim_driver.object_spec import ObjectSpec

#: Contact dimensionality written for object geoms (6: also resists rolling).
OBJECT_CONDIM = 6
# MJCF names written by mjcf_body: the object-name characters plus '/', '.', ':'.
_PREFIX_RE = re.compile(r"[A-Za-z0-9_.:/-]+")


def mjcf_body(
    spec: ObjectSpec,
    prefix: str,
    pos: Sequence[float] = (0.0, 0.0, 0.0),
    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
) -> str:
    """MJCF of the object `spec` as a free body, for a ``<worldbody>``.

    The body is ``<body name="{prefix}">`` with ``<freejoint name="{prefix}/free"/>``
    and one geom ``{prefix}/g{i}`` per part carrying its ``mass`` (MuJoCo computes
    the inertia), its pose (as a quaternion, so independent of the compiler's
    ``angle`` and ``eulerseq``), friction, ``condim="6"`` and contype/conaffinity 1.

    Args:
        spec: the object.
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
    q = unit_quat(quat)
    lines = [
        f'<body name="{prefix}" pos="{_fmt(p)}" quat="{_fmt(q)}">',
        f'  <freejoint name="{prefix}/free"/>',
    ]
    for i, part in enumerate(spec.parts):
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
