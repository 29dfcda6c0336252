"""The sim's face texture is a face to OpenCV's Viola-Jones cascade, and chairs are not.

002 sec 4.5 / 003 sec IV-B: delivery needs the frontal-face detector to find the seated
person; the empty chair must not trigger it.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from _interface_synth import add_noise, draw_chair, textured_background
from services.interface.faces import FaceDetector
from services.sim.face_texture import make_face_texture


@pytest.fixture(scope="module")
def detector() -> FaceDetector:
    return FaceDetector()


def _scene_with_face(face: np.ndarray, size_px: int, rot_deg: float, rng: np.random.Generator):
    h, w = 360, 480
    img = textured_background(h, w, rng).astype(np.float64)
    f = cv2.resize(face, (size_px, size_px), interpolation=cv2.INTER_AREA).astype(np.float64)
    m = cv2.getRotationMatrix2D(((size_px - 1) / 2, (size_px - 1) / 2), rot_deg, 1.0)
    f = cv2.warpAffine(f, m, (size_px, size_px), borderMode=cv2.BORDER_REFLECT)
    x, y = int(rng.integers(0, w - size_px)), int(rng.integers(0, h - size_px))
    img[y:y + size_px, x:x + size_px] = f
    img = cv2.GaussianBlur(img, (0, 0), 0.7)
    return add_noise(img.astype(np.uint8), 4.0, rng), (x + size_px / 2, y + size_px / 2)


def test_texture_shape_and_seed():
    a, b, c = make_face_texture(128, 0), make_face_texture(128, 0), make_face_texture(128, 1)
    assert a.shape == (128, 128, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert np.abs(a.astype(int) - c.astype(int)).mean() > 2.0  # the seed changes the face
    with pytest.raises(ValueError):
        make_face_texture(8)


def test_face_detected_at_many_scales_and_placements(detector):
    """Faces of 45-240 px, rotated up to 10 deg, blurred and noisy: found, at the right place."""
    rng = np.random.default_rng(7)
    hits, total = 0, 0
    for seed in range(5):
        face = make_face_texture(256, seed)
        for size in (45, 70, 110, 170, 240):
            img, centre = _scene_with_face(face, size, rng.uniform(-10, 10), rng)
            boxes = detector.detect(img)
            total += 1
            # every box is on the face (no false positives on the room texture) ...
            for b in boxes:
                du, dv = b.centre_px[0] - centre[0], b.centre_px[1] - centre[1]
                assert np.hypot(du, dv) < 0.25 * size
                assert 0.4 * size < b.w_px < 1.1 * size
            hits += bool(boxes)
    assert hits / total >= 0.95, f"face found in {hits}/{total} scenes"


def test_no_face_on_noise_rooms_or_empty_chairs(detector):
    rng = np.random.default_rng(3)
    for i in range(6):
        noise = rng.integers(0, 256, (360, 480, 3), dtype=np.uint8)
        assert detector.detect(noise) == [], "a face on uniform noise"
        room = textured_background(360, 480, rng)
        assert detector.detect(room) == [], f"a face on room {i}"
        chair = draw_chair(room, 140 + 10 * i, 40, 1.0 + 0.15 * i, rng)
        assert detector.detect(add_noise(chair, 4.0, rng)) == [], f"a face on empty chair {i}"
    # and the same rooms with the face in them do fire: the negatives above are not a dead detector
    face = make_face_texture(256, 0)
    img, _ = _scene_with_face(face, 150, 0.0, rng)
    assert len(detector.detect(img)) == 1


def test_face_on_a_mujoco_box_is_detected_in_a_real_render(tmp_path, detector):
    """The texture as the sim will use it: a 2D texture on a box head, rendered by MuJoCo,
    seen from the front and from the side (each side face shows it upright)."""
    mujoco = pytest.importorskip("mujoco")
    from services.sim.face_texture import write_face_png

    png = write_face_png(tmp_path / "face.png", 256, seed=4)
    cams = [("front", "0 0 1.6", "0 -1 0 0.22 0 1"), ("side", "2 2 1.6", "-1 0 0 0 -0.22 1")]
    cam_xml = "".join(f'<camera name="{n}" pos="{p}" xyaxes="{a}" fovy="30"/>' for n, p, a in cams)
    xml = f"""<mujoco><visual><global offwidth="640" offheight="480"/>
      <quality shadowsize="0"/></visual>
      <asset><texture name="face" type="2d" file="{png}"/><material name="face" texture="face"/>
      </asset>
      <worldbody><light pos="0 0 3" dir="0.5 0 -1" castshadow="false"/>{cam_xml}
        <geom type="box" size="0.09 0.11 0.12" pos="2 0 1.15" material="face"/>
        <geom type="box" size="0.25 0.25 0.02" pos="2 0 0.45" rgba="0.4 0.3 0.2 1"/>
      </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, 480, 640) as r:
        for name, _, _ in cams:
            r.update_scene(data, camera=name)
            boxes = detector.detect(r.render())
            assert len(boxes) == 1, name
            u, v = boxes[0].centre_px
            assert abs(u - 319.5) < 30 and abs(v - 240) < 60, (name, u, v)
