"""The eye-in-hand view's geometry (002 sec 4.4.1-4.4.2): pixels onto a plane through the image's
camera pose, the ellipse's centre and major axis in base, the robot's own gripper masked, the
central window, and the whole view segmented on a synthetic frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.common.robot import RobotDescription
from services.perception.hand_view import (
    Intrinsics, ellipse_to_plane, gripper_mask, pixels_to_plane, roi_px, segment_view,
)
from services.perception.surface import PerceptionError

K = Intrinsics(53.4, 53.4, 159.5, 119.5)


def _down(x, y, z, roll_rad=0.0, tilt_rad=0.0):
    """A camera at (x, y, z) in base looking down (optical z = -base z), image x rotated ``roll``
    from base +x toward base -y, the optical axis tilted by ``tilt`` about the image's x axis."""
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    ex = np.array([c, -s, 0.0])
    ez = np.array([0.0, 0.0, -1.0])
    ey = np.cross(ez, ex)
    r = np.stack([ex, ey, ez], axis=1)
    ct, st = math.cos(tilt_rad), math.sin(tilt_rad)
    r = r @ np.array([[1, 0, 0], [0, ct, -st], [0, st, ct]])
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = (x, y, z)
    return t


def _project(p, t):
    pc = np.linalg.inv(t) @ np.append(p, 1.0)
    return np.array([K.fx * pc[0] / pc[2] + K.cx, K.fy * pc[1] / pc[2] + K.cy])


@pytest.mark.parametrize("roll,tilt", [(0.0, 0.0), (0.7, 0.0), (-2.0, 0.15), (1.2, -0.2)])
def test_pixels_land_where_the_points_are(roll, tilt):
    t = _down(0.5, 0.1, 0.32, roll, tilt)
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(0.4, 0.6, 20), rng.uniform(0.0, 0.2, 20), np.full(20, 0.02)])
    uv = np.array([_project(p, t) for p in pts])
    back = pixels_to_plane(uv, K, t, 0.02)
    assert np.allclose(back, pts, atol=1e-9)


def test_the_image_centre_is_below_a_vertical_camera():
    t = _down(0.47, -0.03, 0.30)
    p = pixels_to_plane((K.cx, K.cy), K, t, 0.0)[0]
    assert np.allclose(p, (0.47, -0.03, 0.0), atol=1e-12)


def test_a_plane_above_the_camera_is_refused():
    with pytest.raises(PerceptionError, match="behind the camera"):
        pixels_to_plane((K.cx, K.cy), K, _down(0.5, 0.0, 0.3), 0.5)


@pytest.mark.parametrize("yaw_deg", [-80.0, -30.0, 0.0, 45.0, 89.0])
@pytest.mark.parametrize("roll", [0.0, 0.9, -2.5])
def test_the_major_axis_yaw_in_base(yaw_deg, roll):
    """An object's long axis at ``yaw`` in base, seen by a camera rolled by ``roll``: the ellipse's
    projected axis has the object's yaw (modulo pi), its centre the object's centre."""
    t = _down(0.5, 0.0, 0.3, roll)
    c = np.array([0.52, 0.03, 0.0])
    a = math.radians(yaw_deg)
    end = c + 0.05 * np.array([math.cos(a), math.sin(a), 0.0])
    uc, ue = _project(c, t), _project(end, t)
    ang = math.atan2(ue[1] - uc[1], ue[0] - uc[0])
    e = ellipse_to_plane(uc, ang, float(np.linalg.norm(ue - uc)), 3.0, K, t, 0.0)
    assert np.allclose(e.center_m, c, atol=1e-9)
    d = (math.degrees(e.major_axis_yaw_rad) - yaw_deg + 90.0) % 180.0 - 90.0
    assert abs(d) < 1e-6
    assert e.sigma_major_m == pytest.approx(0.05, rel=1e-6)
    assert e.camera_height_m == pytest.approx(0.3)


def test_the_central_window_covers_the_plane_size():
    x0, x1, y0, y1 = roi_px(320, 240, K, 0.30, 0.15)
    assert (x1 - x0) == pytest.approx(2 * K.fx * 0.5 + 1, abs=2)
    assert 0 <= x0 < K.cx < x1 <= 320 and 0 <= y0 < K.cy < y1 <= 240
    assert roi_px(320, 240, K, 0.01, 0.15) == (0, 320, 0, 240)  # clipped to the image


def test_the_gripper_mask_is_a_part_of_the_image_and_follows_the_aperture():
    rd = RobotDescription.default()
    hc = rd.hand_camera.camera
    open_ = gripper_mask(hc.width_px, hc.height_px, K, rd, rd.gripper.max_aperture_m, 0)
    closed = gripper_mask(hc.width_px, hc.height_px, K, rd, rd.gripper.min_aperture_m, 0)
    assert open_.shape == (hc.height_px, hc.width_px)
    assert 0.02 < open_.mean() < 0.7
    assert not open_[int(K.cy), int(K.cx)]          # the view straight down the last link is free
    assert not np.array_equal(open_, closed)


def test_segment_view_finds_a_dark_bar_on_a_light_floor():
    """A synthetic frame: a 19 x 5 cm dark bar at yaw 30 deg on a light floor, 30 cm below a camera
    looking straight down (pixels drawn by the same pinhole): centre and yaw come back."""
    import cv2

    t = _down(0.48, 0.02, 0.30, 0.4)
    img = np.full((240, 320, 3), 200, np.uint8)
    rng = np.random.default_rng(3)
    img = np.clip(img.astype(int) + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8)
    c = np.array([0.49, 0.03, 0.02])
    a = math.radians(30.0)
    u, v = np.array([math.cos(a), math.sin(a), 0]), np.array([-math.sin(a), math.cos(a), 0])
    corners = [c + sx * 0.095 * u + sy * 0.025 * v for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    poly = np.round([_project(p, t) for p in corners]).astype(np.int32)
    cv2.fillConvexPoly(img, poly, (20, 20, 30))
    res = segment_view(img, K, t, 0.02, RobotDescription.default(), None)
    assert res.found, res.reason
    assert math.hypot(*(res.ellipse.center_m[:2] - c[:2])) < 0.01
    d = (math.degrees(res.ellipse.major_axis_yaw_rad) - 30.0 + 90.0) % 180.0 - 90.0
    assert abs(d) < 8.0
    empty = segment_view(np.full((240, 320, 3), 200, np.uint8), K, t, 0.02, RobotDescription.default(), None)
    assert not empty.found and empty.reason
