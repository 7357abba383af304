"""Bad input refused: property-based fuzzing of every queryable and of the
command topic of one real stack (hypothesis).

Payloads: random bytes, random msgpack and JSON values of every type (NaN,
infinities, huge integers, deep nesting, non-string keys), requests of the
right shape with one field mistyped, non-finite or out of range, and a few
larger than the 1 MiB message limit. Every query must get one reply: an error
`{"ok": false, "code", "message"}`, or `{"ok": true, ...}` when the payload
happens to be valid (a primitive request that could be valid is always given a
bad parameter, so no goal ever runs). Afterwards: the same pids, every
liveliness token, no restart, no torque beyond the limits, no command taken
from the fuzzer, and the arm within 1 mrad of where it started.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Iterator

import msgpack
import numpy as np
import pytest
import zenoh
from _reliability import StateLog, figure
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from grasp_hal.control.primitives.baseline import BaselineParams
from grasp_hal.control.primitives.grasping import GraspParams
from grasp_hal.control.primitives.landing import LandParams
from grasp_hal.control.primitives.launching import LaunchParams
from grasp_hal.control.primitives.moves import HandParams, MoveParams
from grasp_hal.control.primitives.pick_place import PickPlaceParams
from grasp_hal.control.primitives.release import ReleaseParams
from grasp_hal.control.primitives.transport import LiftParams, TransportParams
from grasp_hal.hal.arm import WAM7_LIMITS
from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.messages import MAX_MESSAGE_BYTES, decode_command, decode_request
from grasp_hal.services.zenoh_config import ZenohConfig, open_session

ROBOT = "grasp/wam0"
PARAMS = {
    "move": MoveParams,
    "hand": HandParams,
    "launch": LaunchParams,
    "land": LandParams,
    "grasp": GraspParams,
    "lift": LiftParams,
    "transport": TransportParams,
    "release": ReleaseParams,
    "pick_and_place": PickPlaceParams,
    "baseline_pick_and_place": BaselineParams,
}
GOAL_KEYS = {"params", "perceived", "surface"}
SETTINGS = dict(
    deadline=None,
    database=None,
    phases=[Phase.explicit, Phase.generate, Phase.shrink],
    suppress_health_check=list(HealthCheck),
)

# ------------------------------------------------------------------ payloads

NAMES = st.text("abcdefghijklmnopqrstuvwxyz0123456789_-", min_size=1, max_size=20)
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0]),
)
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    FLOATS,
    st.text(max_size=40),
    st.binary(max_size=40),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6),
        st.dictionaries(st.one_of(st.text(max_size=12), st.integers(-5, 5)), inner, max_size=6),
    ),
    max_leaves=24,
)
MAPS = st.dictionaries(st.text(max_size=16), VALUES, max_size=6)


def _encode(obj, how: str) -> bytes:  # noqa: ANN001
    if how == "msgpack":
        try:
            return msgpack.packb(obj, use_bin_type=True)
        except (TypeError, ValueError, OverflowError):
            how = "json"
    # JSON as a generic client sends it: NaN/Infinity tokens, bytes as text
    return json.dumps(obj, default=repr, allow_nan=True).encode()


def _json_keys(obj):  # noqa: ANN001, ANN202
    if isinstance(obj, dict):
        return {str(k): _json_keys(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_json_keys(v) for v in obj]
    return obj


@st.composite
def payloads(draw, valid_shape=None) -> bytes:  # noqa: ANN001
    """Bytes of a request: junk, a random value, or a near-valid map."""
    how = draw(st.sampled_from(["msgpack", "json"]))
    kind = draw(st.sampled_from(["junk", "value", "map", "near"] if valid_shape is not None else
                                ["junk", "value", "map"]))
    if kind == "junk":
        return draw(st.one_of(
            st.binary(max_size=300),
            st.sampled_from([b"", b"{", b"[", b"null", b"\xc1", b"\x80", b"{}", b"NaN",
                             b'{"a": NaN}', b'{"a": Infinity}', b"\xff" * 64,
                             b"[" * 5000 + b"]" * 5000, b"\x91" * 4000]),
        ))
    if kind == "value":
        return _encode(draw(VALUES), how)
    if kind == "map":
        return _encode(draw(MAPS), how)
    base = dict(draw(valid_shape))
    return _encode(base if how == "msgpack" else _json_keys(base), how)


BAD_NUMBERS = [math.nan, math.inf, -math.inf, "1.0", None, True, [1.0], {}, 1e300, -1e300]


@st.composite
def bad_params(draw, name: str) -> dict:  # noqa: ANN001
    """A params map with at least one field that the primitive must refuse."""
    fields = {f.name: f for f in dataclasses.fields(PARAMS[name])}
    out = {}
    for fname in draw(st.lists(st.sampled_from(sorted(fields)), min_size=0, max_size=3)):
        out[fname] = draw(VALUES)  # anything: right or wrong
    f = fields[draw(st.sampled_from(sorted(fields)))]
    md = f.metadata
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    if md.get("choices"):
        bad = draw(st.one_of(st.sampled_from(["", "nope", None, 1, ["pinch"]]),
                             st.text(max_size=8).filter(lambda s: s not in md["choices"])))
    elif isinstance(default, bool):
        bad = draw(st.sampled_from([0, 1, "true", None, [], 1.0]))
    elif isinstance(default, tuple) or md.get("size"):
        n = md.get("size") or len(default)
        good = [0.0] * n
        bad = draw(st.sampled_from([
            good[:-1], good + [0.0], "xyz", 5, None,
            [math.nan] + good[1:], [math.inf] + good[1:], [1e300] * n, [True] * n,
            [str(x) for x in good],
        ]))
    else:
        bad = draw(st.sampled_from(BAD_NUMBERS))
    if draw(st.booleans()):
        out[f.name] = bad
    else:
        out[draw(st.sampled_from(["__fuzz__", "", "speed ", "PARAMS"]))] = bad
    return out


@st.composite
def primitive_requests(draw) -> tuple[str, bytes, bool]:
    """(primitive name, payload, sure to be refused)."""
    name = draw(st.one_of(st.sampled_from(sorted(PARAMS)), NAMES))
    if name not in PARAMS:
        return name, draw(payloads()), True  # unknown_primitive
    shape = st.fixed_dictionaries(
        {"params": bad_params(name)},
        optional={"perceived": VALUES, "surface": VALUES},
    )
    raw = draw(payloads(valid_shape=shape))
    try:
        req, as_json = decode_request(raw, "fuzz")
    except MessageError:
        return name, raw, True
    if set(req) <= GOAL_KEYS:  # could be valid: make sure a parameter is wrong
        req = {**req, "params": draw(bad_params(name))}
        raw = _encode(_json_keys(req) if as_json else req, "json" if as_json else "msgpack")
    return name, raw, True


def _shape(**fields) -> st.SearchStrategy:  # noqa: ANN003
    """A map of the right keys; each value drawn from its strategy or any VALUES."""
    return st.fixed_dictionaries({}, optional={k: st.one_of(v, VALUES) for k, v in fields.items()})


RESET_SHAPE = _shape(
    object=st.one_of(st.sampled_from(["hammer", "maglite", "no_such", "", "../etc/passwd"]),
                     MAPS),
    seed=st.one_of(st.integers(-10, 2**40), FLOATS),
    perception_error=st.dictionaries(
        st.sampled_from(["position_m", "orientation_deg", "surface_height_m", "x"]),
        st.lists(FLOATS, max_size=3), max_size=3),
    position=st.lists(FLOATS, max_size=3),
    yaw=FLOATS,
)
FAULT_SHAPE = _shape(
    name=st.sampled_from(["strain_saturated", "strain_frozen", "ft_frozen", "ft_nan",
                          "finger_stuck", "melt", ""]),
    value=st.one_of(st.none(), st.booleans(), st.integers(-5, 8), FLOATS),
)
FLAG_SHAPE = _shape(release=st.booleans(), reason=st.text(max_size=300),
                    reset_stats=st.booleans())

# ------------------------------------------------------------------ the rig


class Rig:
    def __init__(self, stack) -> None:  # noqa: ANN001
        self.stack = stack
        self.c = stack.client()
        self.session = open_session(ZenohConfig(mode="client", connect=(stack.endpoint,)))
        self.log = StateLog(self.session)
        self.count = {"queries": 0, "commands": 0, "errors": 0, "ok": 0}  # errors, ok: replies
        self.pids = {n: p["pid"] for n, p in self.c.health()["processes"].items()}
        self.sent: list[tuple[float, str, bytes]] = []  # (when, key, payload) of each query

    def close(self) -> None:
        self.log.close()
        self.session.close()

    def ask(self, key: str, payload: bytes, must_fail: bool) -> dict:
        """The first reply's body; `self.bodies` has every reply's (estop has two)."""
        replies = list(self.session.get(
            key, payload=payload, timeout=5.0, consolidation=zenoh.ConsolidationMode.NONE))
        self.count["queries"] += 1
        self.sent.append((time.monotonic(), key, payload[:300]))
        assert replies, f"no reply at all on {key} for {payload[:80]!r}"
        self.bodies = [self._check(key, payload, r, must_fail) for r in replies]
        return self.bodies[0]

    def _check(self, key: str, payload: bytes, r, must_fail: bool) -> dict:  # noqa: ANN001
        ok = r.ok is not None
        body_raw = (r.ok if ok else r.err).payload.to_bytes()
        assert body_raw != b"Timeout", f"{key} timed out for {payload[:80]!r}"
        try:
            body = json.loads(body_raw) if body_raw[:1] == b"{" else msgpack.unpackb(body_raw)
        except Exception as exc:  # noqa: BLE001
            raise AssertionError(f"{key}: undecodable reply {body_raw[:120]!r} ({exc})") from None
        assert isinstance(body, dict) and body.get("ok") is ok, (key, payload[:80], body)
        if ok:
            self.count["ok"] += 1
            assert not must_fail, f"{key} accepted {payload[:200]!r}: {body}"
        else:
            self.count["errors"] += 1
            assert isinstance(body.get("code"), str) and body["code"], body
            assert isinstance(body.get("message"), str) and body["message"], body
            assert body["code"] != "internal", (key, payload[:200], body)  # no handler crashed
        return body

    def check_alive(self) -> None:
        h = self.c.health()
        assert {n: p["pid"] for n, p in h["processes"].items()} == self.pids, h
        assert all(p["running"] and p["alive"] for p in h["processes"].values()), h
        assert h["processes"]["controller"]["restarts"] == 0, h
        assert self.c.alive() == {"driver", "controller", "supervisor"}


@pytest.fixture(scope="module")
def rig(lockstep_stack) -> Iterator[Rig]:
    r = Rig(lockstep_stack)
    r.c.reset(object="hammer", seed=0)
    r.q0 = r.c.wait_state(lambda s: True).robot.arm.q.copy()
    r.status0 = r.c.driver_status()
    yield r
    r.close()


def _oversized(rig: Rig, key: str) -> None:
    big = b"{" + b" " * (MAX_MESSAGE_BYTES + 10) + b"}"
    rig.ask(key, big, must_fail=True)
    rig.ask(key, msgpack.packb({"params": {"x": "y" * (MAX_MESSAGE_BYTES + 10)}}), must_fail=True)


# ------------------------------------------------------------------ the tests


def test_fuzz_primitives(rig):
    @settings(max_examples=650, **SETTINGS)
    @given(primitive_requests())
    def run(case):  # noqa: ANN001
        name, raw, must_fail = case
        rig.ask(f"{ROBOT}/primitive/{name}", raw, must_fail)

    run()
    _oversized(rig, f"{ROBOT}/primitive/hand")
    assert not rig.c.controller_status()["busy"]
    rig.check_alive()


READ_ONLY = ["health", "perception", "driver/perception", "driver/status", "controller/status",
             "sim/object_pose", "cancel"]


def test_fuzz_status_and_read_only_queryables(rig):
    @settings(max_examples=700, **SETTINGS)
    @given(st.one_of(st.sampled_from(READ_ONLY), NAMES.map(lambda n: f"series/{n}")),
           payloads(valid_shape=FLAG_SHAPE))
    def run(key, raw):  # noqa: ANN001
        rig.ask(f"{ROBOT}/{key}", raw, must_fail=key.startswith("series/"))

    run()
    for key in READ_ONLY:
        _oversized(rig, f"{ROBOT}/{key}")
    rig.check_alive()


def test_fuzz_arm_hold_reset_and_fault(rig):
    shapes = {"arm": FLAG_SHAPE, "hold": FLAG_SHAPE, "sim/reset": RESET_SHAPE,
              "sim/fault": FAULT_SHAPE}

    @settings(max_examples=500, **SETTINGS)
    @given(st.sampled_from(sorted(shapes)).flatmap(
        lambda k: st.tuples(st.just(k), payloads(valid_shape=shapes[k]))))
    def run(case):  # noqa: ANN001
        key, raw = case
        rig.ask(f"{ROBOT}/{key}", raw, must_fail=False)

    try:
        run()
        for key in shapes:
            _oversized(rig, f"{ROBOT}/{key}")
    finally:
        for name in ("strain_saturated", "strain_frozen", "ft_frozen", "ft_nan", "finger_stuck"):
            rig.c.fault(name, None)
    rig.check_alive()
    rig.c.reset(object="hammer", seed=0)  # whatever a fuzzed reset placed, back to the trial
    assert rig.c.driver_status()["mode"] == "idle"


def test_fuzz_estop_always_stops(rig):
    @settings(max_examples=150, **SETTINGS)
    @given(payloads(valid_shape=FLAG_SHAPE))
    def run(raw):  # noqa: ANN001
        rig.ask(f"{ROBOT}/estop", raw, must_fail=False)
        by = {b.get("by"): b for b in rig.bodies}
        assert set(by) == {"driver", "supervisor"}, rig.bodies  # both heard it
        body = by["driver"]
        if not body["ok"]:  # a malformed e-stop request still stops
            assert body["code"] == "bad_request" and body.get("mode") == "estop", body
        else:
            assert body["mode"] in ("estop", "idle"), body  # or a valid release
        if body.get("mode") == "idle":
            rig.c.estop(reason="fuzz: latch again")

    run()
    assert rig.c.driver_status()["mode"] == "estop"
    rig.c.estop(release=True)
    rig.check_alive()


def _command_shape() -> st.SearchStrategy:
    vec = lambda n: st.one_of(  # noqa: E731
        st.lists(st.floats(-1e3, 1e3), min_size=n, max_size=n),
        st.lists(FLOATS, min_size=n, max_size=n),
        st.lists(FLOATS, max_size=n + 2),
        VALUES,
    )
    return st.fixed_dictionaries(
        {
            "v": st.one_of(st.just(1), VALUES),
            "seq": st.one_of(st.integers(-5, 2**63 - 1), VALUES),
            "arm": st.one_of(st.fixed_dictionaries({"tau": vec(7)}), VALUES),
            "hand": st.one_of(
                st.fixed_dictionaries({
                    "mode": st.one_of(st.lists(st.integers(-2, 6), min_size=4, max_size=4), VALUES),
                    "value": vec(4), "max_velocity": vec(4), "max_torque": vec(4),
                }),
                VALUES,
            ),
        },
        optional={"sent_wall": FLOATS, "extra": st.one_of(st.just({"tare": True}), VALUES)},
    )


def test_fuzz_command_topic_while_armed(rig):
    rig.c.arm()
    before = rig.c.driver_status()
    pub = rig.session.declare_publisher(f"{ROBOT}/command")
    time.sleep(0.2)
    sent = {"future": 0}

    @settings(max_examples=700, **SETTINGS)
    @given(payloads(valid_shape=_command_shape()))
    def run(raw):  # noqa: ANN001
        try:
            cmd = decode_command(raw)
        except MessageError:
            cmd = None
        if cmd is not None:  # a valid command: it must answer no state ever published
            d = msgpack.unpackb(raw) if raw[:1] != b"{" else json.loads(raw)
            d["seq"] = rig.log.latest().state.seq + 10**6 + cmd.seq % 1000
            raw = msgpack.packb(d)
            sent["future"] += 1
        pub.put(raw)
        rig.count["commands"] += 1
        if rig.count["commands"] % 20 == 0:
            time.sleep(0.002)  # let the loop drain (more than 32 in a tick is a flood: dropped)

    run()
    pub.put(b"\x00" * (MAX_MESSAGE_BYTES + 10))
    rig.count["commands"] += 1
    pub.undeclare()
    time.sleep(0.3)
    after = rig.c.driver_status()
    assert after["mode"] == "active", after["reason"]
    assert after["conflicts"] == before["conflicts"] == 0  # no fuzzed command was taken
    assert after["clamped"] == before["clamped"]
    assert after["future"] >= before["future"] + sent["future"]
    assert after["dropped"] > before["dropped"]
    rig.check_alive()
    rig.c.hold("fuzz done")


def test_zz_after_the_fuzz_nothing_moved(rig):
    states = rig.log.snapshot()
    q = np.array([s.state.robot.arm.q for s in states[::3]])
    tau = np.array([s.state.robot.arm.tau for s in states[::3]])
    drift = float(np.max(np.abs(q - rig.q0)))
    moved = [s for s in states if np.max(np.abs(s.state.robot.arm.q - rig.q0)) > 1e-3]
    if moved:  # what was sent just before the arm first moved
        last = [x for x in rig.sent if x[0] <= moved[0].at][-5:]
        print("first moved:", moved[0].state.mode, moved[0].state.reason, last)
    over = float(np.max(np.abs(tau) - WAM7_LIMITS.torque))
    total = rig.count["queries"] + rig.count["commands"]
    status = rig.c.driver_status()
    figure(
        "payloads fuzzed",
        f"{total} ({rig.count['queries']} queries: {rig.count['errors']} error replies, "
        f"{rig.count['ok']} ok replies (estop has two); {rig.count['commands']} commands: "
        f"{status['dropped']} dropped, {status['future']} refused as future), "
        f"0 crashes, 0 restarts, 0 timeouts",
        "hypothesis, every queryable and the command topic",
    )
    figure(
        "arm during the fuzz",
        f"joint drift {drift * 1e3:.3f} mrad, torque max {over:+.3f} N m vs the limits, "
        f"{status['conflicts']} fuzzed commands applied",
    )
    rig.check_alive()
    assert total >= 2000, rig.count
    assert drift < 1e-3, drift
    assert over <= 1e-6, over
