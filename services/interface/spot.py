"""Green laser spot detection (002 sec 4.1 step 1, 001 sec 3.2).

EL-E sees the spot through a monochrome omni camera behind a narrow-band green filter
(532 nm, 3 nm bandwidth): almost nothing but laser light survives it. On the sim's RGB render
the filter is emulated per pixel by the green excess G - max(R, B) (`narrowband`): ~0 for
white, grey and yellow light, large where a laser adds green; a single-channel image is taken
as already filtered. Spot pixels are bright and high in that band (`spot_pixels`).

A bright green pixel is not yet a click. The interface uses the temporal cue: the spot
*appears*. `SpotDetector` keeps a running background of the narrow-band level per pixel; a
spot is a small blob of spot pixels whose level rises well above its background, seen at the
same place for `persist_frames` consecutive frames. A static green object is part of the
background from the first frame on, so it never rises; a flicker does not persist; a
whole-image change (the robot moved, the light changed) re-learns the background instead of
clicking.

`find_green_spots` is the single-frame part, used on the stereo images after the head has
turned (002 sec 4.1 step 3), where there is no background yet.

Example: ``python -m services.interface.spot`` runs the detector on a synthetic sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from services.interface.config import SpotConfig


def narrowband(image: np.ndarray) -> np.ndarray:
    """The emulated 532 nm narrow-band image, float32 grey levels.

    RGB (H x W x 3, RGB order): G - max(R, B), clipped at 0 -- the green a laser adds on top of
    broadband light, which the real filter passes while it blocks the rest. Grey (H x W): the
    image is already filtered (a monochrome camera behind the filter), returned as is.
    """
    img = np.asarray(image)
    if img.ndim == 2:
        return img.astype(np.float32)
    if img.ndim != 3 or img.shape[2] < 3:
        raise ValueError(f"expected an H x W grey or H x W x 3 RGB image, got {img.shape}")
    rgb = img[..., :3].astype(np.int16)
    excess = rgb[..., 1] - np.maximum(rgb[..., 0], rgb[..., 2])
    return np.clip(excess, 0, None).astype(np.float32)


def spot_pixels(image: np.ndarray, cfg: SpotConfig = SpotConfig(),
                band: np.ndarray | None = None) -> np.ndarray:
    """Boolean mask of pixels that could be laser light: narrow-band level >= min_green_excess
    and, for RGB, bright (G >= min_green_level)."""
    img = np.asarray(image)
    nb = narrowband(img) if band is None else band
    mask = nb >= cfg.min_green_excess
    if img.ndim == 3:
        mask &= img[..., 1] >= cfg.min_green_level
    return mask


@dataclass(frozen=True)
class Blob:
    """A connected group of spot pixels: weighted centroid (u, v) px, area px, peak weight."""

    u_px: float
    v_px: float
    area_px: int
    peak: float


def find_blobs(mask: np.ndarray, weight: np.ndarray, cfg: SpotConfig = SpotConfig(),
               signal: np.ndarray | None = None, margin_px: int = 2,
               ring_baseline: bool = True) -> list[Blob]:
    """Connected components of `mask` within the spot area bounds, brightest peak first.

    `peak` is the largest `weight` in the component. The centroid is sub-pixel (the
    triangulation needs it: depth error ~ z^2 sigma_px / (f b)): with `signal` (the raw green
    narrow-band image, or its rise over a background model) it is weighted by the signal above a
    baseline over the blob grown by `margin_px`, i.e. by how much of each pixel the spot covers,
    edge pixels included; the baseline is the median of a ring `margin_px` outside the blob
    (`ring_baseline`, for single frames) or 0 (a background-subtracted signal). Without
    `signal`, the centroid is weighted by `weight` over the blob.
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    hgt, wid = mask.shape
    blobs: list[Blob] = []
    for i in range(1, n):
        area = int(stats[i, cv2.CC_STAT_AREA])
        if not (cfg.min_area_px <= area <= cfg.max_area_px):
            continue
        x0, y0 = int(stats[i, cv2.CC_STAT_LEFT]), int(stats[i, cv2.CC_STAT_TOP])
        x1 = x0 + int(stats[i, cv2.CC_STAT_WIDTH])
        y1 = y0 + int(stats[i, cv2.CC_STAT_HEIGHT])
        m = margin_px
        # window with a ring: grow by 2m so the ring (m..2m outside) is inside the window
        wx0, wy0 = max(0, x0 - 2 * m), max(0, y0 - 2 * m)
        wx1, wy1 = min(wid, x1 + 2 * m), min(hgt, y1 + 2 * m)
        sub = (labels[wy0:wy1, wx0:wx1] == i).astype(np.uint8)
        peak = float(np.where(sub > 0, weight[wy0:wy1, wx0:wx1], 0.0).max())
        if signal is not None and m > 0:
            grown = cv2.dilate(sub, np.ones((2 * m + 1, 2 * m + 1), np.uint8))
            ring = cv2.dilate(grown, np.ones((2 * m + 1, 2 * m + 1), np.uint8)) & (1 - grown)
            win = signal[wy0:wy1, wx0:wx1].astype(np.float64)
            baseline = float(np.median(win[ring > 0])) if (ring_baseline and ring.any()) else 0.0
            wts = np.where(grown > 0, np.clip(win - baseline, 0.0, None), 0.0)
        else:
            wts = np.where(sub > 0, weight[wy0:wy1, wx0:wx1], 0.0).astype(np.float64)
        total = float(wts.sum())
        if total <= 0.0:
            continue
        ys, xs = np.mgrid[wy0:wy1, wx0:wx1]
        blobs.append(Blob(float((wts * xs).sum() / total), float((wts * ys).sum() / total), area,
                          peak))
    blobs.sort(key=lambda b: -b.peak)
    return blobs


def find_green_spots(image: np.ndarray, cfg: SpotConfig = SpotConfig()) -> list[Blob]:
    """Single-frame spot candidates (small bright green blobs), brightest first.

    Used on the stereo images; a static green object may be among them, and the stereo step
    keeps the candidate pair consistent with the omni ray (see `stereo.locate_spot`).
    """
    nb = narrowband(image)
    return find_blobs(spot_pixels(image, cfg, nb), nb, cfg, signal=nb)


@dataclass(frozen=True)
class Detection:
    """A confirmed laser spot in the omni image.

    `new` is True on the first frame the track is confirmed (the moment of the click);
    `frames` counts the frames it has been seen; `confidence` in [0, 1] grows with the rise
    over the background and with persistence.
    """

    u_px: float
    v_px: float
    area_px: int
    confidence: float
    t_s: float
    first_seen_t_s: float
    frames: int
    new: bool


@dataclass
class _Track:
    u_px: float
    v_px: float
    first_seen_t_s: float
    frames: int = 1
    missed: int = 0
    confirmed: bool = False


class SpotDetector:
    """Stateful omni-image spot detector: feed frames in time order to `update`.

    Call `reset()` when the camera moves relative to the scene (the base drives) — the
    background model is per pixel and assumes a still camera.
    """

    def __init__(self, cfg: SpotConfig = SpotConfig()) -> None:
        self.cfg = cfg
        self._background: np.ndarray | None = None  # running mean of the narrow-band image
        self._track: _Track | None = None
        self.scene_changes = 0  # how often the whole image changed (a diagnostic for the service)

    def reset(self) -> None:
        """Forget the background and any track; the next frame starts a new background."""
        self._background = None
        self._track = None

    def update(self, image: np.ndarray, t_s: float) -> Detection | None:
        """Process one frame taken at `t_s` (sim or wall seconds); a Detection when confirmed.

        A pixel is spot-like when it passes the filter now (`spot_pixels`) *and* its
        narrow-band level rose by `min_rise` over its running background. The rise is measured
        on the continuous level, not on the filter's yes/no output: the edge of a static green
        object flickers across the threshold with sensor noise, but its level does not rise.
        """
        cfg = self.cfg
        nb = narrowband(image)
        if self._background is None or self._background.shape != nb.shape:
            self._background = nb.copy()
            self._track = None
            return None
        rise = nb - self._background
        fg = spot_pixels(image, cfg, nb) & (rise >= cfg.min_rise)
        if fg.mean() > cfg.max_changed_fraction:
            self.scene_changes += 1
            self._background = nb.copy()
            self._track = None
            return None
        blobs = find_blobs(fg, rise, cfg, signal=rise, ring_baseline=False)
        alpha = np.where(fg, cfg.foreground_alpha, cfg.background_alpha).astype(np.float32)
        self._background += alpha * rise
        return self._step_track(blobs, t_s)

    def _step_track(self, blobs: list[Blob], t_s: float) -> Detection | None:
        cfg = self.cfg
        tr = self._track
        if tr is not None:
            near = [b for b in blobs if np.hypot(b.u_px - tr.u_px, b.v_px - tr.v_px) <= cfg.gate_px]
            if not near and not tr.confirmed:
                # a tentative track (a noise pixel, a flicker) must not block a real spot
                tr = self._track = None
            elif not near:
                tr.missed += 1
                if tr.missed > cfg.max_missed_frames:
                    self._track = None
                return None
            else:
                b = near[0]
                tr.u_px, tr.v_px = b.u_px, b.v_px
                tr.frames += 1
                tr.missed = 0
        if tr is None:
            if not blobs:
                return None
            b = blobs[0]
            tr = self._track = _Track(b.u_px, b.v_px, t_s)
        if tr.frames < cfg.persist_frames:
            return None
        new = not tr.confirmed
        tr.confirmed = True
        persistence = min(1.0, tr.frames / (2.0 * cfg.persist_frames))
        contrast = min(1.0, b.peak / (2.0 * max(cfg.min_rise, 1e-6)))
        return Detection(b.u_px, b.v_px, b.area_px, float(persistence * contrast), t_s,
                         tr.first_seen_t_s, tr.frames, new)


if __name__ == "__main__":
    rng = np.random.default_rng(0)
    det = SpotDetector()
    base = rng.integers(40, 200, (480, 640, 3)).astype(np.uint8)
    for i in range(8):
        frame = base.copy()
        if i >= 3:
            cv2.circle(frame, (320, 200), 3, (60, 255, 60), -1)
        print(i, det.update(frame, i / 30.0))
