"""The place's reference forces (`grasp.settled_finger_reference`): a held object still swinging
gives none; once each finger's vertical force stays in the band, their medians."""

import numpy as np

from services.manipulation.config import PlaceConfig
from services.manipulation.grasp import settled_finger_reference

BAND = PlaceConfig().settle_band_n


def _window(left_x, right_x, rng):
    return [(np.array([lx, 5.0, 0.0]) + rng.normal(0, 0.03, 3), np.array([rx, -5.0, 0.0]) + rng.normal(0, 0.03, 3))
            for lx, rx in zip(left_x, right_x)]


def test_a_swinging_held_object_gives_no_reference_and_a_steady_one_its_median():
    rng = np.random.default_rng(3)
    t = np.arange(15) * 0.02
    # a rim-held bowl's swing after the approach: the vertical forces +-2.4 N about 1.2 N at ~2 Hz
    swing = 1.2 + 2.4 * np.sin(2 * np.pi * 2.0 * t)
    assert settled_finger_reference(_window(swing, -swing, rng), BAND) is None
    # settled: both within the sensors' noise of 1.2 N -> the reference, the noise out
    steady = np.full(15, 1.2)
    ref = settled_finger_reference(_window(steady, steady, rng), BAND)
    assert ref is not None
    assert abs(ref[0][0] - 1.2) < 0.05 and abs(ref[1][0] - 1.2) < 0.05 and abs(ref[0][1] - 5.0) < 0.05
    # one finger steady, the other still swinging: not settled
    assert settled_finger_reference(_window(steady, swing, rng), BAND) is None
    assert settled_finger_reference([], BAND) is None
