"""The MuJoCo-backed driver: the HAL devices of the simulated WAM + BH-280.

Like Drake's hardware station, it gives a controller only what the real robot
gives (joint states, hand state, raw strain counts, the wrist F/T with the
hand's weight in it). The world (object pose, contacts) stays in here; the
sim-only `reset_trial` hands out a *perceived* object pose with the error of a
real perception system, and the true pose only for scoring. Its models are
modules of their own: `perception_model` (the perceived scene), `sensor_model`
(noise, quantisation, faults) and `object_state` (the object's truth).
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from grasp_hal.hal._values import trusted
from grasp_hal.hal.arm import WAM7_KD, WAM7_KP, WAM7_LIMITS, ArmState
from grasp_hal.hal.driver import Driver, Lifecycle, RobotState
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.hal.force_torque import Wrench
from grasp_hal.hal.hand import HandState
from grasp_hal.hal.strain import RAW_MAX, RAW_MIN, StrainReading
from grasp_hal.robot_model.mjcf import FINGERS, INNER_KP
from grasp_hal.sim_driver.devices import SimArm, SimForceTorque, SimHand, SimStrain
from grasp_hal.sim_driver.hand_model import HandModel
from grasp_hal.sim_driver.object_state import ObjectState
from grasp_hal.sim_driver.objects import ObjectSpec, get_object
from grasp_hal.sim_driver.perception_model import PerceptionError, perceived_scene
from grasp_hal.sim_driver.scene import OBJECT_BODY, ROBOT_BASE, TableConfig, check_obstacles, scene_mjcf
from grasp_hal.sim_driver.sensor_model import SensorModel

#: Hand above the middle of the table, palm down, 0.25 m above its top [rad].
READY_Q = np.array([0.0, 0.7481, 0.0, 2.052, 0.0, 0.3415, 0.0])
#: Fingers in a loose cup, spread for a tripod.
READY_HAND = (0.7, 0.7, 0.7, math.radians(60))


def _index(idx: np.ndarray) -> slice | np.ndarray:
    """A slice for indices that are consecutive (a view, cheaper than fancy indexing;
    take a copy where one is needed), else the indices themselves."""
    i = [int(x) for x in idx]
    if i and i == list(range(i[0], i[0] + len(i))):
        return slice(i[0], i[0] + len(i))
    return idx


_isfinite = math.isfinite


class SimDriver(SensorModel, ObjectState, Driver):
    """MuJoCo simulation of the WAM 7-DOF, BH8-280, strain gauges and wrist F/T.

    Args:
        timestep: physics step [s].
        control_period: one `cycle()` [s]; a multiple of `timestep`.
        seed: seeds the sensor noise (and `reset_trial` draws).
        object: library name or object spec placed on the table, or None.
        table: table config (a dict of `TableConfig` fields, or one).
        strain_noise: standard deviation of the strain noise [counts].
        ft_noise: standard deviations of force [N] and torque [N m] noise.
        obstacles: static world geoms for tests, e.g. ``[{"type": "box",
            "size": [hx, hy, hz], "pos": [x, y, z]}]`` (world frame, optional ``quat``).
        max_looks: looks `perceive` answers per trial after the reset's [count]; the
            default, 3, is the most a pick and place asks for (one per retry,
            PickPlaceParams.retries at its maximum), so a client cannot average
            the perception error away by asking again and again.
    """

    name = "sim"

    def __init__(
        self,
        *,
        timestep: float = 0.001,
        control_period: float = 0.002,
        seed: int = 0,
        object: str | dict[str, Any] | ObjectSpec | None = None,  # noqa: A002
        table: dict[str, Any] | TableConfig | None = None,
        strain_noise: float = 2.0,
        ft_noise: tuple[float, float] = (0.08, 0.004),
        obstacles: list[dict[str, Any]] | None = None,
        max_looks: int = 3,
    ) -> None:
        super().__init__()
        if isinstance(max_looks, bool) or not isinstance(max_looks, int) or not 0 <= max_looks <= 100:
            raise ConfigurationError(f"sim driver: max_looks must be a whole number in 0..100, got {max_looks!r}")
        self.max_looks = max_looks
        for name, v in (("timestep", timestep), ("control_period", control_period)):
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigurationError(f"sim driver: {name} must be a positive number of seconds, got {v!r}")
        if not 0.0002 <= timestep <= 0.005:
            raise ConfigurationError(f"sim driver: timestep {timestep} s outside 0.0002..0.005 s")
        n = control_period / timestep
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            raise ConfigurationError(
                f"sim driver: control_period {control_period} s must be a whole multiple of timestep {timestep} s"
            )
        self.timestep = float(timestep)
        self.control_period = float(control_period)
        self.substeps = int(round(n))
        self.seed = int(seed)
        try:
            self.object_spec = get_object(object) if object is not None else None
            self.table = table if isinstance(table, TableConfig) else TableConfig(**(table or {}))
            self.obstacles = check_obstacles(obstacles)
        except (ValueError, TypeError) as exc:
            raise ConfigurationError(f"sim driver: {exc}") from None
        self._init_sensors(strain_noise, ft_noise)
        self.hand_model = HandModel()
        self.clamped = 0
        self.faults: dict[str, Any] = {}
        self.rng = np.random.default_rng(self.seed)
        self.trial: dict[str, Any] | None = None
        self.truth: dict[str, Any] | None = None  # the trial's record for scoring (trial_truth)
        self.video: Any = None

    # ------------------------------------------------------------ lifecycle

    def _on_configure(self) -> None:
        self._build()
        self.arm = SimArm(self, WAM7_LIMITS)
        self.hand = SimHand(self)
        self.ft = SimForceTorque(self)
        self.strain = SimStrain(self)
        self._reset_robot()

    def _build(self) -> None:
        xml = scene_mjcf(self.object_spec, self.table, self.timestep, robot_base=ROBOT_BASE,
                         obstacles=self.obstacles)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._arm_qadr = np.array([m.jnt_qposadr[m.joint(f"wam/j{i}").id] for i in range(1, 8)])
        self._arm_vadr = np.array([m.jnt_dofadr[m.joint(f"wam/j{i}").id] for i in range(1, 8)])
        self._inner_q = np.array([m.jnt_qposadr[m.joint(f"hand/{f}/inner").id] for f in FINGERS])
        self._distal_q = np.array([m.jnt_qposadr[m.joint(f"hand/{f}/distal").id] for f in FINGERS])
        self._spread_q = np.array([m.jnt_qposadr[m.joint(f"hand/{f}/spread").id] for f in ("F1", "F2")])
        self._arm_act = np.array([m.actuator(f"wam/m{i}").id for i in range(1, 8)])
        self._inner_act = np.array([m.actuator(f"hand/{f}/inner").id for f in FINGERS])
        self._distal_act = np.array([m.actuator(f"hand/{f}/distal").id for f in FINGERS])
        self._spread_act = m.actuator("hand/spread").id
        self._strain_adr = [m.sensor_adr[m.sensor(f"hand/{f}/strain").id] for f in FINGERS]
        self._ft_adr = (m.sensor_adr[m.sensor("ft/force").id], m.sensor_adr[m.sensor("ft/torque").id])
        self._spread_q0 = int(self._spread_q[0])
        self._strain_idx = np.array(self._strain_adr) + 1  # the torque about the distal axis
        fa, ta = self._ft_adr
        self._ft_idx = np.r_[fa:fa + 3, ta:ta + 3]
        self._obj_qadr = (m.jnt_qposadr[m.joint(f"{OBJECT_BODY}/free").id]
                          if self.object_spec is not None else None)
        self._obj_vadr = (m.jnt_dofadr[m.joint(f"{OBJECT_BODY}/free").id]
                          if self.object_spec is not None else None)
        self._hold_q = READY_Q.copy()
        # per-tick indexing: slices where the indices are consecutive, plain lists for
        # the values read as Python floats
        self._arm_qsl = _index(self._arm_qadr)
        self._arm_vsl = _index(self._arm_vadr)
        self._arm_asl = _index(self._arm_act)
        self._ft_sl = _index(self._ft_idx)
        self._inner_ql = self._inner_q.tolist()
        self._distal_ql = self._distal_q.tolist()
        self._inner_al = self._inner_act.tolist()
        self._strain_il = self._strain_idx.tolist()
        self._strain_gain_l = self._strain_gain.tolist()
        # the hand's servo targets in one assignment: inner[3], distal[3], spread
        self._hand_act = np.array([*self._inner_act.tolist(), *self._distal_act.tolist(), self._spread_act])
        self._forcerange_set: list[float] | None = None  # the inner force limits last written
        # MjData's and MjModel's arrays read every tick, as views taken once (each
        # attribute access builds a new view); valid as long as this model and data
        d = self.data
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._actuator_force, self._sensordata = d.actuator_force, d.sensordata
        self._qfrc_bias = d.qfrc_bias
        self._forcerange = m.actuator_forcerange

    def _reset_robot(self, q: np.ndarray = READY_Q, hand: tuple[float, ...] = READY_HAND) -> None:
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[self._arm_qadr] = q
        d.qpos[self._inner_q] = hand[:3]
        d.qpos[self._distal_q] = np.array(hand[:3]) / 3
        d.qpos[self._spread_q] = hand[3]
        d.ctrl[self._inner_act] = hand[:3]
        d.ctrl[self._distal_act] = np.array(hand[:3]) / 3
        d.ctrl[self._spread_act] = hand[3]
        self._hold_q = np.array(q, dtype=float)
        self.hand_model.reset(np.array(hand[:3]), hand[3])
        self.arm_tau_applied = np.zeros(7)
        self.arm.tau_cmd = np.zeros(7)  # as a new driver's: no command carried into a trial
        mujoco.mj_forward(self.model, d)
        self.ft.history.clear()
        self._sense()

    def _on_activate(self) -> None:
        # a fresh activation starts from the measured state: never replay a stale command
        self.arm.tau_cmd = self._brake_torque()
        s = self.sensed
        self.hand_model.reset(s.inner, s.spread)

    def _on_deactivate(self) -> None:
        self._hold_q = self.sensed.q.copy()
        s = self.sensed
        self.hand_model.reset(s.inner, s.spread)

    def _on_shutdown(self) -> None:
        pass

    # ------------------------------------------------------------- the loop

    def time(self) -> float:
        return float(self.data.time)

    def _brake_torque(self) -> np.ndarray:
        """What the sim does when no one commands the arm: hold the latched posture
        under gravity compensation (the real WAM's brakes-and-PD idle)."""
        q, dq = self._qpos[self._arm_qadr], self._qvel[self._arm_vadr]
        tau = self._qfrc_bias[self._arm_vadr] + WAM7_KP * (self._hold_q - q) - WAM7_KD * dq
        return np.clip(tau, -WAM7_LIMITS.torque, WAM7_LIMITS.torque)

    def cycle(self) -> None:
        d, m = self.data, self.model
        active = self.lifecycle is Lifecycle.ACTIVE
        # the joint angles and inner forces as Python floats (the hand model's arithmetic)
        ql = self._qpos.tolist()
        inner = [ql[i] for i in self._inner_ql]
        distal = [ql[i] for i in self._distal_ql]
        spread = ql[self._spread_q0]
        af = self._actuator_force.tolist()
        inner_force = [abs(af[i]) for i in self._inner_al]
        it, dt_, st, tlim = self.hand_model.tick_floats(
            self.control_period, inner, distal, spread, inner_force, INNER_KP
        )
        ctrl = self._ctrl
        stuck = self.faults.get("finger_stuck")
        if stuck is not None:  # fault injection: a finger jammed where it is
            it_a, dt_a = np.array(it), np.array(dt_)
            it_a[stuck], dt_a[stuck] = np.array(inner)[stuck], np.array(distal)[stuck]
            it, dt_ = it_a.tolist(), dt_a.tolist()
        ctrl[self._hand_act] = [*it, *dt_, st]
        t3 = tlim[:3]
        if t3 != self._forcerange_set:  # the torque limits change only with a hand command
            self._forcerange[self._inner_act] = [[-x, x] for x in t3]
            self._forcerange_set = t3
        arm_act = self._arm_asl
        for _ in range(self.substeps):
            ctrl[arm_act] = self.arm.tau_cmd if active else self._brake_torque()
            mujoco.mj_step(m, d)
        self.arm_tau_applied = ctrl[arm_act].copy()
        self._sense()
        if self.truth is not None:
            self._track_truth()
        if self.video is not None:
            self.video.maybe_frame(d)

    def read(self) -> RobotState:
        """`Driver.read`, the HAL values built once, unchecked again: the sensed arrays
        are new, read-only and (checked here, in one pass) finite. Anything else (a
        non-finite reading, a driver not configured) goes through `Driver.read`, for
        its error."""
        lc = self._lifecycle
        if lc is Lifecycle.UNCONFIGURED or lc is Lifecycle.FINALIZED:
            return super().read()
        s = self.sensed
        q, dq, tau, inner, outer, spread = s.q, s.dq, s.tau, s.inner, s.outer, s.spread
        arrays = (q, dq, tau, inner, outer)
        for a, n in zip(arrays, (7, 7, 7, 3, 3), strict=True):
            if type(a) is not np.ndarray or a.shape != (n,) or a.dtype != np.float64 or a.flags.writeable \
                    or not a.flags.owndata:
                return super().read()
        w = (s.ft - self.ft.offset).tolist()
        if (type(spread) is not float or len(w) != 6
                or not all(map(_isfinite, [*q.tolist(), *dq.tolist(), *tau.tolist(), *inner.tolist(),
                                           *outer.tolist(), spread, *w]))):
            return super().read()
        raw = tuple(map(int, s.strain.tolist()))  # as SimStrain.read (a NaN raises its error)
        if len(raw) != 3 or not (RAW_MIN <= min(raw) and max(raw) <= RAW_MAX):
            return super().read()
        force, torque = np.array(w[:3]), np.array(w[3:])
        force.setflags(write=False)
        torque.setflags(write=False)
        hm = self.hand_model
        return trusted(
            RobotState,
            t=float(self.data.time),
            arm=ArmState.trusted(q=q, dq=dq, tau=tau),
            hand=HandState.trusted(inner=inner, outer=outer, spread=spread, status=hm.status(),
                                   breakaway=tuple(hm.breakaway)),
            strain=StrainReading.trusted(raw=raw),  # type: ignore[arg-type]
            ft=Wrench.trusted(force=force, torque=torque),
        )

    def start_video(self, path: str, fps: int = 30) -> None:
        """Render the scene offscreen into `path` (MP4) from now on."""
        from grasp_hal.sim_driver.video import VideoRecorder

        self.stop_video()
        self.video = VideoRecorder(self.model, path, fps=fps)

    def stop_video(self) -> int:
        """Finish the video; returns the number of frames written."""
        if self.video is None:
            return 0
        n = self.video.close()
        self.video = None
        return n

    # --------------------------------------------------------- trials (sim only)

    def reset_trial(
        self,
        object: str | dict[str, Any] | ObjectSpec | None = None,  # noqa: A002
        seed: int = 0,
        perception_error: dict[str, Any] | PerceptionError | None = None,
        position: tuple[float, float] | None = None,
        yaw: float | None = None,
        region: tuple[tuple[float, float], tuple[float, float]] = ((0.50, 0.68), (-0.15, 0.15)),
        settle_s: float = 0.6,
    ) -> dict[str, Any]:
        """Set up a trial: robot at READY, the object at a random pose on the table.

        Returns the true and the perceived object pose in the robot base frame
        (frame 0), and the perceived support surface.
        """
        err = perception_error if isinstance(perception_error, PerceptionError) else \
            PerceptionError.from_dict(perception_error)
        spec = get_object(object) if object is not None else self.object_spec
        if spec is None:
            raise ValueError("object: none given and none in the scene")
        rng = np.random.default_rng(seed)
        (x0, x1), (y0, y1) = region
        x, y = position if position is not None else (rng.uniform(x0, x1), rng.uniform(y0, y1))
        th = yaw if yaw is not None else rng.uniform(-math.pi / 2, math.pi / 2)
        cx, cy, _ = self.table.center
        hx, hy = self.table.half_size
        if not (all(math.isfinite(v) for v in (x, y)) and abs(x - cx) < hx - 0.05 and abs(y - cy) < hy - 0.05):
            raise ValueError(f"position: {[x, y]} is not on the table (x {cx - hx + 0.05:.2f}..{cx + hx - 0.05:.2f},"
                             f" y {cy - hy + 0.05:.2f}..{cy + hy - 0.05:.2f} m, world frame)")
        if not math.isfinite(th) or abs(th) > 2 * math.pi:
            raise ValueError(f"yaw: {th!r} must be a finite angle within +-2 pi rad")
        if self.lifecycle is Lifecycle.ACTIVE:
            # before the reset, not after: deactivating latches the hold at the measured
            # posture, which after the settle differs from READY by ~1e-7 rad, so a trial
            # run after another would not be the same trial as a first one
            self.deactivate()
        if spec != self.object_spec:
            self.object_spec = spec
            self._build()
        self.rng = np.random.default_rng(seed + 1_000_003)
        self._reset_robot()
        self.ft.offset = np.zeros(6)
        quat = np.array([math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)])
        tilt = self.table.rotation()
        tq = np.zeros(4)
        mujoco.mju_mat2Quat(tq, tilt.reshape(-1))
        full = np.zeros(4)
        mujoco.mju_mulQuat(full, tq, quat)
        z = self.table.height_at(x, y) - spec.lowest_point_z(full) + 0.002
        qa, va = self._obj_qadr, self._obj_vadr
        self.data.qpos[qa:qa + 3] = (x, y, z)
        self.data.qpos[qa + 3:qa + 7] = full
        self.data.qvel[va:va + 6] = 0
        mujoco.mj_forward(self.model, self.data)
        for _ in range(int(settle_s / self.control_period)):
            self._settle_cycle()
        self.data.time = 0.0
        true_p, true_q = self.object_pose()
        self.trial = {
            "object": spec.name,
            "true": {"pos": true_p.tolist(), "quat": true_q.tolist(), "spec": spec.to_dict()},
            "seed": seed,
            **perceived_scene(rng, self.object_spec, self.table, true_p, true_q, err),
            "frame": "robot base (DH frame 0)",
        }
        qa = self._obj_qadr
        rest = float(self.data.qpos[qa + 2] + spec.lowest_point_z(self.data.qpos[qa + 3:qa + 7])
                     - self.table.height_at(float(self.data.qpos[qa]), float(self.data.qpos[qa + 1])))
        self.truth = {"_tick": 0, "max_clearance_m": rest, "liftoff_offset": None}
        self._trial_error = err
        # another look (perceive) draws from its own stream: the trial's draws stay as they were
        self._look_rng = np.random.default_rng(seed + 2_000_003)
        self._looks = 0
        return self.trial

    def perceive(self) -> dict[str, Any]:
        """Look again: the object where it is now, perceived with a fresh draw of the
        trial's perception error (what a perception system re-run mid-trial gives).

        Returns the scene (``perceived``, ``surface``) plus ``object``, ``spec``,
        ``frame`` and ``look`` (1 for the first look after the reset's). Raises
        ConfigurationError before any trial."""
        if self.trial is None or self.object_spec is None:
            raise ConfigurationError("perceive: no trial has been reset yet (reset_trial)")
        if self._looks >= self.max_looks:
            raise ConfigurationError(f"perceive: this trial's {self.max_looks} looks are used up (the sim "
                                     "driver's max_looks); a new trial (sim/reset) has its own")
        true_p, true_q = self.object_pose()
        self._looks += 1
        # the support surface is seen as the table it is, whatever the object did: a round
        # object rolled by the fingers has its up axis turned (a pen rolled 75 deg gave a
        # "surface" normal 75 deg off, and the retry's launch pose lay on its side)
        return {
            "object": self.trial["object"],
            **perceived_scene(self._look_rng, self.object_spec, self.table, true_p, true_q, self._trial_error,
                              up=self.table.rotation()[:, 2]),
            "frame": self.trial["frame"],
            "look": self._looks,
        }

    def _settle_cycle(self) -> None:
        for _ in range(self.substeps):
            self.data.ctrl[self._arm_act] = self._brake_torque()
            mujoco.mj_step(self.model, self.data)
        self._sense()
