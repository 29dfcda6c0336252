"""Synthetic images for the interface tests: textured rooms, green discs, textured planes.

Drawn with OpenCV so the tests run in milliseconds without the sim; the geometry (where a
3D point lands in an image) always comes from `services.interface.geometry.project_points`,
and test assertions compare against the 3D truth, not against these drawings' parameters
alone.
"""

from __future__ import annotations

import cv2
import numpy as np

from services.interface.geometry import CameraIntrinsics, project_points

SPOT_RGB = (70, 255, 70)  # a saturated green laser dot as a camera sees it


def textured_background(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """A room-like RGB image: flat walls and furniture panels, a wood-grain band, fine grain.

    Greenish things but no laser-green (G stays within 25 of max(R, B), below the emulated
    filter's threshold); the tests add laser-green objects where they mean to.
    """
    img = np.empty((h, w, 3))
    img[:] = rng.uniform(90, 210, 3)                       # wall
    for _ in range(int(rng.integers(3, 7))):                # furniture / pictures / doors
        x0, y0 = int(rng.integers(0, w - 20)), int(rng.integers(0, h - 20))
        x1 = int(min(w, x0 + rng.integers(20, w // 2)))
        y1 = int(min(h, y0 + rng.integers(20, h // 2)))
        img[y0:y1, x0:x1] = rng.uniform(40, 220, 3)
    y0 = int(rng.integers(h // 2, h - 10))                  # a wood-grain floor band
    yy, xx = np.mgrid[y0:h, 0:w]
    grain = 18 * np.sin(xx / rng.uniform(3, 9) + 2 * np.sin(yy / 17.0))
    img[y0:h] = np.array([150, 110, 80]) + grain[..., None]
    img += cv2.GaussianBlur(rng.normal(0, 10, (h, w)), (0, 0), 1.0)[..., None]
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    img[..., 1] = np.minimum(img[..., 1], np.maximum(img[..., 0], img[..., 2]) + 25)
    return np.clip(img, 0, 255).astype(np.uint8)


def add_noise(img: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    noisy = img.astype(np.float64) + rng.normal(0, sigma, img.shape)
    return np.clip(noisy, 0, 255).astype(np.uint8)


def draw_disc(img: np.ndarray, centre_uv: tuple[float, float], radius_px: float,
              colour=SPOT_RGB) -> np.ndarray:
    """Anti-aliased filled disc at a sub-pixel centre (OpenCV pixel-centre convention)."""
    out = img.copy()
    shift = 4
    c = (int(round(centre_uv[0] * 2**shift)), int(round(centre_uv[1] * 2**shift)))
    cv2.circle(out, c, int(round(radius_px * 2**shift)), colour, -1, cv2.LINE_AA, shift=shift)
    return out


def draw_point_as_disc(img: np.ndarray, point_base: np.ndarray, radius_m: float,
                       k: CameraIntrinsics, t_base_cam: np.ndarray, colour=SPOT_RGB) -> np.ndarray:
    """Draw a 3D disc facing the camera (a laser dot) of physical radius `radius_m`."""
    uv, z = project_points(point_base, k, t_base_cam)
    r_px = max(0.8, k.fx_px * radius_m / z[0])
    return draw_disc(img, (uv[0, 0], uv[0, 1]), r_px, colour)


def paste_plane_texture(img: np.ndarray, texture_rgb: np.ndarray, corners_base: np.ndarray,
                        k: CameraIntrinsics, t_base_cam: np.ndarray) -> np.ndarray:
    """Render a flat textured quad (corners TL, TR, BR, BL in base) into the image."""
    uv, z = project_points(corners_base, k, t_base_cam)
    assert np.all(z > 0), "quad behind the camera"
    th, tw = texture_rgb.shape[:2]
    src = np.float32([[-0.5, -0.5], [tw - 0.5, -0.5], [tw - 0.5, th - 0.5], [-0.5, th - 0.5]])
    hmat = cv2.getPerspectiveTransform(src, uv.astype(np.float32))
    h, w = img.shape[:2]
    warped = cv2.warpPerspective(texture_rgb, hmat, (w, h), flags=cv2.INTER_AREA)
    mask = cv2.warpPerspective(np.full((th, tw), 255, np.uint8), hmat, (w, h))
    out = img.copy()
    out[mask > 127] = warped[mask > 127]
    return out


def draw_chair(img: np.ndarray, x0: int, y0: int, scale: float, rng: np.random.Generator,
               colour=None) -> np.ndarray:
    """An empty chair seen from the front: backrest with slats, seat, legs."""
    out = img.copy()
    col = tuple(int(c) for c in (colour if colour is not None else rng.uniform(40, 160, 3)))
    dark = tuple(int(c * 0.6) for c in col)
    s = scale
    bx0, bx1 = int(x0), int(x0 + 120 * s)
    cv2.rectangle(out, (bx0, int(y0)), (bx1, int(y0 + 12 * s)), col, -1)          # top rail
    for i in range(4):                                                             # slats
        xs = int(x0 + (12 + 30 * i) * s)
        cv2.rectangle(out, (xs, int(y0 + 12 * s)), (int(xs + 10 * s), int(y0 + 90 * s)), col, -1)
    cv2.rectangle(out, (bx0, int(y0)), (int(bx0 + 10 * s), int(y0 + 200 * s)), dark, -1)  # posts
    cv2.rectangle(out, (int(bx1 - 10 * s), int(y0)), (bx1, int(y0 + 200 * s)), dark, -1)
    cv2.rectangle(out, (int(bx0 - 10 * s), int(y0 + 100 * s)), (int(bx1 + 10 * s),
                  int(y0 + 125 * s)), col, -1)                                     # seat
    for xl in (bx0 - 8 * s, bx1 - 2 * s):                                           # front legs
        cv2.rectangle(out, (int(xl), int(y0 + 125 * s)), (int(xl + 10 * s), int(y0 + 210 * s)),
                      dark, -1)
    return out
