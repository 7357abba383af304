"""The perceived object model: what a perception system gives (each part's shape with
an error, its catalogue mass or none, a 3D position error, the table's surface), the bounding box alone,
the exact model of the earlier runs; the looks a trial allows; the trial's truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _sim_helpers import make_driver

from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.sim_driver.driver import SimDriver
from grasp_hal.sim_driver.objects import get_object
from grasp_hal.sim_driver.perception_model import PerceptionError


def test_the_default_model_gives_each_part_off_by_the_shape_error_and_its_mass() -> None:
    d = make_driver(active=False, object="hammer")
    true = get_object("hammer")
    vertical = []
    for seed in range(8):
        trial = d.reset_trial("hammer", seed=seed)
        parts = trial["spec"]["parts"]
        assert len(parts) == len(true.parts)
        for got, want in zip(parts, true.parts, strict=True):
            assert got["mass"] == want.mass and "friction" not in got
            assert got["type"] == want.type
            off = np.abs(np.array(got["size"] + got["pos"]) - np.array(list(want.size) + list(want.pos)))
            assert np.all(off <= 0.002 + 1e-12) and np.any(off > 0)
        err = np.array(trial["perceived"]["pos"]) - np.array(trial["true"]["pos"])
        assert 0.01 - 1e-9 <= np.linalg.norm(err) <= 0.02 + 1e-9
        vertical.append(abs(err[2]))
        assert trial["true"]["spec"]["parts"][0]["mass"] == true.parts[0].mass  # the truth keeps it
    assert max(vertical) > 0.003  # the position error is in 3D, not only across the table


def test_the_surface_is_the_table_with_its_height_error_not_the_objects_axes() -> None:
    d = make_driver(active=False, object="maglite")
    for seed in range(6):
        trial = d.reset_trial("maglite", seed=seed)
        normal = np.array(trial["surface"]["normal"])
        np.testing.assert_allclose(normal, d.table.rotation()[:, 2])  # whatever the orientation error
        point = np.array(trial["surface"]["point"])
        table_z = d.table.height_at(point[0], point[1]) - 0.0
        # base frame: the world less the robot base's height
        from grasp_hal.sim_driver.scene import ROBOT_BASE

        dz = point[2] - (table_z - ROBOT_BASE[2])
        assert abs(dz) <= 0.005 + 1e-12


def test_box_gives_only_the_bounding_box_and_mass_unknown_no_mass() -> None:
    d = make_driver(active=False, object="hammer")
    true = get_object("hammer")
    lo, hi = true.bounding_box()
    box = d.reset_trial("hammer", seed=2, perception_error={"model": "box", "shape_m": 0.0})
    assert len(box["spec"]["parts"]) == 1
    part = box["spec"]["parts"][0]
    assert part["type"] == "box" and part["mass"] == pytest.approx(true.total_mass)
    np.testing.assert_allclose(part["size"], (hi - lo) / 2)
    unknown = d.reset_trial("hammer", seed=2, perception_error={"mass_known": False})
    assert all("mass" not in p for p in unknown["spec"]["parts"])
    box = d.reset_trial("hammer", seed=2, perception_error={"model": "box", "mass_known": False})
    assert "mass" not in box["spec"]["parts"][0]


def test_exact_is_the_earlier_model_bit_for_bit() -> None:
    d = make_driver(active=False, object="screwdriver")
    trial = d.reset_trial("screwdriver", seed=4, perception_error={"model": "exact"})
    assert trial["spec"] == get_object("screwdriver").to_dict()
    err = np.array(trial["perceived"]["pos"]) - np.array(trial["true"]["pos"])
    assert abs(err[2]) < 1e-12  # horizontal only, as the runs of record drew it
    with pytest.raises(ValueError, match="shape_m"):
        PerceptionError.from_dict({"model": "exact", "shape_m": 0.002})


@pytest.mark.parametrize("bad, field", [({"model": "mesh"}, "model"), ({"shape_m": 0.5}, "shape_m"),
                                        ({"mass_known": 1}, "mass_known")])
def test_bad_model_options_name_the_field(bad: dict, field: str) -> None:
    with pytest.raises(ValueError, match=f"perception_error.{field}"):
        PerceptionError.from_dict(bad)


def test_perceive_answers_at_most_max_looks_per_trial() -> None:
    d = SimDriver(object="pipe", max_looks=2)
    d.configure()
    d.reset_trial("pipe", seed=1)
    assert d.perceive()["look"] == 1 and d.perceive()["look"] == 2
    with pytest.raises(ConfigurationError, match="max_looks"):
        d.perceive()
    d.reset_trial("pipe", seed=1)  # a new trial has its own
    assert d.perceive()["look"] == 1
    with pytest.raises(ConfigurationError, match="max_looks"):
        SimDriver(max_looks=-1)


def test_the_truth_records_how_high_the_object_rose_and_where_it_hung() -> None:
    d = make_driver(active=False, object="pipe")
    d.reset_trial("pipe", seed=1)
    t0 = d.trial_truth()
    assert abs(t0["max_clearance_m"]) < 0.003 and t0["liftoff_offset"] is None
    qa = d._obj_qadr
    d.data.qpos[qa + 2] += 0.06  # lifted by hand, and let fall
    for _ in range(200):
        d.cycle()
    t = d.trial_truth()
    assert 0.05 < t["max_clearance_m"] < 0.07 and t["liftoff_offset"] is not None
    assert abs(t["clearance_m"]) < 0.003  # back on the table
    assert math.isfinite(t["speed_mps"]) and math.isfinite(t["spin_radps"])
