"""Faces for Deliver_To_Person (002 sec 4.5, 003 sec IV-B).

002 sec 4.5: the robot orients its stereo camera toward the laser detection and runs "a
Viola-Jones frontal face detector as implemented in OpenCV" to decide whether a person is near
the designated location. 003 sec IV-B: a click is on a person when there is a face in a
gravity-oriented (vertical) cylinder of radius t_f around the click.

Here: `FaceDetector` runs OpenCV's frontal-face Haar cascade on one image; `faces_3d`
matches the left/right boxes and triangulates their centres into `base`; `face_near` is the
cylinder test.

Example: ``python -m eval.faces_check`` runs the detector on the sim's face texture in a scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from services.interface.config import FaceConfig, StereoConfig
from services.interface.geometry import CameraIntrinsics, pixel_rays, triangulate_pixels


@dataclass(frozen=True)
class FaceBox:
    """A detected face box in pixels (x, y = top-left corner, w, h)."""

    x_px: int
    y_px: int
    w_px: int
    h_px: int

    @property
    def centre_px(self) -> tuple[float, float]:
        # OpenCV pixel centres are integer coordinates: a box [x, x + w) is centred at x + (w-1)/2
        return (self.x_px + (self.w_px - 1) / 2.0, self.y_px + (self.h_px - 1) / 2.0)


@dataclass(frozen=True)
class Face3D:
    """A face located in base by stereo, with the boxes it came from."""

    position_base: np.ndarray
    uncertainty_m: float
    left: FaceBox
    right: FaceBox


class FaceDetector:
    """OpenCV's Viola-Jones frontal-face cascade (`cv2.data.haarcascades`), loaded once."""

    def __init__(self, cfg: FaceConfig = FaceConfig()) -> None:
        self.cfg = cfg
        path = cv2.data.haarcascades + cfg.cascade_file
        self._cascade = cv2.CascadeClassifier(path)
        if self._cascade.empty():
            raise RuntimeError(f"could not load the face cascade {path}")

    def detect(self, image: np.ndarray) -> list[FaceBox]:
        """Face boxes in an RGB (H x W x 3) or grey (H x W) uint8 image, largest first."""
        img = np.asarray(image)
        if img.ndim == 3:
            grey = cv2.cvtColor(np.ascontiguousarray(img[..., :3]), cv2.COLOR_RGB2GRAY)
        elif img.ndim == 2:
            grey = img
        else:
            raise ValueError(f"expected an H x W grey or H x W x 3 RGB image, got {img.shape}")
        if grey.dtype != np.uint8:
            raise ValueError(f"expected a uint8 image, got {grey.dtype}")
        if self.cfg.equalize_histogram:
            grey = cv2.equalizeHist(grey)
        max_size = (self.cfg.max_size_px, self.cfg.max_size_px) if self.cfg.max_size_px else (0, 0)
        found = self._cascade.detectMultiScale(
            grey, scaleFactor=self.cfg.scale_factor, minNeighbors=self.cfg.min_neighbors,
            minSize=(self.cfg.min_size_px, self.cfg.min_size_px), maxSize=max_size)
        boxes = [FaceBox(int(x), int(y), int(w), int(h))
                 for (x, y, w, h) in np.reshape(found, (-1, 4))]
        boxes.sort(key=lambda b: -b.w_px * b.h_px)
        return boxes


def faces_3d(left: list[FaceBox], right: list[FaceBox], k_left: CameraIntrinsics,
             t_base_left: np.ndarray, k_right: CameraIntrinsics, t_base_right: np.ndarray,
             cfg: FaceConfig = FaceConfig(),
             stereo_cfg: StereoConfig = StereoConfig()) -> list[Face3D]:
    """Match left/right face boxes and triangulate their centres into base.

    Greedy on the ray gap: each left box takes the unused right box of similar size whose
    centre ray passes nearest to its own (in front of both cameras, within the depth range,
    reprojecting within `max_reprojection_px`); faces outside [min_face_height_m,
    max_face_height_m] are dropped.
    """
    tri_cfg = stereo_cfg.model_copy(update={"max_ray_gap_m": cfg.max_ray_gap_m,
                                            "max_reprojection_px": cfg.max_reprojection_px})
    pairs = []
    for i, bl in enumerate(left):
        for j, br in enumerate(right):
            ratio = max(bl.w_px, br.w_px) / max(1, min(bl.w_px, br.w_px))
            if ratio > cfg.max_size_ratio:
                continue
            tri = triangulate_pixels(np.array(bl.centre_px), np.array(br.centre_px), k_left,
                                     t_base_left, k_right, t_base_right, tri_cfg)
            if tri is None:
                continue
            if not (cfg.min_face_height_m <= tri.point_base[2] <= cfg.max_face_height_m):
                continue
            pairs.append((tri.ray_gap_m, i, j, tri))
    pairs.sort(key=lambda p: p[0])
    used_l: set[int] = set()
    used_r: set[int] = set()
    out: list[Face3D] = []
    for _, i, j, tri in pairs:
        if i in used_l or j in used_r:
            continue
        used_l.add(i)
        used_r.add(j)
        out.append(Face3D(tri.point_base, tri.uncertainty_m, left[i], right[j]))
    return out


def one_sided_face_aim(left: list[FaceBox], right: list[FaceBox], k_left: CameraIntrinsics,
                       t_base_left: np.ndarray, k_right: CameraIntrinsics, t_base_right: np.ndarray,
                       cfg: FaceConfig = FaceConfig()) -> np.ndarray | None:
    """Where to turn the stereo pair when a face was found in one image only (not in the papers).

    A person near the robot fills much of the pair's 40 x 30 deg view: looking above the click, their
    face can sit at one image's edge, inside the left camera's view and past the right one's (the
    pair is 10 cm apart), so `faces_3d` has nothing to match. The largest box of the image that has
    boxes when the other has none gives a ray from its camera; the face is on it, at the depth at
    which a face ``cfg.aim_face_width_m`` wide spans the box (only to aim the head: the stereo
    measures the face after). None when both images have boxes (a match failed for another reason)
    or neither has."""
    if bool(left) == bool(right):
        return None
    box, k, t = (left[0], k_left, t_base_left) if left else (right[0], k_right, t_base_right)
    origin, d = pixel_rays(np.array(box.centre_px), k, t)
    depth_m = k.fx_px * cfg.aim_face_width_m / max(1, box.w_px)
    return origin + depth_m * d[0]


@dataclass(frozen=True)
class FaceNear:
    """The face nearest the click's vertical axis, and its horizontal distance from it."""

    face: Face3D
    horizontal_distance_m: float


def face_near(point_base: np.ndarray, faces: list[Face3D],
              radius_t_f_m: float = FaceConfig().radius_t_f_m) -> FaceNear | None:
    """Is there a face within the vertical cylinder of radius t_f around the click? (003 IV-B)

    The cylinder is gravity-oriented (base z is up on a flat floor) and unbounded in height:
    a person clicks on their own body or lap, below their face. Returns the nearest such face,
    or None. t_f defaults to 1.0 m (002 sec 4.5, see `FaceConfig.radius_t_f_m`).
    """
    p = np.asarray(point_base, dtype=np.float64).reshape(3)
    best: FaceNear | None = None
    for f in faces:
        d = float(np.hypot(*(f.position_base[:2] - p[:2])))
        if d <= radius_t_f_m and (best is None or d < best.horizontal_distance_m):
            best = FaceNear(f, d)
    return best
