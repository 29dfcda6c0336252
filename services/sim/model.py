"""MJCF of EL-E and its world, generated from the robot description and a scenario.

Menagerie style: default classes (``visual`` group 1, ``collision`` group 0, finger ``pad``),
named joints, actuators and sensors, a ``home`` keyframe. Geom groups follow
docs/architecture.md: 0 collision (laser + cameras), 1 robot decoration (cameras only), 2 scene
decoration (laser + cameras), 3 markers such as the laser-pointer spot (cameras only).

Modelling choices (and why):

- Base: a planar base (slide x, slide y, hinge yaw) driven by velocity actuators whose targets
  the engine computes from the commanded (v, w) each control tick, i.e. the wheels roll without
  slip and the base cannot move sideways. Real wheel contact on a 2 ms step made odometry and
  stability depend on contact tuning rather than on the configured noise; the drift is produced
  by the wheel-encoder model in ``world.py`` (001 sec 3.2: ERRATIC differential drive). The
  wheels and caster are drawn (group 1); the base body collides with furniture and objects.
- Robot-robot collisions are off (contype 2 / conaffinity 1); robot-world and world-world on.
- Grasping follows MuJoCo's advice: elliptic cones, impratio 10, condim 4 foam pads with a
  softer solref, position-servoed fingers whose force is capped at the commanded effort.
- The arm is gravity-compensated (``gravcomp``) like the Katana's own controller; the force
  plate (a force/torque sensor where the arm base meets the carriage) still reads its weight.

    MUJOCO_GL=egl python -m services.sim.model phone_on_table   # compiles and prints sizes
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import mujoco
import numpy as np

from services.common.robot import RobotDescription
from services.sim.materials import RENDER_MATERIAL_XML, Material
from services.sim.mjcf import Registry, fmt, xyaxes_looking_along, yaw_quat
from services.sim.objects import object_body_xml
from services.sim.scenario import ResolvedObject, Scenario, parse_material, resolve_objects
from services.sim.surfaces import surface_body_xml

TIMESTEP_S = 0.002
FACE_TEX_PX = 256
POSTIT_SIZE_M = 0.076          # 3 in Post-it note (003's touch targets)
# The green spot is drawn as a small emissive sphere centred on the hit point: a saturating laser
# spot blooms over a few pixels whatever the viewing angle, which a flat disc would not do.
SPOT_RADIUS_M = 0.015
POPUP_SLOTS = 4                # sim-only pop-up boxes (SIM_SPAWN): mocap bodies parked below the floor until spawned

ARM_KP = (150.0, 400.0, 300.0, 80.0, 30.0)    # position servo gains, N m / rad
ARM_DAMPING = (6.0, 12.0, 8.0, 2.5, 1.0)       # joint damping, N m s / rad
PAD_CONTACT_XML = 'condim="4" priority="1" friction="1.2 0.02 0.002" solref="0.005 1" solimp="0.95 0.999 0.002"'
"""The finger pads' contact attributes (the ``pad`` default class; tests build a gripper replica from it)."""
FINGER_KP = 1000.0                             # N / m; force is capped by the commanded effort
BASE_KV_LIN = 3000.0                           # N / (m/s)
BASE_KV_YAW = 150.0                            # N m / (rad/s)
ZENITHER_KP = 30000.0                          # N / m (ball screw, stiff)
TILT_KP = 40.0                                 # N m / rad (Dynamixel RX-28 holding torque ~3.7 N m)
PANTILT_KP = 20.0


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _look_at_xyaxes(eye, target) -> str:
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    left = np.cross([0.0, 0.0, 1.0], f)
    left /= np.linalg.norm(left)
    up = np.cross(f, left)
    return xyaxes_looking_along(np.column_stack([f, left, up]))


def robot_xml(rd: RobotDescription) -> tuple[str, str, str]:
    """(bodies, actuators, sensors) MJCF fragments of EL-E, base at the world origin."""
    b, z, lz, a, g, h = rd.base, rd.zenither, rd.laser, rd.arm, rd.gripper, rd.head
    hb = (b.body_height_m - b.body_clearance_m) / 2
    wheel_y = b.wheel_separation_m / 2
    col_h = z.column_size_m[2]
    am = a.link_mass_kg
    pad_len = 0.045
    fl, ft, fw = g.finger_length_m, g.pad_thickness_m, g.finger_width_m

    def finger(side: str, sgn: float) -> str:
        pad_c = fmt(fl - pad_len / 2, sgn * ft / 2, 0)
        strip_c = fmt(fl / 2, sgn * (ft + 0.002), 0)
        return f"""
              <body name="finger_{side}" pos="{fmt(a.wrist_to_palm_m, 0, 0)}">
                <inertial pos="{fmt(fl / 2, 0, 0)}" mass="{g.finger_mass_kg}" diaginertia="3e-5 3e-5 1e-5"/>
                <joint name="finger_{side}" class="finger" type="slide" axis="0 {fmt(sgn)} 0" range="{fmt(g.min_aperture_m / 2, g.max_aperture_m / 2)}"/>
                <site name="finger_{side}_ft" pos="0 0 0" size="0.004"/>
                <geom name="finger_{side}_strip" class="collision" type="box" size="{fmt(fl / 2, 0.002, fw / 2)}" pos="{strip_c}" rgba="0.7 0.7 0.72 1"/>
                <geom name="finger_{side}_pad" class="pad" type="box" size="{fmt(pad_len / 2, ft / 2, fw / 2)}" pos="{pad_c}"/>
              </body>"""

    tilt_axis = np.add((0.0, 0.0, 0.0), lz.mount_in_carriage_m)
    omni_rot = _rot_y(h.omni_tilt_rad)
    chase_eye, chase_target = (-1.6, -1.4, 1.8), (0.6, 0.0, 0.5)
    bodies = f"""
    <body name="base" childclass="el_e">
      <inertial pos="0 0 0.12" mass="{b.mass_kg}" diaginertia="0.6 0.6 0.8"/>
      <joint name="base_x" type="slide" axis="1 0 0" damping="0"/>
      <joint name="base_y" type="slide" axis="0 1 0" damping="0"/>
      <joint name="base_yaw" type="hinge" axis="0 0 1" damping="0"/>
      <site name="base_frame" pos="0 0 0" size="0.01"/>
      <geom name="base_body" class="collision" type="box" size="{fmt(b.footprint_length_m / 2, b.footprint_width_m / 2, hb)}" pos="{fmt(0, 0, b.body_clearance_m + hb)}" rgba="0.25 0.25 0.3 1"/>
      <geom name="wheel_left" class="visual" type="cylinder" size="{fmt(b.wheel_radius_m, b.wheel_width_m / 2)}" pos="{fmt(0, wheel_y, b.wheel_radius_m)}" euler="{fmt(math.pi / 2, 0, 0)}" rgba="0.1 0.1 0.1 1"/>
      <geom name="wheel_right" class="visual" type="cylinder" size="{fmt(b.wheel_radius_m, b.wheel_width_m / 2)}" pos="{fmt(0, -wheel_y, b.wheel_radius_m)}" euler="{fmt(math.pi / 2, 0, 0)}" rgba="0.1 0.1 0.1 1"/>
      <geom name="caster" class="visual" type="sphere" size="{fmt(b.caster_radius_m)}" pos="{fmt(b.caster_x_m, 0, b.caster_radius_m)}" rgba="0.1 0.1 0.1 1"/>
      <geom name="zenither_column" class="collision" type="box" size="{fmt(z.column_size_m[0] / 2, z.column_size_m[1] / 2, col_h / 2)}" pos="{fmt(z.column_x_m, 0, b.body_height_m + col_h / 2)}" rgba="0.7 0.7 0.72 1"/>
      <geom name="zenither_rail" class="visual" type="box" size="{fmt(0.01, 0.03, 0.5)}" pos="{fmt(z.column_x_m + z.column_size_m[0] / 2 + 0.01, 0, 0.5)}" rgba="0.6 0.6 0.62 1"/>
      <geom name="head_box" class="visual" type="box" size="0.07 0.07 0.06" pos="{fmt(h.omni_in_base_m[0] - 0.03, 0, h.omni_in_base_m[2] + 0.04)}" rgba="0.2 0.2 0.22 1"/>
      <camera name="omni" pos="{fmt(*h.omni_in_base_m)}" xyaxes="{xyaxes_looking_along(omni_rot)}" fovy="{fmt(h.omni.fovy_deg)}"/>
      <camera name="omni_left" pos="{fmt(*h.omni_in_base_m)}" xyaxes="{xyaxes_looking_along(_rot_z(h.omni_side_yaw_rad) @ omni_rot)}" fovy="{fmt(h.omni.fovy_deg)}"/>
      <camera name="omni_right" pos="{fmt(*h.omni_in_base_m)}" xyaxes="{xyaxes_looking_along(_rot_z(-h.omni_side_yaw_rad) @ omni_rot)}" fovy="{fmt(h.omni.fovy_deg)}"/>
      <camera name="chase" pos="{fmt(*chase_eye)}" xyaxes="{_look_at_xyaxes(chase_eye, chase_target)}" fovy="50"/>
      <body name="head_pan" pos="{fmt(*h.pantilt_axis_in_base_m)}">
        <inertial pos="0 0 0" mass="0.3" diaginertia="1e-3 1e-3 1e-3"/>
        <joint name="head_pan" type="hinge" axis="0 0 1" range="{fmt(h.pan_min_rad, h.pan_max_rad)}" damping="0.5"/>
        <body name="head_tilt">
          <inertial pos="{fmt(*h.stereo_center_in_head_m)}" mass="0.3" diaginertia="1e-3 1e-3 1e-3"/>
          <joint name="head_tilt" type="hinge" axis="0 1 0" range="{fmt(h.tilt_min_rad, h.tilt_max_rad)}" damping="0.5"/>
          <geom name="stereo_bar" class="visual" type="box" size="{fmt(0.025, h.stereo_baseline_m / 2 + 0.03, 0.02)}" pos="{fmt(h.stereo_center_in_head_m[0] - 0.026, 0, h.stereo_center_in_head_m[2])}" rgba="0.15 0.15 0.15 1"/>
          <camera name="stereo_left" pos="{fmt(h.stereo_center_in_head_m[0], h.stereo_baseline_m / 2, h.stereo_center_in_head_m[2])}" xyaxes="0 -1 0 0 0 1" fovy="{fmt(h.stereo.fovy_deg)}"/>
          <camera name="stereo_right" pos="{fmt(h.stereo_center_in_head_m[0], -h.stereo_baseline_m / 2, h.stereo_center_in_head_m[2])}" xyaxes="0 -1 0 0 0 1" fovy="{fmt(h.stereo.fovy_deg)}"/>
        </body>
      </body>
      <body name="carriage" pos="{fmt(z.carriage_x_m, 0, 0)}">
        <inertial pos="0 0 0.03" mass="{z.carriage_mass_kg}" diaginertia="0.02 0.02 0.02"/>
        <joint name="zenither" type="slide" axis="0 0 1" range="{fmt(z.min_height_m, z.max_height_m)}" damping="400"/>
        <geom name="carriage_plate" class="collision" type="box" size="0.07 0.09 0.012" pos="0 0 0.045" rgba="0.75 0.75 0.78 1"/>
        <geom name="carriage_bracket" class="visual" type="box" size="{fmt((z.carriage_x_m - z.column_x_m) / 2, 0.05, 0.01)}" pos="{fmt(-(z.carriage_x_m - z.column_x_m) / 2, 0, 0.045)}" rgba="0.75 0.75 0.78 1"/>
        <body name="laser" pos="{fmt(*tilt_axis)}">
          <inertial pos="0 0 0" mass="0.37" diaginertia="4e-4 4e-4 4e-4"/>
          <joint name="laser_tilt" type="hinge" axis="0 1 0" range="{fmt(lz.tilt_min_rad, lz.tilt_max_rad)}" damping="0.3"/>
          <site name="laser_frame" pos="{fmt(*lz.optical_offset_in_tilt_m)}" size="0.005"/>
          <geom name="laser_box" class="visual" type="box" size="0.03 0.03 0.04" pos="-0.005 0 -0.015" rgba="0.1 0.1 0.1 1"/>
          <geom name="laser_window" class="visual" type="cylinder" size="0.022 0.012" pos="0 0 0" rgba="0.05 0.05 0.08 1"/>
        </body>
        <body name="arm_base" pos="{fmt(*a.mount_in_carriage_m)}">
          <inertial pos="0 0 0.01" mass="0.3" diaginertia="1e-3 1e-3 1e-3"/>
          <site name="forceplate" pos="0 0 0" size="0.01"/>
          <geom name="forceplate_box" class="visual" type="box" size="0.06 0.06 0.008" pos="0 0 -0.008" rgba="0.3 0.3 0.35 1"/>
          <body name="arm_link1" gravcomp="1">
            <inertial pos="0 0 0.1" mass="{am[0]}" diaginertia="4e-3 4e-3 2e-3"/>
            <joint name="{a.joint_names[0]}" class="arm" axis="0 0 1" range="{fmt(a.q_min_rad[0], a.q_max_rad[0])}" damping="{ARM_DAMPING[0]}"/>
            <geom name="arm_column" class="collision" type="capsule" size="{fmt(a.link_radii_m[0])}" fromto="{fmt(0, 0, 0.05, 0, 0, a.base_height_m - 0.03)}" rgba="0.85 0.85 0.85 1"/>
            <body name="arm_link2" pos="{fmt(0, 0, a.base_height_m)}" gravcomp="1">
              <inertial pos="{fmt(a.upper_arm_m / 2, 0, 0)}" mass="{am[1]}" diaginertia="1e-3 4e-3 4e-3"/>
              <joint name="{a.joint_names[1]}" class="arm" axis="0 -1 0" range="{fmt(a.q_min_rad[1], a.q_max_rad[1])}" damping="{ARM_DAMPING[1]}"/>
              <geom name="arm_upper" class="collision" type="capsule" size="{fmt(a.link_radii_m[1])}" fromto="{fmt(0, 0, 0, a.upper_arm_m, 0, 0)}" rgba="0.85 0.85 0.85 1"/>
              <body name="arm_link3" pos="{fmt(a.upper_arm_m, 0, 0)}" gravcomp="1">
                <inertial pos="{fmt(a.forearm_m / 2, 0, 0)}" mass="{am[2]}" diaginertia="5e-4 3e-3 3e-3"/>
                <joint name="{a.joint_names[2]}" class="arm" axis="0 -1 0" range="{fmt(a.q_min_rad[2], a.q_max_rad[2])}" damping="{ARM_DAMPING[2]}"/>
                <geom name="arm_fore" class="collision" type="capsule" size="{fmt(a.link_radii_m[2])}" fromto="{fmt(0, 0, 0, a.forearm_m, 0, 0)}" rgba="0.85 0.85 0.85 1"/>
                <body name="arm_link4" pos="{fmt(a.forearm_m, 0, 0)}" gravcomp="1">
                  <inertial pos="0.03 0 0" mass="{am[3]}" diaginertia="3e-4 3e-4 3e-4"/>
                  <joint name="{a.joint_names[3]}" class="arm" axis="0 -1 0" range="{fmt(a.q_min_rad[3], a.q_max_rad[3])}" damping="{ARM_DAMPING[3]}"/>
                  <geom name="arm_wrist" class="collision" type="capsule" size="0.022" fromto="0 0 0 0.05 0 0" rgba="0.85 0.85 0.85 1"/>
                  <body name="hand" gravcomp="1">
                    <inertial pos="0.08 0 0" mass="{am[4]}" diaginertia="3e-4 3e-4 3e-4"/>
                    <joint name="{a.joint_names[4]}" class="arm" axis="1 0 0" range="{fmt(a.q_min_rad[4], a.q_max_rad[4])}" damping="{ARM_DAMPING[4]}"/>
                    <geom name="palm" class="collision" type="box" size="{fmt(0.02, g.max_aperture_m / 2 + 0.015, g.palm_half_height_m)}" pos="{fmt(a.wrist_to_palm_m - 0.02, 0, 0)}" rgba="0.3 0.3 0.32 1"/>
                    <site name="palm_ir" pos="{fmt(a.wrist_to_palm_m + 0.001, 0, 0)}" size="0.004" rgba="1 0 0 1"/>
                    <site name="tcp" pos="{fmt(a.wrist_to_tcp_m, 0, 0)}" size="0.004" rgba="0 0 1 1"/>
                    <camera name="hand" pos="{fmt(*rd.hand_camera.offset_from_wrist_m)}" xyaxes="0 -1 0 0 0 1" fovy="{fmt(rd.hand_camera.camera.fovy_deg)}"/>{finger("left", 1.0)}{finger("right", -1.0)}
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>"""
    jn = a.joint_names
    arm_act = "\n".join(
        f'    <position name="{jn[i]}" joint="{jn[i]}" kp="{ARM_KP[i]}" ctrlrange="{fmt(a.q_min_rad[i], a.q_max_rad[i])}" forcerange="-40 40"/>'
        for i in range(5)
    )
    actuators = f"""
    <velocity name="base_x" joint="base_x" kv="{BASE_KV_LIN}" forcerange="-600 600"/>
    <velocity name="base_y" joint="base_y" kv="{BASE_KV_LIN}" forcerange="-600 600"/>
    <velocity name="base_yaw" joint="base_yaw" kv="{BASE_KV_YAW}" forcerange="-150 150"/>
    <position name="zenither" joint="zenither" kp="{ZENITHER_KP}" ctrlrange="{fmt(z.min_height_m, z.max_height_m)}" forcerange="-2000 2000"/>
    <position name="laser_tilt" joint="laser_tilt" kp="{TILT_KP}" ctrlrange="{fmt(lz.tilt_min_rad, lz.tilt_max_rad)}" forcerange="-3.7 3.7"/>
    <position name="head_pan" joint="head_pan" kp="{PANTILT_KP}" ctrlrange="{fmt(h.pan_min_rad, h.pan_max_rad)}" forcerange="-5 5"/>
    <position name="head_tilt" joint="head_tilt" kp="{PANTILT_KP}" ctrlrange="{fmt(h.tilt_min_rad, h.tilt_max_rad)}" forcerange="-5 5"/>
{arm_act}
    <!-- finger set-points may be wound past the joint range by the engine's integral action -->
    <position name="finger_left" joint="finger_left" kp="{FINGER_KP}" ctrlrange="{fmt(g.min_aperture_m / 2 - 0.03, g.max_aperture_m / 2 + 0.03)}" forcerange="{fmt(-g.max_effort_n, g.max_effort_n)}"/>
    <position name="finger_right" joint="finger_right" kp="{FINGER_KP}" ctrlrange="{fmt(g.min_aperture_m / 2 - 0.03, g.max_aperture_m / 2 + 0.03)}" forcerange="{fmt(-g.max_effort_n, g.max_effort_n)}"/>"""
    sensors = """
    <force name="finger_left_force" site="finger_left_ft"/>
    <torque name="finger_left_torque" site="finger_left_ft"/>
    <force name="finger_right_force" site="finger_right_ft"/>
    <torque name="finger_right_torque" site="finger_right_ft"/>
    <force name="forceplate_force" site="forceplate"/>
    <torque name="forceplate_torque" site="forceplate"/>"""
    return bodies, actuators, sensors


def _person_xml(reg: Registry, name: str, x: float, y: float, yaw: float, seated: bool) -> str:
    """Chair (+ a seated person facing local +x, face texture on the head's front)."""
    g = [
        reg.geom(f"{name}_seat", Material.DIFFUSE, 'type="box" size="0.22 0.22 0.02" pos="0 0 0.45" rgba="0.4 0.25 0.15 1"'),
        reg.geom(f"{name}_back", Material.DIFFUSE, 'type="box" size="0.02 0.22 0.25" pos="-0.21 0 0.72" rgba="0.4 0.25 0.15 1"'),
    ]
    for px, py in ((0.19, 0.19), (0.19, -0.19), (-0.19, 0.19), (-0.19, -0.19)):
        g.append(reg.geom(f"{name}_leg", Material.DIFFUSE, f'type="cylinder" size="0.018 0.215" pos="{fmt(px, py, 0.215)}" rgba="0.3 0.2 0.1 1"'))
    if seated:
        g += [
            reg.geom(f"{name}_thighs", Material.DIFFUSE, 'type="box" size="0.22 0.17 0.07" pos="0.04 0 0.54" rgba="0.2 0.25 0.45 1"'),
            reg.geom(f"{name}_shins", Material.DIFFUSE, 'type="box" size="0.06 0.16 0.24" pos="0.28 0 0.25" rgba="0.2 0.25 0.45 1"'),
            reg.geom(f"{name}_torso", Material.DIFFUSE, 'type="box" size="0.11 0.19 0.27" pos="-0.08 0 0.88" rgba="0.7 0.3 0.3 1"'),
            reg.geom(f"{name}_neck", Material.DIFFUSE, 'type="cylinder" size="0.05 0.04" pos="-0.07 0 1.18" rgba="0.8 0.62 0.5 1"'),
            reg.geom(f"{name}_head", Material.DIFFUSE, 'type="box" size="0.1 0.085 0.11" pos="-0.06 0 1.32" rgba="0.8 0.62 0.5 1"'),
            f'<geom name="{reg.name(name + "_face")}" class="decor" type="box" size="0.001 0.085 0.11" pos="0.041 0 1.32" material="mat_face"/>',
            reg.geom(f"{name}_arm", Material.DIFFUSE, 'type="capsule" size="0.04" fromto="-0.05 0.23 1.05 0.25 0.25 0.80" rgba="0.7 0.3 0.3 1"'),
        ]
    return "\n".join([f'<body name="{name}" pos="{fmt(x, y, 0)}" quat="{yaw_quat(yaw)}">'] + ["  " + s for s in g] + ["</body>"])


def _wall_xml(reg: Registry, name: str, wall) -> str:
    (x0, y0), (x1, y1) = wall.start_m, wall.end_m
    length = math.hypot(x1 - x0, y1 - y0)
    yaw = math.atan2(y1 - y0, x1 - x0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    t = wall.thickness_m
    # Wall frame: x along the wall, +y its front; shift so the front face is on the start->end line.
    lines = [f'<body name="{name}" pos="{fmt(cx, cy, 0)}" quat="{yaw_quat(yaw)}">',
             "  " + reg.geom(f"{name}_slab", Material.DIFFUSE, f'type="box" size="{fmt(length / 2, t / 2, wall.height_m / 2)}" pos="{fmt(0, -t / 2, wall.height_m / 2)}" rgba="0.88 0.86 0.8 1"')]
    for i, (s, zt) in enumerate(wall.targets_m):
        lines.append("  " + reg.geom(f"{name}_postit{i}", Material.DIFFUSE,
                     f'type="box" size="{fmt(POSTIT_SIZE_M / 2, 0.0005, POSTIT_SIZE_M / 2)}" pos="{fmt(s - length / 2, 0.0005, zt)}" rgba="1 0.95 0.3 1" contype="0" conaffinity="0" group="2"'))
    lines.append("</body>")
    return "\n".join(lines)


@dataclass
class BuiltWorld:
    """A compiled world plus the builder's metadata (laser material classes, object names)."""

    model: mujoco.MjModel
    xml: str
    geom_material: np.ndarray              # (ngeom,) int8 Material per geom
    objects: list[ResolvedObject]
    surface_names: list[str]
    home_qpos: np.ndarray
    robot_body_ids: np.ndarray             # bodies belonging to EL-E


def _home_ctrl(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """Servo set-points holding ``qpos`` (velocity servos at rest)."""
    ctrl = np.zeros(model.nu)
    for i in range(model.nu):
        j = model.actuator_trnid[i, 0]
        if model.actuator_biastype[i] != mujoco.mjtBias.mjBIAS_NONE and model.actuator_gainprm[i, 0] > 0 and model.actuator_biasprm[i, 1] < 0:
            ctrl[i] = qpos[model.jnt_qposadr[j]]         # position servo
    return ctrl


def _face_texture(seed: int) -> np.ndarray:
    try:
        from services.sim.face_texture import make_face_texture
    except ImportError:  # the face helper's module is optional for everything but face tests
        img = np.full((FACE_TEX_PX, FACE_TEX_PX, 3), 200, np.uint8)
        return img
    return make_face_texture(FACE_TEX_PX, seed)


def build_world(sc: Scenario, rd: RobotDescription | None = None, timestep_s: float = TIMESTEP_S) -> BuiltWorld:
    """Compile the scenario's world with EL-E in it (deterministic for the scenario's seed)."""
    rd = rd or RobotDescription.default()
    reg = Registry()
    objs = resolve_objects(sc)
    floor_mat = parse_material(sc.floor)
    bodies, actuators, sensors = robot_xml(rd)
    world: list[str] = []
    floor = reg.geom("floor", floor_mat, 'type="plane" size="30 30 0.1" rgba="1 1 1 1"')
    floor = floor.replace(f'material="mat_{floor_mat.name.lower()}"', 'material="mat_floor"')
    world.append(floor)
    for s in sc.surfaces:
        world.append(surface_body_xml(reg, s.name, s.spec(), s.x_m, s.y_m, math.radians(s.yaw_deg)))
    for i, r in enumerate(sc.floor_regions):
        mat = parse_material(r.material)
        rgba = r.rgba or {Material.CARPET: (0.5, 0.3, 0.25, 1.0), Material.TILE: (0.85, 0.85, 0.82, 1.0)}.get(mat, (0.6, 0.6, 0.6, 1.0))
        yaw = math.radians(r.yaw_deg)
        world.append(reg.geom(f"floor_region{i}", mat,
                              f'type="box" size="{fmt(r.size_m[0] / 2, r.size_m[1] / 2, r.thickness_m / 2)}" '
                              f'pos="{fmt(r.x_m, r.y_m, r.thickness_m / 2)}" quat="{yaw_quat(yaw)}" rgba="{fmt(*rgba)}"'))
    for i, w in enumerate(sc.walls):
        world.append(_wall_xml(reg, f"wall{i}", w))
    if sc.person is not None:
        p = sc.person
        world.append(_person_xml(reg, "person", p.x_m, p.y_m, math.radians(p.yaw_deg), True))
    for i, c in enumerate(sc.chairs):
        world.append(_person_xml(reg, f"chair{i}", c.x_m, c.y_m, math.radians(c.yaw_deg), False))
    for o in objs:
        world.append(object_body_xml(reg, o.name, o.object_spec(), o.pos_m, o.quat_wxyz))
    world.append('<body name="laser_spot" mocap="true" pos="0 0 -5">\n'
                 f'  <geom name="laser_spot" class="marker" type="sphere" size="{fmt(SPOT_RADIUS_M)}" material="mat_spot" rgba="0.3 1 0.3 1"/>\n</body>')
    for i in range(POPUP_SLOTS):  # resized and moved into the world by SimWorld.spawn_box
        world.append(f'<body name="popup{i}" mocap="true" pos="{fmt(-50.0 - i, -50.0, -5.0)}">\n  '
                     + reg.geom(f"popup{i}", Material.DIFFUSE, 'type="box" size="0.05 0.05 0.05" rgba="0.95 0.45 0.1 1"')
                     + '\n</body>')
    floor_tex = ('<texture name="floor_tex" type="2d" builtin="checker" width="256" height="256" rgb1="0.82 0.82 0.8" rgb2="0.72 0.72 0.7"/>'
                 if floor_mat == Material.TILE else
                 '<texture name="floor_tex" type="2d" builtin="flat" mark="random" random="0.3" width="256" height="256" rgb1="0.45 0.38 0.33" markrgb="0.35 0.3 0.25"/>')
    mats = "\n".join(f'    <material name="mat_{m.name.lower()}" {RENDER_MATERIAL_XML[m]}/>' for m in Material)
    xml = f"""<mujoco model="el_e_{sc.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep_s}" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0"/>
    <map znear="0.01" zfar="50"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
  </visual>
  <default>
    <default class="world"><geom contype="1" conaffinity="1" group="0" friction="0.8 0.01 0.001"/></default>
    <default class="object"><geom contype="1" conaffinity="1" group="0" friction="0.8 0.01 0.001"/></default>
    <default class="decor"><geom contype="0" conaffinity="0" group="2"/></default>
    <default class="marker"><geom contype="0" conaffinity="0" group="3"/></default>
    <default class="el_e">
      <joint armature="0.01"/>
      <default class="arm"><joint type="hinge" armature="0.05"/></default>
      <default class="finger"><joint damping="8" armature="0.01"/></default>
      <default class="visual"><geom contype="0" conaffinity="0" group="1" density="0"/></default>
      <default class="collision"><geom contype="2" conaffinity="1" group="0" density="0" friction="0.8 0.01 0.001"/></default>
      <!-- elastic foam on the fingers (001 sec 3.2): high friction, torsional friction; a short
           time constant (2.5 steps) and dmax 0.999 keep even a 0.6 g pill from being squeezed
           through (MuJoCo's contact stiffness scales with the light object's mass); the pads
           then give ~1.5 mm at 10 N, like foam -->
      <default class="pad"><geom contype="2" conaffinity="1" group="0" density="0" {PAD_CONTACT_XML}
        rgba="0.15 0.15 0.15 1"/></default>
    </default>
  </default>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.75 0.78 0.82" rgb2="0.95 0.95 0.95" width="64" height="64"/>
    {floor_tex}
    <material name="mat_floor" texture="floor_tex" texrepeat="8 8" texuniform="true"/>
    <texture name="face_tex" type="2d" builtin="flat" width="{FACE_TEX_PX}" height="{FACE_TEX_PX}" rgb1="0.8 0.6 0.5"/>
    <material name="mat_face" texture="face_tex" texrepeat="1 1" texuniform="false"/>
    <material name="mat_spot" emission="1" specular="0"/>
{mats}
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 5" dir="0.2 0.3 -1" castshadow="false" diffuse="0.55 0.55 0.55"/>
{bodies}
{chr(10).join("    " + line for w in world for line in w.splitlines())}
  </worldbody>
  <actuator>{actuators}
  </actuator>
  <sensor>{sensors}
  </sensor>
</mujoco>"""
    spec = mujoco.MjSpec.from_string(xml)
    tex = spec.texture("face_tex")
    tex.builtin = mujoco.mjtBuiltin.mjBUILTIN_NONE
    tex.nchannel = 3
    face_seed = sc.person.face_seed if sc.person is not None else 0
    tex.data = np.ascontiguousarray(_face_texture(face_seed)).tobytes()
    model = spec.compile()
    geom_material = np.zeros(model.ngeom, np.int8)
    for name, m in reg.material_of.items():
        geom_material[model.geom(name).id] = int(m)
    # home keyframe: robot at its start pose, arm folded, fingers open, objects where placed.
    data = mujoco.MjData(model)
    qpos = data.qpos.copy()
    r = sc.robot

    def setq(joint: str, v: float) -> None:
        qpos[model.joint(joint).qposadr[0]] = v

    setq("base_x", r.x_m)
    setq("base_y", r.y_m)
    setq("base_yaw", math.radians(r.yaw_deg))
    setq("zenither", r.carriage_height_m)
    setq("laser_tilt", math.radians(r.laser_tilt_deg))
    for jn, q in zip(rd.arm.joint_names, rd.arm.q_home_rad):
        setq(jn, q)
    setq("finger_left", rd.gripper.max_aperture_m / 2)
    setq("finger_right", rd.gripper.max_aperture_m / 2)
    # Menagerie style: the start state is also the model's ``home`` keyframe.
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=_home_ctrl(model, qpos).tolist())
    model = spec.compile()
    base_id = model.body("base").id
    robot_ids = np.array([i for i in range(model.nbody) if model.body_rootid[i] == base_id or i == base_id])
    return BuiltWorld(model=model, xml=xml, geom_material=geom_material, objects=objs,
                      surface_names=[s.name for s in sc.surfaces], home_qpos=qpos, robot_body_ids=robot_ids)


if __name__ == "__main__":
    from services.sim.scenario import load

    bw = build_world(load(sys.argv[1] if len(sys.argv) > 1 else "phone_on_table"))
    m = bw.model
    print(f"nbody={m.nbody} ngeom={m.ngeom} nq={m.nq} nu={m.nu} nsensor={m.nsensor} objects={[o.name for o in bw.objects]}")
