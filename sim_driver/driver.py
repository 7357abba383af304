"""The MuJoCo-backed driver: the HAL devices of the simulated WAM + BH-280.

Like Drake's hardware station, it gives a controller only what the real robot
gives (joint states, hand state, raw strain counts, the wrist F/T with the
hand's weight in it). The world (object pose, contacts) stays in here; the
sim-only `reset_trial` hands out a *perceived* object pose with the error of a
real perception system, and the true pose only for scoring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from grasp_hal.hal._values import trusted
from grasp_hal.hal.arm import WAM7_KD, WAM7_KP, WAM7_LIMITS, ArmState
from grasp_hal.hal.driver import Driver, Lifecycle, RobotState
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.hal.force_torque import Wrench
from grasp_hal.hal.hand import HandState
from grasp_hal.hal.strain import RAW_MAX, RAW_MIN, RAW_UNLOADED, StrainReading
from grasp_hal.robot_model.description import BASE_HEIGHT
from grasp_hal.robot_model.mjcf import FINGERS, INNER_KP
from grasp_hal.sim_driver.devices import SimArm, SimForceTorque, SimHand, SimStrain
from grasp_hal.sim_driver.hand_model import HandModel
from grasp_hal.sim_driver.objects import ObjectSpec, get_object
from grasp_hal.sim_driver.scene import OBJECT_BODY, PAYLOAD_WELD, TableConfig, check_obstacles, scene_mjcf

#: Hand above the middle of the table, palm down, 0.25 m above its top [rad].
READY_Q = np.array([0.0, 0.7481, 0.0, 2.052, 0.0, 0.3415, 0.0])
#: Fingers in a loose cup, spread for a tripod.
READY_HAND = (0.7, 0.7, 0.7, math.radians(60))
ROBOT_BASE = (0.0, 0.0, BASE_HEIGHT)

#: Strain gauge scale: the rated +-1 N m over the 12-bit range; each finger's
#: gauge differs a little, as real ones do (calibration is per finger).
STRAIN_COUNTS_PER_NM = (1900.0, 1750.0, 2050.0)
STRAIN_NONLINEARITY = 0.08  # relative gain change per N m
#: The F/T puck's signed 16-bit range: force in 1/256 N, torque in 1/4096 N m.
_FT_LO = np.array([-128.0] * 3 + [-8.0] * 3)
_FT_HI = np.array([127.996] * 3 + [7.9998] * 3)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _index(idx: np.ndarray) -> slice | np.ndarray:
    """A slice for indices that are consecutive (a view, cheaper than fancy indexing;
    take a copy where one is needed), else the indices themselves."""
    i = [int(x) for x in idx]
    if i and i == list(range(i[0], i[0] + len(i))):
        return slice(i[0], i[0] + len(i))
    return idx


_isfinite = math.isfinite


@dataclass
class Sensed:
    q: np.ndarray = field(default_factory=lambda: np.zeros(7))
    dq: np.ndarray = field(default_factory=lambda: np.zeros(7))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(7))
    inner: np.ndarray = field(default_factory=lambda: np.zeros(3))
    outer: np.ndarray = field(default_factory=lambda: np.zeros(3))
    spread: float = 0.0
    strain: np.ndarray = field(default_factory=lambda: np.full(3, RAW_UNLOADED))
    ft: np.ndarray = field(default_factory=lambda: np.zeros(6))


#: What the perceived scene gives of the object (PerceptionError.model): "parts", each
#: part's shape and position with the shape error (and its mass unless mass_known is
#: false); "box", only the oriented
#: bounding box; "exact", the simulator's own model (every part's exact size, mass and
#: friction, a horizontal position error, the surface from the object's axes), the model
#: of the runs recorded before the imperfect one, kept for comparison.
PERCEPTION_MODELS = ("parts", "box", "exact")


@dataclass(frozen=True)
class PerceptionError:
    """Ranges of the perception error drawn at each reset (magnitudes, uniform), and what
    the perceived object model holds."""

    position_m: tuple[float, float] = (0.01, 0.02)
    orientation_deg: tuple[float, float] = (5.0, 10.0)
    #: the support surface's perceived height off by this much, either sign [m]
    surface_height_m: tuple[float, float] = (0.0, 0.005)
    #: the perceived surface normal (the table's; in the "exact" model the perceived
    #: object's up axis, already off by the orientation error) turned by this much more
    #: about a random axis across it [deg]
    surface_tilt_deg: tuple[float, float] = (0.0, 0.0)
    #: each perceived part's sizes and position coordinates off by up to this, either
    #: sign, uniform [m] (a depth camera's shape fit: millimetres)
    shape_m: float = 0.002
    #: the perceived parts carry their masses, as an object catalogue gives them (YCB
    #: publishes each object's); False: no mass, the wrist weighs the payload once lifted
    #: and the centre of mass is taken at the centre of the parts' volume
    mass_known: bool = True
    model: str = "parts"

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> PerceptionError:
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise ValueError("perception_error: expected a map")
        allowed = {"position_m", "orientation_deg", "surface_height_m", "surface_tilt_deg", "shape_m",
                   "mass_known", "model"}
        unknown = set(d) - allowed
        if unknown:
            raise ValueError(f"perception_error: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")
        out: dict[str, Any] = {}
        limits = {"position_m": 0.1, "orientation_deg": 45.0, "surface_height_m": 0.05, "surface_tilt_deg": 20.0}
        for k, v in d.items():
            if k == "shape_m":
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 0.02:
                    raise ValueError(f"perception_error.shape_m: expected a number in 0..0.02 [m], got {v!r}")
                out[k] = float(v)
                continue
            if k == "mass_known":
                if not isinstance(v, bool):
                    raise ValueError(f"perception_error.mass_known: expected true or false, got {v!r}")
                out[k] = v
                continue
            if k == "model":
                if v not in PERCEPTION_MODELS:
                    raise ValueError(f"perception_error.model: {v!r}; allowed: {list(PERCEPTION_MODELS)}")
                out[k] = v
                continue
            if (not isinstance(v, (list, tuple)) or len(v) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                               and math.isfinite(x) for x in v)):
                raise ValueError(f"perception_error.{k}: expected [lo, hi], two finite numbers")
            lo, hi = float(v[0]), float(v[1])
            if not 0 <= lo <= hi <= limits[k]:
                raise ValueError(f"perception_error.{k}: need 0 <= lo <= hi <= {limits[k]}, got {v}")
            out[k] = (lo, hi)
        if out.get("model") == "exact" and out.get("shape_m", 0.0) > 0:
            raise ValueError("perception_error.shape_m: the \"exact\" model has no shape error (give 0)")
        if out.get("model") == "exact" and out.get("mass_known") is False:
            raise ValueError("perception_error.mass_known: the \"exact\" model has the masses (give true or omit it)")
        if out.get("model") == "exact":  # the earlier model's defaults: no shape or surface error
            out.setdefault("shape_m", 0.0)
            out.setdefault("mass_known", True)
            out.setdefault("surface_height_m", (0.0, 0.0))
        return cls(**out)

    def to_dict(self) -> dict[str, Any]:
        """The map `from_dict` reads back."""
        return {"position_m": list(self.position_m), "orientation_deg": list(self.orientation_deg),
                "surface_height_m": list(self.surface_height_m), "surface_tilt_deg": list(self.surface_tilt_deg),
                "shape_m": self.shape_m, "mass_known": self.mass_known, "model": self.model}


class SimDriver(Driver):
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
        self.strain_noise = float(strain_noise)
        self.ft_noise = (float(ft_noise[0]), float(ft_noise[1]))
        self._noise_scale = np.array([self.strain_noise] * 3 + [self.ft_noise[0]] * 3 + [self.ft_noise[1]] * 3)
        self._strain_gain = np.array(STRAIN_COUNTS_PER_NM)
        self._ft_quantum = np.array([256.0] * 3 + [4096.0] * 3)
        self.sensed = Sensed()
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

    #: the object's clearance over the table is sampled every this many periods (20 ms
    #: at the WAM's 2 ms: a lift at 0.1 m/s rises 2 mm between samples)
    TRUTH_EVERY = 10
    #: the clearance at which the object counts as lifted clear (trials.LIFT_CLEARANCE_M)
    CLEAR_M = 0.03

    def _track_truth(self) -> None:
        """Sample the object's lowest point over the table (scoring only): the highest
        clearance of the trial and, the first time it is clear, where it was under the palm."""
        t = self.truth
        assert t is not None
        t["_tick"] += 1
        if t["_tick"] % self.TRUTH_EVERY:
            return
        clear = self._clearance()
        p = self._qpos[self._obj_qadr:self._obj_qadr + 3]
        if clear > t["max_clearance_m"]:
            t["max_clearance_m"] = clear
        if clear >= self.CLEAR_M and t["liftoff_offset"] is None:
            palm = self.data.site_xpos[self.model.site("hand/palm").id]
            t["liftoff_offset"] = [float(p[0] - palm[0]), float(p[1] - palm[1])]

    def _clearance(self) -> float:
        """The object's lowest point over the table top under it [m] (truth)."""
        qa = self._obj_qadr
        p = self._qpos[qa:qa + 3]
        return float(p[2] + self.object_spec.lowest_point_z(self._qpos[qa + 3:qa + 7])
                     - self.table.height_at(float(p[0]), float(p[1])))

    def trial_truth(self) -> dict[str, Any]:
        """The trial's truth for scoring, never the controller's: the object's highest
        clearance over the table so far [m] (sampled every TRUTH_EVERY periods), the
        object's horizontal offset from the palm when it first rose CLEAR_M clear (None
        before), its clearance, speed [m/s] and spin [rad/s] now, and the looks taken.
        Empty before any trial."""
        if self.truth is None or self._obj_qadr is None:
            return {}
        va = self._obj_vadr
        v = self._qvel[va:va + 6]
        return {"max_clearance_m": max(self.truth["max_clearance_m"], self._clearance()),
                "liftoff_offset": self.truth["liftoff_offset"], "clearance_m": self._clearance(),
                "speed_mps": float(np.linalg.norm(v[:3])), "spin_radps": float(np.linalg.norm(v[3:6])),
                "looks": self._looks}

    def _sense(self) -> None:
        """Read the sensors after a step. Every array stored in `sensed` is new and
        read-only (never changed afterwards), so the HAL values take it without a copy."""
        s = self.sensed
        qpos = self._qpos
        s.q = _frozen(qpos[self._arm_qsl].copy())
        s.dq = _frozen(self._qvel[self._arm_vsl].copy())
        s.tau = _frozen(self._actuator_force[self._arm_asl].copy())
        s.inner = _frozen(qpos[self._inner_q])  # fancy indexing copies
        s.outer = _frozen(qpos[self._distal_q])
        s.spread = float(qpos[self._spread_q0])
        sd = self._sensordata
        # one draw for the three strain and the six F/T noises: the same numbers, in
        # the same order, as three scalar draws and two of three (numpy's normal(0, s)
        # is 0 + s * standard_normal(), the ziggurat draw)
        noise = self._noise_scale * self.rng.standard_normal(9)
        noise += 0.0
        ft = sd[self._ft_sl] + noise[3:]  # a new array (the sum)
        # strain: torque through each distal joint, on the joint's axis (-y of the
        # site). The gauge is mounted so that a fingertip pressed onto a surface
        # (the load that closes the distal link against its servo) reads higher, as
        # in the paper's Fig. 9; a grasp contact on the pad (pushing it open) reads lower.
        faults = self.faults
        tau_l = sd.tolist()
        tau_l = [tau_l[i] for i in self._strain_il]
        if not faults and all(map(_isfinite, tau_l)):
            # the usual case on plain floats: numpy's elementwise operations below one by
            # one, in its order; round() is np.rint for a finite number (half to even),
            # and the counts are clipped as np.clip clips them
            n_l = noise.tolist()
            counts = [min(max(round(RAW_UNLOADED + (g * (1 + STRAIN_NONLINEARITY * abs(t))) * t + n), RAW_MIN),
                          RAW_MAX) for g, t, n in zip(self._strain_gain_l, tau_l, n_l, strict=False)]
            s.strain = _frozen(np.array(counts, dtype=np.float64))
            self._finish_ft(ft)
            return
        tau = sd[self._strain_idx]
        gain = self._strain_gain * (1 + STRAIN_NONLINEARITY * np.abs(tau))
        strain = RAW_UNLOADED + gain * tau + noise[:3]
        self._quantize_ft(ft)
        self._apply_sensor_faults(strain, ft)
        # np.clip's counts (the clip bounds are integers; a -0.0 would read 0 either way)
        np.rint(strain, out=strain)
        s.strain = _frozen(np.minimum(np.maximum(strain, RAW_MIN, out=strain), RAW_MAX, out=strain))
        s.ft = _frozen(ft)
        self.ft.history.append(ft)

    def _quantize_ft(self, ft: np.ndarray) -> None:
        """The puck's wire format, in place: 1/256 N and 1/4096 N m, signed 16 bit
        (np.round is np.rint)."""
        q = self._ft_quantum
        ft *= q
        np.rint(ft, out=ft)
        ft /= q
        np.minimum(np.maximum(ft, _FT_LO, out=ft), _FT_HI, out=ft)

    def _finish_ft(self, ft: np.ndarray) -> None:
        """The F/T reading quantised and stored (no sensor fault injected)."""
        self._quantize_ft(ft)
        self.sensed.ft = _frozen(ft)
        self.ft.history.append(ft)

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

    def _apply_sensor_faults(self, strain: np.ndarray, ft: np.ndarray) -> None:
        f = self.faults
        if not f:
            return
        if "strain_saturated" in f:
            strain[f["strain_saturated"]] = RAW_MAX
        if "strain_frozen" in f:
            strain[:] = self.sensed.strain
        if "ft_frozen" in f:
            ft[:] = self.sensed.ft
        if "ft_nan" in f:
            ft[:] = np.nan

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

    def inject_fault(self, name: str, value: Any = True) -> None:
        """Fault injection for reliability tests: strain_saturated (finger index),
        strain_frozen, ft_frozen, ft_nan, finger_stuck (finger index); None clears."""
        allowed = {"strain_saturated", "strain_frozen", "ft_frozen", "ft_nan", "finger_stuck"}
        if name not in allowed:
            raise ValueError(f"fault: unknown {name!r}; allowed: {sorted(allowed)}")
        if value is None:
            self.faults.pop(name, None)
        else:
            self.faults[name] = value

    # --------------------------------------------------------- trials (sim only)

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """True object pose (position, quaternion wxyz) in the robot base frame. For scoring only."""
        if self._obj_qadr is None:
            raise ConfigurationError("sim driver: no object in the scene")
        qa = self._obj_qadr
        return self.data.qpos[qa:qa + 3] - np.array(ROBOT_BASE), self.data.qpos[qa + 3:qa + 7].copy()

    def attach_object_to_hand(self, gap: float = 0.02) -> None:
        """Sim only: put the object just below the palm (its top `gap` [m] from the
        palm surface, its z axis against the approach direction, as if lying on a
        table under the hand) and weld it to ``hand/base`` there."""
        if self._obj_qadr is None:
            raise ConfigurationError("sim driver: no object in the scene")
        m, d = self.model, self.data
        palm = m.site("hand/palm").id
        rp = d.site_xmat[palm].reshape(3, 3)
        r_obj = rp @ np.diag([1.0, -1.0, -1.0])  # turned about the palm's x: object z = -approach
        top = float(self.object_spec.bounding_box()[1][2])
        p_obj = d.site_xpos[palm] + rp[:, 2] * (gap + top)
        q_obj = np.zeros(4)
        mujoco.mju_mat2Quat(q_obj, r_obj.reshape(-1))
        qa, va = self._obj_qadr, self._obj_vadr
        d.qpos[qa:qa + 3] = p_obj
        d.qpos[qa + 3:qa + 7] = q_obj
        d.qvel[va:va + 6] = 0
        mujoco.mj_forward(m, d)
        hb = m.body("hand/base").id
        ob = m.body(OBJECT_BODY).id
        r1 = d.xmat[hb].reshape(3, 3)
        q1inv, qrel = np.zeros(4), np.zeros(4)
        mujoco.mju_negQuat(q1inv, d.xquat[hb])
        mujoco.mju_mulQuat(qrel, q1inv, d.xquat[ob])
        eq = m.equality(PAYLOAD_WELD).id
        m.eq_data[eq, 0:3] = 0.0  # anchor: the object's origin
        m.eq_data[eq, 3:6] = r1.T @ (d.xpos[ob] - d.xpos[hb])
        m.eq_data[eq, 6:10] = qrel
        d.eq_active[eq] = 1
        mujoco.mj_forward(m, d)

    def detach_object(self) -> None:
        """Sim only: release the object welded by `attach_object_to_hand`."""
        if self._obj_qadr is not None:
            self.data.eq_active[self.model.equality(PAYLOAD_WELD).id] = 0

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
            **self._perceived_scene(rng, true_p, true_q, err),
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
            **self._perceived_scene(self._look_rng, true_p, true_q, self._trial_error,
                                    up=self.table.rotation()[:, 2]),
            "frame": self.trial["frame"],
            "look": self._looks,
        }

    def _perceived_scene(self, rng: np.random.Generator, true_p: np.ndarray, true_q: np.ndarray,
                         err: PerceptionError, up: np.ndarray | None = None) -> dict[str, Any]:
        """The perceived object (pose and model, ``spec``) and support surface.

        The "parts" and "box" models: the position off in 3D, each part's shape off by
        `shape_m`, no mass unless `mass_known`; the surface is the table's plane (its
        normal, tilted by `surface_tilt_deg`; its height under the perceived object, off
        by `surface_height_m`), not the object's axes. The "exact" model draws as the
        runs before it did, bit for bit: the normal is the true `up` (base frame) turned
        by the object's orientation error, or without `up` (a reset) the perceived
        object's up axis; the surface under the perceived object's lowest point."""
        spec = self.object_spec
        assert spec is not None
        exact = err.model == "exact"
        perceived_p, perceived_q = _perturb(rng, true_p, true_q, err, vertical=not exact)
        if exact:
            if up is None:  # normal = the perceived object's up axis
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, perceived_q)
                normal = rot.reshape(3, 3)[:, 2]
            else:  # the error's rotation (perceived = error * true) applied to the true up
                t_inv, dq, rot = np.zeros(4), np.zeros(4), np.zeros(9)
                mujoco.mju_negQuat(t_inv, true_q)
                mujoco.mju_mulQuat(dq, perceived_q, t_inv)
                mujoco.mju_quat2Mat(rot, dq)  # (not mju_rotVecQuat: the runs of record drew it so, bit for bit)
                normal = rot.reshape(3, 3) @ np.asarray(up, float)
        else:
            normal = self.table.rotation()[:, 2].copy()
        dz = rng.uniform(*err.surface_height_m) * rng.choice([-1.0, 1.0])
        if err.surface_tilt_deg[1] > 0:  # drawn only when asked: other trials keep their draws
            normal = _tilt(rng, normal, err.surface_tilt_deg)
        if exact:
            surface_point = perceived_p + np.array([0, 0, spec.lowest_point_z(perceived_q) + dz])
            perceived_spec = spec.to_dict()
        else:  # the table's height under the perceived object (base frame: world less the base)
            x, y = float(perceived_p[0]), float(perceived_p[1])
            surface_point = np.array([x, y, self.table.height_at(x, y) - ROBOT_BASE[2] + dz])
            perceived_spec = _perceived_spec(rng, spec, err)
        return {
            "perceived": {"pos": perceived_p.tolist(), "quat": perceived_q.tolist()},
            "surface": {"point": surface_point.tolist(), "normal": normal.tolist()},
            "spec": perceived_spec,
        }

    def _settle_cycle(self) -> None:
        for _ in range(self.substeps):
            self.data.ctrl[self._arm_act] = self._brake_torque()
            mujoco.mj_step(self.model, self.data)
        self._sense()


def _tilt(rng: np.random.Generator, normal: np.ndarray, deg: tuple[float, float]) -> np.ndarray:
    """`normal` rotated by an angle in `deg` about a random axis perpendicular to it."""
    a = rng.normal(size=3)
    axis = np.cross(normal, a)
    axis /= np.linalg.norm(axis)
    theta = math.radians(rng.uniform(*deg))
    # Rodrigues, axis perpendicular to normal
    out = normal * math.cos(theta) + np.cross(axis, normal) * math.sin(theta)
    return out / np.linalg.norm(out)


def _perceived_spec(rng: np.random.Generator, spec: ObjectSpec, err: PerceptionError) -> dict[str, Any]:
    """The object model a perception system gives (the "parts" or "box" model): each
    part's type, sizes and position, sizes and coordinates off by up to `shape_m`
    (uniform, either sign; a size at least 1 mm), its orientation in the object frame;
    no mass unless `mass_known`, no friction. "box": one box, the object's bounding box
    in its own frame, off the same way."""
    m = err.shape_m

    def off(v: Any, floor: float | None = None) -> list[float]:
        out = np.asarray(v, float) + rng.uniform(-m, m, size=len(v)) if m > 0 else np.asarray(v, float)
        return (np.maximum(out, floor) if floor is not None else out).tolist()

    if err.model == "box":
        lo, hi = spec.bounding_box()
        part: dict[str, Any] = {"type": "box", "size": off((hi - lo) / 2, 0.001), "pos": off((hi + lo) / 2),
                                "euler_deg": [0.0, 0.0, 0.0]}
        if err.mass_known:
            part["mass"] = spec.total_mass
        return {"name": spec.name, "parts": [part]}
    parts = []
    for p in spec.parts:
        q: dict[str, Any] = {"type": p.type, "size": off(p.size, 0.001), "pos": off(p.pos),
                             "euler_deg": list(p.euler_deg)}
        if err.mass_known:
            q["mass"] = p.mass
        parts.append(q)
    return {"name": spec.name, "parts": parts}


def _perturb(rng: np.random.Generator, p: np.ndarray, q: np.ndarray,
             err: PerceptionError, vertical: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """A perceived pose: position off by an error of magnitude in `position_m` in a
    random direction (in 3D; horizontal only without `vertical`, the "exact" model's
    draw), orientation off by a rotation of angle in `orientation_deg` about a random axis."""
    mag = rng.uniform(*err.position_m)
    if vertical:
        d = rng.normal(size=3)
        pp = p + mag * d / np.linalg.norm(d)
    else:
        ang = rng.uniform(0, 2 * math.pi)
        pp = p + mag * np.array([math.cos(ang), math.sin(ang), 0.0])
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    theta = math.radians(rng.uniform(*err.orientation_deg))
    dq = np.array([math.cos(theta / 2), *(math.sin(theta / 2) * axis)])
    qq = np.zeros(4)
    mujoco.mju_mulQuat(qq, dq, q)
    return pp, qq
