"""The simulated BH8-280 behaves like the real one (robot-facts.md):
distal = inner/3 before breakaway, the TorqueSwitch breaks away on a blocked
inner link, F1/F2 spread symmetrically, a blocked finger reports STALLED."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from _sim_helpers import ArmHold, body_point, contacts, cycles, hand_cmd, make_driver, site_in_palm

from grasp_hal.hal.hand import BH280_GEOMETRY, BH280_RANGES, FingerStatus
from grasp_hal.sim_driver.driver import READY_HAND, SimDriver

SPREAD = READY_HAND[3]
F3 = 2
#: The arm is held stiffer than libbarrett's gains in the blocked-finger tests:
#: with the soft default wrist gains (kp 50 N m/rad) the 20-40 N a blocked
#: finger pushes with turns the whole hand away from a world-fixed obstacle.
STIFF = 30.0
#: Longest delay from a finger coming to rest to its STALLED report [s].
STALL_REPORT_S = 0.1


def _f3_inner_midpoint(inner: float) -> np.ndarray:
    """World position of F3's inner-link midpoint at the ready pose with F3's inner
    joint at `inner` [rad], from MuJoCo's kinematics."""
    d = make_driver(active=False)
    q = d.data.qpos
    q[d._inner_q[F3]] = inner
    q[d._distal_q[F3]] = inner * BH280_RANGES.coupling
    mujoco.mj_kinematics(d.model, d.data)
    return body_point(d, "hand/F3/inner", np.array([BH280_GEOMETRY.inner_length / 2, 0.0, 0.0]))


def _blocked_driver() -> SimDriver:
    """Ready pose, an obstacle where F3's inner-link midpoint is at inner = 1.1 rad."""
    mid = _f3_inner_midpoint(1.1)
    # thin across the finger's path, wide along the joint axis (world y at the ready pose)
    box = {"type": "box", "size": [0.004, 0.015, 0.004], "pos": mid.tolist()}
    return make_driver(obstacles=[box])


def _open_to(d: SimDriver, hold: ArmHold, inner: float, spread: float = SPREAD,
             s: float = 0.4) -> None:
    d.hand.command(hand_cmd(inner, spread))
    hold.run(cycles(s, d))
    st = d.read().hand
    np.testing.assert_allclose(st.inner, inner, atol=0.01)
    assert all(x == FingerStatus.REACHED for x in st.status)


# ------------------------------------------------------------------ coupling


def test_distal_follows_one_third_of_inner_while_closing_in_the_air() -> None:
    d = make_driver(seed=1)
    hold = ArmHold(d)
    _open_to(d, hold, 0.3)
    assert not contacts(d), "the hand must be in free air"
    d.hand.command(hand_cmd(2.0, SPREAD))  # default speed, 2.5 rad/s
    transient = cycles(0.02, d)
    n = cycles(1.0, d)
    errs, inner, reached_at = [], [], None
    for k in range(n):
        hold.cycle()
        st = d.read().hand
        inner.append(st.inner.copy())
        if k >= transient:
            errs.append(np.degrees(st.outer - st.inner / 3))
        assert not any(st.breakaway), f"cycle {k}: breakaway in free air"
        if reached_at is None and all(s == FingerStatus.REACHED for s in st.status[:3]):
            reached_at = (k + 1) * d.control_period
    errs_a = np.abs(np.array(errs))
    inner_a = np.array(inner)
    print(f"coupling error max {errs_a.max():.3f} deg; reached 2.0 rad after {reached_at} s")
    assert errs_a.max() < 1.0, f"|distal - inner/3| up to {errs_a.max():.3f} deg"
    # it really closed from 0.3 to 2.0, at about the default 2.5 rad/s
    assert inner_a[transient:, :].min() < 0.35 and inner_a[-1].min() > 1.98
    assert reached_at is not None and 1.7 / 2.5 <= reached_at <= 1.7 / 2.5 + 0.1
    assert np.max(inner_a) < 2.0 + 0.02, "no overshoot past the goal"
    assert not contacts(d)


# ---------------------------------------------------------------- breakaway


def test_torque_switch_breaks_away_when_the_inner_link_is_blocked() -> None:
    d = _blocked_driver()
    hold = ArmHold(d, stiffness=STIFF)
    _open_to(d, hold, 0.3)
    assert not contacts(d), "the obstacle must not touch the open finger"
    d.hand.command(hand_cmd(2.0, SPREAD))
    inner, outer, flags = [], [], []
    for _ in range(cycles(1.0, d)):
        hold.cycle()
        st = d.read().hand
        inner.append(st.inner.copy())
        outer.append(st.outer.copy())
        flags.append(st.breakaway)
    inner_a, outer_a = np.array(inner), np.array(outer)
    k_break = next((k for k, f in enumerate(flags) if f[F3]), None)
    assert k_break is not None, "F3's TorqueSwitch never broke away"
    assert all(f[F3] for f in flags[k_break:]), "breakaway flag must stay set while blocked"
    # the obstacle is touching F3's inner link, and nothing else of the hand
    touching = {g for c in contacts(d) for g in c[:2] if g.startswith("hand/")}
    assert touching == {"hand/F3/inner/g0"}, touching
    # F3's inner link stopped before the obstacle, and stays there
    b = inner_a[k_break, F3]
    assert 0.5 < b < 1.1
    # it never closes further; it may give back a little (contact and arm compliance)
    after = inner_a[k_break:, F3]
    assert after.max() < b + 0.01 and after.min() > b - 0.06, "inner link must stop at breakaway"
    # ... while its distal link keeps closing, to its 48 deg stop
    d_break = outer_a[k_break, F3]
    assert d_break == pytest.approx(b / 3, abs=math.radians(1.5))
    assert outer_a[-1, F3] > BH280_RANGES.outer[1] - math.radians(2)
    assert outer_a[-1, F3] - d_break > 0.3
    print(f"F3 broke away at inner {b:.3f} rad (then {after.min():.3f}..{after.max():.3f}), "
          f"distal {d_break:.3f} -> {outer_a[-1, F3]:.3f} rad")
    # the free fingers close normally, coupled, without breakaway
    assert not any(f[0] or f[1] for f in flags)
    np.testing.assert_allclose(inner_a[-1, :2], 2.0, atol=0.02)
    np.testing.assert_allclose(outer_a[-1, :2], inner_a[-1, :2] / 3, atol=math.radians(1))


# ------------------------------------------------------------------- spread


def test_spread_moves_f1_and_f2_symmetrically() -> None:
    d = make_driver()
    hold = ArmHold(d)
    _open_to(d, hold, 0.7, spread=0.0, s=0.5)
    m = d.model
    j1, j2 = (m.jnt_qposadr[m.joint(f"hand/{f}/spread").id] for f in ("F1", "F2"))
    d.hand.command(hand_cmd(0.7, math.pi))
    worst_q, worst_tip, spreads = 0.0, 0.0, []
    for _ in range(cycles(1.2, d)):
        hold.cycle()
        q1, q2 = d.data.qpos[j1], d.data.qpos[j2]
        worst_q = max(worst_q, abs(q1 - q2))
        p1, p2 = site_in_palm(d, "hand/F1/tip"), site_in_palm(d, "hand/F2/tip")
        # mirror images about the palm's xz plane: same x and z, opposite y
        worst_tip = max(worst_tip, float(np.max(np.abs(p1 - p2 * np.array([1, -1, 1])))))
        spreads.append(d.read().hand.spread)
    print(f"spread joints differ by <= {worst_q:.2e} rad, "
          f"tips mirror within {worst_tip * 1e3:.3f} mm")
    # the equality coupling is soft: 0.1 deg while moving at 4.3 rad/s, like gear backlash
    assert worst_q < math.radians(0.2)
    assert worst_tip < 0.5e-3
    assert min(spreads) < 0.05 and spreads[-1] == pytest.approx(math.pi, abs=0.02)
    assert np.all(np.diff(spreads) > -1e-3), "spread must sweep monotonically 0 -> pi"
    assert d.read().hand.status[3] == FingerStatus.REACHED
    # at pi, F1 and F2 point back toward F3 (along -x of the palm)
    assert site_in_palm(d, "hand/F1/tip")[0] < 0


# -------------------------------------------------------------------- stall


@pytest.mark.parametrize("max_torque", [BH280_RANGES.finger_torque, 1.0],
                         ids=["breakaway-then-distal-stop", "below-breakaway"])
def test_blocked_finger_reports_stalled_soon_after_it_stops(max_torque: float) -> None:
    d = _blocked_driver()
    hold = ArmHold(d, stiffness=STIFF)
    _open_to(d, hold, 0.3)
    d.hand.command(hand_cmd(2.0, SPREAD, max_torque=max_torque))
    inner, outer, status = [], [], []
    for _ in range(cycles(1.0, d)):
        hold.cycle()
        st = d.read().hand
        inner.append(st.inner[F3])
        outer.append(st.outer[F3])
        status.append(st.status[F3])
    inner_a, outer_a = np.array(inner), np.array(outer)
    broke = d.read().hand.breakaway[F3]
    assert broke == (max_torque >= 1.2), "breakaway iff the torque limit exceeds its threshold"
    assert inner_a[-1] < 1.5, "F3 must be blocked far before its 2.0 rad goal"
    k_stall = next((k for k, s in enumerate(status) if s == FingerStatus.STALLED), None)
    assert k_stall is not None, "a blocked finger must report STALLED"
    # it has stopped once both links turn slower than 0.01 rad/s until the stall
    speed = np.maximum(np.abs(np.diff(inner_a)), np.abs(np.diff(outer_a))) / d.control_period
    fast = np.nonzero(speed[:k_stall] > 0.01)[0]
    k_stop = int(fast.max()) + 2 if len(fast) else 0
    delay = (k_stall - k_stop) * d.control_period
    print(f"F3 stopped at {k_stop * d.control_period:.3f} s (inner {inner_a[k_stop]:.3f}, distal "
          f"{outer_a[k_stop]:.3f} rad), STALLED at {k_stall * d.control_period:.3f} s "
          f"(delay {delay * 1e3:.0f} ms)")
    # OWD: encoder unchanged for 6 hand cycles; the sim's puck checks a 100 ms window
    assert delay <= STALL_REPORT_S
    # not before it was blocked: still moving freely at the start of the move
    assert k_stall * d.control_period > 0.1
    assert all(s == FingerStatus.STALLED for s in status[k_stall:]), "STALLED is latched"
    # the free fingers reached their goal
    assert d.read().hand.status[:2] == (FingerStatus.REACHED, FingerStatus.REACHED)
