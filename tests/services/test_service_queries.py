"""Remote primitives, JSON clients, busy goals and bad input, on one shared real stack."""

from __future__ import annotations

import json
import math
import threading
import time

import msgpack
import numpy as np
import pytest
import zenoh

from grasp_hal.hal.messages import Mode
from grasp_hal.services.client import ServiceError
from grasp_hal.services.zenoh_config import ZenohConfig, open_session

REPLY_FIELDS = {"ok", "success", "stage", "reason", "metrics", "duration_s", "goal_id"}
#: Slow fingers: the goal runs long enough to be refused a second time and cancelled.
# a close that takes seconds of robot time (at 0.05 rad/s the sim's puck would call the
# slow start a stall: under 4 mrad of progress in its 100 ms window)
SLOW_HAND = {"inner": [2.0, 2.0, 2.0], "speed": 0.2, "timeout_s": 60.0}


def _raw_get(session: zenoh.Session, key: str, payload: bytes | None, timeout: float = 5.0):
    replies = list(session.get(key, payload=payload, timeout=timeout))
    assert replies, f"no reply on {key}"
    r = replies[0]
    if r.ok is not None:
        return True, r.ok.payload.to_bytes()
    return False, r.err.payload.to_bytes()


@pytest.fixture(scope="module")
def plain_session(stack):
    """A bare Zenoh client session, as any user's program would open."""
    with open_session(ZenohConfig(mode="client", connect=(stack.endpoint,))) as s:
        yield s


def _settle(c) -> None:
    """Leave the driver armed and no goal running (tests share the stack)."""
    c.cancel()
    deadline = time.monotonic() + 10
    while c.controller_status()["busy"] and time.monotonic() < deadline:
        time.sleep(0.05)
    st = c.driver_status()
    if st["mode"] == "estop":
        c.estop(release=True)
    if c.driver_status()["mode"] != "active":
        c.arm()


def test_remote_primitive_returns_a_reply(stack):
    c = stack.client()
    reply = c.run("hand", params={"inner": [1.0, 1.0, 1.0]}, timeout=60)
    assert REPLY_FIELDS <= set(reply), reply
    assert reply["ok"] is True and reply["success"] is True, reply
    assert reply["stage"] == "hand"
    assert reply["duration_s"] > 0
    np.testing.assert_allclose(reply["metrics"]["inner"], [1.0] * 3, atol=0.05)
    # the goal's time series is served afterwards
    series = c.series(reply["goal_id"])
    assert series["goal_id"] == reply["goal_id"] and isinstance(series["series"], dict)
    # the driver was armed by the controller for the goal and stays ACTIVE
    assert c.wait_state(lambda s: True).mode == Mode.ACTIVE


def test_json_request_from_a_plain_session_gets_a_json_reply(stack, plain_session):
    key = "grasp/wam0/primitive/hand"
    ok, body = _raw_get(plain_session, key, b'{"params": {"inner": [0.8, 0.8, 0.8]}}', timeout=60)
    reply = json.loads(body)  # JSON text, not msgpack
    assert ok and reply["ok"] is True and reply["success"] is True, reply
    assert REPLY_FIELDS <= set(reply)
    # an error is JSON too, and names the field
    ok, body = _raw_get(plain_session, key, b'{"params": {"speed": 99}}')
    err = json.loads(body)
    assert not ok and err["code"] == "bad_request" and "speed" in err["message"], err
    # the supervisor's health answers JSON as well
    ok, body = _raw_get(plain_session, "grasp/wam0/health", b"{}")
    assert ok and json.loads(body)["processes"]["driver"]["alive"] is True
    # no payload at all (`zenoh get -s grasp/wam0/health`): JSON too, with its encoding
    for key in ("grasp/wam0/health", "grasp/wam0/driver/status", "grasp/wam0/controller/status"):
        (r,) = list(plain_session.get(key, timeout=5.0))
        assert r.ok is not None and str(r.ok.encoding).startswith("application/json"), (key, r.ok.encoding)
        assert json.loads(r.ok.payload.to_bytes())["ok"] is True


def test_a_second_goal_is_refused_with_busy(stack):
    c = stack.client()
    _settle(c)
    first: dict = {}

    def run_first() -> None:
        with stack.client() as c1:
            try:
                first["reply"] = c1.run("hand", params=SLOW_HAND, timeout=60)
            except ServiceError as exc:
                first["error"] = exc

    t = threading.Thread(target=run_first)
    t.start()
    deadline = time.monotonic() + 10
    while not c.controller_status()["busy"]:
        assert time.monotonic() < deadline, "the first goal never started"
        time.sleep(0.02)
    t0 = time.monotonic()
    with pytest.raises(ServiceError) as exc:
        c.run("hand", params={"inner": [1.0, 1.0, 1.0]}, timeout=10)
    assert exc.value.code == "busy", exc.value.body
    assert "hand" in exc.value.message
    assert time.monotonic() - t0 < 1.0  # refused at once, not queued
    assert c.cancel()["cancelled"] is True
    t.join(20)
    assert "reply" in first, first
    assert first["reply"]["success"] is False and first["reply"]["stage"] == "cancelled"


# ------------------------------------------------------------------ bad input

MALFORMED = b"\xc1\xff\x00garbage"  # not msgpack (0xc1 is never used), not JSON
BAD_REQUESTS = {
    # key suffix: requests of the wrong shape for it
    "primitive/hand": [
        {"params": {"inner": "wide"}},
        {"params": {"speed": -1}},
        {"bogus": 1},
        [1, 2],
    ],
    "cancel": [{"reason": 3}, {"x": 1}],
    "series/nosuchgoal": [{}],
    "perception": [{"x": 1}],
    "arm": [{"release": "yes"}, {"x": 1}],
    "hold": [{"reason": 5}, {"x": 1}],
    "sim/reset": [
        {"object": "no_such_object"},
        {"seed": "one"},
        {"seed": -4},
        {"object": 12},
        {"perception_error": {"position_m": [0.5, 0.1]}},
        {"position": [1, "a"]},
    ],
    "sim/fault": [{"name": "melt"}, {"name": "ft_nan", "value": 1.5}, {"x": 1}],
    "sim/object_pose": [{"x": 1}],
    "driver/status": [{"reset_stats": "no"}],
    "driver/perception": [{"x": 1}],
    "perceive": [{"x": 1}, {"at_seq": -1}, {"at_seq": "now"}],
    "controller/status": [{"reset_stats": 1}],
    "health": [{"x": 1}],
}


def _error_body(ok: bool, body: bytes, as_json: bool) -> dict:
    assert not ok, body[:300]
    return json.loads(body) if as_json else msgpack.unpackb(body)


def test_bad_input_to_every_queryable_gets_an_error_and_nothing_dies(stack, plain_session):
    c = stack.client()
    _settle(c)
    pids = {n: p["pid"] for n, p in c.health()["processes"].items()}
    for suffix, requests in BAD_REQUESTS.items():
        key = f"grasp/wam0/{suffix}"
        ok, body = _raw_get(plain_session, key, MALFORMED)
        err = msgpack.unpackb(body) if body[:1] != b"{" else json.loads(body)
        assert not ok and err["code"] in ("bad_request", "not_found"), (key, err)
        ok, body = _raw_get(plain_session, key, b'{"seed": NaN, "params": {"speed": NaN}}')
        err = _error_body(ok, body, as_json=True)
        assert err["code"] in ("bad_request", "not_found") and err["message"], (key, err)
        for req in requests:
            for as_json in (False, True):
                payload = json.dumps(req).encode() if as_json else msgpack.packb(req)
                ok, body = _raw_get(plain_session, key, payload)
                err = _error_body(ok, body, as_json)
                assert err["ok"] is False and err["code"] and err["message"], (key, req, err)
    ok, body = _raw_get(plain_session, "grasp/wam0/primitive/no_such_primitive", b"{}")
    err = _error_body(ok, body, as_json=True)
    assert err["code"] == "unknown_primitive" and "pick_and_place" in err["message"]
    ok, body = _raw_get(plain_session, "grasp/wam0/sim/reset", b'{"object": "no_such_object"}')
    err = _error_body(ok, body, as_json=True)
    assert "no_such_object" in err["message"] and "hammer" in err["message"]  # lists what exists
    # nothing died, nothing restarted
    health = c.health()
    assert {n: p["pid"] for n, p in health["processes"].items()} == pids
    assert all(p["running"] and p["alive"] for p in health["processes"].values()), health
    assert health["processes"]["controller"]["restarts"] == 0


def test_a_malformed_estop_request_still_stops(stack, plain_session):
    c = stack.client()
    _settle(c)
    ok, body = _raw_get(plain_session, "grasp/wam0/estop", b'{"release": "please"}')
    err = json.loads(body)
    assert not ok and err["code"] == "bad_request" and "fails safe" in err["message"]
    assert c.wait_state(lambda s: s.mode == Mode.ESTOP, timeout=5).mode == Mode.ESTOP
    with pytest.raises(ServiceError) as exc:
        c.arm()
    assert exc.value.code == "estop"
    assert any(r.get("by") == "driver" and r["mode"] == "idle" for r in c.estop(release=True))
    assert c.arm()["mode"] == "active"


def test_a_nan_command_is_dropped_and_the_arm_does_not_move(stack, plain_session):
    c = stack.client()
    _settle(c)
    before = c.driver_status()
    s0 = c.wait_state(lambda s: s.mode == Mode.ACTIVE)
    nan_cmd = {
        "v": 1,
        "seq": s0.seq,
        "sent_wall": 0.0,
        "arm": {"tau": [math.nan, 80.0, -60.0, 30.0, 12.0, -12.0, 2.0]},
        "hand": {
            "mode": [3, 3, 3, 3],
            "value": [1.8, 1.8, 1.8, 1.0],
            "max_velocity": [2.5] * 4,
            "max_torque": [1.8, 1.8, 1.8, 1.0],
        },
    }
    pub = plain_session.declare_publisher("grasp/wam0/command")
    for _ in range(20):
        latest = c.wait_state(lambda s: True)
        nan_cmd["seq"] = latest.seq
        pub.put(msgpack.packb(nan_cmd))
        time.sleep(0.01)
    pub.undeclare()
    time.sleep(0.3)
    after = c.driver_status()
    s1 = c.wait_state(lambda s: True)
    assert after["dropped"] >= before["dropped"] + 15, (before["dropped"], after["dropped"])
    assert "must be finite" in after["last_drop"]
    assert s1.mode == Mode.ACTIVE, s1.reason
    assert np.max(np.abs(s1.robot.arm.q - s0.robot.arm.q)) < 2e-3
    assert np.max(np.abs(s1.robot.hand.inner - s0.robot.hand.inner)) < 2e-2  # no finger closed


def test_reset_publishes_only_the_perceived_scene(stack):
    c = stack.client()
    _settle(c)
    got: list[dict] = []
    sub = c.subscribe("perception", lambda s: got.append(msgpack.unpackb(s.payload.to_bytes())))
    time.sleep(0.2)
    trial = c.reset(object="hammer", seed=7, perception_error={"position_m": [0.01, 0.01]})
    deadline = time.monotonic() + 5
    while not got and time.monotonic() < deadline:
        time.sleep(0.02)
    sub.undeclare()
    assert trial["mode"] == "idle" and trial["object"] == "hammer"
    assert got, "no perception message"
    msg = got[0]
    assert set(msg) == {"perceived", "surface", "spec", "object", "frame"}  # never the true pose
    assert msg["perceived"] == trial["perceived"] and msg["object"] == "hammer"
    err = np.linalg.norm(np.array(trial["perceived"]["pos"]) - np.array(trial["true"]["pos"]))
    assert err == pytest.approx(0.01, abs=1e-6)
    # the controller holds that scene (its topic message may arrive after the
    # reset's reply); the true pose is only on sim/object_pose
    _held(c, trial)
    pose = c.object_pose()
    np.testing.assert_allclose(pose["pos"], trial["true"]["pos"], atol=1e-3)
    assert c.wait_state(lambda s: True).mode == Mode.IDLE  # a reset leaves the driver IDLE


def test_perceive_looks_again_with_a_fresh_error_and_never_the_truth(stack):
    c = stack.client()
    _settle(c)
    trial = c.reset(object="maglite", seed=5)
    _held(c, trial)
    looks = [c.query(c.keys.perceive) for _ in range(2)]
    true_p = np.array(trial["true"]["pos"])
    for n, look in enumerate(looks, 1):
        assert "true" not in look and look["object"] == "maglite" and look["look"] == n
        err = np.linalg.norm(np.array(look["perceived"]["pos"]) - true_p)
        assert 0.01 - 1e-3 <= err <= 0.02 + 1e-3  # the object has not moved: the paper's error
    assert looks[0]["perceived"] != trial["perceived"] and looks[1]["perceived"] != trial["perceived"]
    assert looks[0]["perceived"] != looks[1]["perceived"]  # each look its own draw
    assert looks[1]["seq"] >= 0 and looks[1]["late_ticks"] == 0  # no at_seq: of the newest state
    # the latest look is the scene the controller (and a restarted one) holds now
    held = _held(c, looks[1])
    assert "true" not in held
    assert c.query(c.keys.driver_perception)["perceived"] == looks[1]["perceived"]


def _held(c, want: dict, timeout: float = 5.0) -> dict:
    """The controller's scene once it is `want`'s (its topic message may lag)."""
    deadline, held = time.monotonic() + timeout, None
    while held is None or held["perceived"] != want["perceived"]:
        assert time.monotonic() < deadline, f"the controller holds {held}, not {want['perceived']}"
        try:
            held = c.query(c.keys.perception)
        except ServiceError as exc:
            assert exc.code == "no_perception"
        time.sleep(0.02)
    return held


def test_a_goal_without_a_pose_starts_from_the_drivers_latest_scene(stack):
    """A reset's topic message may reach the controller after the client saw the
    reset answered; a goal started then must not run on the scene the controller
    held before. So a goal without a `perceived` pose takes the driver's copy at
    its start: here the controller is handed a stale scene on the topic, and the
    goal's start replaces it with the driver's."""
    c = stack.client()
    _settle(c)
    trial = c.reset(object="pipe", seed=11)
    _held(c, trial)
    stale = dict(c.query(c.keys.perception))
    stale["perceived"] = {"pos": [0.6, 0.1, -0.33], "quat": [1.0, 0.0, 0.0, 0.0]}
    c.session.put(c.keys.perception, msgpack.packb(stale))
    _held(c, stale)
    c.arm()
    reply = c.run("hand", params={"inner": [1.0, 1.0, 1.0]}, timeout=60)
    assert reply["success"], reply
    assert c.query(c.keys.perception)["perceived"] == trial["perceived"]


def test_a_client_that_times_out_cancels_its_goal(stack):
    c = stack.client()
    _settle(c)
    # fingers open first: the slow close then takes 7 s of robot time, whatever an
    # earlier test left them at (the shared stack)
    c.run("hand", params={"inner": [0.5, 0.5, 0.5], "speed": 2.0}, timeout=60)
    with pytest.raises(ServiceError) as exc:
        c.run("hand", params=SLOW_HAND, timeout=0.5)
    assert exc.value.code == "unreachable" and "no reply within 0.5 s" in exc.value.message
    deadline = time.monotonic() + 5
    while c.controller_status()["busy"]:
        assert time.monotonic() < deadline, "the goal kept running"
        time.sleep(0.02)
