"""Wire messages: round trips, schema version, and errors that name the field."""

import math

import msgpack
import numpy as np
import pytest

from grasp_hal.hal.arm import ArmCommand, ArmState
from grasp_hal.hal.driver import RobotState
from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.force_torque import Wrench
from grasp_hal.hal.hand import HandCommand, HandState
from grasp_hal.hal.messages import (
    SCHEMA_VERSION,
    CommandMsg,
    Mode,
    StateMsg,
    decode_command,
    decode_reply,
    decode_request,
    decode_state,
    encode_command,
    encode_reply,
    encode_state,
)
from grasp_hal.hal.strain import StrainReading


def _state():
    return RobotState(
        t=1.25,
        arm=ArmState(q=np.linspace(-1, 1, 7), dq=np.zeros(7), tau=np.ones(7)),
        hand=HandState(inner=np.array([0.1, 0.2, 0.3]), outer=np.array([0.03, 0.06, 0.1]), spread=0.5),
        strain=StrainReading(raw=(2048, 2000, 2100)),
        ft=Wrench(force=np.array([0.0, 0.1, -10.7]), torque=np.zeros(3)),
    )


def test_state_round_trip():
    msg = StateMsg(seq=7, mode=Mode.HOLD, robot=_state(), reason="watchdog", cmd_seq=6, missed=2)
    back = decode_state(encode_state(msg))
    assert back.seq == 7 and back.mode is Mode.HOLD and back.reason == "watchdog"
    np.testing.assert_array_equal(back.robot.arm.q, msg.robot.arm.q)
    assert back.robot.strain.raw == (2048, 2000, 2100)


def test_command_round_trip():
    cmd = CommandMsg(seq=3, arm=ArmCommand(tau=np.arange(7.0)), hand=HandCommand.hold(_state().hand))
    back = decode_command(encode_command(cmd))
    np.testing.assert_array_equal(back.arm.tau, np.arange(7.0))
    assert back.hand.mode == cmd.hand.mode


def _cmd_dict():
    return msgpack.unpackb(encode_command(CommandMsg(seq=1, arm=ArmCommand(tau=np.zeros(7)),
                                                     hand=HandCommand.hold(_state().hand))))


@pytest.mark.parametrize("mutate,field", [
    (lambda d: d["arm"].update(tau=[0.0] * 6), "command.arm.tau"),
    (lambda d: d["arm"].update(tau=[0.0] * 6 + [math.nan]), "command.arm.tau[6]"),
    (lambda d: d["arm"].update(tau=[0.0] * 6 + ["x"]), "command.arm.tau[6]"),
    (lambda d: d.pop("seq"), "command.seq"),
    (lambda d: d.update(v=SCHEMA_VERSION + 1), "command.v"),
    (lambda d: d["hand"].update(mode=[1, 1, 1, 9]), "command.hand.mode[3]"),
    (lambda d: d["hand"].update(max_torque=[1.0, 1.0, 1.0, -1.0]), "command.hand.max_torque"),
    (lambda d: d.update(arm=[1, 2]), "command.arm"),
])
def test_bad_command_names_the_field(mutate, field):
    d = _cmd_dict()
    mutate(d)
    with pytest.raises(MessageError) as err:
        decode_command(msgpack.packb(d))
    assert field in str(err.value)


def test_garbage_is_a_clear_error():
    with pytest.raises(MessageError, match="not a msgpack message"):
        decode_state(b"\xc1\xc1\xc1")
    with pytest.raises(MessageError, match="expected a map"):
        decode_command(msgpack.packb([1, 2, 3]))


def test_json_requests_get_json_replies_and_nan_is_refused():
    req, as_json = decode_request(b'{"params": {"omega": 0.1}}', "primitive/land")
    assert as_json and req == {"params": {"omega": 0.1}}
    assert encode_reply({"ok": True, "x": np.float64(1.5)}, as_json=True) == b'{"ok": true, "x": 1.5}'
    with pytest.raises(MessageError, match="non-finite"):
        decode_request(b'{"params": {"omega": NaN}}', "primitive/land")
    req, as_json = decode_request(msgpack.packb({"a": 1}), "x")
    assert not as_json and req == {"a": 1}
    assert decode_reply(encode_reply({"ok": False}, as_json=False)) == {"ok": False}


def test_wrong_length_hand_fields_are_message_errors():
    """A HAL type refusing a field surfaces as a field-named MessageError, so the
    controller counts the state as bad instead of crashing on a TypeError."""
    from grasp_hal.sim_driver.driver import SimDriver

    d = SimDriver(object="pen")
    d.configure()
    raw = encode_state(StateMsg(1, Mode.IDLE, d.read()))
    for key, bad in (("strain", [1, 2]), ("status", [0]), ("breakaway", [True])):
        m = msgpack.unpackb(raw)
        m["hand"][key] = bad
        with pytest.raises(MessageError, match=key):
            decode_state(msgpack.packb(m))
