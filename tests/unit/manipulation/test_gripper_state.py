"""The gripper's state from the finger forces and aperture (001 sec 4.4.1: both fingers below
1.5 N = nothing held), never from truth."""

from __future__ import annotations

import numpy as np

from services.manipulation.gripper_state import GripperWatcher, classify

LIM = dict(holding_force_n=1.5, min_aperture_m=0.002, max_aperture_m=0.12, closed_margin_m=0.001, open_fraction=0.9)


def test_holding_needs_one_finger_at_1_5_n():
    assert classify(10.0, 10.0, 0.05, **LIM).state == "holding"
    assert classify(1.6, 0.3, 0.05, **LIM).state == "holding"           # one finger suffices (001 sec 4.4.1)
    v = classify(1.4, 1.4, 0.05, **LIM)
    assert v.state == "empty" and "1.5 N" in v.reason


def test_a_pill_at_the_minimum_gap_is_held_and_an_empty_close_is_not():
    assert classify(9.9, 9.9, 0.0025, **LIM).state == "holding"         # a pill: force, tiny gap
    v = classify(0.3, 0.3, 0.002, **LIM)
    assert v.state == "empty"


def test_open_fingers_hold_nothing_whatever_they_touch():
    v = classify(3.0, 0.3, 0.119, **LIM)
    assert v.state == "empty" and "open" in v.reason


def test_the_watcher_takes_the_median_and_says_unknown_without_data():
    w = GripperWatcher(5, **LIM)
    assert w.verdict(0.05).state == "unknown"
    for f in (10.0, 10.0, 0.0, 10.0, 10.0):     # one dropout sample does not empty the gripper
        w.add_fingers(np.array([0.0, f, 0.0]), np.array([0.0, -f, 0.0]))
    assert w.verdict(0.05).state == "holding"
    assert w.verdict(None).state == "unknown"
