"""pick_and_place's per-stage parameters: parsed into each stage's dataclass,
and refused with the field's full name when wrong."""

import pytest

from grasp_hal.control.params import ParamError
from grasp_hal.control.primitives.pick_place import stage_params


def test_stage_maps_reach_their_stages():
    p, per = stage_params({"grasp_mode": "envelop", "lift_height": 0.1,
                           "grasp": {"f_attract": 4.0}, "release": {"touch_speed": 0.01}})
    assert p.grasp_mode == "envelop"
    assert per["grasp"].f_attract == 4.0
    assert per["release"].touch_speed == 0.01
    assert per["lift"].height == 0.1  # the top-level lift_height still sets the lift


def test_defaults_are_auto():
    p, per = stage_params({})
    assert p.grasp_mode == "auto"
    assert per["launch"].cup_spread == 0.5


@pytest.mark.parametrize("raw, where", [
    ({"grasp": {"f_attract": "x"}}, "params.grasp.f_attract"),
    ({"grasp": {"f_attract": float("nan")}}, "params.grasp.f_attract"),
    ({"release": {"touch_speed": 5.0}}, "params.release.touch_speed"),
    ({"lift": {"nope": 1}}, "params.lift"),
    ({"grasp": [1, 2]}, "params.grasp"),
    ({"stages": {}}, "params"),
    ({"grasp_mode": "squeeze"}, "params.grasp_mode"),
    ({"retries": 1.5}, "params.retries"),  # a count: a whole number
    ({"retries": 4}, "params.retries"),
    ({"grasp": {"waypoints": 2.5}}, "params.grasp.waypoints"),
])
def test_bad_stage_params_name_the_field(raw, where):
    with pytest.raises(ParamError) as exc:
        stage_params(raw)
    assert where in str(exc.value)


def test_a_whole_float_is_a_count():
    p, per = stage_params({"retries": 2.0, "grasp": {"waypoints": 8.0}})
    assert p.retries == 2 and isinstance(p.retries, int) and per["grasp"].waypoints == 8


class _Ctx:
    def __init__(self, height: float, mass: float | None = 0.1) -> None:  # a perceived box this high [m]
        self.perception = {"extent": [0.07, 0.0045, height / 2], "mass": mass}


def test_a_thin_object_is_held_where_it_was_pinched():
    """A thin object's grasp closes to the flat-distal angle and pushes on, and its
    lift and transport do not drive the fingers on past the pinch (THIN_SQUEEZE),
    unless the request says otherwise; others keep their defaults."""
    from grasp_hal.control.primitives.pick_place import _object_choice
    from grasp_hal.control.primitives.preshape import THIN_ATTRACT, THIN_SQUEEZE, flat_distal_inner

    raw = {"transport": {"squeeze_advance": 0.1}, "grasp": {"f_attract": 3.0}}
    _, per = stage_params(raw)
    thin = _object_choice(_Ctx(0.009), per, raw)
    assert thin["lift"].squeeze_advance == THIN_SQUEEZE
    assert thin["transport"].squeeze_advance == 0.1  # asked for
    assert thin["transport"].restart_stalled  # its hold pushes again what stalled
    assert thin["grasp"].final_inner == flat_distal_inner() and thin["grasp"].push_on_contact
    assert thin["grasp"].f_attract == 3.0 != THIN_ATTRACT  # asked for
    thick = _object_choice(_Ctx(0.02), per, raw)
    assert thick["lift"].squeeze_advance == 0.25 and thick["grasp"].final_inner == 2.0
    assert not thick["transport"].restart_stalled
    assert per["lift"].squeeze_advance == 0.25  # the parsed map itself is not changed


@pytest.mark.parametrize("mass, squeeze", [(0.015, "thin"), (0.1, 0.25), (None, 0.25)])
def test_a_light_object_is_held_where_it_was_pinched(mass, squeeze):
    """An object the wrist cannot weigh (under the lift's min_payload_n, 0.5 N:
    the marker's 15 g) gets the thin object's hold but keeps the grasp of its
    shape; a heavier one, or one of unknown mass, keeps the defaults."""
    from grasp_hal.control.primitives.pick_place import _object_choice
    from grasp_hal.control.primitives.preshape import THIN_SQUEEZE

    _, per = stage_params({})
    out = _object_choice(_Ctx(0.02, mass), per, {})
    want = THIN_SQUEEZE if squeeze == "thin" else squeeze
    assert out["lift"].squeeze_advance == out["transport"].squeeze_advance == want
    assert out["transport"].restart_stalled == (squeeze == "thin")
    assert out["grasp"] == per["grasp"]  # not thin: its grasp is unchanged
    raw = {"lift": {"min_payload_n": 0.1}}  # a wrist that can weigh 15 g
    out = _object_choice(_Ctx(0.02, 0.015), stage_params(raw)[1], raw)
    assert out["lift"].squeeze_advance == 0.25


@pytest.mark.parametrize("stage, reason, again", [
    ("land", "palm tilted 35 deg from the surface", True),
    ("land", "no contact of all fingers within 0.15 m of travel", True),
    ("land", "strain above limit (800 counts)", False),
    ("grasp", "fingers closed without touching the object (missed it)", True),
    ("grasp", "timeout after 25 s", False),
    ("lift", "object not held: wrist feels 0.02 N of 5.89 N expected", True),
    ("release", "object lost before the release", False),
])
def test_which_failures_are_tried_again(stage, reason, again):
    from grasp_hal.control.engine import Outcome
    from grasp_hal.control.primitives.recovery import retryable

    assert retryable(stage, Outcome(False, stage, reason, {})) is again
