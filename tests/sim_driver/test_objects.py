"""Tests of the object library: file format, validation, geometry helpers and MJCF."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from grasp_hal.robot_model.rotations import euler_deg_to_quat, quat_to_mat
from grasp_hal.sim_driver.hand_fit import fit_problems
from grasp_hal.sim_driver.object_files import load_object_file, parse_objects
from grasp_hal.sim_driver.object_mjcf import mjcf_body
from grasp_hal.sim_driver.object_spec import DEFAULT_FRICTION, ObjectSpec, ObjectSpecError, PartSpec
from grasp_hal.sim_driver.objects import LIBRARY_PATH, get_object, library

PAPER_NAMES = {"pen", "marker", "screwdriver", "hammer", "maglite", "cellphone", "pipe"}

# YCB objects: published bounding dimensions [mm] (sorted) and mass [g] (Calli et al., IEEE RAM
# 2015, object table), and the tolerance of the composed stand-in's dimensions [mm].
YCB = {
    "ycb_master_chef_can": ((102, 102, 139), 414, 0.5),
    "ycb_tomato_soup_can": ((66, 66, 101), 349, 0.5),
    "ycb_mustard_bottle": ((50, 85, 175), 603, 0.5),
    "ycb_sugar_box": ((38, 89, 175), 514, 0.5),
    "ycb_pudding_box": ((35, 89, 110), 187, 0.5),
    "ycb_potted_meat_can": ((50, 82, 97), 370, 0.5),
    "ycb_banana": ((36, 64, 190), 66, 1.0),  # 36 x 190 published; the arc makes it 64 mm deep
    "ycb_large_marker": ((18, 18, 121), 15.8, 0.5),
    "ycb_foam_brick": ((50, 50, 75), 28, 0.5),
    "ycb_wood_block": ((85, 85, 200), 729, 0.5),
    "ycb_tennis_ball": ((64.7, 64.7, 64.7), 58, 0.5),
    "ycb_large_clamp": ((32, 125, 165), 125, 1.5),
}
LIBRARY_NAMES = PAPER_NAMES | set(YCB)


def _scene(body_xml: str, compiler: str = '<compiler angle="radian"/>', floor: bool = False) -> str:
    plane = '<geom name="floor" type="plane" size="1 1 0.1"/>' if floor else ""
    return f"<mujoco>{compiler}<worldbody>{plane}{body_xml}</worldbody></mujoco>"


def _random_quats(n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    quats = [np.array([1.0, 0.0, 0.0, 0.0]), np.array(euler_deg_to_quat((90.0, 0.0, 0.0)))]
    for _ in range(n):
        q = rng.normal(size=4)
        quats.append(q / np.linalg.norm(q))
    return quats


# ------------------------------------------------------------------------ library


def test_library_has_the_papers_seven_and_the_ycb_objects() -> None:
    lib = library()
    assert set(lib) == LIBRARY_NAMES
    for name, spec in lib.items():
        assert spec.name == name
        assert spec.description, f"{name} needs a description with its source"
    assert get_object("pen") is lib["pen"]
    assert library() is not library()  # a fresh dict: callers cannot corrupt the cache


# name: (length range [m] along x, width range [m] across it, mass range [kg])
REALISTIC = {
    "pen": ((0.13, 0.15), (0.008, 0.010), (0.005, 0.02)),
    "marker": ((0.12, 0.14), (0.016, 0.022), (0.010, 0.025)),
    "screwdriver": ((0.28, 0.32), (0.025, 0.035), (0.12, 0.20)),
    "hammer": ((0.30, 0.36), (0.08, 0.12), (0.50, 0.75)),
    "maglite": ((0.24, 0.27), (0.050, 0.062), (0.40, 0.65)),
    "cellphone": ((0.14, 0.165), (0.068, 0.078), (0.14, 0.23)),
    "pipe": ((0.24, 0.26), (0.032, 0.035), (0.08, 0.20)),
}


@pytest.mark.parametrize("name", sorted(REALISTIC))
def test_library_sizes_and_masses_are_realistic(name: str) -> None:
    spec = library()[name]
    (lmin, lmax), (wmin, wmax), (mmin, mmax) = REALISTIC[name]
    lo, hi = spec.bounding_box()
    ext = hi - lo
    assert lmin <= ext[0] <= lmax
    assert wmin <= ext[1] <= wmax
    assert mmin <= spec.total_mass <= mmax
    assert ext[0] == max(ext)  # lying down: the long axis along x
    assert spec.lowest_point_z() < 0.0 < hi[2]


@pytest.mark.parametrize("name", sorted(YCB))
def test_ycb_objects_have_the_published_sizes_and_masses_and_fit_the_hand(name: str) -> None:
    dims, grams, tol = YCB[name]
    spec = library()[name]
    lo, hi = spec.bounding_box()
    ext = hi - lo
    assert sorted(ext * 1e3) == pytest.approx(dims, abs=tol)
    assert spec.total_mass * 1e3 == pytest.approx(grams, abs=1e-6)
    assert ext[0] == max(ext)  # the long axis along x
    assert "YCB" in spec.description and "Calli" in spec.description and "Fits the BH-280" in spec.description
    assert fit_problems(spec) == []


def test_library_part_details() -> None:
    lib = library()
    handle, shaft = lib["screwdriver"].parts
    assert 0.10 <= 2 * handle.size[1] <= 0.12 and 0.028 <= 2 * handle.size[0] <= 0.032
    assert 0.18 <= 2 * shaft.size[1] <= 0.20 and 0.006 <= 2 * shaft.size[0] <= 0.007
    handle, head = lib["hammer"].parts
    assert 0.025 <= 2 * min(handle.size[1:]) <= 0.03 and 0.32 <= 2 * handle.size[0] <= 0.34
    assert 0.40 <= head.mass <= 0.50 and sorted(2 * np.array(head.size)) == pytest.approx(
        [0.025, 0.025, 0.10]
    )
    assert head.pos[0] > 0.1  # at one end, across the handle (long along y)
    barrel, mag_head = lib["maglite"].parts
    assert mag_head.size[0] > barrel.size[0] and 0.055 <= 2 * mag_head.size[0] <= 0.06
    body, cap = lib["marker"].parts
    assert cap.size[0] > body.size[0]
    phone = lib["cellphone"].parts[0]
    assert 2 * np.array(phone.size) == pytest.approx([0.15, 0.072, 0.008])


# ---------------------------------------------------------------------- file format

PEN_JSON: dict[str, Any] = {
    "objects": [
        {
            "name": "pen",
            "description": "test pen",
            "parts": [
                {
                    "type": "cylinder",
                    "size": [0.005, 0.07],
                    "pos": [0, 0, 0],
                    "euler_deg": [0, 90, 0],
                    "mass": 0.01,
                    "friction": [0.9],
                }
            ],
        },
        {
            "name": "t-bar_2",
            "parts": [
                {"type": "box", "size": [0.1, 0.01, 0.01], "mass": 0.2, "rgba": [1, 0, 0, 1]},
                {
                    "type": "capsule",
                    "size": [0.01, 0.05],
                    "pos": [0.1, 0, 0],
                    "euler_deg": [90, 0, 0],
                    "mass": 0.1,
                    "friction": [1.2, 0.01, 0.001],
                },
                {"type": "sphere", "size": [0.02], "pos": [-0.1, 0, 0], "mass": 0.05},
                {"type": "ellipsoid", "size": [0.02, 0.03, 0.01], "mass": 0.05},
            ],
        },
    ]
}

PEN_TOML = """
[[objects]]
name = "pen"
description = "test pen"

[[objects.parts]]
type = "cylinder"
size = [0.005, 0.07]
pos = [0, 0, 0]
euler_deg = [0, 90, 0]
mass = 0.01
friction = 0.9

[[objects]]
name = "t-bar_2"

[[objects.parts]]
type = "box"
size = [0.1, 0.01, 0.01]
mass = 0.2
rgba = [1.0, 0.0, 0.0, 1.0]

[[objects.parts]]
type = "capsule"
size = [0.01, 0.05]
pos = [0.1, 0.0, 0.0]
euler_deg = [90, 0, 0]
mass = 0.1
friction = [1.2, 0.01, 0.001]

[[objects.parts]]
type = "sphere"
size = [0.02]
pos = [-0.1, 0, 0]
mass = 0.05

[[objects.parts]]
type = "ellipsoid"
size = [0.02, 0.03, 0.01]
mass = 0.05
"""


def test_json_and_toml_give_equal_specs(tmp_path: Path) -> None:
    jpath, tpath = tmp_path / "objs.json", tmp_path / "objs.TOML"
    jpath.write_text(json.dumps(PEN_JSON))
    tpath.write_text(PEN_TOML)
    from_json, from_toml = load_object_file(jpath), load_object_file(tpath)
    assert from_json == from_toml
    assert [o.name for o in from_json] == ["pen", "t-bar_2"]
    pen = from_json[0].parts[0]
    assert pen.friction == (0.9, DEFAULT_FRICTION[1], DEFAULT_FRICTION[2])
    assert all(isinstance(v, float) for v in pen.pos + pen.size + pen.euler_deg)
    assert from_json[1].parts[3].euler_deg == (0.0, 0.0, 0.0)  # default
    assert from_json[1].description == ""


def test_to_dict_round_trips() -> None:
    for specs in (parse_objects(PEN_JSON, "mem"), list(library().values())):
        text = json.dumps({"objects": [s.to_dict() for s in specs]})
        assert parse_objects(json.loads(text), "round trip") == specs


def _bad(path: str, value: Any = None, delete: bool = False) -> dict[str, Any]:
    """PEN_JSON with the item at a dotted path (e.g. 'objects.0.parts.0.mass') changed."""
    data = copy.deepcopy(PEN_JSON)
    keys: list[Any] = [int(k) if k.isdigit() else k for k in path.split(".")]
    node = data
    for k in keys[:-1]:
        node = node[k]
    if delete:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


BAD_INPUTS = [
    (
        _bad("objects.0.parts.0.mass", -0.01),
        ["src: object 'pen' part 0: mass must be > 0, got -0.01"],
    ),
    (_bad("objects.0.parts.0.mass", 0), ["object 'pen' part 0: mass must be > 0, got 0"]),
    (_bad("objects.0.parts.0.mass", "heavy"), ["object 'pen' part 0: mass must be a number"]),
    (_bad("objects.0.parts.0.mass", True), ["object 'pen' part 0: mass must be a number"]),
    (_bad("objects.0.parts.0.mass", math.inf), ["object 'pen' part 0: mass must be finite"]),
    (
        _bad("objects.1.parts.1.type", "cone"),
        [
            "object 't-bar_2' part 1: unknown type 'cone'; "
            "allowed: box, capsule, cylinder, ellipsoid, sphere"
        ],
    ),
    (
        _bad("objects.0.parts.0.size", [0.005, math.nan]),
        ["object 'pen' part 0: size[1] must be finite, got nan"],
    ),
    (
        _bad("objects.0.parts.0.size", [0.005, 0.07, 0.01]),
        ["object 'pen' part 0: size must have 2 numbers", "radius, half-length", "got 3"],
    ),
    (
        _bad("objects.1.parts.2.size", [0.02, 0.02]),
        ["object 't-bar_2' part 2: size must have 1 number (radius [m] for a sphere), got 2"],
    ),
    (
        _bad("objects.0.parts.0.size", [0.005, -0.07]),
        ["object 'pen' part 0: size[1] (half-length) must be > 0, got -0.07"],
    ),
    (_bad("objects.0.parts.0.size", 0.005), ["object 'pen' part 0: size must be a list"]),
    (
        _bad("objects.0.parts.0.pos", "0 0 0"),
        ["object 'pen' part 0: pos must be a list of 3 numbers", "got '0 0 0'"],
    ),
    (_bad("objects.0.parts.0.pos", {"x": 0}), ["object 'pen' part 0: pos must be a list"]),
    (_bad("objects.0.parts.0.pos", [0, 0]), ["object 'pen' part 0: pos must have 3 numbers"]),
    (
        _bad("objects.0.parts.0.pos", [0, 0, math.inf]),
        ["object 'pen' part 0: pos[2] must be finite, got inf"],
    ),
    (
        _bad("objects.0.parts.0.euler_deg", [0, -math.inf, 0]),
        ["object 'pen' part 0: euler_deg[1] must be finite, got -inf"],
    ),
    (
        _bad("objects.0.parts.0.friction", [1, 0.1, 0.1, 0.1]),
        ["object 'pen' part 0: friction must have 1 to 3 numbers", "got 4"],
    ),
    (
        _bad("objects.0.parts.0.friction", [1, math.nan]),
        ["object 'pen' part 0: friction[1] must be finite, got nan"],
    ),
    (
        _bad("objects.0.parts.0.friction", [-1]),
        ["object 'pen' part 0: friction[0] must be >= 0, got -1.0"],
    ),
    (
        _bad("objects.1.parts.0.rgba", [1, 0, 0]),
        ["object 't-bar_2' part 0: rgba must have 4 numbers", "got 3"],
    ),
    (
        _bad("objects.1.parts.0.rgba", [1, 0, 2, 1]),
        ["object 't-bar_2' part 0: rgba[2] must be in [0, 1], got 2.0"],
    ),
    (
        _bad("objects.1.parts.0.rgba", [1, 0, math.nan, 1]),
        ["object 't-bar_2' part 0: rgba[2] must be finite, got nan"],
    ),
    (
        _bad("objects.0.parts.0.colour", [1, 0, 0, 1]),
        [
            "object 'pen' part 0: unknown field 'colour'; "
            "allowed: euler_deg, friction, mass, pos, rgba, size, type"
        ],
    ),
    (
        _bad("objects.0.parts.0.mass", delete=True),
        ["object 'pen' part 0: missing field 'mass'"],
    ),
    (_bad("objects.0.parts.0.type", delete=True), ["object 'pen' part 0: missing field 'type'"]),
    (_bad("objects.1.parts.3", "sphere"), ["object 't-bar_2' part 3: a part must be a table"]),
    (_bad("objects.1.name", delete=True), ["src: object #1: missing field 'name'"]),
    (
        _bad("objects.1.name", "t bar"),
        ["object #1: name must match [A-Za-z0-9_-]+, got 't bar'"],
    ),
    (_bad("objects.1.name", ""), ["object #1: name must match [A-Za-z0-9_-]+, got ''"]),
    (_bad("objects.1.name", 7), ["object #1: name must match [A-Za-z0-9_-]+, got 7"]),
    (
        _bad("objects.1.name", "pen"),
        ["object #1: duplicate name 'pen' (already used by object #0)"],
    ),
    (_bad("objects.0.parts", []), ["object 'pen': parts must be a non-empty list, got []"]),
    (_bad("objects.0.parts", delete=True), ["object 'pen': missing field 'parts'"]),
    (
        _bad("objects.0.parts", {"type": "box"}),
        ["object 'pen': parts must be a non-empty list"],
    ),
    (
        _bad("objects.0.material", "wood"),
        ["object 'pen': unknown field 'material'; allowed: description, name, parts"],
    ),
    (_bad("objects.0.description", 3), ["object 'pen': description must be a string, got 3"]),
    (_bad("objects.1", ["pen"]), ["object #1: an object must be a table"]),
    (_bad("objects", []), ["src: objects must be a non-empty list, got []"]),
    (_bad("objects", delete=True), ["src: missing field 'objects'"]),
    (_bad("version", 2), ["src: unknown field 'version'; allowed: objects"]),
]


@pytest.mark.parametrize(("data", "expected"), BAD_INPUTS)
def test_bad_input_is_refused_naming_object_and_field(
    data: dict[str, Any], expected: list[str]
) -> None:
    with pytest.raises(ObjectSpecError) as info:
        parse_objects(data, "src")
    for text in expected:
        assert text in str(info.value)
    assert isinstance(info.value, ValueError)


def test_file_errors_name_the_file(tmp_path: Path) -> None:
    yaml = tmp_path / "objs.yaml"
    yaml.write_text("objects: []")
    with pytest.raises(
        ObjectSpecError,
        match=r"objs\.yaml: unsupported file type '\.yaml'; "
        r"allowed: \.json, \.toml",
    ):
        load_object_file(yaml)
    bad_json = tmp_path / "broken.json"
    bad_json.write_text('{"objects": [')
    with pytest.raises(ObjectSpecError, match=r"broken\.json: invalid JSON: .*line 1"):
        load_object_file(bad_json)
    bad_toml = tmp_path / "broken.toml"
    bad_toml.write_text("[[objects]\nname = 'x'")
    with pytest.raises(ObjectSpecError, match=r"broken\.toml: invalid TOML"):
        load_object_file(bad_toml)
    bad_spec = tmp_path / "bad.toml"
    bad_spec.write_text(PEN_TOML.replace("mass = 0.01", "mass = nan"))
    with pytest.raises(
        ObjectSpecError,
        match=r"bad\.toml: object 'pen' part 0: mass must be "
        r"finite, got nan",
    ):
        load_object_file(bad_spec)
    with pytest.raises(FileNotFoundError):
        load_object_file(tmp_path / "missing.json")


def test_get_object() -> None:
    with pytest.raises(ObjectSpecError) as info:
        get_object("spoon")
    assert str(info.value) == (
        "object 'spoon': not in the library library.json; available: cellphone, hammer, "
        f"maglite, marker, pen, pipe, screwdriver, {', '.join(sorted(YCB))} (or pass a dict spec)"
    )
    spec = get_object(PEN_JSON["objects"][1])
    assert spec == parse_objects(PEN_JSON, "x")[1]
    assert get_object(spec) is spec
    with pytest.raises(ObjectSpecError, match=r"^object 't-bar_2' part 0: mass must be > 0"):
        get_object(_bad("objects.1.parts.0.mass", -1)["objects"][1])
    with pytest.raises(ObjectSpecError, match=r"^object: missing field 'name'"):
        get_object({"parts": []})
    with pytest.raises(ObjectSpecError, match="expected a library name, a dict spec"):
        get_object(3)  # type: ignore[arg-type]


def test_dataclasses_validate_and_are_frozen() -> None:
    part = PartSpec(type="sphere", size=[0.01], mass=0.1, pos=np.zeros(3))
    assert part.size == (0.01,) and part.pos == (0.0, 0.0, 0.0)
    assert part.friction == DEFAULT_FRICTION and part.rgba is None
    with pytest.raises(ObjectSpecError, match=r"^part: mass must be > 0, got -1"):
        PartSpec(type="sphere", size=(0.01,), mass=-1)
    with pytest.raises(ObjectSpecError, match=r"^object 'a b': name must match"):
        ObjectSpec(name="a b", parts=(part,))
    with pytest.raises(ObjectSpecError, match=r"^object 'ball': parts must be a non-empty"):
        ObjectSpec(name="ball", parts=())
    with pytest.raises(ObjectSpecError, match=r"^object 'ball' part 0: must be a PartSpec"):
        ObjectSpec(name="ball", parts=({"type": "sphere"},))  # type: ignore[arg-type]
    spec = ObjectSpec(name="ball", parts=[part])
    assert spec.parts == (part,)
    with pytest.raises(AttributeError):
        spec.name = "other"  # type: ignore[misc]
    with pytest.raises(AttributeError):
        part.mass = 1.0  # type: ignore[misc]


# ------------------------------------------------------------------------ rotations


def test_euler_matches_mujoco() -> None:
    rng = np.random.default_rng(0)
    for euler in [(0.0, 90.0, 0.0), (90.0, 0.0, 0.0), *rng.uniform(-180, 180, size=(20, 3))]:
        expected = np.zeros(4)
        mujoco.mju_euler2Quat(expected, np.radians(euler), "xyz")
        assert np.allclose(euler_deg_to_quat(euler), expected, atol=1e-15)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, expected)
        assert np.allclose(quat_to_mat(expected), mat.reshape(3, 3), atol=1e-15)


# ---------------------------------------------------------------------------- MJCF


ALL_SPECS = sorted(library().items()) + [(s.name, s) for s in parse_objects(PEN_JSON, "t")[1:]]


@pytest.mark.parametrize(("name", "spec"), ALL_SPECS, ids=[n for n, _ in ALL_SPECS])
def test_mjcf_compiles_with_the_right_mass_and_poses(name: str, spec: ObjectSpec) -> None:
    pos = (0.1, -0.2, 0.3)
    quat = tuple(_random_quats(1, seed=1)[-1])
    model = mujoco.MjModel.from_xml_string(_scene(mjcf_body(spec, f"obj/{name}", pos, quat)))
    body = model.body(f"obj/{name}")
    assert body.mass[0] == pytest.approx(spec.total_mass, abs=1e-9)
    assert model.njnt == 1 and model.joint(f"obj/{name}/free").type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert model.ngeom == len(spec.parts)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rot = quat_to_mat(np.asarray(quat) / np.linalg.norm(quat))
    for i, part in enumerate(spec.parts):
        geom = model.geom(f"obj/{name}/g{i}")
        assert geom.bodyid[0] == body.id
        assert geom.condim[0] == 6 and geom.contype[0] == 1 and geom.conaffinity[0] == 1
        assert np.array_equal(geom.friction, part.friction)
        assert np.allclose(geom.size[: len(part.size)], part.size, atol=0)
        assert np.allclose(data.geom_xpos[geom.id], np.add(pos, rot @ part.pos), atol=1e-12)
        xmat = data.geom_xmat[geom.id].reshape(3, 3)
        assert np.allclose(xmat, rot @ quat_to_mat(part.quat), atol=1e-12)
        if part.rgba is not None:
            assert np.allclose(geom.rgba, part.rgba, atol=1e-7)  # float32 in MuJoCo


def test_mjcf_ignores_compiler_angle_and_eulerseq() -> None:
    spec = library()["hammer"]
    xml = mjcf_body(spec, "h", (0, 0, 0), euler_deg_to_quat((10, 20, 30)))
    ref = mujoco.MjModel.from_xml_string(_scene(xml))
    other = mujoco.MjModel.from_xml_string(
        _scene(xml, compiler='<compiler angle="degree" eulerseq="ZYX"/>')
    )
    assert np.allclose(ref.geom_quat, other.geom_quat, atol=0)
    assert np.allclose(ref.body_quat, other.body_quat, atol=0)


def test_mjcf_two_copies_have_unique_names() -> None:
    pen = library()["pen"]
    xml = mjcf_body(pen, "pen_a", (0, 0, 0.1), (1, 0, 0, 0)) + mjcf_body(
        pen, "pen_b", (0.1, 0, 0.1), (1, 0, 0, 0)
    )
    model = mujoco.MjModel.from_xml_string(_scene(xml))
    assert model.nbody == 3 and model.ngeom == 2


def test_mjcf_defaults_and_bad_arguments() -> None:
    part = PartSpec(type="cylinder", size=(0.01, 0.05), mass=0.1)
    xml = mjcf_body(ObjectSpec(name="c", parts=(part,)), "c")
    assert 'friction="1.0 0.02 0.0005"' in xml and 'condim="6"' in xml
    assert "quat=" not in xml.split("\n")[2]  # no rotation written for zero Euler angles
    spec = library()["pen"]
    with pytest.raises(ValueError, match="prefix must match"):
        mjcf_body(spec, 'pen"/><bad', (0, 0, 0), (1, 0, 0, 0))
    with pytest.raises(ValueError, match="pos must be 3 finite numbers"):
        mjcf_body(spec, "pen", (0, 0), (1, 0, 0, 0))
    with pytest.raises(ValueError, match="quat must have a non-zero norm"):
        mjcf_body(spec, "pen", (0, 0, 0), (0, 0, 0, 0))
    with pytest.raises(ValueError, match="quat must be 4 finite numbers"):
        spec.lowest_point_z((1, 0, 0, math.nan))


# ------------------------------------------------------------------------ geometry


def _surface_points(part: PartSpec, n: int = 240) -> np.ndarray:
    """Dense samples of a primitive's surface in its own frame (brute-force reference)."""
    s = part.size
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    if part.type == "box":
        g = np.linspace(-1.0, 1.0, 9)
        a, b = (m.ravel() for m in np.meshgrid(g, g))
        faces = []
        for axis in range(3):
            for sign in (-1.0, 1.0):
                p = np.zeros((a.size, 3))
                others = [k for k in range(3) if k != axis]
                p[:, axis], p[:, others[0]], p[:, others[1]] = sign, a, b
                faces.append(p)
        return np.concatenate(faces) * np.asarray(s)
    if part.type in ("sphere", "ellipsoid"):
        phi = np.linspace(0.0, np.pi, n // 2 + 1)
        tt, pp = (m.ravel() for m in np.meshgrid(t, phi))
        unit = np.stack([np.sin(pp) * np.cos(tt), np.sin(pp) * np.sin(tt), np.cos(pp)], axis=1)
        return unit * (np.asarray(s * 3) if part.type == "sphere" else np.asarray(s))
    r, h = s
    if part.type == "cylinder":
        zs = np.linspace(-h, h, 21)
        tt, zz = (m.ravel() for m in np.meshgrid(t, zs))
        return np.stack([r * np.cos(tt), r * np.sin(tt), zz], axis=1)
    sphere = _surface_points(PartSpec(type="sphere", size=(r,), mass=1.0), n)  # capsule
    return np.concatenate([sphere + [0, 0, h], sphere - [0, 0, h]])


def _sampled_box(spec: ObjectSpec, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rot = quat_to_mat(quat)
    pts = []
    for part in spec.parts:
        local = _surface_points(part) @ quat_to_mat(part.quat).T + part.pos
        pts.append(local @ rot.T)
    allp = np.concatenate(pts)
    return allp.min(axis=0), allp.max(axis=0)


@pytest.mark.parametrize(("name", "spec"), ALL_SPECS, ids=[n for n, _ in ALL_SPECS])
def test_bounding_box_and_lowest_point_match_dense_sampling(name: str, spec: ObjectSpec) -> None:
    for quat in _random_quats(12, seed=len(name)):
        lo, hi = spec.bounding_box(quat)
        s_lo, s_hi = _sampled_box(spec, quat)
        # Exact formulas: never smaller than the samples, and within 1 mm of them.
        assert np.all(lo <= s_lo + 1e-12) and np.all(hi >= s_hi - 1e-12)
        assert np.allclose(lo, s_lo, atol=1e-3) and np.allclose(hi, s_hi, atol=1e-3)
        assert spec.lowest_point_z(quat) == lo[2]
        assert spec.lowest_point_z(quat) == pytest.approx(s_lo[2], abs=1e-3)


@pytest.mark.parametrize(("name", "spec"), ALL_SPECS, ids=[n for n, _ in ALL_SPECS])
def test_lowest_point_matches_mujoco_plane_distance(name: str, spec: ObjectSpec) -> None:
    """An object placed with lowest_point_z is `gap` above MuJoCo's floor plane."""
    gap = 0.02
    for quat in _random_quats(6, seed=100 + len(name)):
        pos = (0.05, -0.03, gap - spec.lowest_point_z(quat))
        model = mujoco.MjModel.from_xml_string(_scene(mjcf_body(spec, "o", pos, quat), floor=True))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        floor = model.geom("floor").id
        dists = [
            mujoco.mj_geomDistance(model, data, floor, model.geom(f"o/g{i}").id, 0.1, None)
            for i in range(len(spec.parts))
        ]
        assert min(dists) == pytest.approx(gap, abs=1e-3)


def test_simple_extents_are_exact() -> None:
    pen = library()["pen"]
    assert pen.lowest_point_z() == pytest.approx(-0.0045, abs=1e-12)
    assert pen.lowest_point_z(euler_deg_to_quat((0, 90, 0))) == pytest.approx(-0.07, abs=1e-12)
    box = ObjectSpec(name="b", parts=(PartSpec(type="box", size=(0.1, 0.02, 0.01), mass=1),))
    q = euler_deg_to_quat((0, 0, 45))
    lo, hi = box.bounding_box(q)
    half = (0.1 + 0.02) / math.sqrt(2)
    assert np.allclose(hi, [half, half, 0.01]) and np.allclose(lo, -hi)


@pytest.mark.parametrize("name", sorted(LIBRARY_NAMES))
def test_library_object_rests_where_placed(name: str) -> None:
    """Placed with lowest_point_z at the identity, each object is at rest (z up is its rest pose).

    Only the soft-contact penetration (< 1 mm) and a tilt below 0.5 deg are allowed, so the
    marker and the Maglite, whose heads are wider, must have their axes tilted in the file.
    """
    spec = library()[name]
    body = mjcf_body(spec, name, (0, 0, -spec.lowest_point_z()), (1, 0, 0, 0))
    xml = (
        '<mujoco><compiler angle="radian"/>'
        '<option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10"/>'
        '<worldbody><geom name="floor" type="plane" size="1 1 0.1" condim="6" '
        f'friction="1 0.02 0.0005"/>{body}</worldbody></mujoco>'
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    start = data.qpos.copy()
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert np.linalg.norm(data.qpos[:3] - start[:3]) < 1e-3
    turn = np.zeros(3)
    mujoco.mju_subQuat(turn, data.qpos[3:7], start[3:7])
    assert np.degrees(np.linalg.norm(turn)) < 0.5
    assert np.linalg.norm(data.qvel) < 1e-3  # at rest: no rolling away


def test_library_path_is_the_shipped_file() -> None:
    assert LIBRARY_PATH.name == "library.json" and LIBRARY_PATH.parent.name == "objects"
    assert load_object_file(LIBRARY_PATH) == list(library().values())
