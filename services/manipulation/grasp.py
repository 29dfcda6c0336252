"""The overhead grasp of 001 sec 4.4.1 as a pure state machine: readings in, set-points out.

The gripper starts 20 cm above the surface, directly above the grasp point with the fingers at
the commanded yaw (the service moves it there: step ``approach``). Then:

1. ``descend``: lower the fingertips until the palm IR sees something between the fingers, the
   force plate feels a contact, or a finger feels more than 1.0 N in the vertical direction
   (finger x, along the fingers); or until it has descended too far (``bottom``).
   ``recentre`` (not in the papers, ``finger_on_top="recentre"``): when ONE finger's vertical
   force ended the descent and the palm IR saw nothing, that finger stands on the object's edge
   (a cup's rim): rise, move toward that finger along the closing axis, descend again; with
   ``recentre_with_palm_ir`` also when the palm IR saw the object first (a flat object nearly as
   wide as the aperture, one finger on its edge).
   ``relieve`` (not in the papers, ``relieve_press``): after a finger's or the force plate's
   contact, rise slowly until the fingertips no longer press (the descent's overshoot).
2. ``close``: close the gripper until it presses against the object or the surface; if neither
   finger feels more than 8 N and the fingers did not reach their minimum gap, ``raise`` by a
   small amount and close again, repeatedly. The 8 N is read across the fingers by default
   (``close_stop_force="squeeze"``), so the fingertips' axial press left from the descent does not
   end the close before the fingers move; ``"magnitude"`` is the literal whole force.
3. ``lift``: move the gripper up by 10 cm.
4. ``check``: if both fingers read less than 1.5 N nothing is held: a grasp failure.

`OverheadGrasp.step(readings)` returns a `Setpoint` (the fingertips' height to hold or move to,
the gripper's aperture and effort, whether a contact is expected so the collision monitor lets
it pass); `outcome` is set when it ends, with the step that ended it and the readings. The
service supplies the readings and turns set-points into arm and gripper commands.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from schemas.common import Pose2D
from services.common.frames import base_to_odom, odom_to_base
from services.manipulation.config import GraspConfig


@dataclass
class Readings:
    t_s: float
    tips_z_m: float                 # the fingertips' height (base), from the arm's encoders
    aperture_m: float
    aperture_vel_mps: float
    left_f: np.ndarray              # finger forces (3,), finger frame: x along the fingers
    right_f: np.ndarray
    palm_ir: bool
    plate_fz_n: float


@dataclass
class Setpoint:
    tips_z_m: float
    aperture_m: float
    effort_n: float
    expect_contact: bool
    shift_m: float = 0.0    # the fingertips' midpoint this far from the grasp point toward the LEFT finger


@dataclass
class Outcome:
    outcome: str          # succeeded | failed
    step: str             # the step that ended it
    reason: str
    left_n: float
    right_n: float
    aperture_m: float
    lifted_m: float = 0.0
    shift_m: float = 0.0    # where it went down: this far from the grasp point toward the left finger


@dataclass
class Event:
    t_s: float
    step: str
    text: str


@dataclass
class OverheadGrasp:
    cfg: GraspConfig
    surface_m: float
    max_aperture_m: float
    rate_hz: float = 50.0
    phase: str = "descend"
    outcome: Outcome | None = None
    events: list[Event] = field(default_factory=list)
    contact: str = ""

    def __post_init__(self) -> None:
        self._t0 = self._phase_t0 = None
        self._z_cmd = None
        self._f0 = None
        self._fz0 = 0.0
        self._raises = 0
        self._z_closed = 0.0
        self._settled_since = None
        self._check: list[tuple[float, float]] = []
        self._ir_z: float | None = None
        self._t_last: float | None = None
        self._v = 0.0
        self._bottom_z = self.surface_m - self.cfg.descend_below_surface_m
        self._shift = 0.0           # the set-point's sideways offset (toward the left finger), m
        self._shift_goal = 0.0
        self._recentres = 0
        self._sub = ""              # the recentre's sub-step: rise, shift, settle
        self._relief_z0 = 0.0       # the fingertips' height where the relief started

    # -- helpers --------------------------------------------------------------------------------
    def _enter(self, r: Readings, phase: str, text: str) -> None:
        self.phase = phase
        self._phase_t0 = r.t_s
        self._settled_since = None
        self.events.append(Event(r.t_s, phase, text))

    def _tared(self, r: Readings) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(r.left_f, float)[:3] - self._f0[0], np.asarray(r.right_f, float)[:3] - self._f0[1]

    @staticmethod
    def _mags(r: Readings) -> tuple[float, float]:
        return float(np.linalg.norm(np.asarray(r.left_f)[:3])), float(np.linalg.norm(np.asarray(r.right_f)[:3]))

    def _finish(self, r: Readings, outcome: str, reason: str, lifted: float = 0.0) -> Setpoint:
        lf, rf = self._mags(r)
        self.outcome = Outcome(outcome, self.phase, reason, lf, rf, r.aperture_m, lifted, self._shift)
        self.events.append(Event(r.t_s, "done", f"{outcome}: {reason}"))
        return Setpoint(r.tips_z_m, r.aperture_m if outcome == "failed" else self.cfg.min_aperture_m,
                        self.cfg.close_effort_n, True, self._shift)

    def _close_sp(self, z: float, expect: bool = True) -> Setpoint:
        return Setpoint(z, self.cfg.min_aperture_m, self.cfg.close_effort_n, expect, self._shift)

    def _open_sp(self) -> Setpoint:
        """The fingertips at the commanded height, the gripper open (descend, recentre, relieve)."""
        return Setpoint(self._z_cmd, self.max_aperture_m, self.cfg.close_effort_n, True, self._shift)

    def _on_top(self, lt: np.ndarray, rt: np.ndarray) -> str:
        """'left' / 'right' when that finger alone feels the vertical contact (the other below
        half the contact threshold), else ''."""
        lv, rv, c = abs(float(lt[0])), abs(float(rt[0])), self.cfg.finger_contact_n
        if lv > c and rv < c / 2:
            return "left"
        if rv > c and lv < c / 2:
            return "right"
        return ""

    # -- the machine ----------------------------------------------------------------------------
    def step(self, r: Readings) -> Setpoint:
        c = self.cfg
        dt = 1.0 / self.rate_hz if self._t_last is None else min(max(r.t_s - self._t_last, 0.0), 0.5)
        self._t_last = r.t_s
        if self._t0 is None:  # the first reading: the tare (fingers and plate at rest above the point)
            self._t0 = r.t_s
            self._f0 = (np.asarray(r.left_f, float)[:3].copy(), np.asarray(r.right_f, float)[:3].copy())
            self._fz0 = r.plate_fz_n
            self._z_cmd = r.tips_z_m
            self._enter(r, "descend", f"descending from {100 * (r.tips_z_m - self.surface_m):.1f} cm above the surface")
        if self.outcome is not None:
            return Setpoint(self._z_cmd, r.aperture_m, c.close_effort_n, True, self._shift)
        lt, rt = self._tared(r)

        if self.phase == "descend":
            vert = max(abs(lt[0]), abs(rt[0]))
            plate = abs(r.plate_fz_n - self._fz0)
            why = ""
            if r.palm_ir and self._ir_z is None:
                self._ir_z = r.tips_z_m
                self.events.append(Event(r.t_s, "descend", "the palm IR sees an object between the fingers"))
            if self._ir_z is not None and r.tips_z_m <= self._ir_z - c.palm_ir_follow_m + 1e-4:
                why, self.contact = "the palm IR sees an object between the fingers", "palm_ir"
            elif vert > c.finger_contact_n:
                why, self.contact = f"a finger feels {vert:.2f} N vertically (> {c.finger_contact_n:.1f} N)", "finger"
            elif plate > c.forceplate_contact_n:
                why, self.contact = f"the force plate's vertical force changed by {plate:.2f} N", "forceplate"
            elif r.tips_z_m <= self._bottom_z + 0.002 or (self._z_cmd <= self._bottom_z and
                                                           r.t_s - self._phase_t0 > 20.0):
                why, self.contact = "descended to the lowest point without a contact", "bottom"
            # with the palm IR lit the finger may have met the surface beside a flat object: only
            # a contact well above the surface is an object's edge under that finger
            on_object = self._ir_z is None or (c.recentre_with_palm_ir and
                                               r.tips_z_m > self.surface_m + c.recentre_min_above_surface_m)
            side = self._on_top(lt, rt) if self.contact == "finger" and on_object else ""
            if (why and side and c.finger_on_top == "recentre" and self._recentres < c.max_recentres):
                self._recentres += 1
                sgn = 1.0 if side == "left" else -1.0
                self._shift_goal = self._shift + sgn * c.recentre_shift_m
                self._z_cmd = r.tips_z_m + c.recentre_rise_m
                between = "nothing between the fingers" if self._ir_z is None else "the palm IR lit (an object wider than it)"
                self._enter(r, "recentre", f"contact: {why}, the {side} finger alone with {between}: "
                                           f"its edge is under it; up {100 * c.recentre_rise_m:.0f} cm, "
                                           f"{100 * c.recentre_shift_m:.1f} cm toward the {side} finger, descending again "
                                           f"({self._recentres}/{c.max_recentres})")
                self._sub = "rise"
                self.contact = ""
                return self._open_sp()
            if why:
                self._z_cmd = r.tips_z_m  # stop where it is
                self._z_closed = r.tips_z_m
                if c.relieve_press and self.contact in ("finger", "forceplate"):
                    self._relief_z0 = r.tips_z_m
                    self._enter(r, "relieve", f"contact: {why}; rising until the fingertips no longer press")
                    return self._open_sp()
                self._enter(r, "close", f"contact: {why}; closing")
                return self._close_sp(self._z_cmd)
            floor = self._bottom_z if self._ir_z is None else max(self._bottom_z, self._ir_z - c.palm_ir_follow_m)
            self._v = min(c.descend_speed_mps, self._v + c.accel_mps2 * dt)
            self._z_cmd = max(floor, self._z_cmd - self._v * dt)
            return self._open_sp()  # seeks contact

        if self.phase == "recentre":  # rise, then sideways at the descent's speed, then settle, then descend
            if self._sub == "rise":
                if abs(r.tips_z_m - self._z_cmd) < 0.002 or r.t_s - self._phase_t0 > 1.0:
                    self._sub, self._phase_t0 = "shift", r.t_s
            elif self._sub == "shift":
                d = self._shift_goal - self._shift
                self._shift += float(np.clip(d, -c.descend_speed_mps * dt, c.descend_speed_mps * dt))
                if abs(self._shift_goal - self._shift) < 1e-6:
                    self._sub, self._phase_t0 = "settle", r.t_s
            elif r.t_s - self._phase_t0 >= 0.3:  # the arm caught up with the sideways set-point
                self._v = 0.0
                self._z_cmd = r.tips_z_m
                self._enter(r, "descend", f"descending again {100 * abs(self._shift):.1f} cm toward the "
                                          f"{'left' if self._shift > 0 else 'right'} finger")
            return self._open_sp()

        if self.phase == "relieve":  # up slowly until the press of the descent's overshoot is gone
            vert = max(abs(float(lt[0])), abs(float(rt[0])))
            plate = abs(r.plate_fz_n - self._fz0)
            rise = r.tips_z_m - self._relief_z0
            text = ""
            if vert < c.relieve_below_n and plate < c.forceplate_contact_n / 2:
                text = (f"relieved {1000 * max(rise, 0.0):.1f} mm up ({vert:.2f} N on the fingers, "
                        f"{plate:.2f} N on the plate); closing")
            elif rise >= c.relieve_max_m or self._z_cmd - self._relief_z0 >= c.relieve_max_m + 0.002:
                # (or the command's own rise: fingertips held down that do not follow it)
                text = f"still {vert:.2f} N on a finger {1000 * rise:.1f} mm up: closing"
            if text:
                self._z_cmd = r.tips_z_m
                self._enter(r, "close", text)
                return self._close_sp(self._z_cmd)
            self._z_cmd += c.relieve_speed_mps * dt
            return self._open_sp()

        if self.phase == "close":
            if c.close_stop_force == "squeeze":  # across the fingers: what the closing produces (config)
                fmax = max(float(np.linalg.norm(lt[1:])), float(np.linalg.norm(rt[1:])))
            else:  # the whole force (literal 001), the descent's axial press included
                fmax = max(float(np.linalg.norm(lt)), float(np.linalg.norm(rt)))
            elapsed = r.t_s - self._phase_t0
            if fmax > c.stop_force_n:
                return self._start_lift(r, f"a finger feels {fmax:.2f} N (> {c.stop_force_n:.0f} N)")
            if r.aperture_m <= c.min_aperture_m + 0.0005:
                return self._start_lift(r, f"the fingers reached their minimum gap ({1000 * r.aperture_m:.1f} mm)")
            if abs(r.aperture_vel_mps) < c.close_settled_mps and elapsed > 0.3:
                self._settled_since = self._settled_since if self._settled_since is not None else r.t_s
            else:
                self._settled_since = None
            pressed = self._settled_since is not None and r.t_s - self._settled_since > 0.2
            if pressed or elapsed > c.close_timeout_s:
                if self._raises < c.max_raises:
                    self._raises += 1
                    self._z_cmd = r.tips_z_m + c.raise_step_m
                    self._enter(r, "raise", f"pressed at {fmax:.2f} N and {100 * r.aperture_m:.1f} cm: raising "
                                            f"{100 * c.raise_step_m:.0f} cm and closing again ({self._raises}/{c.max_raises})")
                    return self._close_sp(self._z_cmd)
                return self._start_lift(r, f"pressed at {fmax:.2f} N after {self._raises} raises")
            return self._close_sp(self._z_cmd)

        if self.phase == "raise":
            if abs(r.tips_z_m - self._z_cmd) < 0.002 or r.t_s - self._phase_t0 > 1.0:
                self._enter(r, "close", "closing again")
            return self._close_sp(self._z_cmd)

        if self.phase == "lift":
            target = self._z_closed_final + c.lift_m
            self._v = min(c.lift_speed_mps, self._v + c.accel_mps2 * dt,
                          (2 * c.accel_mps2 * max(target - self._z_cmd, 0.0)) ** 0.5 + 1e-3)
            self._z_cmd = min(target, self._z_cmd + self._v * dt)
            if self._z_cmd >= target and abs(r.tips_z_m - target) < 0.005:
                self._enter(r, "check", f"lifted {100 * (r.tips_z_m - self._z_closed_final):.1f} cm; checking the grasp")
                self._check = []
            return self._close_sp(self._z_cmd)

        if self.phase == "check":
            self._check.append(self._mags(r))
            if r.t_s - self._phase_t0 >= 0.3:
                lf, rf = np.median(np.array(self._check), axis=0)
                lifted = r.tips_z_m - self._z_closed_final
                if max(lf, rf) < c.detect_force_n:
                    self.outcome = Outcome("failed", "check", f"both fingers read less than {c.detect_force_n:.1f} N "
                                                              f"({lf:.2f}, {rf:.2f} N): nothing in the grasp (001 sec 4.4.1)",
                                           float(lf), float(rf), r.aperture_m, lifted, self._shift)
                else:
                    self.outcome = Outcome("succeeded", "check", f"holding: {lf:.2f} / {rf:.2f} N at "
                                                                 f"{100 * r.aperture_m:.1f} cm", float(lf), float(rf),
                                           r.aperture_m, lifted, self._shift)
                self.events.append(Event(r.t_s, "done", f"{self.outcome.outcome}: {self.outcome.reason}"))
            return self._close_sp(self._z_cmd)
        raise AssertionError(self.phase)

    def _start_lift(self, r: Readings, why: str) -> Setpoint:
        self._v = 0.0
        self._z_closed_final = r.tips_z_m
        self._z_cmd = r.tips_z_m
        self._enter(r, "lift", f"closed: {why}; lifting {100 * self.cfg.lift_m:.0f} cm")
        return self._close_sp(self._z_cmd)


def held_offset_in_fingers(centre_xy_m, grasped_xy_m, finger_yaw_rad: float) -> np.ndarray:
    """The held object's centre relative to the grasp point, in the fingers' frame (x along the
    closing axis at ``finger_yaw_rad`` in ``base``): fixed while the object is held, whatever the
    base and the wrist do after the grasp."""
    g = np.asarray(grasped_xy_m, float)
    return odom_to_base(np.asarray(centre_xy_m, float)[:2], Pose2D(x_m=g[0], y_m=g[1], theta_rad=finger_yaw_rad))


def gripper_xy_for_place(goal_xy_m, offset_fingers_m, finger_yaw_rad: float) -> np.ndarray:
    """Where the grasp point goes (``base``) so that the held object's centre lands on ``goal_xy_m``
    with the closing axis at ``finger_yaw_rad``."""
    return np.asarray(goal_xy_m, float)[:2] - base_to_odom(offset_fingers_m, Pose2D(theta_rad=finger_yaw_rad))


def settled_finger_reference(samples, band_n: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The reference of the place's 'vertical force > 2 N' (001 sec 4.5) from a window of
    (left, right) finger force samples (N, the fingers' frames): their per-component medians when
    each finger's vertical force (finger x) stayed within ``band_n`` over the window; None while it
    did not -- a held object still swinging in the grasp (a bowl held by its rim pivots about the
    closing axis after a joint move), whose swing the lowering would take for the surface."""
    if len(samples) == 0:
        return None
    left, right, ranges = finger_window(samples)
    if max(ranges) > band_n:
        return None
    return left, right


def finger_window(samples) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """A window of (left, right) finger force samples (N): each finger's per-component median and
    the range of its vertical force (finger x) over the window."""
    left, right = _stack(samples)
    return (np.median(left, axis=0), np.median(right, axis=0),
            (float(np.ptp(left[:, 0])), float(np.ptp(right[:, 0]))))


def swing_margins(samples, left_ref: np.ndarray, right_ref: np.ndarray) -> tuple[float, float]:
    """How far each finger's vertical force (finger x) strayed from its reference over a window of
    (left, right) samples (N): the swing of a held object that did not settle. The place's 2 N test
    (001 sec 4.5) then asks for 2 N beyond it, so the swing itself is not taken for the surface."""
    if len(samples) == 0:
        return 0.0, 0.0
    left, right = _stack(samples)
    return (float(np.max(np.abs(left[:, 0] - float(left_ref[0])))),
            float(np.max(np.abs(right[:, 0] - float(right_ref[0])))))


def _stack(samples) -> tuple[np.ndarray, np.ndarray]:
    """A window of (left, right) finger force samples as two (n, 3) arrays (N, the fingers' frames)."""
    return (np.array([np.asarray(s[0], float)[:3] for s in samples]),
            np.array([np.asarray(s[1], float)[:3] for s in samples]))


def vertical_excess_n(left_f, right_f, ref: tuple[np.ndarray, np.ndarray], margins_n=(0.0, 0.0)) -> float:
    """The place's contact signal (N): the larger of the fingers' vertical force changes from the
    reference, each less its swing margin (0 for a settled reference: 001's test as written)."""
    return max(abs(float(left_f[0]) - float(ref[0][0])) - margins_n[0],
               abs(float(right_f[0]) - float(ref[1][0])) - margins_n[1])
