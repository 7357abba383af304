"""The simulated wrist F/T and fingertip strain gauges read like the real ones
(robot-facts.md): the F/T has the hand's weight in it until tared and then
reads a held object's weight; the strain gauges are raw 12-bit counts near
2048 unloaded that change by far more than the paper's 50-count contact
threshold when a fingertip is loaded, and the change is the torque about the
distal joint."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from _sim_helpers import ArmHold, PalmImpedance, contacts, cycles, hand_cmd, make_driver

from grasp_hal.hal.hand import BH280_GEOMETRY
from grasp_hal.hal.strain import CONTACT_THRESHOLD, RAW_MAX, RAW_MIN, RAW_UNLOADED
from grasp_hal.robot_model.description import BH280_MASSES
from grasp_hal.robot_model.mjcf import FINGERS
from grasp_hal.sim_driver.driver import READY_HAND, SimDriver
from grasp_hal.sim_driver.objects import library

G = 9.81
SPREAD = READY_HAND[3]


def _mean(d: SimDriver, cycle, n: int, what) -> np.ndarray:
    vals = []
    for _ in range(n):
        cycle()
        vals.append(np.asarray(what(d.read()), dtype=float))
    return np.mean(vals, axis=0)


# ----------------------------------------------------------------- F/T


def test_untared_ft_carries_the_hands_own_weight() -> None:
    d = make_driver(active=False, seed=3)
    for _ in range(cycles(0.3, d)):
        d.cycle()
    f = _mean(d, d.cycle, 50, lambda s: s.ft.force)
    expected = BH280_MASSES.total * G
    assert BH280_MASSES.total == pytest.approx(1.097)
    print(f"untared |f| = {np.linalg.norm(f):.3f} N, hand weight {expected:.3f} N")
    assert np.linalg.norm(f) == pytest.approx(expected, rel=0.05)
    # the force the arm applies to the hand: up, in the world (palm down: -z of the sensor)
    m = d.model
    r = d.data.site_xmat[m.site("wam/ft").id].reshape(3, 3)
    assert (r @ f)[2] > 0.99 * np.linalg.norm(f)


@pytest.mark.parametrize("name", ["hammer", "maglite"])
def test_tared_ft_reads_a_held_objects_weight(name: str) -> None:
    d = make_driver(active=False, object=name, seed=4)
    d.reset_trial(name, seed=4)  # the object rests on the table, far below the hand
    d.activate()
    hold = ArmHold(d)
    d.hand.command(hand_cmd(0.0, SPREAD))  # fingers open, clear of the payload
    hold.run(cycles(0.8, d))  # the fingers' and arm's motion dies out before the tare
    d.ft.tare()
    f0 = _mean(d, hold.cycle, 50, lambda s: s.ft.force)
    assert np.linalg.norm(f0) < 0.1, f"tared reading {f0} should be ~0"
    d.attach_object_to_hand(gap=0.05)  # below the open fingers' bent distal links
    hold.run(cycles(1.4, d))  # the payload's swing on the soft weld and arm dies out
    f1 = _mean(d, hold.cycle, 200, lambda s: s.ft.force)
    held = [c for c in contacts(d) if "object/" in c[0] + c[1]]
    assert not held, f"the payload must hang free: {held}"
    weight = library()[name].total_mass * G
    err = (np.linalg.norm(f1 - f0) - weight) / weight
    print(f"{name}: |df| = {np.linalg.norm(f1 - f0):.3f} N vs m g = {weight:.3f} N "
          f"({err * 100:+.2f} %)")
    assert abs(err) < 0.05
    # the arm holds more up: along -z of the sensor (into the palm) at the palm-down pose
    assert (f1 - f0)[2] < -0.95 * np.linalg.norm(f1 - f0)


# -------------------------------------------------------------- strain


def test_unloaded_strain_is_raw_12_bit_counts_near_mid_range() -> None:
    d = make_driver(active=False, seed=5)
    raws = []
    for _ in range(cycles(0.5, d)):
        d.cycle()
        raw = d.read().strain.raw
        assert all(type(v) is int for v in raw), raw
        assert all(RAW_MIN <= v <= RAW_MAX for v in raw), raw
        raws.append(raw)
    a = np.array(raws)
    print(f"unloaded strain mean {a.mean(axis=0)}, std {a.std(axis=0)}")
    assert np.all(np.abs(a - RAW_UNLOADED) < 100), "unloaded gauges read near 2048"
    assert np.all(a.std(axis=0) < 6) and np.all(a.std(axis=0) > 0.5), "a few counts of noise"


def _distal_contact_torque(d: SimDriver, finger: str) -> float:
    """Torque of the contact forces on a finger's distal link about its distal
    joint axis (closing positive) [N m], from MuJoCo's contact forces."""
    m, data = d.model, d.data
    body = m.body(f"hand/{finger}/distal").id
    jnt = m.joint(f"hand/{finger}/distal").id
    anchor, axis = data.xanchor[jnt], data.xaxis[jnt]
    total = 0.0
    for i, c in enumerate(data.contact[: data.ncon]):
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        if body not in (b1, b2):
            continue
        f6 = np.zeros(6)
        mujoco.mj_contactForce(m, data, i, f6)
        frame = c.frame.reshape(3, 3)
        sign = -1.0 if b1 == body else 1.0  # the force acts on geom2 along the normal
        force, moment = sign * frame.T @ f6[:3], sign * frame.T @ f6[3:]
        total += float(np.dot(np.cross(c.pos - anchor, force) + moment, axis))
    return total


def _press(inner: tuple[float, float, float], depth: float, seed: int = 6):
    """Lower the palm (held level, palm down) until a fingertip touches the table,
    then aim `depth` [m] below that: the palm impedance presses with ~400 N/m * depth.
    Returns (driver, controller, reference strain, pressed strain)."""
    d = make_driver(seed=seed)
    imp = PalmImpedance(d)
    d.hand.command(hand_cmd(inner, SPREAD))
    imp.run(cycles(0.5, d))
    assert not contacts(d)
    ref = _mean(d, imp.cycle, 50, lambda s: s.strain.raw)
    start = imp.p_target.copy()
    n = cycles(0.25 / 0.08, d)  # down at 8 cm/s until the first contact with the table
    touch = None
    for k in range(1, n + 1):
        imp.p_target = start + np.array([0, 0, -0.25]) * k / n
        imp.cycle()
        if any("table" in c[:2] for c in contacts(d)):
            touch = imp.palm()[0]
            break
    assert touch is not None, "the fingertips never reached the table"
    imp.move_to(touch - np.array([0, 0, depth]), speed=0.05)
    imp.run(cycles(0.5, d))
    pressed = _mean(d, imp.cycle, 50, lambda s: s.strain.raw)
    return d, imp, ref, pressed


def _fingers_on_table(d: SimDriver) -> set[str]:
    """Fingers touching the table (MuJoCo orders a pair's geoms by type: the table's
    box comes before a fingertip's mesh)."""
    pairs = [(a, b) if b == "table" else (b, a) for a, b, _ in contacts(d) if "table" in (a, b)]
    return {g.split("/")[1] for g, _ in pairs if g.startswith("hand/")}


def _check_change_is_the_contact_torque(d: SimDriver, finger: int, change: float) -> None:
    tau = _distal_contact_torque(d, FINGERS[finger])
    # the gauge reads the torque the inner link transmits, which balances the contact's
    assert np.sign(change) == np.sign(tau), (change, tau)
    scale = abs(change / tau)
    print(f"  {FINGERS[finger]}: contact torque {tau:+.4f} N m, strain change {change:+.1f} "
          f"counts ({scale:.0f} counts per N m)")
    assert 1500 < scale < 2600, "about 2048 counts per N m (+-1 N m rated over the 12 bits)"


def test_fingertips_pressed_on_the_table_raise_their_strain() -> None:
    d, imp, ref, pressed = _press((0.3, 0.3, 0.3), depth=0.03)
    touching = _fingers_on_table(d)
    assert touching == set(FINGERS), f"all three fingertips on the table, got {touching}"
    assert not any(c for c in contacts(d) if any(g.startswith(("hand/palm", "wam/")) for g in c[:2]))
    change = pressed - ref
    print(f"three fingertips pressed: strain change {change}")
    for i in range(3):
        assert change[i] > CONTACT_THRESHOLD  # a rise, as in the paper's Fig. 9
        _check_change_is_the_contact_torque(d, i, change[i])


@pytest.mark.parametrize("extended", [0, 2], ids=["F1", "F3"])
def test_one_extended_fingertip_pressed_others_stay_unloaded(extended: int) -> None:
    inner = [2.0, 2.0, 2.0]  # the others closed, well above the table
    inner[extended] = 0.45
    d, imp, ref, pressed = _press(tuple(inner), depth=0.03)  # type: ignore[arg-type]
    touching = _fingers_on_table(d)
    assert touching == {FINGERS[extended]}, touching
    change = pressed - ref
    print(f"{FINGERS[extended]} pressed: strain change {change}")
    assert change[extended] > CONTACT_THRESHOLD
    _check_change_is_the_contact_torque(d, extended, change[extended])
    for i in range(3):
        if i != extended:
            assert abs(change[i]) < 15, f"{FINGERS[i]} is not loaded: within noise"
    assert not any(d.read().hand.breakaway)


def test_an_object_against_the_finger_pad_changes_the_strain() -> None:
    """Closing onto something (a grasp contact) pushes the distal link open: the
    gauge falls past the contact threshold within a few ms of the touch (the
    opposite way to a fingertip pressed on the table)."""
    d0 = make_driver(active=False)
    q = d0.data.qpos
    q[d0._inner_q[2]], q[d0._distal_q[2]] = 1.3, 1.3 / 3
    mujoco.mj_kinematics(d0.model, d0.data)
    g = BH280_GEOMETRY
    pad = 0.5 * np.array([g.distal_length * math.cos(g.distal_offset), 0.0,
                          g.distal_length * math.sin(g.distal_offset)])
    b = d0.model.body("hand/F3/distal").id
    mid = d0.data.xpos[b] + d0.data.xmat[b].reshape(3, 3) @ pad
    d = make_driver(obstacles=[{"type": "box", "size": [0.004, 0.015, 0.004], "pos": mid.tolist()}])
    hold = ArmHold(d, stiffness=30.0)
    d.hand.command(hand_cmd(0.3, SPREAD))
    hold.run(cycles(0.4, d))
    d.hand.command(hand_cmd(2.0, SPREAD))
    prev = np.array(d.read().strain.raw, dtype=float)
    k_touch, rise = None, []
    for k in range(cycles(0.6, d)):
        hold.cycle()
        raw = np.array(d.read().strain.raw, dtype=float)
        if k_touch is None:
            if any("obstacle0" in c[:2] for c in contacts(d)):
                k_touch, ref = k, prev
        elif k - k_touch <= 10:
            rise.append(raw[2] - ref[2])
        prev = raw
    assert k_touch is not None, "F3 never touched the obstacle"
    print(f"F3 pad contact: strain change over the first 20 ms {rise}")
    assert max(rise) < 15, "it must not rise"
    assert rise[4] < -CONTACT_THRESHOLD, "past the threshold within 10 ms"
