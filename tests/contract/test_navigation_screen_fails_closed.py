"""The safety screen fails closed: a laser line it cannot judge (any exception in the screen's
code or data) stops the base through the gate, never lets it pass. A demo run on half-edited code
showed the opposite: the line handler raised on every line, the error was counted and logged as
"not fatal", and the base drove on into the table."""

from __future__ import annotations

import logging
import types

import numpy as np

from schemas.common import Header, Pose2D
from schemas.hw import LaserScan, Odometry
from services.navigation.config import NavigationConfig
from services.navigation.screen import Verdict
from services.navigation.service import NavigationService


class _Odom:
    def fresh(self):
        return Odometry(header=Header(stamp_s=1.0, frame="odom"), pose=Pose2D(), linear_mps=0.3)


class _BrokenScreen:
    def add_line(self, *a, **k):
        raise ValueError("a corrupt line")


def test_a_line_the_screen_cannot_judge_stops_the_base():
    engaged: list[Verdict] = []
    svc = types.SimpleNamespace(
        _screen_on=True, _odom=_Odom(), screen=_BrokenScreen(), screen_errors=0, config=NavigationConfig(),
        gate=types.SimpleNamespace(sources={}), _known_top=None, log=logging.getLogger("test"),
        now=lambda: 1.0, _engage=engaged.append)
    line = LaserScan(header=Header(stamp_s=1.0), ranges_m=np.ones(10).tolist(), angle_min_rad=-0.5,
                     angle_increment_rad=0.1, carriage_height_m=0.9, tilt_rad=0.78)
    NavigationService._on_line(svc, line)  # type: ignore[arg-type]
    assert engaged and engaged[-1].kind == "stop", engaged
    assert "safety screen failed" in engaged[-1].reason and "corrupt line" in engaged[-1].reason
    assert svc.screen_errors == 1
