"""The one description of EL-E's body: dimensions, sensor mounts and limits.

Read by the simulator (which builds its MJCF from it, ``services/sim/model.py``) and by every
service that needs a transform (perception assembles point clouds with :meth:`laser_in_base`,
the interface triangulates with :meth:`stereo_in_base`). Nothing here is duplicated as literals
elsewhere (DESIGN.md sec 4).

Sources: 001 sec 3 (ERRATIC base, Katana 6M, zenither, Hokuyo UTM-30LX on a Dynamixel RX-28 tilt
servo at the bottom of the carriage with 0.3 deg encoders, force-sensing fingers, AMTI HE6X6
force plate 89 N / 44 N, 0.044 N / 0.021 N), 002 sec 3 (zenither 0.2 m/s up, 0.46 m/s down,
scans 0.02-0.925 m above the floor, head at ~1.6 m, stereo top at 1.70 m, 52 deg / 40 deg
lenses, 150 deg eye-in-hand camera, 0.5 m/s typical, 2 m/s max), 001 Fig. 8 (overhead grasp
workspace 10-35 cm from the manipulator, -45..45 deg).

Frames (docs/architecture.md): ``base`` is on the floor midway between the drive wheels, x
forward, y left, z up. Angles: pan is about +z (positive = left); tilt (laser and head) is about
+y, so a positive tilt pitches the sensor's forward axis *down*. Camera poses are returned in
the OpenCV optical convention (x right, y down, z along the optical axis).

    python -m services.common.robot      # prints the default description and a few transforms
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

Vec3 = tuple[float, float, float]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class BaseSpec(_Frozen):
    """ERRATIC differential-drive base (001 sec 3.2: two powered wheels, one caster at the back)."""

    footprint_length_m: float = 0.40   # ~0.4 m square footprint (issue 3)
    footprint_width_m: float = 0.40
    body_height_m: float = 0.22        # top of the base plate above the floor
    body_clearance_m: float = 0.03     # bottom of the base body above the floor
    wheel_radius_m: float = 0.0762     # 6 in wheels (ERRATIC)
    wheel_width_m: float = 0.03
    wheel_separation_m: float = 0.34   # distance between the two drive wheels' contact points
    caster_x_m: float = -0.16          # passive caster at the back
    caster_radius_m: float = 0.03
    mass_kg: float = 28.0              # robot is ~38.6 kg with most of it in the base (002 sec 3)
    typical_speed_mps: float = 0.5     # 002 sec 3
    max_speed_mps: float = 2.0         # 002 sec 3
    max_accel_mps2: float = 1.0
    max_yaw_rate_radps: float = 2.0
    max_yaw_accel_radps2: float = 4.0


class ZenitherSpec(_Frozen):
    """The 1-DoF linear actuator lifting the carriage (002 sec 3).

    ``carriage_height_m`` everywhere means the height of the laser tilt axis above the floor,
    which is the height the laser scans from at zero tilt: 0.02-0.925 m (002 sec 3).
    """

    column_x_m: float = -0.02           # column near the base's centre (002 sec 3)
    column_size_m: Vec3 = (0.08, 0.08, 1.45)
    min_height_m: float = 0.02
    max_height_m: float = 0.925
    up_speed_mps: float = 0.20
    down_speed_mps: float = 0.46
    carriage_x_m: float = 0.26          # the carriage hangs in front of the base (so it reaches the floor)
    carriage_mass_kg: float = 2.0


class LaserSpec(_Frozen):
    """Hokuyo UTM-30LX on a Dynamixel RX-28 tilt servo, bottom of the carriage (001 sec 3.2)."""

    mount_in_carriage_m: Vec3 = (0.04, 0.0, 0.0)   # tilt axis relative to the carriage origin
    optical_offset_in_tilt_m: Vec3 = (0.0, 0.0, 0.0)  # scan centre on the tilt axis
    fov_deg: float = 270.0
    resolution_deg: float = 0.25
    n_beams: int = 1081                # 270 / 0.25 + 1
    range_min_m: float = 0.10
    range_max_m: float = 30.0
    # Lines per second as the robot runs the laser: 20 Hz in 001 sec 3.2 (the UTM-30LX's maximum is
    # 40 Hz). The sim publishes laser/scan at this rate and perception plans its sweeps with it.
    line_rate_hz: float = 20.0
    tilt_min_rad: float = -0.70        # looking up
    tilt_max_rad: float = 1.45         # looking almost straight down
    tilt_max_speed_radps: float = 3.0
    tilt_encoder_resolution_deg: float = 0.3   # 001 sec 3.2
    usable_half_fov_deg: float = 45.0  # the carriage limits the useful field to -45..45 deg (001 Fig. 8)


class ArmSpec(_Frozen):
    """Katana 6M-like 5-DoF arm: base yaw, shoulder, elbow, wrist pitch, wrist roll.

    Zero configuration: the arm stretched horizontally forward. Pitch joints turn about -y of
    their parent, so a positive shoulder/elbow/wrist angle raises the link that follows.
    The forearm (0.21 m) is longer than the 6M180's 0.139 m (it includes the wrist block) so that the
    overhead workspace of 001 Fig. 8 (10-35 cm radially) is reachable with the last link vertical.
    """

    mount_in_carriage_m: Vec3 = (0.0, 0.0, 0.06)   # arm base (top of the force plate) above the tilt axis
    base_height_m: float = 0.2015      # arm base to shoulder axis (Katana 6M)
    upper_arm_m: float = 0.190         # shoulder to elbow (Katana 6M)
    forearm_m: float = 0.210           # elbow to wrist pitch axis (6M180 forearm + wrist block)
    wrist_to_tcp_m: float = 0.18       # wrist pitch axis to the grasp point, 2 cm above the fingertips
    wrist_to_palm_m: float = 0.10      # wrist pitch axis to the palm face (finger roots)
    joint_names: tuple[str, ...] = ("arm_yaw", "arm_shoulder", "arm_elbow", "arm_wrist_pitch", "arm_wrist_roll")
    q_min_rad: tuple[float, ...] = (-2.9, -0.6, -2.7, -2.6, -3.0)
    q_max_rad: tuple[float, ...] = (2.9, 2.1, 2.7, 2.6, 3.0)
    q_home_rad: tuple[float, ...] = (0.0, 1.5, -2.5, 1.0, 0.0)   # folded: gripper forward, 0.21 m above the arm base
    max_joint_speed_radps: float = 1.2
    # collision capsules of the column (arm base to shoulder), the upper arm and the forearm: the
    # sim model's geometry and the view model's occluders (services.manipulation.view) read them
    link_radii_m: tuple[float, float, float] = (0.04, 0.03, 0.025)
    link_mass_kg: tuple[float, ...] = (0.8, 0.9, 0.6, 0.35, 0.25)  # Katana 6M is ~4.3 kg in total
    workspace_radius_min_m: float = 0.10   # 001 Fig. 8
    workspace_radius_max_m: float = 0.35
    workspace_half_angle_deg: float = 45.0
    # With the laser this far above the surface the whole 20 cm overhead descent (001 sec 4.4.1)
    # is reachable over the 10-35 cm workspace: the canonical height of 001 sec 3.1 for grasping.
    grasp_laser_above_surface_m: float = 0.10
    grasp_start_above_surface_m: float = 0.20   # 001 sec 4.4.1


class GripperSpec(_Frozen):
    """Two-finger gripper with force-sensing, foam-covered fingers (001 sec 3.2).

    Modelled with two prismatic fingers (the Katana's fingers pivot; what matters for the papers'
    behaviours is the aperture, the squeeze force and the force sensing).
    """

    max_aperture_m: float = 0.12       # between the finger pads (issue 3)
    min_aperture_m: float = 0.002      # very small gap, fingers not touching (001 sec 4.4.1)
    finger_length_m: float = 0.10      # palm to fingertip
    finger_width_m: float = 0.025
    palm_half_height_m: float = 0.03   # the palm box across the closing direction (sim model, view model)
    pad_thickness_m: float = 0.006     # elastic foam (001 sec 3.2)
    finger_mass_kg: float = 0.03
    max_effort_n: float = 20.0
    grasp_stop_force_n: float = 8.0    # 001 sec 4.4.1
    grasp_detect_force_n: float = 1.5  # 001 sec 4.4.1
    max_speed_mps: float = 0.10        # per finger
    ir_beam_length_m: float = 0.10     # the palm IR sees this far between the fingers


class ForcePlateSpec(_Frozen):
    """AMTI HE6X6 under the arm (001 sec 3.2)."""

    max_force_z_n: float = 89.0
    max_force_xy_n: float = 44.0
    resolution_z_n: float = 0.044
    resolution_xy_n: float = 0.021
    max_torque_nm: float = 20.0
    resolution_torque_nm: float = 0.003


class CameraSpec(_Frozen):
    """A pinhole camera; ``fovy_deg`` is the vertical field of view."""

    width_px: int
    height_px: int
    fovy_deg: float
    rate_hz: float


class HeadSpec(_Frozen):
    """The laser-pointer interface head at ~1.6 m (002 sec 3, Fig. 2).

    The omni-directional (catadioptric) camera is modelled as one wide pinhole camera looking
    forward and down, covering the floor in front and to the sides (issue 3 allows this).
    The stereo pair (narrow lenses, 40 deg x 30 deg, 002 sec 4.1) sits on a pan/tilt unit above it.
    """

    pantilt_axis_in_base_m: Vec3 = (-0.02, 0.0, 1.58)  # pan and tilt axes intersect here
    top_height_m: float = 1.70         # 002 sec 3: the top of the stereo pair, EL-E's highest point
    stereo_center_in_head_m: Vec3 = (0.04, 0.0, 0.06)    # midpoint of the two optical centres
    stereo_baseline_m: float = 0.12
    pan_min_rad: float = -2.8
    pan_max_rad: float = 2.8
    tilt_min_rad: float = -0.8
    tilt_max_rad: float = 1.3
    pantilt_max_speed_radps: float = 2.0
    # The 2008 papers do not name the pan/tilt unit; taken as Dynamixel RX-28-class servos like
    # the laser's tilt (001 sec 3.2: 0.3 deg encoders). The images' poses come from these readings.
    pantilt_encoder_resolution_deg: float = 0.3
    omni_in_base_m: Vec3 = (0.02, 0.0, 1.45)
    omni_tilt_rad: float = 0.70        # optical axis pitched down
    # Optional side views (omni_left / omni_right) yawed by this much: with the 115 deg wide
    # front view they cover ~240 deg of azimuth with a blind spot at the back (002 sec 4.1).
    omni_side_yaw_rad: float = 1.09
    omni: CameraSpec = CameraSpec(width_px=640, height_px=480, fovy_deg=100.0, rate_hz=10.0)
    stereo: CameraSpec = CameraSpec(width_px=640, height_px=480, fovy_deg=30.0, rate_hz=10.0)


class HandCameraSpec(_Frozen):
    """Colour eye-in-hand camera at the wrist behind the gripper, 150 deg diagonal (002 sec 3)."""

    offset_from_wrist_m: Vec3 = (0.07, 0.0, 0.045)  # in the wrist-roll frame (x along the last link)
    # 150 deg diagonal at 4:3 is 132 deg vertical (pinhole: the real lens' distortion is not modelled)
    camera: CameraSpec = CameraSpec(width_px=320, height_px=240, fovy_deg=132.0, rate_hz=10.0)


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _tf(rot: np.ndarray, trans) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = trans
    return t


# Body frame (x forward, y left, z up) -> OpenCV optical frame (x right, y down, z forward).
R_BODY_TO_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class RobotDescription(_Frozen):
    """EL-E's body. Use :meth:`default` for the papers' robot."""

    base: BaseSpec = BaseSpec()
    zenither: ZenitherSpec = ZenitherSpec()
    laser: LaserSpec = LaserSpec()
    arm: ArmSpec = ArmSpec()
    gripper: GripperSpec = GripperSpec()
    forceplate: ForcePlateSpec = ForcePlateSpec()
    head: HeadSpec = HeadSpec()
    hand_camera: HandCameraSpec = HandCameraSpec()
    name: str = Field(default="el_e")

    @classmethod
    def default(cls) -> "RobotDescription":
        return cls()

    # -- transforms (all 4x4 homogeneous, child frame expressed in ``base``) ---------------------

    def carriage_in_base(self, carriage_height_m: float) -> np.ndarray:
        """Carriage frame: origin on the laser tilt axis' height, axes parallel to ``base``."""
        z = self.zenither
        return _tf(np.eye(3), (z.carriage_x_m, 0.0, carriage_height_m))

    def laser_in_base(self, carriage_height_m: float, tilt_rad: float) -> np.ndarray:
        """Laser scan frame in ``base``: x = beam at angle 0, z = scan-plane normal (001 sec 3.2).

        Beam i points along (cos a_i, sin a_i, 0) in this frame, a_i = angle_min + i * increment.
        A positive tilt pitches the scan plane down about the horizontal (y) axis.
        """
        tilt = _tf(_rot_y(tilt_rad), np.add(self.zenither_carriage_xyz(carriage_height_m), self.laser.mount_in_carriage_m))
        return tilt @ _tf(np.eye(3), self.laser.optical_offset_in_tilt_m)

    def tilt_to_see_rad(self, carriage_height_m: float, point_base_m) -> float:
        """The laser tilt (rad, positive down) whose scan plane passes through a point (``base``):
        the tilt pitches the plane about the horizontal axis through the laser, so only the
        point's height below the laser and its distance ahead of it (x) matter. A grasp scan
        centred here sees the point mid-sweep (001 sec 4.4: the grasp scan from where Fine
        Navigation stopped, the object 10-35 cm from the manipulator, steeply below the laser)."""
        o = self.laser_in_base(carriage_height_m, 0.0)[:3, 3]
        return math.atan2(float(o[2]) - float(point_base_m[2]), float(point_base_m[0]) - float(o[0]))

    def scan_tilt_centre_deg(self, carriage_height_m: float, point_base_m) -> float:
        """The tilt-sweep centre (deg) that aims a scan at a point: `tilt_to_see_rad`, within the
        servo's range (the scan plan shifts a sweep inside that range in any case). The executive,
        Fine Navigation and the manipulation bench aim their grasp scans with it."""
        t = self.tilt_to_see_rad(carriage_height_m, point_base_m)
        return math.degrees(min(max(t, self.laser.tilt_min_rad), self.laser.tilt_max_rad))

    def zenither_carriage_xyz(self, carriage_height_m: float) -> np.ndarray:
        return np.array([self.zenither.carriage_x_m, 0.0, carriage_height_m])

    def arm_base_in_base(self, carriage_height_m: float) -> np.ndarray:
        """Arm base (top of the force plate, on the yaw axis) in ``base``."""
        return _tf(np.eye(3), self.zenither_carriage_xyz(carriage_height_m) + np.asarray(self.arm.mount_in_carriage_m))

    def stereo_in_base(self, pan_rad: float, tilt_rad: float) -> tuple[np.ndarray, np.ndarray]:
        """(T_left, T_right): stereo optical frames (OpenCV convention) in ``base``.

        Left is at +y (the robot's left) by half the baseline from the stereo centre.
        """
        h = self.head
        head = _tf(_rot_z(pan_rad) @ _rot_y(tilt_rad), h.pantilt_axis_in_base_m)
        out = []
        for side in (+1.0, -1.0):
            p = np.add(h.stereo_center_in_head_m, (0.0, side * h.stereo_baseline_m / 2.0, 0.0))
            out.append(head @ _tf(R_BODY_TO_OPTICAL, p))
        return out[0], out[1]

    OMNI_CAMERAS: ClassVar[tuple[str, ...]] = ("omni", "omni_left", "omni_right")

    def omni_in_base(self, camera: str = "omni") -> np.ndarray:
        """Optical frame (OpenCV convention) in ``base`` of the omni view (front) or a side view."""
        h = self.head
        yaw = {"omni": 0.0, "omni_left": h.omni_side_yaw_rad, "omni_right": -h.omni_side_yaw_rad}[camera]
        return _tf(_rot_z(yaw) @ _rot_y(h.omni_tilt_rad) @ R_BODY_TO_OPTICAL, h.omni_in_base_m)

    def laser_angles_rad(self) -> np.ndarray:
        """Beam angles of one line, -135..135 deg in 0.25 deg steps (UTM-30LX)."""
        lz = self.laser
        half = math.radians(lz.fov_deg) / 2.0
        return -half + math.radians(lz.resolution_deg) * np.arange(lz.n_beams)


if __name__ == "__main__":
    rd = RobotDescription.default()
    print(rd.model_dump_json(indent=2))
    np.set_printoptions(precision=3, suppress=True)
    print("laser_in_base(0.5, 0.3) =\n", rd.laser_in_base(0.5, 0.3))
    print("stereo_in_base(0, 0) =\n", *rd.stereo_in_base(0.0, 0.0), sep="\n")
