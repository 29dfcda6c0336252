"""The eye-in-hand view's geometry: a segmented ellipse (002 sec 4.4.2) from pixels to ``base``.

The 2008 El-E looked straight down at the object from 30 cm (002 sec 4.4.1) and treated the view
as a 2D image; the centre of the ellipse and its major axis positioned the gripper. Here each
pixel's ray, through the image's own intrinsics and camera pose in ``base`` (OpenCV optical frame:
x right, y down, z forward), is cut with the horizontal plane ``z = plane_z`` in ``base``; the
major axis's yaw is that of the line through the two projected ends of the ellipse's major axis,
so a camera that is not exactly vertical or is rolled is accounted for. Pure numpy.

    python -m services.perception.hand_view     # a camera 30 cm above the floor looking down
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.common.robot import R_BODY_TO_OPTICAL, RobotDescription
from services.perception.surface import PerceptionError


@dataclass(frozen=True)
class Intrinsics:
    fx: float
    fy: float
    cx: float
    cy: float


def pixels_to_plane(uv_px, k: Intrinsics, t_camera_in_base, plane_z_m: float) -> np.ndarray:
    """Where the rays through pixels ``uv_px`` ((2,) or (N, 2), x right, y down) meet the plane
    ``z = plane_z_m`` of ``base``: float[N, 3]. Raises `PerceptionError` for a ray parallel to the
    plane or one that meets it behind the camera."""
    uv = np.atleast_2d(np.asarray(uv_px, dtype=np.float64))
    t = np.asarray(t_camera_in_base, dtype=np.float64)
    d_cam = np.stack([(uv[:, 0] - k.cx) / k.fx, (uv[:, 1] - k.cy) / k.fy, np.ones(len(uv))], axis=1)
    d = d_cam @ t[:3, :3].T
    o = t[:3, 3]
    dz = d[:, 2]
    if np.any(np.abs(dz) < 1e-9):
        raise PerceptionError("a pixel's ray is parallel to the plane")
    s = (float(plane_z_m) - o[2]) / dz
    if np.any(s <= 0):
        raise PerceptionError(f"the plane z = {plane_z_m:.3f} m is behind the camera (camera at z = {o[2]:.3f} m)")
    return o + s[:, None] * d


def gripper_boxes_in_hand(rd: RobotDescription, aperture_m: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The gripper's palm and two fingers as (lo, hi) corners of boxes in the wrist-roll frame (x along
    the last link, y the closing axis), from the robot description: what the wrist camera sees of
    its own hand (the sim builds the same shapes, services/sim/model.py)."""
    a, g = rd.arm, rd.gripper
    half_y = g.max_aperture_m / 2 + 0.015
    boxes = [(np.array([a.wrist_to_palm_m - 0.04, -half_y, -0.03]), np.array([a.wrist_to_palm_m, half_y, 0.03]))]
    inner, outer = max(aperture_m, 0.0) / 2 - 0.002, max(aperture_m, 0.0) / 2 + g.pad_thickness_m + 0.006
    for sgn in (1.0, -1.0):
        ys = sorted((sgn * inner, sgn * outer))
        boxes.append((np.array([a.wrist_to_palm_m, ys[0], -g.finger_width_m / 2]),
                      np.array([a.wrist_to_palm_m + g.finger_length_m, ys[1], g.finger_width_m / 2])))
    return boxes


def gripper_mask(width_px: int, height_px: int, k: Intrinsics, rd: RobotDescription, aperture_m: float,
                 margin_px: int = 4) -> np.ndarray:
    """bool[H, W]: the pixels of the eye-in-hand camera (``rd.hand_camera``) that see the robot's own
    gripper at ``aperture_m`` (rigidly mounted: a fixed region but for the fingers' opening), grown
    by ``margin_px``. Each box is clipped to 5 mm in front of the camera, its corners projected and
    their convex hull filled."""
    import cv2

    off = np.asarray(rd.hand_camera.offset_from_wrist_m, dtype=np.float64)
    mask = np.zeros((height_px, width_px), np.uint8)
    for lo, hi in gripper_boxes_in_hand(rd, aperture_m):
        lo = lo.copy()
        # depth along the view = hand x - the camera's x; keep the part 5 mm or more ahead
        lo[0] = max(lo[0], off[0] + 0.005)
        if lo[0] >= hi[0]:
            continue
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        p = (corners - off) @ R_BODY_TO_OPTICAL  # hand -> optical: p_opt = R^T (p - o)
        uv = np.stack([k.fx * p[:, 0] / p[:, 2] + k.cx, k.fy * p[:, 1] / p[:, 2] + k.cy], axis=1)
        uv = np.clip(uv, -4 * max(width_px, height_px), 5 * max(width_px, height_px))
        hull = cv2.convexHull(np.round(uv).astype(np.int32))
        cv2.fillConvexPoly(mask, hull, 1)
    if margin_px > 0:
        mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1, 2 * margin_px + 1)))
    return mask.astype(bool)


def roi_px(width_px: int, height_px: int, k: Intrinsics, camera_height_m: float, half_m: float) -> tuple[int, int, int, int]:
    """(x0, x1, y0, y1): the image's central window that covers +-``half_m`` on a plane
    ``camera_height_m`` below a camera looking straight down, clipped to the image."""
    hx = int(math.ceil(k.fx * half_m / max(camera_height_m, 1e-3)))
    hy = int(math.ceil(k.fy * half_m / max(camera_height_m, 1e-3)))
    cx, cy = int(round(k.cx)), int(round(k.cy))
    return max(0, cx - hx), min(width_px, cx + hx + 1), max(0, cy - hy), min(height_px, cy + hy + 1)


@dataclass(frozen=True)
class EllipseOnPlane:
    center_m: np.ndarray       # (3,), base, on the plane
    major_axis_yaw_rad: float  # yaw of the major axis in base, in [-pi/2, pi/2)
    sigma_major_m: float
    sigma_minor_m: float
    camera_height_m: float     # the camera above the plane


def ellipse_to_plane(center_px, major_angle_px_rad: float, sigma_major_px: float, sigma_minor_px: float,
                     k: Intrinsics, t_camera_in_base, plane_z_m: float) -> EllipseOnPlane:
    """The ellipse (centre, major axis angle from +x towards +y of the image, the two sigmas, all in
    pixels) on the plane ``z = plane_z_m`` in ``base``."""
    c = np.asarray(center_px, dtype=np.float64)
    a = float(major_angle_px_rad)
    u_major = np.array([math.cos(a), math.sin(a)])
    u_minor = np.array([-math.sin(a), math.cos(a)])
    # the axis ends at least 1 px out, so a degenerate ellipse still gives a direction
    sm, sn = max(float(sigma_major_px), 1.0), max(float(sigma_minor_px), 1.0)
    pts = pixels_to_plane(np.stack([c, c + sm * u_major, c - sm * u_major, c + sn * u_minor, c - sn * u_minor]),
                          k, t_camera_in_base, plane_z_m)
    major = pts[1] - pts[2]
    yaw = math.atan2(major[1], major[0])
    yaw = (yaw + math.pi / 2) % math.pi - math.pi / 2
    s_major = float(np.linalg.norm(major[:2]) / 2) if sigma_major_px >= 1.0 else 0.0
    s_minor = float(np.linalg.norm((pts[3] - pts[4])[:2]) / 2) if sigma_minor_px >= 1.0 else 0.0
    cam_h = float(np.asarray(t_camera_in_base, dtype=np.float64)[2, 3] - plane_z_m)
    return EllipseOnPlane(pts[0], yaw, s_major, s_minor, cam_h)


@dataclass(frozen=True)
class ViewSegmentation:
    found: bool
    reason: str
    camera_height_m: float
    center_px: np.ndarray | None = None   # in the whole image
    major_axis_angle_px_rad: float = 0.0
    area_px: int = 0
    ellipse: EllipseOnPlane | None = None
    roi: tuple[int, int, int, int] = (0, 0, 0, 0)
    mask: np.ndarray | None = None        # bool[H, W] of the whole image: the selected component
    excluded: np.ndarray | None = None    # bool[H, W]: the gripper's own pixels


def segment_view(rgb: np.ndarray, k: Intrinsics, t_camera_in_base, plane_z_m: float, rd: RobotDescription,
                 aperture_m: float | None, config=None) -> ViewSegmentation:
    """002 sec 4.4.2 on an eye-in-hand frame (RGB uint8 [H, W, 3]): the robot's own gripper masked out
    (at ``aperture_m``; None = no mask), the central window of +-``roi_half_m`` on the plane, EM with
    two Gaussians (`visual_segmentation.segment_object`), the ellipse projected onto ``z = plane_z_m``."""
    from services.perception.config import VisualSegConfig
    from services.perception.visual_segmentation import segment_object

    vs = config or VisualSegConfig()
    t = np.asarray(t_camera_in_base, dtype=np.float64)
    h, w = rgb.shape[:2]
    cam_h = float(t[2, 3] - plane_z_m)
    if cam_h <= 0.01:
        return ViewSegmentation(False, f"the camera is {100 * cam_h:.1f} cm above the plane: not looking down at it", cam_h)
    gm = gripper_mask(w, h, k, rd, aperture_m, vs.gripper_margin_px) if aperture_m is not None else np.zeros((h, w), bool)
    x0, x1, y0, y1 = roi_px(w, h, k, cam_h, vs.roi_half_m)
    bgr = np.ascontiguousarray(np.asarray(rgb)[y0:y1, x0:x1, ::-1])
    try:
        seg = segment_object(bgr, vs, gm[y0:y1, x0:x1])
    except PerceptionError as exc:
        return ViewSegmentation(False, str(exc), cam_h, roi=(x0, x1, y0, y1), excluded=gm)
    if not seg.found:
        return ViewSegmentation(False, "no segmented component near the image centre above the size threshold "
                                       f"({100 * vs.min_area_fraction:.1f} % of the view, 002 sec 4.4.2)", cam_h,
                                roi=(x0, x1, y0, y1), excluded=gm)
    centre = np.asarray(seg.center_px, dtype=np.float64) + (x0, y0)
    try:
        e = ellipse_to_plane(centre, seg.major_axis_angle_rad, seg.sigma_major_px, seg.sigma_minor_px, k, t, plane_z_m)
    except PerceptionError as exc:
        return ViewSegmentation(False, f"the ellipse does not project onto the plane: {exc}", cam_h, roi=(x0, x1, y0, y1))
    full = np.zeros((h, w), bool)
    full[y0:y1, x0:x1] = seg.mask
    return ViewSegmentation(True, "", cam_h, centre, float(seg.major_axis_angle_rad), int(seg.mask.sum()), e,
                            (x0, x1, y0, y1), full, gm)


if __name__ == "__main__":
    # a camera 30 cm above the floor at (0.5, 0.1), optical z down, image x along base -y
    t = np.eye(4)
    t[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    t[:3, 3] = (0.5, 0.1, 0.3)
    k = Intrinsics(60.0, 60.0, 160.0, 120.0)
    e = ellipse_to_plane((190.0, 120.0), 0.0, 20.0, 5.0, k, t, 0.0)
    print(np.round(e.center_m, 4), round(math.degrees(e.major_axis_yaw_rad), 1), round(e.sigma_major_m, 4))
