"""The safety screen (001 sec 4.6.2), run on every laser line while the base moves.

"When EL-E moves, it lifts the actuated laser range finder to a height of approximately 90cm
off the ground and tilts it down. [...] EL-E detects points in the laser scan above and below
ground level. It can detect obstacles greater than 2cm in height." The line cuts the floor at a
fixed distance ahead; an obstacle crosses it while the robot drives toward it, so the returns
that are obstacles are kept in ``odom`` (`services.common.frames`, as the behaviours keep their
features) and checked against the robot's path at every line: an obstacle inside the stopping
envelope ahead of the body (the braking distance at the commanded speed plus a margin) stops
the base, one inside the slow-down band ahead of that slows it (nav2's collision monitor:
stop and slowdown zones). Returns below the floor by more than the same 2 cm are drop-offs
(001: "a descending flight of stairs as points in the scan below ground level").

**Noise from the sensor's model, not a tuned count.** A floor return's height error is the
range noise along the beam and the tilt encoder's quantisation across it:
``sigma_z^2 = (sigma_r sin d)^2 + (r cos d * q / sqrt(12))^2`` (d the beam's depression, q the
0.3 deg encoder step, 001 sec 3.2; sigma_r the UTM-30LX's 10 mm). A floor return exceeds the
2 cm threshold with probability ``p = Q(0.02 / sigma_z)``, independently from beam to beam; an
obstacle therefore needs a run of ``n`` adjacent beams above the threshold, with ``n`` the
smallest for which the expected false stops over an hour of driving (every beam in the corridor,
every line) stay below ``false_stops_per_hour``: ``N_beams * rate * 3600 * p^n <= budget``
(`min_run`). A real obstacle of 2 cm width at the line's range already spans more beams.

Pure: `line_points`, `min_run`, `detect`, `screened_motion` and `assess` take arrays and configs; `SafetyScreen`
holds the odom memory. The service wires it (leases, carriage and tilt, the gate stop).

    python -c "from services.navigation.screen import min_run; from services.navigation.config import ScreenConfig; print(min_run(ScreenConfig()))"
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from services.common.robot import RobotDescription
from services.navigation.config import ScreenConfig
from services.navigation.motion import stopping_distance_m

TURNING_CIRCLE = "within the turning circle"  # the stop's words for a turn in place (the drive's turn-clear backup reads them)

VerdictKind = Literal["clear", "slow", "stop"]


@dataclass(frozen=True)
class Verdict:
    kind: VerdictKind
    reason: str
    closest_m: float = math.inf  # the nearest obstacle ahead of the body's front (m), inf if none

    def __str__(self) -> str:
        return self.kind if not self.reason else f"{self.kind}: {self.reason}"


def line_points(ranges_m: np.ndarray, angle_min_rad: float, angle_increment_rad: float, carriage_height_m: float,
                tilt_rad: float, robot: RobotDescription, half_fov_deg: float = 90.0) -> tuple[np.ndarray, np.ndarray]:
    """One laser line -> (points in ``base`` (N, 3), beam index (N,)) of its valid returns, with
    the robot description's laser mount at the line's carriage height and tilt (the laser's
    origin in ``base`` is ``robot.laser_in_base(...)[:3, 3]``). Only beams within ``half_fov_deg``
    of the laser's forward axis are kept: tilted down, they look forward and down; the rear part
    of the 270 deg line looks up at the robot's own column and arm."""
    r = np.asarray(ranges_m, dtype=np.float64)
    a_all = angle_min_rad + np.arange(len(r)) * angle_increment_rad
    ok = np.isfinite(r) & (r >= robot.laser.range_min_m) & (r <= robot.laser.range_max_m)
    idx = np.nonzero(ok & (np.abs(a_all) <= math.radians(half_fov_deg)))[0]
    a = a_all[idx]
    local = np.stack([r[idx] * np.cos(a), r[idx] * np.sin(a), np.zeros(len(idx))], axis=1)
    t = robot.laser_in_base(carriage_height_m, tilt_rad)
    return local @ t[:3, :3].T + t[:3, 3], idx


def height_sigma_m(range_m: np.ndarray | float, depression_rad: np.ndarray | float, cfg: ScreenConfig) -> np.ndarray:
    """1-sigma height error of a return (range noise along the beam, tilt quantisation across it)."""
    q = math.radians(cfg.tilt_resolution_deg) / math.sqrt(12.0)
    d = np.asarray(depression_rad, dtype=float)
    r = np.asarray(range_m, dtype=float)
    return np.sqrt((cfg.range_sigma_m * np.sin(d)) ** 2 + (r * np.cos(d) * q) ** 2)


def _q(x: float) -> float:
    """The standard normal's upper tail."""
    return 0.5 * math.erfc(x / math.sqrt(2.0))


def floor_geometry(cfg: ScreenConfig, robot: RobotDescription) -> tuple[float, int]:
    """(worst floor-return height sigma (m), beams in the corridor) of the screen's line, where
    it meets the floor across the corridor."""
    t = robot.laser_in_base(cfg.carriage_height_m, math.radians(cfg.tilt_deg))
    origin, rot = t[:3, 3], t[:3, :3]
    half = robot.base.footprint_width_m / 2 + cfg.side_margin_m
    inc = math.radians(robot.laser.resolution_deg)
    worst, n = 0.0, 0
    for a in np.arange(-math.pi / 2, math.pi / 2, inc):
        d = rot @ np.array([math.cos(a), math.sin(a), 0.0])
        if d[2] >= -1e-6:
            continue
        r = origin[2] / -d[2]
        p = origin + r * d
        if abs(p[1]) <= half and p[0] > 0:
            n += 1
            worst = max(worst, float(height_sigma_m(r, math.asin(-d[2]), cfg)))
    return worst, n


def min_run(cfg: ScreenConfig, robot: RobotDescription | None = None) -> int:
    """Adjacent beams above the 2 cm threshold that make an obstacle (see the module docstring)."""
    robot = robot or RobotDescription.default()
    sigma, n_beams = floor_geometry(cfg, robot)
    p = _q(min(cfg.obstacle_height_m, cfg.drop_off_depth_m) / max(sigma, 1e-9))
    trials = max(1, n_beams) * robot.laser.line_rate_hz * 3600.0
    if p <= 0.0 or trials * p <= cfg.false_stops_per_hour:
        return 1
    return max(1, math.ceil(math.log(cfg.false_stops_per_hour / trials) / math.log(p)))


def _runs(mask: np.ndarray, beam: np.ndarray, n: int) -> np.ndarray:
    """Of the returns where ``mask`` holds, those in runs of >= n adjacent beams."""
    keep = np.zeros(len(mask), dtype=bool)
    i = 0
    while i < len(mask):
        if not mask[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(mask) and mask[j + 1] and beam[j + 1] == beam[j] + 1:
            j += 1
        if j - i + 1 >= n:
            keep[i:j + 1] = True
        i = j + 1
    return keep


def detect(points_base: np.ndarray, beam: np.ndarray, laser_origin_base: np.ndarray, cfg: ScreenConfig,
           run: int) -> tuple[np.ndarray, np.ndarray]:
    """(obstacle points, drop-off points) of one line in ``base``: runs of ``run`` adjacent beams
    more than 2 cm above (below) the floor, below the robot's height, ahead of the rear axle.

    A return below the floor lies beyond the edge it fell past (by depth / tan(depression)); the
    drop-off point kept is where its beam crossed the floor's level: the nearest place the floor
    is known to be missing (the edge lies between it and the last floor the line saw)."""
    if len(points_base) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    z = points_base[:, 2]
    ahead = points_base[:, 0] > 0.0
    high = ahead & (z > cfg.obstacle_height_m) & (z < cfg.robot_height_m)
    low = ahead & (z < -cfg.drop_off_depth_m)
    drops = points_base[_runs(low, beam, run)]
    o = np.asarray(laser_origin_base, dtype=float)
    if len(drops):
        f = o[2] / (o[2] - drops[:, 2])
        drops = o + (drops - o) * f[:, None]
    return points_base[_runs(high, beam, run)], drops


def front_profile(cfg: ScreenConfig, robot: RobotDescription) -> tuple[tuple[float, float, float], ...]:
    """The robot's forward extent by height while the screen drives (the carriage at
    ``cfg.carriage_height_m``, the arm folded): ``(z_from_m, front_x_m, half_width_m)`` rows, each
    holding from its height up to the next row's. Below the carriage the footprint's front; from
    the carriage plate up, the carriage hanging ahead of the base; from the folded gripper's
    lowest point up, the fingertips (the home pose's TCP by the arm's kinematics, the fingertips
    2 cm beyond it, ArmSpec). A wall at the fingers' height is met 0.39 m before the footprint's
    front would meet it."""
    from services.common.kinematics import fk_tcp_in_arm_base

    h = cfg.carriage_height_m
    base_front = robot.base.footprint_length_m / 2
    half = robot.base.footprint_width_m / 2
    arm_base = robot.arm_base_in_base(h)[:3, 3]
    tcp = arm_base + fk_tcp_in_arm_base(robot.arm.q_home_rad, robot.arm)[:3, 3]
    finger_tip_x = float(tcp[0]) + cfg.fingertip_beyond_tcp_m
    gripper_low_z = float(tcp[2]) - cfg.gripper_half_height_m
    carriage_front = max(base_front, robot.zenither.carriage_x_m + cfg.carriage_half_length_m)
    return ((0.0, base_front, half), (h + cfg.carriage_plate_above_m, carriage_front, half),
            (gripper_low_z, max(carriage_front, finger_tip_x), half))


def _front_at(z: np.ndarray, profile) -> tuple[np.ndarray, np.ndarray]:
    front = np.full(z.shape, profile[0][1])
    half = np.full(z.shape, profile[0][2])
    for z0, f, hw in profile[1:]:
        front = np.where(z >= z0, f, front)
        half = np.where(z >= z0, hw, half)
    return front, half


def screened_motion(cmd_linear_mps: float, cmd_angular_radps: float, odom_linear_mps: float,
                    odom_angular_radps: float, cfg: ScreenConfig) -> tuple[float, float]:
    """The motion the screen judges: the larger of the commanded and the measured speed (a base
    still coasting after its command dropped is still moving), except that a measured forward
    speed under ``cfg.at_rest_speed_mps`` with no forward command is the odometry's noise — the
    wheels' jitter while turning in place — not forward motion, so it does not put the forward
    envelope on a turn (the turning circle governs turns). A commanded forward speed counts from
    any value."""
    v_odom = odom_linear_mps if (cmd_linear_mps > 0.0 or odom_linear_mps >= cfg.at_rest_speed_mps) else 0.0
    v = max(cmd_linear_mps, v_odom)
    w = cmd_angular_radps if abs(cmd_angular_radps) > abs(odom_angular_radps) else odom_angular_radps
    return v, w


def far_front_m(cfg: ScreenConfig, robot: RobotDescription) -> float:
    """The body's farthest forward extent (m ahead of the base origin): the folded fingertips."""
    return max(f for _z, f, _h in front_profile(cfg, robot))


def _turning_radius(front: np.ndarray, half_w: np.ndarray, cfg: ScreenConfig) -> np.ndarray:
    """Turning in place sweeps the circle through the body's corners (at each point's height)."""
    return np.hypot(front, half_w) + cfg.side_margin_m


def _obstacle_fronts(pts: np.ndarray, profile, cfg: ScreenConfig, known_top_m: float | None) -> tuple[np.ndarray, np.ndarray]:
    """For each obstacle point (``base``), the body's front and half-width it counts against (see
    `assess`)."""
    x, y = pts[:, 0], pts[:, 1]
    far_front = max(f for _z, f, _h in profile)
    far_half = max(h for _z, _f, h in profile)
    front, half_w = _front_at(pts[:, 2], profile)
    unbounded = np.full(x.shape, known_top_m is None)
    # an obstacle already under the gripper's reach evidently does not reach up to it: its own height's front
    under = (x > 0.0) & (x < far_front - cfg.stop_margin_m) & (np.abs(y) <= far_half + cfg.side_margin_m)
    unbounded &= ~under
    return np.where(unbounded, far_front, front), np.where(unbounded, far_half, half_w)


def reverse_to_turn_m(obstacles_base: np.ndarray, cfg: ScreenConfig, robot: RobotDescription,
                      known_top_m: float | None = None) -> float:
    """How much farther the base must back straight up (m) before a turn in place clears every
    obstacle point (``base``): 0 when the turning circle (`assess`'s, through the body's corners
    at each point's height) is clear already; ``inf`` when a point inside it is not ahead of the
    base (backing up would not clear it, or would drive into it)."""
    if len(obstacles_base) == 0:
        return 0.0
    front, half_w = _obstacle_fronts(obstacles_base, front_profile(cfg, robot), cfg, known_top_m)
    radius = _turning_radius(front, half_w, cfg)
    x, y = obstacles_base[:, 0], obstacles_base[:, 1]
    inside = np.hypot(x, y) <= radius
    if not np.any(inside):
        return 0.0
    if np.any(inside & (x <= 0.0)):
        return math.inf
    xi, yi, ri = x[inside], y[inside], radius[inside]
    # backing d moves a point ahead to (x + d, y): clear once (x + d)^2 + y^2 > r^2
    return float(np.max(np.sqrt(np.maximum(ri**2 - yi**2, 0.0)) - xi))


def assess(obstacles_base: np.ndarray, drops_base: np.ndarray, linear_mps: float, angular_radps: float,
           cfg: ScreenConfig, robot: RobotDescription, known_top_m: float | None = None) -> Verdict:
    """stop / slow / clear for the base moving at (``linear_mps``, ``angular_radps``) with these
    obstacle and drop-off points (``base``) around it.

    What the body's front is for a point: the line looks down from the laser, so it never sees
    above the laser's height and a return on a vertical face (a wall, a person, a cabinet) says
    nothing of what is above it; such an obstacle may reach the folded gripper, whose fingertips
    stand 0.39 m ahead of the footprint (`front_profile`). So every obstacle counts against the
    body's farthest front, unless the drive approaches a surface whose top it knows from a scan
    (``known_top_m``: Medium and Fine Navigation): then the obstacles are that surface and what
    stands on it, each counted against the front at its own height. An obstacle straight ahead
    already closer than the fingertips evidently does not reach up to them (or the gripper would
    be in it): it counts at its own height too. Drop-offs count against the footprint's front."""
    profile = front_profile(cfg, robot)
    stop_d = stopping_distance_m(max(linear_mps, 0.0), robot.base.max_accel_mps2, cfg.latency_s) + cfg.stop_margin_m
    best: Verdict = Verdict("clear", "")
    for pts, what in ((obstacles_base, "obstacle"), (drops_base, "drop-off")):
        if len(pts) == 0:
            continue
        x, y = pts[:, 0], pts[:, 1]
        if what == "drop-off":
            front, half_w = np.full(x.shape, profile[0][1]), np.full(x.shape, profile[0][2])
        else:
            front, half_w = _obstacle_fronts(pts, profile, cfg, known_top_m)
        half = half_w + cfg.side_margin_m
        ahead = (np.abs(y) <= half) & (x >= front - cfg.stop_margin_m)
        gap = (x - front)[ahead]
        closest = float(gap.min()) if gap.size else math.inf
        if abs(angular_radps) > cfg.turning_yaw_rate_radps:
            # turning in place sweeps the circle through the body's corners at each height
            radius = _turning_radius(front, half_w, cfg)
            inside = np.hypot(x, y) <= radius
            if np.any(inside):
                return Verdict("stop", f"{what} {TURNING_CIRCLE} ({float(radius[inside].min()):.2f} m)", closest)
        if linear_mps > 0.0 and closest <= stop_d:
            return Verdict("stop", f"{what} {closest:.2f} m ahead of the front, inside the stopping "
                                   f"envelope {stop_d:.2f} m", closest)
        if linear_mps > 0.0 and closest <= stop_d + cfg.slow_band_m and best.kind == "clear":
            best = Verdict("slow", f"{what} {closest:.2f} m ahead of the front", closest)
    return best


@dataclass
class SafetyScreen:
    """The screen's memory: obstacle and drop-off returns in ``odom``, forgotten after
    ``memory_s`` of robot time (things move: people) or once far behind."""

    cfg: ScreenConfig
    robot: RobotDescription = field(default_factory=RobotDescription.default)
    run: int = 0
    obstacles: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (stamp, (K, 3) odom)
    drops: list[tuple[float, np.ndarray]] = field(default_factory=list)
    lines: int = 0

    def __post_init__(self) -> None:
        if self.run <= 0:
            self.run = min_run(self.cfg, self.robot)

    def add_line(self, ranges_m: np.ndarray, angle_min_rad: float, angle_increment_rad: float, carriage_height_m: float,
                 tilt_rad: float, pose_odom: tuple[float, float, float], stamp_s: float) -> int:
        """Take one line seen at ``pose_odom``; returns how many obstacle/drop-off points it added."""
        pts, beam = line_points(ranges_m, angle_min_rad, angle_increment_rad, carriage_height_m, tilt_rad, self.robot,
                                self.cfg.half_fov_deg)
        origin = self.robot.laser_in_base(carriage_height_m, tilt_rad)[:3, 3]
        obst, drop = detect(pts, beam, origin, self.cfg, self.run)
        self.lines += 1
        added = 0
        for arr, store in ((obst, self.obstacles), (drop, self.drops)):
            if len(arr):
                store.append((stamp_s, _to_odom(arr, pose_odom)))
                added += len(arr)
        self._forget(stamp_s)
        return added

    def _forget(self, now_s: float) -> None:
        self.obstacles = [(t, a) for t, a in self.obstacles if now_s - t <= self.cfg.memory_s]
        self.drops = [(t, a) for t, a in self.drops if now_s - t <= self.cfg.memory_s]

    def assess(self, pose_odom: tuple[float, float, float], linear_mps: float, angular_radps: float,
               known_top_m: float | None = None) -> Verdict:
        obst = _to_base(_stack(self.obstacles), pose_odom)
        drop = _to_base(_stack(self.drops), pose_odom)
        return assess(obst, drop, linear_mps, angular_radps, self.cfg, self.robot, known_top_m)

    def reverse_to_turn_m(self, pose_odom: tuple[float, float, float], known_top_m: float | None = None) -> float:
        """`reverse_to_turn_m` of the remembered obstacles seen from ``pose_odom``."""
        return reverse_to_turn_m(_to_base(_stack(self.obstacles), pose_odom), self.cfg, self.robot, known_top_m)

    def clear(self) -> None:
        self.obstacles.clear()
        self.drops.clear()


def _stack(items: list[tuple[float, np.ndarray]]) -> np.ndarray:
    return np.concatenate([a for _t, a in items]) if items else np.zeros((0, 3))


def _to_odom(p_base: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    out = p_base.copy()
    out[:, 0] = x + c * p_base[:, 0] - s * p_base[:, 1]
    out[:, 1] = y + s * p_base[:, 0] + c * p_base[:, 1]
    return out


def _to_base(p_odom: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = p_odom[:, 0] - x, p_odom[:, 1] - y
    out = p_odom.copy()
    out[:, 0] = c * dx + s * dy
    out[:, 1] = -s * dx + c * dy
    return out
