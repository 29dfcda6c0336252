"""Procedural frontal-face texture for the simulated seated person (002 sec 4.5, 003 sec IV-B).

The delivery behaviour looks for a person with OpenCV's Viola-Jones frontal-face cascade
(``haarcascade_frontalface_default.xml``). The sim has no photographs, so the person's head
carries this drawn face instead. The drawing is not a caricature chosen at random: the Haar
features of the frontal-face cascade respond to the dark eye/brow band over lighter cheeks, the
lighter nose bridge between darker eye sockets, and a darker mouth line, all inside a lighter oval
framed by darker hair. Those contrasts are drawn here with soft (shaded, blurred) edges so the
cascade fires at many scales, while the seed varies skin tone, hair, eye spacing and mouth so
that tests do not depend on one lucky picture.

The texture is RGB (H x W x 3 uint8), square, with the face filling most of the image and
the hair running to the borders, row 0 at the top. In MuJoCo 4 a `type="2d"` texture on a
*box* geom's material shows upright on each of the box's four side faces (checked by the
interface tests with a real render and the cascade); on a plane or a textured-quad mesh it
comes out rotated. So: give the head a box geom whose local z is up, e.g.

    <texture name="face" type="2d" file="face.png"/>   (from `write_face_png`)
    <material name="face" texture="face"/>
    <geom type="box" size="0.09 0.11 0.12" material="face" .../>

Run ``python -m services.sim.face_texture out.png [seed]`` to write one to look at.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

# Skin tones (RGB) spanning light to dark; the cascade works on grey levels, so the darkest are
# kept light enough that the dark eye band still stands out from the cheeks.
_SKIN_TONES_RGB = np.array(
    [[236, 200, 172], [224, 184, 150], [206, 160, 124], [186, 138, 104], [160, 112, 82]],
    dtype=np.float64,
)
_HAIR_TONES_RGB = np.array(
    [[40, 28, 20], [70, 48, 30], [25, 22, 22], [110, 80, 50], [60, 60, 64]], dtype=np.float64
)


def _soft_ellipse(
    shape: tuple[int, int], centre_xy: tuple[float, float], axes_xy: tuple[float, float],
    softness_px: float, angle_deg: float = 0.0,
) -> np.ndarray:
    """Float mask in [0, 1]: 1 inside the ellipse, a smooth ramp of ~softness_px at the edge."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    a = np.deg2rad(angle_deg)
    dx, dy = xx - centre_xy[0], yy - centre_xy[1]
    u = dx * np.cos(a) + dy * np.sin(a)
    v = -dx * np.sin(a) + dy * np.cos(a)
    r = np.sqrt((u / axes_xy[0]) ** 2 + (v / axes_xy[1]) ** 2)
    # distance (px, approx.) outside the boundary, measured along the minor scale
    d_px = (r - 1.0) * min(axes_xy)
    return np.clip(0.5 - d_px / max(softness_px, 1e-6), 0.0, 1.0)


def _blend(img: np.ndarray, mask: np.ndarray, colour_rgb: np.ndarray) -> None:
    """In-place alpha blend of a flat colour through a [0, 1] mask."""
    img[:] = img * (1.0 - mask[..., None]) + colour_rgb[None, None, :] * mask[..., None]


def make_face_texture(size_px: int = 256, seed: int = 0) -> np.ndarray:
    """Draw a frontal face, size_px x size_px RGB uint8; the seed varies its details.

    Geometry is in units of the image side s: face oval centred at (0.5 s, 0.54 s) with half
    axes ~(0.34 s, 0.44 s); eyes at ~0.47 s height, ~0.15 s either side of the centre line;
    mouth at ~0.77 s. These proportions are those of an average adult face, which is what the
    frontal-face cascade was trained on.
    """
    if size_px < 32:
        raise ValueError(f"size_px must be >= 32, got {size_px}")
    rng = np.random.default_rng(seed)
    s = float(size_px)
    shape = (size_px, size_px)

    skin = _SKIN_TONES_RGB[rng.integers(len(_SKIN_TONES_RGB))] + rng.normal(0.0, 4.0, 3)
    hair = _HAIR_TONES_RGB[rng.integers(len(_HAIR_TONES_RGB))] + rng.normal(0.0, 3.0, 3)
    dark = np.array([30.0, 22.0, 20.0])

    img = np.empty((size_px, size_px, 3), dtype=np.float64)
    img[:] = hair  # hair / background behind the head

    cx = 0.5 * s + rng.normal(0.0, 0.005 * s)
    face_w = (0.33 + rng.uniform(-0.02, 0.02)) * s
    face_h = (0.44 + rng.uniform(-0.02, 0.02)) * s
    face_cy = 0.55 * s
    # neck below the face, slightly darker than the face
    neck = np.zeros(shape)
    neck[int(0.85 * s):, int(cx - 0.17 * s):int(cx + 0.17 * s)] = 1.0
    neck = cv2.GaussianBlur(neck, (0, 0), 0.02 * s)
    _blend(img, neck, skin * 0.8)
    _blend(img, _soft_ellipse(shape, (cx, face_cy), (face_w, face_h), 0.02 * s), skin)

    # Hair cap over the forehead: an ellipse above, cut by the face oval's top.
    hairline = (0.20 + rng.uniform(-0.02, 0.03)) * s
    cap = _soft_ellipse(shape, (cx, hairline), (face_w * 1.05, 0.13 * s), 0.015 * s)
    _blend(img, cap, hair)

    # Shading: darker temples/cheek sides, lighter nose bridge and forehead centre.
    side = 1.0 - _soft_ellipse(shape, (cx, face_cy + 0.02 * s), (face_w * 0.8, face_h * 0.9),
                               0.08 * s)
    side *= _soft_ellipse(shape, (cx, face_cy), (face_w, face_h), 0.02 * s)
    _blend(img, side * 0.35, skin * 0.6)

    eye_y = (0.47 + rng.uniform(-0.01, 0.01)) * s
    eye_dx = (0.145 + rng.uniform(-0.01, 0.01)) * s
    eye_w, eye_h = 0.065 * s, (0.028 + rng.uniform(-0.004, 0.004)) * s
    for sgn in (-1.0, 1.0):
        ex = cx + sgn * eye_dx
        # eye socket shadow
        _blend(img, _soft_ellipse(shape, (ex, eye_y), (eye_w * 1.4, eye_h * 2.4), 0.03 * s) * 0.45,
               skin * 0.55)
        # sclera, iris, pupil
        _blend(img, _soft_ellipse(shape, (ex, eye_y), (eye_w, eye_h), 0.006 * s),
               np.array([225.0, 220.0, 215.0]))
        iris_col = np.array([60.0, 45.0, 30.0]) + rng.uniform(0, 40, 3)
        _blend(img, _soft_ellipse(shape, (ex, eye_y), (eye_h * 1.05, eye_h * 1.05), 0.004 * s),
               iris_col)
        _blend(img, _soft_ellipse(shape, (ex, eye_y), (eye_h * 0.45, eye_h * 0.45), 0.003 * s),
               dark)
        # upper lid line
        _blend(img, _soft_ellipse(shape, (ex, eye_y - eye_h * 0.8), (eye_w * 1.05, eye_h * 0.35),
                                  0.004 * s), dark)
        # brow: a slightly tilted thick ellipse above the eye
        brow_y = eye_y - (0.075 + rng.uniform(-0.008, 0.008)) * s
        _blend(img, _soft_ellipse(shape, (ex, brow_y), (eye_w * 1.25, 0.016 * s), 0.006 * s,
                                  angle_deg=-sgn * rng.uniform(4.0, 10.0)), hair * 0.8)

    # Nose: lighter bridge, darker sides and nostrils.
    nose_top, nose_bot = eye_y + 0.02 * s, (0.64 + rng.uniform(-0.01, 0.01)) * s
    nose_cy, nose_h = 0.5 * (nose_top + nose_bot), 0.5 * (nose_bot - nose_top)
    _blend(img, _soft_ellipse(shape, (cx, nose_cy), (0.035 * s, nose_h), 0.02 * s) * 0.5,
           np.minimum(skin * 1.12, 255.0))
    for sgn in (-1.0, 1.0):
        _blend(img, _soft_ellipse(shape, (cx + sgn * 0.045 * s, nose_cy + 0.01 * s),
                                  (0.014 * s, nose_h * 0.8), 0.015 * s) * 0.35, skin * 0.6)
        _blend(img, _soft_ellipse(shape, (cx + sgn * 0.022 * s, nose_bot), (0.013 * s, 0.008 * s),
                                  0.004 * s) * 0.8, skin * 0.35)

    # Mouth: darker lips with a dark line between them.
    mouth_y = (0.765 + rng.uniform(-0.01, 0.01)) * s
    mouth_w = (0.10 + rng.uniform(-0.012, 0.012)) * s
    lip = skin * np.array([0.78, 0.55, 0.55])
    _blend(img, _soft_ellipse(shape, (cx, mouth_y), (mouth_w, 0.024 * s), 0.006 * s), lip)
    _blend(img, _soft_ellipse(shape, (cx, mouth_y), (mouth_w * 0.95, 0.004 * s), 0.003 * s),
           skin * 0.3)
    # chin shadow under the lower lip
    _blend(img, _soft_ellipse(shape, (cx, mouth_y + 0.06 * s), (0.06 * s, 0.015 * s), 0.02 * s)
           * 0.25, skin * 0.7)

    # Mild skin texture so flat regions are not perfectly flat.
    img += cv2.GaussianBlur(rng.normal(0.0, 6.0, (size_px, size_px)), (0, 0), 0.01 * s)[..., None]
    img = cv2.GaussianBlur(img, (0, 0), 0.004 * s + 0.3)
    return np.clip(img, 0.0, 255.0).astype(np.uint8)


def write_face_png(path: str | Path, size_px: int = 256, seed: int = 0) -> Path:
    """Write `make_face_texture(size_px, seed)` as a PNG (for an MJCF `<texture file=...>`)."""
    path = Path(path)
    bgr = cv2.cvtColor(make_face_texture(size_px, seed), cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), bgr):
        raise OSError(f"could not write {path}")
    return path


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "face_texture.png"
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    print(f"wrote {write_face_png(out, 256, seed)}")
