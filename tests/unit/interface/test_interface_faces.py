"""Faces for Deliver_To_Person (002 sec 4.5, 003 sec IV-B): found by stereo, and the cylinder."""

from __future__ import annotations

import numpy as np
import pytest

from _interface_synth import add_noise, draw_chair, paste_plane_texture, textured_background
from services.interface.config import FaceConfig
from services.interface.faces import Face3D, FaceBox, FaceDetector, face_near, faces_3d, one_sided_face_aim
from services.interface.geometry import PanTiltHead, aim_pan_tilt, intrinsics_from_fovy
from services.sim.face_texture import make_face_texture

K = intrinsics_from_fovy(640, 480, 30.0)
HEAD = PanTiltHead()
HEAD_SIDE_M = 0.22  # the textured square on the head: face plus hair


@pytest.fixture(scope="module")
def detector() -> FaceDetector:
    return FaceDetector()


def _face_quad(centre: np.ndarray) -> np.ndarray:
    """Corners TL, TR, BR, BL of the face square, facing the robot at the base origin."""
    v = -centre[:2] / np.linalg.norm(centre[:2])          # from the face toward the robot
    right = np.array([v[1], -v[0], 0.0])                   # the person's right = robot's left
    right = -right                                         # as seen by the robot: image right
    up = np.array([0.0, 0.0, 1.0])
    h = HEAD_SIDE_M / 2
    return np.array([centre - h * right + h * up, centre + h * right + h * up,
                     centre + h * right - h * up, centre - h * right - h * up])


def _stereo_view(rng, look_at, face_centre=None, seed=0, chair=False):
    sol = aim_pan_tilt(look_at, HEAD.centre_in_base)
    poses = HEAD.pair_in_base(sol.pan_rad, sol.tilt_rad)
    room = textured_background(480, 640, rng)
    if chair:
        room = draw_chair(room, 250, 150, 1.3, rng)
    imgs = []
    for t in poses:
        img = room
        if face_centre is not None:
            img = paste_plane_texture(room, make_face_texture(256, seed),
                                      _face_quad(face_centre), K, t)
        imgs.append(add_noise(img, 3.0, rng))
    return imgs, poses


@pytest.mark.parametrize("face_centre, seed", [
    ((1.2, 0.3, 1.15), 0), ((2.0, -0.6, 1.10), 1), ((3.0, 0.8, 1.20), 2), ((1.6, 0.0, 1.6), 3)])
def test_face_found_and_located_by_stereo(detector, face_centre, seed):
    rng = np.random.default_rng(seed)
    c = np.array(face_centre)
    click = np.array([c[0], c[1], 0.55])  # the person clicks on their lap
    (il, ir), (tl, tr) = _stereo_view(rng, c - [0, 0, 0.1], c, seed)  # head looks at the person
    bl, br = detector.detect(il), detector.detect(ir)
    assert len(bl) == 1 and len(br) == 1
    faces = faces_3d(bl, br, K, tl, K, tr)
    assert len(faces) == 1
    # the box centre is near the middle of the drawn face (the texture's nose, ~3 cm below the
    # square's centre): within 6 cm of the square's centre
    assert np.linalg.norm(faces[0].position_base - c) < 0.06, faces[0].position_base
    near = face_near(click, faces)
    assert near is not None and near.horizontal_distance_m < 0.06


def test_a_face_in_one_image_only_is_found_by_turning_the_pair_toward_it(detector):
    """A seated person close by (`elle demo`, session 17: the user 1.3 m away, the head looking above
    their feet): the face at the left image's edge is past the right camera's view, so there is
    nothing to match; turned toward the left box, both cameras see it."""
    c = np.array([1.2, 0.4, 1.3])
    rng = np.random.default_rng(0)
    (il, ir), (tl, tr) = _stereo_view(rng, c + [0.0, -0.36, -0.1], c, 0)
    bl, br = detector.detect(il), detector.detect(ir)
    assert len(bl) == 1 and not br
    assert faces_3d(bl, br, K, tl, K, tr) == []
    again = one_sided_face_aim(bl, br, K, tl, K, tr)
    assert again is not None
    (il, ir), (tl, tr) = _stereo_view(rng, again, c, 0)
    faces = faces_3d(detector.detect(il), detector.detect(ir), K, tl, K, tr)
    assert len(faces) == 1 and np.linalg.norm(faces[0].position_base - c) < 0.06, faces
    # both images with boxes (a failed match) or none: nothing to turn toward
    assert one_sided_face_aim([], [], K, tl, K, tr) is None
    assert one_sided_face_aim(bl, bl, K, tl, K, tr) is None


def test_empty_chair_has_no_face(detector):
    rng = np.random.default_rng(20)
    (il, ir), (tl, tr) = _stereo_view(rng, np.array([1.8, 0.2, 0.8]), chair=True)
    assert detector.detect(il) == [] and detector.detect(ir) == []


def test_stereo_matching_rejects_inconsistent_boxes():
    rng = np.random.default_rng(21)
    c = np.array([1.8, 0.2, 1.15])
    (il, ir), (tl, tr) = _stereo_view(rng, c, c, 0)
    det = FaceDetector()
    bl, br = det.detect(il), det.detect(ir)
    assert len(faces_3d(bl, br, K, tl, K, tr)) == 1
    # a box of a very different size, or on another row, is not the same face
    b = br[0]
    assert faces_3d(bl, [FaceBox(b.x_px, b.y_px, 2 * b.w_px, 2 * b.h_px)], K, tl, K, tr) == []
    assert faces_3d(bl, [FaceBox(b.x_px, b.y_px + 60, b.w_px, b.h_px)], K, tl, K, tr) == []
    # a face at floor level is not a person's: the same boxes, heights limited above it
    high_only = FaceConfig(min_face_height_m=1.5)
    assert faces_3d(bl, br, K, tl, K, tr, high_only) == []


def _face(x, y, z):
    b = FaceBox(0, 0, 50, 50)
    return Face3D(np.array([x, y, z]), 0.02, b, b)


def test_face_in_vertical_cylinder_of_radius_t_f():
    assert FaceConfig().radius_t_f_m == 1.0  # 002 sec 4.5: face to laser detection below 1.0 m
    faces = [_face(2.0, 0.0, 1.2), _face(2.0, 1.5, 1.1)]
    click = np.array([2.3, 0.4, 0.5])  # 0.5 m from the first face horizontally, 0.7 m lower
    hit = face_near(click, faces)
    assert hit is not None and hit.face is faces[0] and np.isclose(hit.horizontal_distance_m, 0.5)
    # vertical cylinder: height does not matter, only the horizontal distance
    assert face_near(np.array([2.3, 0.4, 2.0]), faces).face is faces[0]
    # the nearest face wins when two are inside
    assert face_near(np.array([2.0, 1.2, 0.0]), faces).face is faces[1]
    # outside the radius: no face
    assert face_near(np.array([3.5, -1.0, 0.0]), faces) is None
    assert face_near(click, faces, radius_t_f_m=0.4) is None
    assert face_near(click, []) is None
