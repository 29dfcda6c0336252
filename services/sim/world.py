"""``SimWorld``: the simulated EL-E and its world, the engine the sim bus service wraps.

No bus here: commands are method calls, sensors are return values, time is ``time_s`` (sim
time). The service publishes at the rates of DESIGN.md sec 5 by calling the sensor methods when
sim time reaches each period, and renders cameras only while someone subscribes.

Control runs every ``control_dt_s`` (10 ms) between physics steps (2 ms): setpoints are moved
towards their targets at the papers' speeds (zenither 0.2 m/s up, 0.46 m/s down, 002 sec 3;
base accel-limited, 2 m/s max) and fed to MuJoCo servos; a base command older than
``cmd_timeout_s`` is replaced by a stop (watchdog, DESIGN.md sec 5); ``estop`` latches a stop
of every actuator. Odometry integrates noisy wheel encoders (per-run wheel-scale error plus
per-tick noise), so it drifts as wheel odometry does.

API (units and frames in the names)::

    w = SimWorld("phone_on_table")            # scenario name, path or Scenario; seed from it
    w.reset(scenario=None, seed=None)
    w.step(n=1) / w.step_for(seconds); w.time_s
    w.set_base_cmd(v_mps, w_radps); w.set_zenither_target(height_m)
    w.set_tilt(angle_rad, speed_radps); w.set_arm_targets(q_rad[5], max_speed_radps=None)
    w.set_gripper(aperture_m, effort_n)
    w.set_pantilt(pan_rad, tilt_rad); w.estop(); w.clear_estop()
    w.odom() -> Odom; w.zenither_state(); w.tilt_state(); w.arm_state(); w.gripper_state()
    w.finger_wrenches() -> (2, 6); w.forceplate_wrench() -> (6,); w.palm_ir() -> bool
    w.laser_line() -> LaserLine; w.render(camera) -> CameraFrame
    w.set_laser_pointer(on, target_world_xyz, jitter_m=None); w.truth() -> dict; w.warnings() -> dict

    MUJOCO_GL=egl python -m services.sim.world phone_on_table    # drives forward 2 s, prints odom/truth
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from typing import Literal

from pydantic import BaseModel, ConfigDict

from services.common.robot import RobotDescription
from services.sim.cameras import CameraConfig, CameraFrame, CameraRig, extrinsic_errors
from services.sim.laser import LaserConfig, LaserLine, LaserModel
from services.sim.render import RenderState
from services.sim.model import TIMESTEP_S, BuiltWorld, build_world
from services.sim.scenario import Scenario, load


class SimConfig(BaseModel):
    """Engine settings; sensor noise defaults follow the papers' sensors (001 sec 3.2)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    timestep_s: float = TIMESTEP_S
    control_dt_s: float = 0.01
    cmd_timeout_s: float = 0.25            # base watchdog (DESIGN.md sec 5)
    finger_force_noise_n: float = 0.03     # ATI Nano25: ~1/80 N resolution, some noise on top
    finger_torque_noise_nm: float = 0.001
    forceplate_force_noise_n: float = 0.06   # "noise lowers the effective resolution" (001 sec 3.2)
    forceplate_torque_noise_nm: float = 0.005
    pointer_jitter_hz: float = 15.0        # how often the user's hand jitter changes the spot
    finger_integral_gain: float = 100.0    # 1/s: set-point wind-up per metre of blocked error
    finger_overdrive_m: float = 0.02       # furthest the wound-up set-point goes past the command
    finger_blocked_speed_mps: float = 0.005  # a finger slower than this at its set-point is blocked
    noslip_iterations: int = 3             # MuJoCo's noslip solver after the main one (0 = off): soft objects crept out of the grip (README)
    noslip_scope: Literal["soft_grip", "soft_objects", "all"] = "soft_grip"  # while a finger touches a soft object / in a scene with one / always
    laser: LaserConfig = LaserConfig()
    cameras: CameraConfig = CameraConfig()


@dataclass
class Odom:
    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    w_radps: float
    stamp_s: float


@dataclass
class JointState:
    position: np.ndarray
    velocity: np.ndarray
    target: np.ndarray
    stamp_s: float


def _toward(cur: np.ndarray | float, tgt: np.ndarray | float, step_up, step_down=None):
    """Move ``cur`` toward ``tgt`` by at most step_up (increasing) / step_down (decreasing).

    Scalars take a plain-float path: the controller calls this eight times per 10 ms tick, and
    numpy's per-call overhead on scalars was a third of the sim service's time at 20x real time.
    """
    step_down = step_up if step_down is None else step_down
    if isinstance(cur, float) and isinstance(tgt, (float, int)) and isinstance(step_up, float) and isinstance(step_down, float):
        return cur + min(max(float(tgt) - cur, -step_down), step_up)
    d = np.asarray(tgt, float) - np.asarray(cur, float)
    return np.asarray(cur, float) + np.clip(d, -np.asarray(step_down), np.asarray(step_up))


class SimWorld:
    """EL-E in a scenario world. See the module docstring for the API."""

    def __init__(self, scenario: Scenario | str | Path, robot: RobotDescription | None = None, cfg: SimConfig | None = None):
        self.rd = robot or RobotDescription.default()
        self.cfg = cfg or SimConfig()
        self.cameras: CameraRig | None = None
        self.reset(scenario)

    # ------------------------------------------------------------------ lifecycle
    def reset(self, scenario: Scenario | str | Path | None = None, seed: int | None = None) -> None:
        """(Re)load a scenario: same scenario + seed gives the same world and noise."""
        if scenario is not None:
            self.scenario = scenario if isinstance(scenario, Scenario) else load(scenario)
        sc = self.scenario
        if seed is not None:
            sc = sc.model_copy(update={"seed": seed})
            self.scenario = sc
        if self.cameras is not None:
            self.cameras.close()
        self.built: BuiltWorld = build_world(sc, self.rd, self.cfg.timestep_s)
        m = self.m = self.built.model
        self._is_soft_geom = np.zeros(m.ngeom, bool)  # the geoms of the soft objects (towel, slipper)
        for o in self.built.objects:
            if o.object_spec().soft:
                self._is_soft_geom[m.geom_bodyid == m.body(o.name).id] = True
        soft = bool(self._is_soft_geom.any())
        scope = self.cfg.noslip_scope
        m.opt.noslip_iterations = int(self.cfg.noslip_iterations) if (scope == "all" or (soft and scope == "soft_objects")) else 0
        self.d = mujoco.MjData(m)
        self.d.qpos[:] = self.built.home_qpos
        mujoco.mj_forward(m, self.d)
        self.rng = np.random.default_rng(sc.seed)
        self.laser = LaserModel(m, self.built.geom_material, self.rd.laser, self.cfg.laser)
        self.cameras = CameraRig(m, self.rd, self.cfg.cameras, seed=sc.seed)
        self._extrinsic_error = extrinsic_errors(self.cfg.cameras, sc.seed)
        self._steps_per_tick = max(1, round(self.cfg.control_dt_s / m.opt.timestep))
        self._substep = 0
        self._jid = {n: m.joint(n).id for n in ("base_x", "base_y", "base_yaw", "zenither", "laser_tilt", "head_pan", "head_tilt",
                                                "finger_left", "finger_right", *self.rd.arm.joint_names)}
        self._qadr = {n: int(m.jnt_qposadr[j]) for n, j in self._jid.items()}
        self._vadr = {n: int(m.jnt_dofadr[j]) for n, j in self._jid.items()}
        self._act = {m.actuator(i).name: i for i in range(m.nu)}
        self._sens = {m.sensor(i).name: (int(m.sensor_adr[i]), int(m.sensor_dim[i])) for i in range(m.nsensor)}
        self._arm_names = self.rd.arm.joint_names
        self._hand_id = m.body("hand").id
        self._palm_site = m.site("palm_ir").id
        self._spot_mocap = int(m.body_mocapid[m.body("laser_spot").id])
        self._spot_geom = m.geom("laser_spot").id
        self._obj_body = {o.name: m.body(o.name).id for o in self.built.objects if o.object_spec().sheet is None}
        self._sheets = {o.name: _SheetIndex.of(m, self.d, o.name) for o in self.built.objects if o.object_spec().sheet is not None}
        self._flex_name = {sh.flex_id: n for n, sh in self._sheets.items()}
        self._pad_geoms = (m.geom("finger_left_pad").id, m.geom("finger_right_pad").id)
        self._finger_geoms = {self._pad_geoms[0]: "left", m.geom("finger_left_strip").id: "left",
                              self._pad_geoms[1]: "right", m.geom("finger_right_strip").id: "right"}
        # "soft_grip": the noslip solver runs while a finger touches a soft object (checked every control tick)
        self._soft_grip_watch = scope == "soft_grip" and soft and self.cfg.noslip_iterations > 0
        self._is_finger_geom = np.zeros(m.ngeom, bool)
        self._is_finger_geom[list(self._finger_geoms)] = True
        q = self.d.qpos
        # targets (what was commanded) and setpoints (rate-limited, fed to the servos)
        self._v_cmd = self._w_cmd = 0.0
        self._v_set = self._w_set = 0.0
        self._base_cmd_time = -1e9
        self._zen_tgt = self._zen_set = float(q[self._qadr["zenither"]])
        self._tilt_tgt = self._tilt_set = float(q[self._qadr["laser_tilt"]])
        self._tilt_speed = self.rd.laser.tilt_max_speed_radps
        self._arm_tgt = np.array([q[self._qadr[n]] for n in self._arm_names])
        self._arm_set = self._arm_tgt.copy()
        self._arm_speed = self.rd.arm.max_joint_speed_radps
        half = float(q[self._qadr["finger_left"]])
        self._grip_tgt = self._grip_set = half
        self._grip_effort = self.rd.gripper.max_effort_n / 2
        self._grip_int = [0.0, 0.0]
        self._pan_tgt = self._pan_set = 0.0
        self._ptilt_tgt = self._ptilt_set = 0.0
        self._estop = False
        self.paused: frozenset[str] = frozenset()  # actuators whose motion is paused (their owner is not heard from)
        # odometry: per-run wheel scale errors + per-tick noise
        n = sc.noise
        self._wheel_scale = 1.0 + self.rng.normal(0.0, n.odom_wheel_scale_sigma, 2)
        self._wheel_noise = n.odom_wheel_noise_sigma
        self._odom = np.zeros(3)
        self._odom_vw = np.zeros(2)
        # laser pointer
        self._pointer_on = False
        self._pointer_target = np.zeros(3)
        self._pointer_sigma_rad = math.radians(n.laser_aim_sigma_deg)
        self._pointer_next_jitter = 0.0
        self._pointer_hit: np.ndarray | None = None
        self._popups = 0  # pop-up boxes spawned (spawn_box)
        self._hide_spot()
        self._control()

    # ------------------------------------------------------------------ time
    @property
    def time_s(self) -> float:
        return float(self.d.time)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps, running the controller every ``control_dt_s``."""
        m, d = self.m, self.d
        while n > 0:
            if self._substep == 0:
                self._control()
                if self._soft_grip_watch:
                    m.opt.noslip_iterations = self.cfg.noslip_iterations if self.fingers_touch_soft() else 0
            k = min(n, self._steps_per_tick - self._substep)
            mujoco.mj_step(m, d, k)
            self._substep = (self._substep + k) % self._steps_per_tick
            n -= k

    def fingers_touch_soft(self) -> bool:
        """A finger geom is in contact with a soft object's geom (the towel, the slipper)."""
        nc = self.d.ncon
        if nc == 0:
            return False
        g = self.d.contact.geom[:nc]
        a, b = g[:, 0], g[:, 1]
        return bool(np.any((self._is_finger_geom[a] & self._is_soft_geom[b]) | (self._is_finger_geom[b] & self._is_soft_geom[a])))

    def step_for(self, seconds: float) -> None:
        self.step(max(1, round(seconds / self.m.opt.timestep)))

    # ------------------------------------------------------------------ commands
    def set_base_cmd(self, v_mps: float, w_radps: float) -> None:
        """Linear / angular velocity command; clipped to the base limits; refreshes the watchdog."""
        b = self.rd.base
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            raise ValueError("non-finite base command")
        self._v_cmd = float(np.clip(v_mps, -b.max_speed_mps, b.max_speed_mps))
        self._w_cmd = float(np.clip(w_radps, -b.max_yaw_rate_radps, b.max_yaw_rate_radps))
        self._base_cmd_time = self.time_s

    def set_zenither_target(self, height_m: float) -> None:
        z = self.rd.zenither
        self._zen_tgt = float(np.clip(_finite(height_m), z.min_height_m, z.max_height_m))

    def set_tilt(self, angle_rad: float, speed_radps: float | None = None) -> None:
        lz = self.rd.laser
        self._tilt_tgt = float(np.clip(_finite(angle_rad), lz.tilt_min_rad, lz.tilt_max_rad))
        if speed_radps is not None:
            self._tilt_speed = float(np.clip(abs(_finite(speed_radps)), 1e-3, lz.tilt_max_speed_radps))

    def set_arm_targets(self, q_rad, max_speed_radps: float | None = None, joint_speeds_radps=None) -> None:
        """Joint targets (``RobotDescription.arm.joint_names`` order); optional slew limit, for
        every joint or per joint (``joint_speeds_radps``, each clipped to ``max_speed_radps`` and
        the arm's maximum: a coordinated move when they are in proportion to the distances)."""
        q = np.asarray(q_rad, float)
        if q.shape != (5,) or not np.all(np.isfinite(q)):
            raise ValueError("arm targets must be 5 finite angles")
        self._arm_tgt = np.clip(q, self.rd.arm.q_min_rad, self.rd.arm.q_max_rad)
        top = self.rd.arm.max_joint_speed_radps
        if max_speed_radps is not None:
            top = float(np.clip(abs(_finite(max_speed_radps)), 1e-3, top))
            self._arm_speed = top
        if joint_speeds_radps is not None:
            js = np.asarray(joint_speeds_radps, float)
            if js.shape != (5,) or not np.all(np.isfinite(js)):
                raise ValueError("arm joint speeds must be 5 finite numbers")
            self._arm_speed = np.clip(np.abs(js), 1e-3, top)

    def set_gripper(self, aperture_m: float, effort_n: float) -> None:
        """Aperture between the pads and the closing force limit per finger."""
        g = self.rd.gripper
        tgt = float(np.clip(_finite(aperture_m), g.min_aperture_m, g.max_aperture_m)) / 2
        self._grip_effort = float(np.clip(abs(_finite(effort_n)), 0.0, g.max_effort_n))
        if tgt != self._grip_tgt:
            self._grip_int = [0.0, 0.0]          # a new target starts without wind-up
        self._grip_tgt = tgt

    def set_pantilt(self, pan_rad: float, tilt_rad: float) -> None:
        h = self.rd.head
        self._pan_tgt = float(np.clip(_finite(pan_rad), h.pan_min_rad, h.pan_max_rad))
        self._ptilt_tgt = float(np.clip(_finite(tilt_rad), h.tilt_min_rad, h.tilt_max_rad))

    def hold_setpoint(self, actuator: str) -> None:
        """Make a paused actuator's set-point its target (zenither, tilt, arm, pantilt): it stays
        exactly where the pause left it, with no nudge toward the measured position."""
        if actuator == "zenither":
            self._zen_tgt = self._zen_set
        elif actuator == "tilt":
            self._tilt_tgt = self._tilt_set
        elif actuator == "arm":
            self._arm_tgt = np.array(self._arm_set, float)
        elif actuator == "pantilt":
            self._pan_tgt, self._ptilt_tgt = self._pan_set, self._ptilt_set
        else:
            raise ValueError(f"no set-point to hold for {actuator!r}")

    def estop(self) -> None:
        """Latched stop: every actuator holds where it is until :meth:`clear_estop`."""
        if self._estop:
            return
        self._estop = True
        q = self.d.qpos
        self._v_cmd = self._w_cmd = 0.0
        self._zen_tgt = self._zen_set = float(q[self._qadr["zenither"]])
        self._tilt_tgt = self._tilt_set = float(q[self._qadr["laser_tilt"]])
        self._arm_tgt = self._arm_set = np.array([q[self._qadr[n]] for n in self._arm_names])
        self._grip_tgt = self._grip_set
        self._pan_tgt, self._ptilt_tgt = self._pan_set, self._ptilt_set

    def clear_estop(self) -> None:
        self._estop = False

    @property
    def estopped(self) -> bool:
        return self._estop

    # ------------------------------------------------------------------ controller
    def _control(self) -> None:
        m, d, rd = self.m, self.d, self.rd
        dt = self._steps_per_tick * m.opt.timestep
        b = rd.base
        stale = (self.time_s - self._base_cmd_time) > self.cfg.cmd_timeout_s
        v_t, w_t = (0.0, 0.0) if (stale or self._estop) else (self._v_cmd, self._w_cmd)
        if self._estop:
            self._v_set = self._w_set = 0.0
        self._v_set = float(_toward(self._v_set, v_t, b.max_accel_mps2 * dt))
        self._w_set = float(_toward(self._w_set, w_t, b.max_yaw_accel_radps2 * dt))
        th = d.qpos[self._qadr["base_yaw"]]
        ctrl = d.ctrl
        ctrl[self._act["base_x"]] = self._v_set * math.cos(th)
        ctrl[self._act["base_y"]] = self._v_set * math.sin(th)
        ctrl[self._act["base_yaw"]] = self._w_set
        if not self._estop:
            # a paused actuator's set-point stays where it is (its target is kept: it goes on
            # when the pause ends); the servos hold the set-point
            z, paused = rd.zenither, self.paused
            if "zenither" not in paused:
                self._zen_set = float(_toward(self._zen_set, self._zen_tgt, z.up_speed_mps * dt, z.down_speed_mps * dt))
            if "tilt" not in paused:
                self._tilt_set = float(_toward(self._tilt_set, self._tilt_tgt, self._tilt_speed * dt))
            if "arm" not in paused:
                self._arm_set = _toward(self._arm_set, self._arm_tgt, self._arm_speed * dt)
            self._grip_set = float(_toward(self._grip_set, self._grip_tgt, rd.gripper.max_speed_mps * dt))
            if "pantilt" not in paused:
                sp = rd.head.pantilt_max_speed_radps * dt
                self._pan_set = float(_toward(self._pan_set, self._pan_tgt, sp))
                self._ptilt_set = float(_toward(self._ptilt_set, self._ptilt_tgt, sp))
        ctrl[self._act["zenither"]] = self._zen_set
        ctrl[self._act["laser_tilt"]] = self._tilt_set
        for i, n in enumerate(self._arm_names):
            ctrl[self._act[n]] = self._arm_set[i]
        # Finger servos with integral action, like the gripper motor's controller: a finger
        # blocked by an object winds its set-point past the object (up to FINGER_OVERDRIVE_M) so
        # it presses with the commanded effort (the force cap) even when the object is thin.
        for i, f in enumerate(("finger_left", "finger_right")):
            err = self._grip_set - self.d.qpos[self._qadr[f]]
            settled = self._grip_set == self._grip_tgt and abs(self.d.qvel[self._vadr[f]]) < self.cfg.finger_blocked_speed_mps
            if settled and not self._estop:      # anti-windup: only a blocked, settled finger winds up
                lim = self.cfg.finger_overdrive_m
                self._grip_int[i] = min(max(float(self._grip_int[i] + self.cfg.finger_integral_gain * err * dt), -lim), lim)
            ctrl[self._act[f]] = self._grip_set + self._grip_int[i]
            m.actuator_forcerange[self._act[f]] = (-self._grip_effort, self._grip_effort)
        ctrl[self._act["head_pan"]] = self._pan_set
        ctrl[self._act["head_tilt"]] = self._ptilt_set
        self._integrate_odom(dt)
        self._update_pointer()

    def _integrate_odom(self, dt: float) -> None:
        """Wheel-encoder odometry (ERRATIC differential drive, 001 sec 3.2) with drift."""
        d, b = self.d, self.rd.base
        th = d.qpos[self._qadr["base_yaw"]]
        xd, yd = d.qvel[self._vadr["base_x"]], d.qvel[self._vadr["base_y"]]
        v = math.cos(th) * xd + math.sin(th) * yd
        w = d.qvel[self._vadr["base_yaw"]]
        half = b.wheel_separation_m / 2
        wheels = np.array([v - w * half, v + w * half])             # left, right rim speeds (m/s)
        meas = wheels * self._wheel_scale * (1.0 + self.rng.normal(0.0, self._wheel_noise, 2))
        vm = float(meas.mean())
        wm = float((meas[1] - meas[0]) / b.wheel_separation_m)
        o = self._odom
        mid = o[2] + 0.5 * wm * dt
        o[0] += vm * math.cos(mid) * dt
        o[1] += vm * math.sin(mid) * dt
        o[2] = (o[2] + wm * dt + math.pi) % (2 * math.pi) - math.pi
        self._odom_vw[:] = (vm, wm)

    # ------------------------------------------------------------------ sensors
    def odom(self) -> Odom:
        o = self._odom
        return Odom(float(o[0]), float(o[1]), float(o[2]), float(self._odom_vw[0]), float(self._odom_vw[1]), self.time_s)

    def _joint(self, name: str) -> tuple[float, float]:
        return float(self.d.qpos[self._qadr[name]]), float(self.d.qvel[self._vadr[name]])

    def zenither_state(self) -> JointState:
        """Carriage height (= laser tilt-axis height above the floor, m)."""
        p, v = self._joint("zenither")
        return JointState(np.array([p]), np.array([v]), np.array([self._zen_tgt]), self.time_s)

    def _tilt_encoder(self) -> float:
        res = math.radians(self.rd.laser.tilt_encoder_resolution_deg)
        return round(self._joint("laser_tilt")[0] / res) * res

    def tilt_state(self) -> JointState:
        """Tilt angle as the servo's encoder reads it (0.3 deg steps, 001 sec 3.2)."""
        return JointState(np.array([self._tilt_encoder()]), np.array([self._joint("laser_tilt")[1]]), np.array([self._tilt_tgt]), self.time_s)

    def arm_state(self) -> JointState:
        q = np.array([self._joint(n)[0] for n in self._arm_names])
        qd = np.array([self._joint(n)[1] for n in self._arm_names])
        return JointState(q, qd, self._arm_tgt.copy(), self.time_s)

    def _pantilt_encoder(self) -> tuple[float, float]:
        """(pan, tilt) as the head's encoders read them (``pantilt_encoder_resolution_deg`` steps)."""
        res = math.radians(self.rd.head.pantilt_encoder_resolution_deg)
        return (round(self._joint("head_pan")[0] / res) * res, round(self._joint("head_tilt")[0] / res) * res)

    def pantilt_state(self) -> JointState:
        """Pan/tilt positions as the encoders read them (quantised), velocities, targets."""
        return JointState(np.array(self._pantilt_encoder()),
                          np.array([self._joint("head_pan")[1], self._joint("head_tilt")[1]]),
                          np.array([self._pan_tgt, self._ptilt_tgt]), self.time_s)

    def gripper_state(self) -> dict:
        """Aperture between the pads (m), its target and the effort limit (N per finger)."""
        ap = self._joint("finger_left")[0] + self._joint("finger_right")[0]
        return {"aperture_m": ap, "target_m": 2 * self._grip_tgt, "effort_n": self._grip_effort, "stamp_s": self.time_s}

    def _sensor(self, name: str) -> np.ndarray:
        a, n = self._sens[name]
        return self.d.sensordata[a:a + n].copy()

    def finger_wrenches(self) -> np.ndarray:
        """(2, 6) [fx fy fz tx ty tz] of the left and right finger in their sensor frames, noisy."""
        c = self.cfg
        out = np.zeros((2, 6))
        for i, s in enumerate(("left", "right")):
            out[i, :3] = self._sensor(f"finger_{s}_force") + self.rng.normal(0, c.finger_force_noise_n, 3)
            out[i, 3:] = self._sensor(f"finger_{s}_torque") + self.rng.normal(0, c.finger_torque_noise_nm, 3)
        return out

    def forceplate_wrench(self) -> np.ndarray:
        """(6,) wrench under the arm (carriage frame axes): AMTI HE6X6 range, resolution, noise."""
        fp, c = self.rd.forceplate, self.cfg
        w = np.concatenate([self._sensor("forceplate_force"), self._sensor("forceplate_torque")])
        w[:3] += self.rng.normal(0, c.forceplate_force_noise_n, 3)
        w[3:] += self.rng.normal(0, c.forceplate_torque_noise_nm, 3)
        res = np.array([fp.resolution_xy_n, fp.resolution_xy_n, fp.resolution_z_n] + [fp.resolution_torque_nm] * 3)
        lim = np.array([fp.max_force_xy_n, fp.max_force_xy_n, fp.max_force_z_n] + [fp.max_torque_nm] * 3)
        return np.clip(np.round(w / res) * res, -lim, lim)

    def palm_ir(self) -> bool:
        """IR beam in the palm: something between the fingers within the beam length."""
        d = self.d
        pos = d.site_xpos[self._palm_site].copy()
        axis = d.xmat[self._hand_id].reshape(3, 3)[:, 0].copy()
        gid = np.zeros(1, np.int32)
        dist = mujoco.mj_ray(self.m, d, pos, axis, np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, self._hand_id, gid)
        return bool(0.0 <= dist <= self.rd.gripper.ir_beam_length_m)

    def laser_line(self) -> LaserLine:
        ranges, inten = self.laser.scan(self.d, self.rng)
        return LaserLine(ranges_m=ranges, intensities=inten, angle_min_rad=self.laser.angle_min,
                         angle_increment_rad=self.laser.angle_inc, tilt_rad=self._tilt_encoder(),
                         carriage_height_m=self._joint("zenither")[0], stamp_s=self.time_s)

    def render(self, camera: str, noise: bool = True) -> CameraFrame:
        """A camera image with the pose the robot would compute for it (``camera_pose_reported``)."""
        # Poses in MjData lag qpos by one step after mj_step; refresh them (and the mocap spot).
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_camlight(self.m, self.d)
        mujoco.mj_flex(self.m, self.d)
        frame = self.cameras.render(self.d, camera, noise)
        frame.T_camera_in_base = self.camera_pose_reported(camera, frame.T_camera_in_base)
        return frame

    def render_state(self, cameras) -> RenderState:
        """A copy of what rendering ``cameras`` at this step needs, for `RenderThread` (which
        renders it later, in its own thread): joint positions, mocap poses (the laser spot, the
        pop-up boxes), the time and each camera's reported pose. KeyError for an unknown camera."""
        unknown = [c for c in cameras if c not in self.cameras.sizes]
        if unknown:
            raise KeyError(f"no camera {unknown[0]!r} (cameras: {', '.join(self.cameras.names)})")
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_camlight(self.m, self.d)
        poses = {c: self.camera_pose_reported(c, self.cameras.pose_in_base(self.d, c)) for c in cameras}
        return RenderState(model=self.m, seed=int(self.scenario.seed), time_s=self.time_s, qpos=self.d.qpos.copy(),
                           mocap_pos=self.d.mocap_pos.copy(), mocap_quat=self.d.mocap_quat.copy(), poses=poses)

    def camera_pose_reported(self, camera: str, t_exact: np.ndarray | None = None) -> np.ndarray:
        """Pose (OpenCV optical, in base) an image of ``camera`` carries: the robot description at
        the pan/tilt encoder readings (omni: its fixed mount), times the seeded extrinsic error
        (``CameraConfig``). The hand and chase cameras carry MuJoCo's pose (no arm model here)."""
        cc = self.cfg.cameras
        if t_exact is None:
            mujoco.mj_kinematics(self.m, self.d)
            mujoco.mj_camlight(self.m, self.d)
            t_exact = self.cameras.pose_in_base(self.d, camera)
        if not cc.pose_from_encoders or camera in ("hand", "chase"):
            t = np.asarray(t_exact, float)
        elif camera in self.rd.OMNI_CAMERAS:
            t = self.rd.omni_in_base(camera)
        else:
            left, right = self.rd.stereo_in_base(*self._pantilt_encoder())
            t = left if camera == "stereo_left" else right
        return t @ self._extrinsic_error.get(camera, np.eye(4))

    # ------------------------------------------------------------------ sim-only
    def user_hand_world(self) -> np.ndarray:
        """Where the simulated user holds the laser pointer: the seated person's hand, else the
        scenario's ``user_hand_m`` (a standing user)."""
        p = self.scenario.person
        if p is None:
            return np.array(self.scenario.user_hand_m, float)
        yaw = math.radians(p.yaw_deg)
        lx, ly, lz = 0.29, 0.25, p.hand_height_m
        return np.array([p.x_m + math.cos(yaw) * lx - math.sin(yaw) * ly, p.y_m + math.sin(yaw) * lx + math.cos(yaw) * ly, lz])

    def set_laser_pointer(self, on: bool, target_world_xyz=None, jitter_m: float | None = None) -> None:
        """Turn the user's laser pointer on (aimed at a world point, with hand jitter) or off.

        The jitter is the scenario's ``noise.laser_aim_sigma_deg`` (angular, 1 sigma per axis)
        unless ``jitter_m`` is given: then it is that 1-sigma spread at the target's distance.
        """
        self._pointer_on = bool(on)
        if on:
            t = np.asarray(target_world_xyz, float)
            if t.shape != (3,) or not np.all(np.isfinite(t)):
                raise ValueError("laser pointer target must be 3 finite numbers")
            if jitter_m is not None and not (math.isfinite(jitter_m) and jitter_m >= 0):
                raise ValueError("jitter_m must be finite and >= 0")
            dist = float(np.linalg.norm(t - self.user_hand_world()))
            if dist < 1e-3:
                raise ValueError("laser pointer target is at the user's hand")
            self._pointer_sigma_rad = (math.radians(self.scenario.noise.laser_aim_sigma_deg) if jitter_m is None
                                       else math.atan2(float(jitter_m), dist))
            self._pointer_target = t
            self._pointer_next_jitter = self.time_s
        self._update_pointer()

    def laser_spot_world(self) -> np.ndarray | None:
        return None if self._pointer_hit is None else self._pointer_hit.copy()

    def _hide_spot(self) -> None:
        self.d.mocap_pos[self._spot_mocap] = (0.0, 0.0, -5.0)
        self._pointer_hit = None

    def _update_pointer(self) -> None:
        if not self._pointer_on:
            if self._pointer_hit is not None:
                self._hide_spot()
            return
        if self.time_s + 1e-9 < self._pointer_next_jitter:
            return
        self._pointer_next_jitter = self.time_s + 1.0 / self.cfg.pointer_jitter_hz
        hand = self.user_hand_world()
        aim = self._pointer_target - hand
        aim /= np.linalg.norm(aim)
        sig = self._pointer_sigma_rad
        # jitter: rotate the aim by small random angles about two axes perpendicular to it
        u = np.cross(aim, [0.0, 0.0, 1.0])
        u = u / np.linalg.norm(u) if np.linalg.norm(u) > 1e-6 else np.array([1.0, 0.0, 0.0])
        v = np.cross(aim, u)
        a, b = self.rng.normal(0.0, sig, 2)
        # the user's constant aiming error (scenario noise.laser_aim_bias_deg: right, up); u is the
        # aim's right and v its down for any aim that is not vertical
        bias_right, bias_up = self.scenario.noise.laser_aim_bias_deg
        a, b = a + math.radians(bias_right), b - math.radians(bias_up)
        ray = aim + a * u + b * v
        ray /= np.linalg.norm(ray)
        gid = np.zeros(1, np.int32)
        normal = np.zeros(3)
        exclude = self.m.body("person").id if self.scenario.person is not None else -1
        dist = mujoco.mj_ray(self.m, self.d, hand, ray, np.array([1, 0, 1, 0, 0, 0], np.uint8), 1, exclude, gid, normal)
        if dist < 0:
            self._hide_spot()
            return
        hit = hand + dist * ray
        self._pointer_hit = hit
        self.d.mocap_pos[self._spot_mocap] = hit

    def spawn_box(self, size_m, x_m: float, y_m: float, yaw_rad: float = 0.0) -> str:
        """Sim only (the pop-up obstacle of issue 10's benchmark): a box of ``size_m`` (full
        lengths x, y, z) standing on the floor at (``x_m``, ``y_m``) in ``world`` with yaw
        ``yaw_rad``, from now on. One of `POPUP_SLOTS` fixed (mocap) boxes is resized and moved;
        the oldest is reused when all are out. Returns its body name."""
        from services.sim.model import POPUP_SLOTS

        half = np.asarray(size_m, dtype=float).reshape(3) / 2.0
        if not (np.isfinite(half).all() and (half > 0.0).all() and np.isfinite([x_m, y_m, yaw_rad]).all()):
            raise ValueError("a box needs a finite, positive size and a finite pose")
        slot = self._popups % POPUP_SLOTS
        self._popups += 1
        name = f"popup{slot}"
        m, d = self.m, self.d
        gid = m.geom(name).id
        m.geom_size[gid] = half
        m.geom_rbound[gid] = float(np.linalg.norm(half))
        m.geom_aabb[gid] = (0.0, 0.0, 0.0, *half)
        mid = int(m.body_mocapid[m.body(name).id])
        d.mocap_pos[mid] = (x_m, y_m, half[2])
        d.mocap_quat[mid] = (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))
        mujoco.mj_kinematics(m, d)  # the laser's next rays see it
        return name

    def clear_boxes(self) -> None:
        """Park every pop-up box below the floor again (the world as loaded)."""
        from services.sim.model import POPUP_SLOTS

        for i in range(POPUP_SLOTS):
            mid = int(self.m.body_mocapid[self.m.body(f"popup{i}").id])
            self.d.mocap_pos[mid] = (-50.0 - i, -50.0, -5.0)
        self._popups = 0
        mujoco.mj_kinematics(self.m, self.d)

    def robot_pose_world(self) -> tuple[float, float, float]:
        q = self.d.qpos
        return float(q[self._qadr["base_x"]]), float(q[self._qadr["base_y"]]), float(q[self._qadr["base_yaw"]])

    def object_pose_world(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """An object's frame in the world: its body's; a sheet's from its vertices (`_SheetIndex.pose`)."""
        if name in self._sheets:
            return self._sheets[name].pose(self.d)
        bid = self._obj_body[name]
        return self.d.xpos[bid].copy(), self.d.xquat[bid].copy()

    def gripper_contacts(self) -> list[dict]:
        """Contacts of each finger with objects/surfaces: finger, geom, body, normal force (N)."""
        m, d = self.m, self.d
        out = []
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            for k in (0, 1):
                mine, other = int(c.geom[k]), int(c.geom[1 - k])
                if mine in self._finger_geoms and other not in self._finger_geoms:
                    if other >= 0:
                        geom, body = m.geom(other).name, m.body(m.geom_bodyid[other]).name
                    else:  # a flex: the sheet object's name for both
                        geom = body = self._flex_name.get(int(c.flex[1 - k]), "flex")
                    mujoco.mj_contactForce(m, d, i, f6)
                    out.append({"finger": self._finger_geoms[mine], "geom": geom, "body": body,
                                "normal_force_n": float(f6[0]), "position_m": tuple(float(v) for v in c.pos)})
        return out

    def truth(self) -> dict:
        """Ground truth for the evaluation harness and tests only (``<ns>/sim/truth/**``)."""
        x, y, yaw = self.robot_pose_world()
        objs = {}
        for n in (*self._obj_body, *self._sheets):
            p, q = self.object_pose_world(n)
            objs[n] = {"pos_m": p.tolist(), "quat_wxyz": q.tolist()}
        return {"stamp_s": self.time_s, "robot": {"x_m": x, "y_m": y, "yaw_rad": yaw}, "objects": objs,
                "gripper_contacts": self.gripper_contacts(),
                "laser_spot_m": None if self._pointer_hit is None else self._pointer_hit.tolist(),
                "finger_pads_m": [self.d.geom_xpos[g].tolist() for g in self._pad_geoms]}

    def warnings(self) -> dict[str, int]:
        """Non-zero MuJoCo warning counters (instability, contact buffer, bad qacc ...)."""
        out = {}
        for i in range(len(mujoco.mjtWarning.__members__) - 1):
            n = int(self.d.warning[i].number)
            if n:
                out[mujoco.mjtWarning(i).name] = n
        return out

    def close(self) -> None:
        if self.cameras is not None:
            self.cameras.close()
            self.cameras = None


@dataclass(frozen=True)
class _SheetIndex:
    """Where a sheet's (`objects.Sheet`) vertices are in ``flexvert_xpos`` and which of them make
    its edges, from the grid as built (the frame body's x and y)."""

    flex_id: int
    vert_adr: int
    vert_num: int
    radius_m: float
    x_lo: np.ndarray   # vertex masks: the edge at the sheet's -x, +x, -y, +y
    x_hi: np.ndarray
    y_lo: np.ndarray
    y_hi: np.ndarray

    @staticmethod
    def of(m: mujoco.MjModel, d: mujoco.MjData, name: str) -> _SheetIndex:
        fid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_FLEX, name)
        adr, num = int(m.flex_vertadr[fid]), int(m.flex_vertnum[fid])
        mujoco.mj_kinematics(m, d)
        mujoco.mj_flex(m, d)
        bid = m.body(name).id
        local = (d.flexvert_xpos[adr:adr + num] - d.xpos[bid]) @ d.xmat[bid].reshape(3, 3)
        x, y = local[:, 0], local[:, 1]
        tol = 1e-6
        return _SheetIndex(fid, adr, num, float(m.flex_radius[fid]), x <= x.min() + tol, x >= x.max() - tol,
                           y <= y.min() + tol, y >= y.max() - tol)

    def pose(self, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(position, quat wxyz) of the sheet like a rigid object's frame: the vertices' centroid
        lowered by the collision half-thickness (the bottom face), x from its -x edge to its +x edge,
        z the normal of x and the -y -> +y direction (up for a sheet lying face up)."""
        v = d.flexvert_xpos[self.vert_adr:self.vert_adr + self.vert_num]
        ex = v[self.x_hi].mean(0) - v[self.x_lo].mean(0)
        ey = v[self.y_hi].mean(0) - v[self.y_lo].mean(0)
        ex /= max(np.linalg.norm(ex), 1e-12)
        ez = np.cross(ex, ey)
        ez /= max(np.linalg.norm(ez), 1e-12)
        R = np.column_stack([ex, np.cross(ez, ex), ez])
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, R.reshape(-1))
        return v.mean(0) - self.radius_m * ez, q


def _finite(x: float) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError("non-finite command")
    return x


if __name__ == "__main__":
    w = SimWorld(sys.argv[1] if len(sys.argv) > 1 else "phone_on_table")
    for _ in range(200):
        w.set_base_cmd(0.5, 0.2)
        w.step(5)
    print("odom", w.odom())
    print("truth robot", w.truth()["robot"], "warnings", w.warnings())
