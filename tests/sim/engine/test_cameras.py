"""Cameras: the laser spot appears in the omni image where it was aimed (002 sec 4.1), and the
Viola-Jones cascade finds the seated person's face in a stereo image, none on the empty chair
(002 sec 4.5)."""

import math

import cv2
import numpy as np
import pytest

from services.sim.cameras import intrinsics
from services.sim.world import SimWorld


def _world_to_base(w, p_world):
    x, y, yaw = w.robot_pose_world()
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(p_world) - (x, y, 0.0)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])


def _project(frame, p_base):
    t = np.linalg.inv(frame.T_camera_in_base) @ np.append(p_base, 1.0)
    assert t[2] > 0
    return np.array([frame.fx * t[0] / t[2] + frame.cx, frame.fy * t[1] / t[2] + frame.cy])


def _green_spot(rgb):
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    mask = (g > 170) & (g - r > 60) & (g - b > 60)
    ys, xs = np.nonzero(mask)
    return mask.sum(), (np.array([xs.mean(), ys.mean()]) if xs.size else None)


def test_intrinsics_from_fovy():
    fx, fy, cx, cy = intrinsics(640, 480, 90.0)
    assert fy == pytest.approx(240.0) and fx == fy and (cx, cy) == (319.5, 239.5)


@pytest.mark.parametrize("target", [(1.0, 0.35, 0.0), (1.62, -0.1, 0.715)])   # floor; the table top
def test_laser_spot_appears_in_the_omni_image_at_the_aimed_point(target):
    w = SimWorld("phone_on_table")
    w.step_for(0.2)
    off = w.render("omni")
    assert _green_spot(off.rgb)[0] == 0                     # nothing green without the pointer
    w.set_laser_pointer(True, target)
    w.step(1)
    hit = w.laser_spot_world()
    assert hit is not None
    assert np.linalg.norm(hit - target) < 0.06               # hand jitter of ~0.3 deg at ~2 m
    frame = w.render("omni")
    n, centre = _green_spot(frame.rgb)
    assert n >= 2, "spot not visible"
    uv = _project(frame, _world_to_base(w, hit))
    assert np.linalg.norm(centre - uv) < 2.5, (centre, uv)
    w.set_laser_pointer(False)
    w.step(1)
    assert _green_spot(w.render("omni").rgb)[0] == 0
    w.close()


def test_anti_aliasing_changes_only_edges_and_the_spot_is_seen_either_way():
    """``cameras.msaa_samples`` reaches the renders: without anti-aliasing only edge pixels change
    (a fraction of a percent of the omni view) and the laser spot is still seen where it lands.
    The default renders the omni views without it, the stereo pair with 4 samples."""
    from services.sim.cameras import CameraConfig as C
    assert C().msaa_samples.get("omni") == 0 and C().msaa_samples.get("stereo_left", C().msaa_samples_default) == 4
    from services.sim.cameras import CameraConfig
    from services.sim.world import SimConfig

    frames = {}
    for samples in (4, 0):
        w = SimWorld("phone_on_table", cfg=SimConfig(cameras=CameraConfig(msaa_samples={"omni": samples}, pixel_noise_sigma=0.0)))
        w.step_for(0.2)
        w.set_laser_pointer(True, (1.0, 0.35, 0.0))
        w.step(1)
        f = w.render("omni")
        frames[samples] = f
        n, centre = _green_spot(f.rgb)
        assert n >= 2, f"spot not visible at {samples} samples"
        assert np.linalg.norm(centre - _project(f, _world_to_base(w, w.laser_spot_world()))) < 2.5
        w.close()
    diff = np.abs(frames[4].rgb.astype(int) - frames[0].rgb.astype(int)).max(axis=2)
    changed = float(np.mean(diff > 10))
    assert 0.0 < changed < 0.02, changed


def _look_at(w, p_world):
    p = _world_to_base(w, p_world) - np.asarray(w.rd.head.pantilt_axis_in_base_m)
    pan = math.atan2(p[1], p[0])
    tilt = math.atan2(-p[2], math.hypot(p[0], p[1]))         # positive tilt looks down
    w.set_pantilt(pan, tilt)
    w.step_for(1.5)


def _faces(rgb):
    cascade = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")
    assert not cascade.empty()
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    return cascade.detectMultiScale(grey, scaleFactor=1.1, minNeighbors=4, minSize=(24, 24))


def _face_point(x, y, yaw_deg):
    yaw = math.radians(yaw_deg)
    return np.array([x + 0.04 * math.cos(yaw), y + 0.04 * math.sin(yaw), 1.32])


@pytest.mark.parametrize("face_seed,farther_m", [(1, 0.0), (5, 0.8)])
def test_haar_cascade_finds_the_seated_persons_face(face_seed, farther_m):
    from services.sim.scenario import load

    sc = load("person_and_wall")
    sc = sc.model_copy(update={"person": sc.person.model_copy(update={"face_seed": face_seed, "x_m": sc.person.x_m + farther_m})})
    w = SimWorld(sc)
    p = w.scenario.person
    _look_at(w, _face_point(p.x_m, p.y_m, p.yaw_deg))
    frame = w.render("stereo_left")
    faces = _faces(frame.rgb)
    assert len(faces) >= 1
    x, y, fw, fh = max(faces, key=lambda f: f[2] * f[3])
    assert abs(x + fw / 2 - frame.cx) < 60 and abs(y + fh / 2 - frame.cy) < 60
    w.close()


def test_haar_cascade_finds_no_face_on_the_empty_chair():
    w = SimWorld("empty_chair")
    c = w.scenario.chairs[0]
    _look_at(w, _face_point(c.x_m, c.y_m, c.yaw_deg))
    for cam in ("stereo_left", "stereo_right"):
        assert len(_faces(w.render(cam).rgb)) == 0
    w.close()


# -- the poses images carry: encoders + robot description + a seeded extrinsic error (issue 9) --
def _rot_angle(a, b) -> float:
    r = a[:3, :3].T @ b[:3, :3]
    return float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


def _head_world(cameras=None, seed=None):
    from services.sim.cameras import CameraConfig
    from services.sim.world import SimConfig

    w = SimWorld("person_and_wall", cfg=SimConfig(cameras=cameras or CameraConfig()))
    if seed is not None:
        w.reset(seed=seed)
    w.set_pantilt(0.41, 0.29)
    w.step_for(1.5)
    return w


def test_pantilt_state_reads_the_quantised_encoders():
    w = _head_world()
    res = math.radians(w.rd.head.pantilt_encoder_resolution_deg)
    enc = w.pantilt_state().position
    raw = np.array([w.d.qpos[w.m.joint(n).qposadr[0]] for n in ("head_pan", "head_tilt")])
    np.testing.assert_allclose(enc / res, np.round(enc / res), atol=1e-9)
    assert np.all(np.abs(enc - raw) <= res / 2 + 1e-12)
    w.close()


def test_image_poses_come_from_the_encoders_and_the_description_not_mujoco():
    from services.sim.cameras import CameraConfig

    w = _head_world(CameraConfig(extrinsic_error=False))
    enc = w.pantilt_state().position
    tl, tr = w.rd.stereo_in_base(*enc)
    fl, fr = w.render("stereo_left", noise=False), w.render("stereo_right", noise=False)
    np.testing.assert_allclose(fl.T_camera_in_base, tl, atol=1e-12)
    np.testing.assert_allclose(fr.T_camera_in_base, tr, atol=1e-12)
    exact = w.cameras.pose_in_base(w.d, "stereo_left")
    res = math.radians(w.rd.head.pantilt_encoder_resolution_deg)
    err = _rot_angle(exact, fl.T_camera_in_base)
    assert 1e-5 < err <= math.sqrt(2) * res / 2 + 1e-9      # the quantisation shows, within half a step per axis
    np.testing.assert_allclose(w.render("omni", noise=False).T_camera_in_base, w.rd.omni_in_base("omni"), atol=1e-12)
    w.close()


def test_extrinsic_error_is_a_few_mrad_seeded_and_common_to_the_stereo_rig():
    from services.sim.cameras import CameraConfig, extrinsic_errors

    cfg = CameraConfig()
    a, b, c = extrinsic_errors(cfg, 1), extrinsic_errors(cfg, 1), extrinsic_errors(cfg, 2)
    np.testing.assert_array_equal(a["stereo_left"], b["stereo_left"])           # seeded
    assert not np.allclose(a["stereo_left"], c["stereo_left"])
    eye = np.eye(4)
    for cam in ("omni", "stereo_left", "stereo_right"):
        ang = _rot_angle(eye, a[cam])
        assert 1e-4 < ang < 6 * cfg.extrinsic_rot_sigma_rad * math.sqrt(3)        # a few mrad
        assert np.linalg.norm(a[cam][:3, 3]) < 6 * cfg.extrinsic_trans_sigma_m * math.sqrt(3)
    # the pair shares the rig's error; only the stereo calibration's ~0.2 mrad separates them
    assert _rot_angle(a["stereo_left"], a["stereo_right"]) < 6 * cfg.stereo_relative_rot_sigma_rad * math.sqrt(3)
    np.testing.assert_array_equal(a["omni_left"], a["omni"])                    # one catadioptric camera
    np.testing.assert_array_equal(a["hand"], eye)
    # in the sim: the reported pose = the encoder pose x this error, unknown to the services
    w = _head_world()
    tl, _ = w.rd.stereo_in_base(*w.pantilt_state().position)
    fl = w.render("stereo_left", noise=False)
    np.testing.assert_allclose(fl.T_camera_in_base, tl @ extrinsic_errors(cfg, w.scenario.seed)["stereo_left"], atol=1e-12)
    w.close()
