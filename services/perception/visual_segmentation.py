"""Eye-in-hand visual segmentation by EM on 6-D pixel features (002 sec 4.4.2, Fig. 8).

The 2008 El-E looked straight down from 30 cm above the object with its wrist camera and
segmented, after Blobworld (Carson et al.), with a two-mode mixture of Gaussians:

1. features per pixel: image position (x, y), hue, saturation and three texture features of a
   small window (Blobworld's polarity, anisotropy and contrast from the windowed second-moment
   matrix of the gradient);
2. both Gaussians start at the same mean, spatially at the image centre; the object one with a
   small mixture weight and a low variance, the background one with a high weight and a high
   variance -- which biases them to become object and background;
3. after EM the whole image is classified, the binary image cleaned by morphology (open, close),
   and the connected component close to the centre and above a size threshold kept;
4. a 2D Gaussian of that region gives the centre and the major axis for the grasp (the gripper
   spans the minimum cross-section).

EM runs on a subsampled grid of pixels (speed); the classification covers every pixel.

    python -c "from services.perception.visual_segmentation import segment_object; import numpy as np; img = np.full((120, 160, 3), 120, np.uint8); img[50:70, 60:100] = (0, 0, 200); print(segment_object(img).center_px)"
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from services.perception.config import VisualSegConfig
from services.perception.surface import PerceptionError


def pixel_features(image_bgr: np.ndarray, config: VisualSegConfig = VisualSegConfig()) -> np.ndarray:
    """The feature vector of every pixel (002 sec 4.4.2), float32[H, W, 7].

    x, y (fractions of the image), hue, saturation, and the three Blobworld texture features
    (polarity x contrast, anisotropy x contrast, contrast). The paper calls this "six
    dimensions" while listing 2 + 1 + 1 + 3 = 7 quantities; all seven are kept.
    """
    img = np.asarray(image_bgr)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise PerceptionError(f"need a uint8 BGR image [H, W, 3], got {img.dtype} {img.shape}")
    h, w = img.shape[:2]
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV).astype(np.float32)
    hue = hsv[..., 0] / 180.0
    sat = hsv[..., 1] / 255.0
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float32) / 255.0
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)
    s = config.texture_sigma_px
    mxx = cv2.GaussianBlur(gx * gx, (0, 0), s)
    myy = cv2.GaussianBlur(gy * gy, (0, 0), s)
    mxy = cv2.GaussianBlur(gx * gy, (0, 0), s)
    tr = mxx + myy
    disc = np.sqrt(np.maximum((mxx - myy) ** 2 + 4 * mxy ** 2, 0))
    l1 = 0.5 * (tr + disc)
    l2 = 0.5 * (tr - disc)
    eps = 1e-8
    anisotropy = 1.0 - l2 / (l1 + eps)
    contrast = 2.0 * np.sqrt(np.maximum(l1 + l2, 0))
    theta = 0.5 * np.arctan2(2 * mxy, mxx - myy)
    proj = gx * np.cos(theta) + gy * np.sin(theta)
    e_pos = cv2.GaussianBlur(np.maximum(proj, 0), (0, 0), s)
    e_neg = cv2.GaussianBlur(np.maximum(-proj, 0), (0, 0), s)
    polarity = np.abs(e_pos - e_neg) / (e_pos + e_neg + eps)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    # Blobworld scales polarity and anisotropy by contrast, so flat regions have no texture.
    return np.stack([xs / w, ys / h, hue, sat, polarity * contrast, anisotropy * contrast, contrast], axis=-1)


@dataclass(frozen=True)
class Mixture:
    weights: np.ndarray  # float64[2]: [object, background]
    means: np.ndarray  # float64[2, D]
    covs: np.ndarray  # float64[2, D, D]
    iterations: int


def _log_gauss(x: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    d = x.shape[1]
    chol = np.linalg.cholesky(cov)
    y = np.linalg.solve(chol, (x - mean).T)
    logdet = 2.0 * np.sum(np.log(np.diag(chol)))
    return -0.5 * (np.sum(y * y, axis=0) + logdet + d * math.log(2 * math.pi))


def fit_two_gaussians(x: np.ndarray, mean0: np.ndarray, config: VisualSegConfig = VisualSegConfig()) -> Mixture:
    """EM for the object/background mixture, initialised as in 002 sec 4.4.2.

    x: standardised features float[N, D]; mean0: the common initial mean of both Gaussians,
    spatially at the image centre.
    """
    n, d = x.shape
    mean0 = np.asarray(mean0, dtype=np.float64).copy()
    cov_data = np.cov(x, rowvar=False) + 1e-6 * np.eye(d)
    means = np.stack([mean0, mean0])
    covs = np.stack([config.object_variance_scale * cov_data, config.background_variance_scale * cov_data])
    weights = np.array([config.object_weight, 1.0 - config.object_weight])
    reg = 1e-4 * np.eye(d)
    prev = -np.inf
    it = 0
    for it in range(1, config.em_iterations + 1):
        logp = np.stack([np.log(weights[k]) + _log_gauss(x, means[k], covs[k]) for k in range(2)], axis=1)
        m = logp.max(axis=1, keepdims=True)
        lse = m + np.log(np.exp(logp - m).sum(axis=1, keepdims=True))
        resp = np.exp(logp - lse)
        ll = float(lse.mean())
        nk = resp.sum(axis=0) + 1e-9
        weights = nk / n
        means = (resp.T @ x) / nk[:, None]
        for k in range(2):
            dx = x - means[k]
            covs[k] = (resp[:, k, None] * dx).T @ dx / nk[k] + reg
        if abs(ll - prev) < config.em_tolerance:
            break
        prev = ll
    return Mixture(weights, means, covs, it)


@dataclass(frozen=True)
class VisualSegResult:
    """The segmented object as a 2D Gaussian in pixels (002 sec 4.4.2, Fig. 8)."""

    found: bool
    center_px: np.ndarray | None  # float64[2], (x right, y down)
    major_axis_angle_rad: float  # angle of the major axis from +x towards +y (image frame)
    sigma_major_px: float
    sigma_minor_px: float
    mask: np.ndarray  # bool[H, W], the selected component
    object_mask_raw: np.ndarray  # bool[H, W], per-pixel EM classification before clean-up
    mixture: Mixture


def segment_object(image_bgr: np.ndarray, config: VisualSegConfig = VisualSegConfig(),
                   exclude: np.ndarray | None = None) -> VisualSegResult:
    """Segment the object below the eye-in-hand camera (002 sec 4.4.2).

    ``exclude`` (bool[H, W], optional): pixels that are not the scene (the robot's own gripper in
    its wrist camera); they take no part in EM and are never object."""
    feats = pixel_features(image_bgr, config)
    h, w, d = feats.shape
    keep = np.ones((h, w), bool) if exclude is None else ~np.asarray(exclude, bool).reshape(h, w)
    if keep.sum() < 16:
        raise PerceptionError("the exclusion mask leaves almost no pixels to segment")
    flat = feats.reshape(-1, d).astype(np.float64)
    mu = flat[keep.ravel()].mean(axis=0)
    sd = flat[keep.ravel()].std(axis=0) + 1e-6
    z = (flat - mu) / sd
    stride = max(1, w // config.work_width_px)
    sub = feats[::stride, ::stride].reshape(-1, d).astype(np.float64)[keep[::stride, ::stride].ravel()]
    zs = (sub - mu) / sd
    # The common initial mean: spatially the image centre; in colour and texture the mean of a
    # small central window, where the laser segmentation put the object (002 sec 4.4.2).
    cy, cx = h // 2, w // 2
    ry = max(1, int(h * config.centre_window_fraction / 2))
    rx = max(1, int(w * config.centre_window_fraction / 2))
    mean0 = z.reshape(h, w, d)[cy - ry:cy + ry + 1, cx - rx:cx + rx + 1].reshape(-1, d).mean(axis=0)
    mean0[:2] = (np.array([0.5, 0.5]) - mu[:2]) / sd[:2]
    mix = fit_two_gaussians(zs, mean0, config)
    # EM can let the modes trade roles (the tight one spreading over a uniform background).
    # The object is the spatially compact mode, so relabel by spatial spread.
    if np.linalg.det(mix.covs[0][:2, :2]) > np.linalg.det(mix.covs[1][:2, :2]):
        mix = Mixture(mix.weights[::-1].copy(), mix.means[::-1].copy(), mix.covs[::-1].copy(), mix.iterations)
    lp_obj = np.log(mix.weights[0]) + _log_gauss(z, mix.means[0], mix.covs[0])
    lp_bg = np.log(mix.weights[1]) + _log_gauss(z, mix.means[1], mix.covs[1])
    raw = (lp_obj > lp_bg).reshape(h, w) & keep

    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (config.morph_kernel_px, config.morph_kernel_px))
    clean = cv2.morphologyEx(raw.astype(np.uint8), cv2.MORPH_OPEN, k)
    clean = cv2.morphologyEx(clean, cv2.MORPH_CLOSE, k)
    n, lab, stats, cents = cv2.connectedComponentsWithStats(clean, connectivity=8)
    min_area = config.min_area_fraction * h * w
    best, best_d = -1, math.inf
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] < min_area:
            continue
        dist = float(np.hypot(cents[i, 0] - w / 2, cents[i, 1] - h / 2))
        if dist < best_d:
            best, best_d = i, dist
    if best < 0:
        return VisualSegResult(False, None, 0.0, 0.0, 0.0, np.zeros((h, w), bool), raw, mix)
    mask = lab == best
    ys, xs = np.nonzero(mask)
    pts = np.stack([xs, ys], axis=1).astype(np.float64)
    c = pts.mean(axis=0)
    cov = np.cov(pts, rowvar=False)
    vals, vecs = np.linalg.eigh(cov)
    major = vecs[:, 1]
    ang = math.atan2(major[1], major[0])
    ang = (ang + math.pi / 2) % math.pi - math.pi / 2
    return VisualSegResult(True, c, ang, float(math.sqrt(max(vals[1], 0))), float(math.sqrt(max(vals[0], 0))),
                           mask, raw, mix)
