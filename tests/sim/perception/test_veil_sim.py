"""The veil filter on the sim's grasp scans (eval.bench.grasp_point's trial): a cup, whose veil
behind its far rim pulled 001's grasp point away from the robot or flipped it to the raised-point
rule, is grasped at its centre without it, and the overhead check does not veto it."""

from __future__ import annotations

import pytest

from eval.bench.grasp_point import _trial
from services.perception.config import PerceptionConfig


@pytest.mark.parametrize("seed", [1, 2])
def test_the_cup_is_grasped_at_its_centre_and_not_vetoed_by_its_own_veil(seed):
    base = PerceptionConfig()
    binary = base.model_copy(update={"grasp": base.grasp.model_copy(update={"image_min_cell_fraction": 0.0})})
    r = _trial("cup", "table", seed, binary)       # 001's binary image, with and without the veil filter
    assert r["segmented"] and r["veil_points"] > 0, r
    paper, ours = r["none"], r["shadows"]
    assert paper["error_cm"] > 3.0, paper          # the paper's: the near rim (raised point) or past the centre
    assert ours["error_cm"] < 1.5 and ours["rule"] == "centroid", ours
    assert r["overhead_clear"]["shadows"] and r["overhead_clear"]["none"], r
    d = _trial("cup", "table", seed, base)         # the defaults (the image without its sparse cells too)
    assert d["shadows"]["error_cm"] < 1.5 and d["shadows"]["rule"] == "centroid" and d["overhead_clear"]["shadows"], d
