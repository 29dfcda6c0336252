"""What the gripper holds, from the finger forces and the aperture (never from truth): the
executive's Free_To_Grasp / Object_In_Gripper (003 sec III). Pure.

001 sec 4.4.1: if both force-sensing fingers read less than 1.5 N, nothing is held. Open fingers
hold nothing whatever they touch."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GripperVerdict:
    state: str  # holding | empty | unknown
    left_n: float
    right_n: float
    aperture_m: float
    reason: str


def finger_magnitudes(left, right) -> tuple[float, float]:
    return float(np.linalg.norm(np.asarray(left)[:3])), float(np.linalg.norm(np.asarray(right)[:3]))


def classify(left_n: float, right_n: float, aperture_m: float, *, holding_force_n: float, min_aperture_m: float,
             max_aperture_m: float, closed_margin_m: float, open_fraction: float) -> GripperVerdict:
    """holding iff at least one finger reads >= ``holding_force_n`` (001 sec 4.4.1) and the
    fingers are not open (a pill is held at the minimum gap: the force decides)."""
    if aperture_m >= open_fraction * max_aperture_m:
        return GripperVerdict("empty", left_n, right_n, aperture_m, f"open ({100 * aperture_m:.1f} cm)")
    if max(left_n, right_n) < holding_force_n:
        closed = " at the minimum gap" if aperture_m <= min_aperture_m + closed_margin_m else ""
        return GripperVerdict("empty", left_n, right_n, aperture_m,
                              f"both fingers below {holding_force_n:.1f} N ({left_n:.2f}, {right_n:.2f} N{closed}, "
                              f"001 sec 4.4.1)")
    return GripperVerdict("holding", left_n, right_n, aperture_m,
                          f"finger forces {left_n:.2f} / {right_n:.2f} N at {100 * aperture_m:.1f} cm")


class GripperWatcher:
    """The median of the last ``window`` finger samples, classified with the latest aperture."""

    def __init__(self, window: int, **limits):
        self._l: deque[float] = deque(maxlen=window)
        self._r: deque[float] = deque(maxlen=window)
        self.limits = limits

    def add_fingers(self, left, right) -> None:
        a, b = finger_magnitudes(left, right)
        self._l.append(a)
        self._r.append(b)

    def verdict(self, aperture_m: float | None) -> GripperVerdict:
        if aperture_m is None or not self._l:
            return GripperVerdict("unknown", 0.0, 0.0, aperture_m or 0.0, "no gripper state or finger wrenches yet")
        return classify(float(np.median(self._l)), float(np.median(self._r)), aperture_m, **self.limits)
