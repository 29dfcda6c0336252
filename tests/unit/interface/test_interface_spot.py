"""Laser spot detection in the omni image (002 sec 4.1 step 1): the filter and the temporal cue."""

from __future__ import annotations

import numpy as np
import pytest

from _interface_synth import add_noise, draw_disc, textured_background
from services.interface.config import SpotConfig
from services.interface.spot import SpotDetector, find_green_spots, narrowband, spot_pixels

H, W = 240, 320


def _frames(rng, n, spot=None, spot_from=0, spot_until=None, static_green=None):
    """n noisy frames of one room; optional spot (u, v, r) on frames [spot_from, spot_until)."""
    room = textured_background(H, W, rng)
    if static_green is not None:
        room = draw_disc(room, static_green[:2], static_green[2], (60, 230, 60))
    for i in range(n):
        img = room
        if spot is not None and spot_from <= i < (spot_until if spot_until is not None else n):
            img = draw_disc(room, spot[:2], spot[2])
        yield i, add_noise(img, 3.0, rng)


def test_green_filter_passes_laser_green_only():
    img = np.zeros((1, 8, 3), np.uint8)
    img[0] = [(70, 255, 70), (172, 255, 172), (255, 255, 255), (230, 230, 40), (170, 200, 170),
              (20, 120, 20), (0, 0, 0), (200, 120, 60)]
    # laser green, laser on a white floor, white, yellow, pale green, dark green, black, orange
    assert spot_pixels(img)[0].tolist() == [True, True] + [False] * 6
    assert narrowband(img)[0].tolist() == [185, 83, 0, 0, 30, 100, 0, 0]
    grey = np.array([[255, 10]], np.uint8)  # an already filtered (monochrome) image
    assert narrowband(grey).tolist() == [[255.0, 10.0]]
    assert spot_pixels(grey)[0].tolist() == [True, False]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_spot_found_at_the_right_pixel(seed):
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(20, W - 20), rng.uniform(20, H - 20)
    det = SpotDetector()
    found = []
    for i, img in _frames(rng, 10, spot=(u, v, 2.5), spot_from=4):
        d = det.update(img, i / 30.0)
        if d is not None:
            found.append((i, d))
    cfg = SpotConfig()
    # confirmed exactly when it has persisted persist_frames frames, then every frame after
    assert [i for i, _ in found] == list(range(4 + cfg.persist_frames - 1, 10))
    first = found[0][1]
    assert first.new and not any(d.new for _, d in found[1:])
    assert abs(first.first_seen_t_s - 4 / 30.0) < 1e-9
    for _, d in found:
        assert np.hypot(d.u_px - u, d.v_px - v) < 0.3, (d.u_px, d.v_px, u, v)
        assert 5 <= d.area_px <= 40 and 0.0 < d.confidence <= 1.0


def test_no_click_in_60s_without_a_spot_nor_from_a_static_green_object():
    """60 s at 10 Hz of a room with a laser-green object in it, the light slowly brightening
    (+30 grey levels over the minute): no click."""
    rng = np.random.default_rng(5)
    det = SpotDetector()
    rate_hz, n = 10.0, 600
    for i, img in _frames(rng, n, static_green=(150.3, 100.7, 3.0)):
        lit = np.clip(img.astype(np.int16) + int(30 * i / n), 0, 255).astype(np.uint8)
        assert det.update(lit, i / rate_hz) is None, f"false click at t = {i / rate_hz} s"
    assert det.scene_changes == 0
    # the same object in a single frame *is* laser-green: only the temporal cue rejects it
    assert len(find_green_spots(img)) == 1


def test_spot_appearing_next_to_a_static_green_object_is_found():
    rng = np.random.default_rng(6)
    det = SpotDetector()
    hits = [det.update(img, i / 30.0) for i, img in
            _frames(rng, 12, spot=(200.0, 60.0, 2.0), spot_from=5, static_green=(150, 100, 3))]
    hits = [d for d in hits if d is not None]
    assert hits and all(np.hypot(d.u_px - 200.0, d.v_px - 60.0) < 0.5 for d in hits)


def test_flicker_shorter_than_persistence_is_not_a_click():
    rng = np.random.default_rng(7)
    cfg = SpotConfig()
    det = SpotDetector(cfg)
    for i, img in _frames(rng, 40, spot=(100.0, 100.0, 2.5), spot_from=10,
                          spot_until=10 + cfg.persist_frames - 1):
        assert det.update(img, i / 30.0) is None


def test_large_green_object_appearing_is_not_a_spot():
    rng = np.random.default_rng(8)
    det = SpotDetector()
    for i, img in _frames(rng, 12, spot=(160.0, 120.0, 25.0), spot_from=3):  # ~2000 px blob
        assert det.update(img, i / 30.0) is None


def test_whole_image_change_relearns_the_background():
    """The robot moves or the light changes: many pixels rise at once; not a click."""
    rng = np.random.default_rng(9)
    det = SpotDetector()
    room = textured_background(H, W, rng)
    green_room = room.copy()
    green_room[..., 1] = 255  # everything turns green at once
    green_room[..., 0] //= 3
    green_room[..., 2] //= 3
    seq = [room] * 3 + [green_room] * 10
    assert all(det.update(add_noise(f, 3.0, rng), i / 30.0) is None for i, f in enumerate(seq))
    assert det.scene_changes == 1


def test_moving_hand_held_spot_is_tracked_and_reset_forgets():
    rng = np.random.default_rng(10)
    room = textured_background(H, W, rng)
    det = SpotDetector()
    out = []
    for i in range(10):
        img = room if i < 2 else draw_disc(room, (100 + 2.0 * i, 80 + 1.0 * i), 2.5)  # jitter
        out.append(det.update(add_noise(img, 3.0, rng), i / 30.0))
    d = out[-1]
    assert d is not None and np.hypot(d.u_px - 118.0, d.v_px - 89.0) < 0.5
    det.reset()
    assert det.update(add_noise(draw_disc(room, (118, 89), 2.5), 3.0, rng), 1.0) is None
