"""Could the robot's cameras see a point at all? Line of sight from the sim's truth (eval only).

`elle bench interface` must not count as misses the points no camera of the robot could see
(issue 9): the floor behind the seated person, wall points above the omni view. A laser click
needs the spot in the omni camera's view (002 sec 4.1 step 1: the interface watches its front
and side views, 240 deg) and then in both stereo cameras once the head has turned to it (within the pan/tilt
limits), and the user's laser must reach the point from the user's hand. Each is checked by ray
casts in a MuJoCo model of the same scenario (geom groups 0-2: what the cameras render, the spot
marker excluded), and the point's projection into the omni image.

    MUJOCO_GL=egl python -m eval.visibility          # a few points of person_and_wall
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from services.interface.config import StereoConfig
from services.interface.geometry import aim_pan_tilt, pair_centre
from services.sim.model import SPOT_RADIUS_M
from services.sim.world import SimWorld

_GROUPS = np.array([1, 1, 1, 0, 0, 0], np.uint8)   # collision, robot visual, scene decoration
_TOL_M = 0.03                                     # a ray ending this close to the point reaches it


@dataclass(frozen=True)
class Visibility:
    in_omni_view: bool          # projects inside an omni view's image
    omni_line_of_sight: bool
    stereo_reachable: bool      # pan/tilt within limits centres it
    stereo_line_of_sight: bool  # from both stereo cameras, at that pan/tilt
    pointer_reaches: bool       # the user's laser, from the hand, reaches the aimed point itself
    aim_point_world: np.ndarray  # where the jitter-free laser lands (the aimed point, or what hides it)

    @property
    def visible(self) -> bool:
        """The robot's camera chain can see where the (jitter-free) spot lands."""
        return self.in_omni_view and self.omni_line_of_sight and self.stereo_reachable and self.stereo_line_of_sight


def _base_to_world(world: SimWorld, t_base: np.ndarray) -> np.ndarray:
    x, y, yaw = world.robot_pose_world()
    c, s = math.cos(yaw), math.sin(yaw)
    t = np.eye(4)
    t[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    t[:3, 3] = (x, y, 0.0)
    return t @ t_base


def _reaches(world: SimWorld, origin: np.ndarray, target: np.ndarray, exclude_body: int = -1) -> bool:
    """A ray from ``origin`` reaches ``target`` or the top of the sim's spot marker on it (a sphere)."""
    return _ray_reaches(world, origin, target, exclude_body) or \
        _ray_reaches(world, origin, target + (0.0, 0.0, SPOT_RADIUS_M), exclude_body)


def _ray_reaches(world: SimWorld, origin: np.ndarray, target: np.ndarray, exclude_body: int = -1) -> bool:
    d = target - origin
    dist = float(np.linalg.norm(d))
    if dist < 1e-6:
        return True
    u = d / dist
    start = origin + 0.02 * u                      # leave the camera's own housing
    gid = np.zeros(1, np.int32)
    hit = mujoco.mj_ray(world.m, world.d, start, u, _GROUPS, 1, exclude_body, gid)
    return hit < 0 or hit >= dist - 0.02 - _TOL_M


def aim_point(world: SimWorld, target_world) -> tuple[np.ndarray, bool]:
    """Where the user's laser lands when aimed at ``target_world`` without jitter (the sim's pointer
    ray: from the hand, the person's own body left out), and whether that is the target itself."""
    hand = world.user_hand_world()
    t = np.asarray(target_world, float)
    d = t - hand
    dist = float(np.linalg.norm(d))
    u = d / dist
    person = world.m.body("person").id if world.scenario.person is not None else -1
    gid = np.zeros(1, np.int32)
    hit = mujoco.mj_ray(world.m, world.d, hand, u, np.array([1, 0, 1, 0, 0, 0], np.uint8), 1, person, gid)
    if hit < 0 or hit >= dist - _TOL_M:
        return t, True
    return hand + hit * u, False


def _in_image(world: SimWorld, camera: str, p: np.ndarray) -> bool:
    """Whether a world point projects inside an omni view's image."""
    rd = world.rd
    t_omni = _base_to_world(world, rd.omni_in_base(camera))
    spec = rd.head.omni
    pc = np.linalg.inv(t_omni) @ np.append(p, 1.0)
    f = (spec.height_px / 2.0) / math.tan(math.radians(spec.fovy_deg) / 2.0)
    if pc[2] <= 0.05:
        return False
    u = f * pc[0] / pc[2] + spec.width_px / 2.0 - 0.5
    v = f * pc[1] / pc[2] + spec.height_px / 2.0 - 0.5
    return bool(2.0 <= u <= spec.width_px - 3.0 and 2.0 <= v <= spec.height_px - 3.0)


def visibility(world: SimWorld, target_world, omni_cameras: tuple[str, ...] = ("omni", "omni_left", "omni_right")) -> Visibility:
    """Line of sight from the robot's cameras to where the user's laser lands when aimed at a
    world point (the point itself, or the surface in front of it). ``omni_cameras``: the omni
    views that count (the interface watches all three by default, 240 deg; ``("omni",)``: the front)."""
    rd = world.rd
    mujoco.mj_forward(world.m, world.d)
    p, pointer = aim_point(world, target_world)
    # the omni views: projection into an image, then line of sight (the views share one position)
    in_view = any(_in_image(world, c, p) for c in omni_cameras)
    t_omni = _base_to_world(world, rd.omni_in_base(omni_cameras[0]))
    # the cameras sit inside the robot's housings (the omni in the base body's head box, the stereo
    # pair in the tilting bar; the renderer sees through them from inside): their rays leave that body out
    base = world.m.body("base").id
    omni_los = _reaches(world, t_omni[:3, 3], p, base)
    # the stereo pair turned to it
    x, y, yaw = world.robot_pose_world()
    c, s = math.cos(yaw), math.sin(yaw)
    d = p - (x, y, 0.0)
    p_base = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    h = rd.head
    sol = aim_pan_tilt(p_base, pair_centre(rd.stereo_in_base), StereoConfig(), (h.pan_min_rad, h.pan_max_rad),
                       (h.tilt_min_rad, h.tilt_max_rad))
    reachable = bool(sol.converged)
    stereo_los = False
    if reachable:
        tl, tr = rd.stereo_in_base(sol.pan_rad, sol.tilt_rad)
        bar = world.m.body("head_tilt").id     # the stereo cameras sit inside the head's bar
        stereo_los = all(_reaches(world, _base_to_world(world, t)[:3, 3], p, bar) for t in (tl, tr))
    return Visibility(bool(in_view), bool(omni_los), reachable, bool(stereo_los), bool(pointer), p)


if __name__ == "__main__":
    w = SimWorld("person_and_wall")
    for pt in [(1.5, 0.3, 0.0), (3.2, 0.0, 0.0), (1.2, 1.5, 1.6), (1.2, -1.3, 0.40)]:
        print(pt, visibility(w, pt))
