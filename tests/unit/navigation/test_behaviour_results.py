"""Every value a navigation behaviour records for its result is a field of NavBehaviourResult: a
key the schema does not have made back_away's result raise ("1 validation error for
NavBehaviourResult: extra_reverse_m") whenever it backed farther to turn clear (clickable trial 32)."""

from __future__ import annotations

import re
from pathlib import Path

from schemas.navigation import NavBehaviourResult

SRC = Path(__file__).resolve().parents[3] / "services" / "navigation" / "point_behaviours.py"
DROPPED = {"wall_normal_odom"}      # converted to wall_normal_base_xy in _Run.result


def test_every_recorded_result_value_is_a_field_of_the_result():
    keys = set(re.findall(r'\.info\["(\w+)"\]', SRC.read_text()))
    assert "extra_reverse_m" in keys and "rms_m" in keys     # the scan found them
    missing = sorted(k for k in keys - DROPPED if k not in NavBehaviourResult.model_fields)
    assert not missing, f"recorded but not in NavBehaviourResult: {missing}"
    NavBehaviourResult(outcome="reached", extra_reverse_m=0.035)
