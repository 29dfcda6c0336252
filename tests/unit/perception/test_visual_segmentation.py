"""Eye-in-hand EM segmentation (002 sec 4.4.2)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from services.perception.surface import PerceptionError
from services.perception.visual_segmentation import pixel_features, segment_object


def _wood(h=240, w=320, seed=0):
    """A wood-grain table texture: wavy brown stripes with sensor noise."""
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[0:h, 0:w]
    g = np.sin(xs / 5.0 + 3 * np.sin(ys / 30.0))
    img = np.stack([60 + 20 * g, 100 + 25 * g, 150 + 20 * g], axis=-1) + rng.normal(0, 8, (h, w, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def _with_object(img, centre, size, angle_deg, colour, seed=1):
    out = img.copy()
    cv2.fillPoly(out, [cv2.boxPoints((centre, size, angle_deg)).astype(np.int32)], colour)
    noise = np.random.default_rng(seed).normal(0, 5, out.shape)
    return np.clip(out.astype(np.float64) + noise, 0, 255).astype(np.uint8)


def _line_angle_error(a, b):
    d = (a - b) % math.pi
    return min(d, math.pi - d)


@pytest.mark.parametrize("centre, angle_deg, colour", [((170, 115), 30.0, (40, 40, 200)),
                                                      ((150, 130), -50.0, (200, 80, 30)),
                                                      ((165, 118), 85.0, (60, 180, 60))])
def test_em_finds_a_coloured_object_on_a_table_texture(centre, angle_deg, colour):
    img = _with_object(_wood(), centre, (90, 34), angle_deg, colour)
    r = segment_object(img)
    assert r.found
    np.testing.assert_allclose(r.center_px, centre, atol=4.0)
    assert _line_angle_error(r.major_axis_angle_rad, math.radians(angle_deg)) < math.radians(5)
    truth = np.zeros(img.shape[:2], np.uint8)
    cv2.fillPoly(truth, [cv2.boxPoints((centre, (90, 34), angle_deg)).astype(np.int32)], 1)
    iou = np.logical_and(r.mask, truth).sum() / np.logical_or(r.mask, truth).sum()
    assert iou > 0.8, iou
    assert r.sigma_major_px > 2 * r.sigma_minor_px


def test_features_are_position_hue_saturation_and_texture():
    img = _with_object(_wood(), (160, 120), (60, 60), 0.0, (40, 40, 200))
    f = pixel_features(img)
    assert f.shape == (240, 320, 7)
    assert f[0, 0, 0] == 0.0 and f[0, -1, 0] == pytest.approx(319 / 320)
    # the red object is saturated, the texture is strong on the grain, weak inside the flat object
    assert f[120, 160, 3] > f[20, 20, 3]
    assert np.median(f[100:140, 140:180, 6]) < np.median(f[:60, :60, 6])


def test_bad_images_are_refused():
    with pytest.raises(PerceptionError):
        segment_object(np.zeros((10, 10), np.uint8))
    with pytest.raises(PerceptionError):
        segment_object(np.zeros((10, 10, 3), np.float32))
