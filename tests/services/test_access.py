"""Access control: every process a client of the router, each with its own user
and password, and an ACL. An unauthorised session's command and primitive
query have no effect; an authorised one works; TLS endpoints work."""

from __future__ import annotations

import shutil
import time

import msgpack
import numpy as np
import pytest
import zenoh
from _service_stack import launch

from grasp_hal.hal.messages import decode_state
from grasp_hal.services.client import Client, ServiceError, Unreachable
from grasp_hal.services.secure import write_secure_deployment
from grasp_hal.services.zenoh_config import free_port


@pytest.fixture(scope="module")
def secured(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("secure")
    tls = shutil.which("openssl") is not None
    files = write_secure_deployment(tmp / "deploy", tls=tls)
    extra = ["--listen", f"tls/127.0.0.1:{free_port()}"] if tls else []
    stack = launch(tmp, "--clock", "lockstep", "--deploy", str(files["deploy"]), *extra)
    yield stack, files, tls
    stack.stop()


def _client(stack, files, who, endpoint=None):
    c = Client(connect=[endpoint or stack.endpoint], config_file=str(files[who]), connect_timeout=10.0)
    stack.clients.append(c)
    return c


def _q(client):
    states = []
    sub = client.session.declare_subscriber(client.keys.state, lambda s: states.append(
        decode_state(s.payload.to_bytes())))
    deadline = time.monotonic() + 5
    while not states and time.monotonic() < deadline:
        time.sleep(0.01)
    sub.undeclare()
    return states[-1]


def test_authorised_operator_runs_a_primitive(secured):
    stack, files, _ = secured
    op = _client(stack, files, "operator")
    reply = op.run("hand", {"inner": [0.9, 0.9, 0.9]}, timeout=30)
    assert reply["success"], reply


def test_unauthorised_command_and_primitive_have_no_effect(secured):
    stack, files, _ = secured
    op = _client(stack, files, "operator")
    obs = _client(stack, files, "observer")
    op.run("hand", {"inner": [0.8, 0.8, 0.8]}, timeout=30)  # driver ACTIVE, controller streaming
    before = _q(obs)  # reading is allowed
    assert before.mode.value == "active"
    refused = 0
    with pytest.raises((Unreachable, ServiceError)):  # the router drops the query: no queryable answers
        obs.run("hand", {"inner": [2.0, 2.0, 2.0]}, timeout=2)
    refused += 1
    # a flood of commands that would throw the arm around, answering the newest states
    pub = obs.session.declare_publisher(obs.keys.command)
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        seq = _q(obs).seq
        cmd = {"v": 1, "seq": seq, "sent_wall": time.time(), "arm": {"tau": [60.0, 90.0, 50.0, 30.0, 12.0, 12.0, 2.0]},
               "hand": {"mode": [1, 1, 1, 1], "value": [2.4, 2.4, 2.4, 3.1], "max_velocity": [2.5] * 4,
                        "max_torque": [1.8] * 4}}
        pub.put(msgpack.packb(cmd))
        refused += 1
    pub.undeclare()
    after = _q(obs)
    assert np.max(np.abs(after.robot.arm.q - before.robot.arm.q)) < 2e-3
    assert np.max(np.abs(after.robot.hand.inner - before.robot.hand.inner)) < 0.02
    status = op.driver_status()
    assert status.get("conflicts", 0) == 0  # no second writer ever reached the driver
    print(f"access: {refused} unauthorised attempts refused, arm moved "
          f"{np.max(np.abs(after.robot.arm.q - before.robot.arm.q)) * 1e3:.3f} mrad")


def test_wrong_password_cannot_connect(secured, tmp_path):
    stack, files, _ = secured
    bad = tmp_path / "bad.json5"
    bad.write_text(files["operator"].read_text().replace('"password": "', '"password": "x'))
    with pytest.raises(Unreachable):
        Client(connect=[stack.endpoint], config_file=str(bad), connect_timeout=1.0)


def test_tls_endpoint(secured):
    stack, files, tls = secured
    if not tls:
        pytest.skip("openssl not installed: no certificates for the TLS test")
    ep = next(e for e in stack.ready["endpoints"] if e.startswith("tls/"))
    op = _client(stack, files, "operator", endpoint=ep)
    assert op.health()["robot"] == "wam0"


def test_commands_with_the_controllers_credentials_do_reach_the_driver(secured):
    """The check above can fail: the same flood with the controller's user gets through."""
    stack, files, _ = secured
    ctl = _client(stack, files, "controller")
    op = _client(stack, files, "operator")
    op.run("hand", {"inner": [0.8, 0.8, 0.8]}, timeout=30)
    before = op.driver_status()
    pub = ctl.session.declare_publisher(ctl.keys.command)
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        seq = _q(ctl).seq
        cmd = {"v": 1, "seq": seq, "sent_wall": time.time(), "arm": {"tau": [0.0] * 7},
               "hand": {"mode": [1, 1, 1, 1], "value": [0.8, 0.8, 0.8, 1.0], "max_velocity": [2.5] * 4,
                        "max_torque": [1.8] * 4}}
        pub.put(msgpack.packb(cmd))
    pub.undeclare()
    after = op.driver_status()
    assert after["received"] - before["received"] > 10
    op.hold("test done")


def test_the_controller_cannot_ask_the_simulator_for_the_truth(secured):
    """With the controller's credentials every `sim/*` key (the true pose, a reset, a
    fault, a video) goes unanswered; the operator's get answers."""
    stack, files, _ = secured
    ctl = _client(stack, files, "controller")
    op = _client(stack, files, "operator")
    op.reset(object="hammer", seed=1)
    assert "pos" in op.object_pose()
    for key in (ctl.keys.sim_object_pose, ctl.keys.sim_reset, ctl.keys.sim_fault, ctl.keys.sim_video):
        with pytest.raises((Unreachable, ServiceError)):
            ctl.query(key, {}, timeout=2.0)


def test_the_controller_cannot_answer_for_the_simulator(secured):
    """A queryable the controller declares on `sim/object_pose` never answers the
    evaluator: every reply the operator gets is the driver's."""
    stack, files, _ = secured
    ctl = _client(stack, files, "controller")
    op = _client(stack, files, "operator")
    op.reset(object="hammer", seed=1)
    fake = msgpack.packb({"pos": [9.0, 9.0, 9.0], "quat": [1.0, 0.0, 0.0, 0.0]})
    called = []

    def spoof(query):
        called.append(True)
        query.reply(query.key_expr, fake)

    q = ctl.session.declare_queryable(ctl.keys.sim_object_pose, spoof)
    try:
        time.sleep(0.5)
        replies = list(op.session.get(op.keys.sim_object_pose, target=zenoh.QueryTarget.ALL, timeout=3.0))
        oks = [r.ok.payload.to_bytes() for r in replies if r.ok is not None]
        assert oks and fake not in oks
        assert not called
    finally:
        q.undeclare()
