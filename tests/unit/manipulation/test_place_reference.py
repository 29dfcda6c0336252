"""The place's reference forces (`grasp.settled_finger_reference`): a held object still swinging
gives none; once each finger's vertical force stays in the band, their medians."""

import numpy as np

from services.manipulation.config import PlaceConfig
from services.manipulation.grasp import finger_window, settled_finger_reference, swing_margins, vertical_excess_n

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


def test_an_unsettled_swing_is_not_the_surface_but_a_landing_beyond_it_is():
    """Session 19: a rim-held bowl swinging +-3 N when the settle timed out was released 18 cm
    above a table (001's 2 N on the swing) and fell off. With the swing's margin the swing's own
    peaks are not a contact; a landing that pushes 2 N beyond it is; a settled reference keeps
    001's test as written (margins 0)."""
    rng = np.random.default_rng(5)
    t = np.arange(15) * 0.02
    swing = 1.2 + 3.0 * np.sin(2 * np.pi * t / 0.3)   # one whole period in the 0.3 s window
    hist = _window(swing, -swing, rng)
    left, right, _ = finger_window(hist)
    margins = swing_margins(hist, left, right)
    assert 2.5 < margins[0] < 4.5 and 2.5 < margins[1] < 4.5
    ref = (left, right)
    peak = (np.array([1.2 + 3.0, 5.0, 0.0]), np.array([-1.2 - 3.0, -5.0, 0.0]))
    # without the margin (the settle's old fallback) a swing peak read as the surface
    assert vertical_excess_n(*peak, ref) > PlaceConfig().vertical_force_n
    assert vertical_excess_n(*peak, ref, margins) < PlaceConfig().vertical_force_n
    landed = (np.array([left[0] + margins[0] + 2.5, 5.0, 0.0]), np.array([right[0], -5.0, 0.0]))
    assert vertical_excess_n(*landed, ref, margins) > PlaceConfig().vertical_force_n
    # settled: 001's test, 2 N from the reference
    steady = settled_finger_reference(_window(np.full(15, 1.2), np.full(15, 1.2), rng), BAND)
    assert vertical_excess_n(np.array([3.3, 5.0, 0.0]), np.array([1.2, -5.0, 0.0]), steady) > 2.0
    assert vertical_excess_n(np.array([2.9, 5.0, 0.0]), np.array([1.2, -5.0, 0.0]), steady) < 2.0
