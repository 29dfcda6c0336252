"""The manipulation bench's referee (eval/bench/rest.py): a placed object's rest tilt."""

from __future__ import annotations

import math

import pytest

from eval.bench.rest import rest_tilt_deg as _rest_tilt_deg


def _quat(axis, angle_rad):
    ax = [a / math.sqrt(sum(v * v for v in axis)) for a in axis]
    s = math.sin(angle_rad / 2)
    return (math.cos(angle_rad / 2), ax[0] * s, ax[1] * s, ax[2] * s)


def test_a_lying_capsule_rolled_about_its_own_axis_is_not_tilted_and_one_standing_up_is():
    for kind in ("pill", "straw"):
        assert _rest_tilt_deg(kind, _quat((1, 0, 0), 1.3)) == pytest.approx(0.0, abs=1e-6)   # rolled: still lying
        assert _rest_tilt_deg(kind, _quat((0, 0, 1), 2.0)) == pytest.approx(0.0, abs=1e-6)   # turned on the table
        assert _rest_tilt_deg(kind, _quat((0, 1, 0), math.radians(30))) == pytest.approx(30.0, abs=1e-6)


def test_a_box_is_tilted_by_its_z_axis():
    assert _rest_tilt_deg("cellphone", _quat((1, 0, 0), math.radians(20))) == pytest.approx(20.0, abs=1e-6)
    assert _rest_tilt_deg("cellphone", _quat((0, 0, 1), 1.0)) == pytest.approx(0.0, abs=1e-6)
