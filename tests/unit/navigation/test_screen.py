"""The safety screen (001 sec 4.6.2) on synthetic lines of the tilted-down laser: a floor with
the laser's own noise never stops the base; a 3-15 cm box in the path does, before the body
reaches it; a drop-off does; turning stops for what is beside; the run length follows the noise
model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.common.robot import RobotDescription
from services.navigation.config import ScreenConfig
from services.navigation.screen import SafetyScreen, assess, min_run

RD = RobotDescription.default()
CFG = ScreenConfig()
N = RD.laser.n_beams
A0 = -math.radians(RD.laser.fov_deg) / 2
INC = math.radians(RD.laser.resolution_deg)


def cast(pose, boxes=(), floor_z=lambda x, y: 0.0 * x, sigma=CFG.range_sigma_m, rng=None, clip=3.0):
    """One line of the screen's laser at ``pose`` (odom) over a floor and boxes given in odom as
    (xmin, xmax, ymin, ymax, height): ranges with Gaussian noise clipped at ``clip`` sigma (the
    sim's datasheet noise)."""
    t = RD.laser_in_base(CFG.carriage_height_m, math.radians(CFG.tilt_deg))
    x0, y0, th = pose
    c, s = math.cos(th), math.sin(th)
    a = A0 + np.arange(N) * INC
    d_base = np.stack([np.cos(a), np.sin(a), np.zeros(N)], 1) @ t[:3, :3].T
    o_base = t[:3, 3]
    o = np.array([x0 + c * o_base[0] - s * o_base[1], y0 + s * o_base[0] + c * o_base[1], o_base[2]])
    d = np.stack([c * d_base[:, 0] - s * d_base[:, 1], s * d_base[:, 0] + c * d_base[:, 1], d_base[:, 2]], 1)
    r = np.full(N, np.nan)
    down = d[:, 2] < 0
    # the floor: z = floor_z(x, y), found by fixed-point iteration from the plane z = 0
    rf = np.where(down, -o[2] / np.where(down, d[:, 2], -1), np.nan)
    for _ in range(3):
        p = o + rf[:, None] * d
        rf = np.where(down, (floor_z(p[:, 0], p[:, 1]) - o[2]) / np.where(down, d[:, 2], -1), np.nan)
    r = np.where(rf > 0, rf, np.nan)
    for (bx0, bx1, by0, by1, h) in boxes:
        lo = np.array([bx0, by0, 0.0])
        hi = np.array([bx1, by1, h])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - o) / d, (hi - o) / d
        tmin = np.nanmax(np.minimum(t1, t2), axis=1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (tmax >= tmin) & (tmin > 0)
        r = np.where(hit & ~(r < tmin), tmin, r)
    if rng is not None:
        r = r + np.clip(rng.standard_normal(N), -clip, clip) * sigma
    return r.astype(np.float32)


def feed(screen, pose, t, **kw):
    ranges = cast(pose, **kw)
    return screen.add_line(ranges, A0, INC, CFG.carriage_height_m, math.radians(CFG.tilt_deg), pose, t)


def test_the_floor_with_the_lasers_noise_never_stops():
    rng = np.random.default_rng(0)
    screen = SafetyScreen(CFG)
    for i in range(3000):  # 75 s of driving at 40 Hz
        pose = (0.5 * i / 40.0, 0.0, 0.0)
        assert feed(screen, pose, i / 40.0, rng=rng) == 0
        assert screen.assess(pose, 0.5, 0.0).kind == "clear"


def test_a_single_beam_outlier_is_not_an_obstacle_but_a_narrow_box_is():
    screen = SafetyScreen(CFG)
    r = cast((0.0, 0.0, 0.0))
    r[540] -= 0.2  # one return 20 cm short: a lone outlier
    assert screen.add_line(r, A0, INC, CFG.carriage_height_m, math.radians(CFG.tilt_deg), (0, 0, 0), 0.0) == 0
    # a 3 cm wide, 3 cm high box where the line meets the floor spans more than min_run beams
    x_hit = 0.3 + CFG.carriage_height_m / math.tan(math.radians(CFG.tilt_deg))
    assert feed(screen, (0.0, 0.0, 0.0), 0.1, boxes=[(x_hit - 0.05, x_hit + 0.05, -0.015, 0.015, 0.03)]) >= screen.run


@pytest.mark.parametrize("height", [0.03, 0.08, 0.15])
def test_a_box_in_the_path_stops_the_base_before_the_body_reaches_it(height):
    rng = np.random.default_rng(1)
    screen = SafetyScreen(CFG)
    box = (2.0, 2.2, -0.1, 0.1, height)
    front = RD.base.footprint_length_m / 2
    v, dt = 0.5, 1.0 / RD.laser.line_rate_hz
    x, t = 0.0, 0.0
    stopped_at = None
    slowed = False
    while x + front < box[0]:
        feed(screen, (x, 0.0, 0.0), t, boxes=[box], rng=rng)
        verdict = screen.assess((x, 0.0, 0.0), v, 0.0)
        slowed |= verdict.kind == "slow"
        if verdict.kind == "stop":
            stopped_at = x
            break
        x += v * dt
        t += dt
    assert stopped_at is not None, "drove into the box"
    gap = box[0] - (stopped_at + front)
    # braking from 0.5 m/s at 1 m/s^2 takes 0.125 m (+ latency): the base stands before the box
    assert gap > 0.125 + v * CFG.latency_s, f"stop ordered {gap:.3f} m before the box"
    assert slowed, "the slow band comes before the stop"


def test_a_box_beside_the_corridor_does_not_stop_a_straight_drive_but_stops_a_turn():
    screen = SafetyScreen(CFG)
    x_hit = 0.3 + CFG.carriage_height_m / math.tan(math.radians(CFG.tilt_deg))
    box = (x_hit - 0.1, x_hit + 0.1, 0.30, 0.45, 0.10)  # to the left, outside the corridor
    for i in range(40):
        feed(screen, (0.0, 0.0, 0.0), i / 40, boxes=[box])
    assert screen.obstacles, "the box is seen"
    assert screen.assess((x_hit - 0.15, 0.0, 0.0), 0.5, 0.0).kind == "clear"
    # after driving up to it, turning in place toward it would sweep into it
    near = (x_hit - 0.15, 0.0, 0.0)
    assert screen.assess(near, 0.0, 0.8).kind == "stop"


def test_a_drop_off_stops_the_base():
    screen = SafetyScreen(CFG)
    x_hit = 0.3 + CFG.carriage_height_m / math.tan(math.radians(CFG.tilt_deg))

    def stairs(x, y):
        return np.where(x > x_hit - 0.1, -0.18, 0.0)

    assert feed(screen, (0.0, 0.0, 0.0), 0.0, floor_z=stairs) > 0
    assert screen.drops and not screen.obstacles
    # kept where the beams crossed the floor's level (the floor is missing there), not where they
    # landed 0.18 m farther down and on
    assert np.all(np.concatenate([a for _t, a in screen.drops])[:, 0] <= x_hit + 0.01)
    v = screen.assess((x_hit - 0.1 - RD.base.footprint_length_m / 2 - 0.1, 0.0, 0.0), 0.5, 0.0)
    assert v.kind == "stop" and "drop-off" in v.reason


def test_the_run_length_follows_the_noise_model():
    quiet = CFG.model_copy(update={"range_sigma_m": 0.002})
    noisy = CFG.model_copy(update={"range_sigma_m": 0.015})
    assert min_run(quiet) == 1
    assert min_run(noisy) > min_run(CFG) > min_run(quiet)
    # a stricter false-stop budget needs longer runs
    assert min_run(CFG.model_copy(update={"false_stops_per_hour": 1e-6})) > min_run(CFG)


def test_assess_is_clear_with_nothing_and_when_standing():
    empty = np.zeros((0, 3))
    assert assess(empty, empty, 0.5, 0.0, CFG, RD).kind == "clear"
    wall = np.array([[0.35, 0.0, 0.5]])
    assert assess(wall, empty, 0.5, 0.0, CFG, RD).kind == "stop"
    assert assess(wall, empty, 0.0, 0.0, CFG, RD).kind == "clear", "standing still is not a collision"


def test_the_folded_gripper_sets_the_front_unless_the_obstacle_top_is_known():
    """The line looks down from the laser: a return on a wall 0.5 m up says nothing of what is at
    the folded gripper's height (1.12-1.2 m), whose fingertips stand ~0.39 m ahead of the
    footprint. Unknown tops count against the fingertips; a drive that knows the surface's top
    (Medium, Fine: a table at 0.72 m) counts the edge at the footprint's front."""
    from services.navigation.screen import front_profile

    prof = front_profile(CFG, RD)
    fingertips = prof[-1][1]
    assert prof[0][1] == RD.base.footprint_length_m / 2 and fingertips > 0.5
    empty = np.zeros((0, 3))
    wall = np.array([[fingertips + 0.03, 0.0, 0.5]])        # 3 cm ahead of the fingertips
    assert assess(wall, empty, 0.2, 0.0, CFG, RD).kind == "stop"
    edge = np.array([[0.45, 0.0, 0.72]])                    # a table edge 25 cm ahead of the footprint
    assert assess(edge, empty, 0.2, 0.0, CFG, RD, known_top_m=0.72).kind != "stop"
    assert assess(edge, empty, 0.0, 0.8, CFG, RD, known_top_m=0.72).kind == "clear", "turning under the known top"
    far_edge = np.array([[fingertips + 0.03, 0.0, 0.72]])
    assert assess(far_edge, empty, 0.2, 0.0, CFG, RD).kind == "stop", "no known top: the edge may be a wall"
    # turning in place: the fingertips sweep a circle of ~0.62 m radius
    beside = np.array([[0.0, 0.5, 0.5]])
    assert assess(beside, empty, 0.0, 0.8, CFG, RD).kind == "stop"


def test_odometry_jitter_while_turning_in_place_is_not_forward_motion():
    """Backing away from a table and turning 180 deg (002 sec 4.5): a table corner 4.5 cm ahead of
    the fingertips' line, at the side, outside their turning circle. Turning in place, the odometry reads a few
    mm/s of forward speed (the wheels' per-tick noise): that is not forward motion and must not
    stop the turn (CI saw the demo's turn stopped so). A commanded forward speed, or a measured one
    above the at-rest speed, still counts."""
    from services.navigation.screen import front_profile, screened_motion

    fingertips = front_profile(CFG, RD)[-1][1]
    empty = np.zeros((0, 3))
    edge = np.array([[fingertips + 0.045, 0.245, 0.72]])
    radius = math.hypot(fingertips, RD.base.footprint_width_m / 2) + CFG.side_margin_m
    assert math.hypot(*edge[0, :2]) > radius, "outside the turning circle"
    jitter = screened_motion(0.0, 0.1, 0.004, 0.12, CFG)
    assert jitter == (0.0, 0.12)
    assert assess(edge, empty, *jitter, CFG, RD).kind == "clear"
    # the old rule (the larger of command and odometry) stopped it
    assert assess(edge, empty, 0.004, 0.12, CFG, RD).kind == "stop"
    # a forward command counts from any value; a coasting base above the at-rest speed counts
    assert assess(edge, empty, *screened_motion(0.01, 0.0, 0.004, 0.0, CFG), CFG, RD).kind == "stop"
    assert screened_motion(0.0, 0.0, 0.3, 0.0, CFG)[0] == 0.3
    assert assess(edge, empty, *screened_motion(0.0, 0.0, 0.3, 0.0, CFG), CFG, RD).kind == "stop"


def test_how_far_to_back_up_before_a_turn_clears_the_table():
    """After a grasp the base backs 40 cm (002 sec 4.5) and turns in place; the fingertips sweep a
    circle of ~0.67 m. A table edge inside it, ahead: back up until it is outside (and no more);
    something inside it behind or beside the base: backing up cannot clear it."""
    from services.navigation.screen import far_front_m, reverse_to_turn_m

    fingertips = far_front_m(CFG, RD)
    radius = math.hypot(fingertips, RD.base.footprint_width_m / 2) + CFG.side_margin_m
    assert reverse_to_turn_m(np.zeros((0, 3)), CFG, RD) == 0.0
    edge = np.array([[x, y, 0.72] for x in (0.64,) for y in np.linspace(-0.6, 0.6, 25)])  # a table edge 0.64 m ahead
    d = reverse_to_turn_m(edge, CFG, RD)
    assert d == pytest.approx(radius - 0.64, abs=1e-6)
    moved = edge + np.array([d + 1e-6, 0.0, 0.0])
    assert reverse_to_turn_m(moved, CFG, RD) == 0.0
    assert assess(moved, np.zeros((0, 3)), 0.0, 0.8, CFG, RD).kind == "clear", "the turn is clear after backing d"
    assert assess(edge, np.zeros((0, 3)), 0.0, 0.8, CFG, RD).kind == "stop"
    far = edge + np.array([0.2, 0.0, 0.0])
    assert reverse_to_turn_m(far, CFG, RD) == 0.0
    behind = np.vstack([edge, [[-0.3, 0.1, 0.5]]])
    assert reverse_to_turn_m(behind, CFG, RD) == math.inf
