"""Compare the segmentation noise filters (perception `segmentation.noise_filter`: none = 001 literal,
column_fraction = default) on sim grasp scans: the target object's point F1, segments in the VOI,
phantom segments (< 50% of their points on any object), and whether the object closest to the
click is the target. The robot 0.5 m in front of each of the first 4 objects of each scenario,
the grasp scan's sweep as the preset has it.

    python -m eval.compare_segmentation clickable_rows table1_tiled_floor floor_objects
"""

from __future__ import annotations

import sys

import numpy as np

from eval.bench.perception import best_segment_f1
from eval.simscan import sim_tilt_scan
from services.perception.config import GRASP_SCAN, PerceptionConfig
from services.perception.segmentation import closest_object, segment_objects
from services.perception.surface import detect_surface, voi_mask
from services.sim.scenario import load
from services.sim.world import SimWorld

FILTERS = ("none", "column_fraction")


def compare(name: str, standoff_m: float = 0.5, max_objects: int = 4) -> list[tuple]:
    """Per object: (scenario, object, true points in the VOI, {filter: (F1, segments, phantoms, hit)})."""
    sc = load(name)
    w0 = SimWorld(sc)
    t0 = w0.truth()
    w0.close()
    names = list(t0["objects"])
    cfg = PerceptionConfig()
    rows = []
    for oi, obj in enumerate(names[:max_objects]):
        tgt = np.array(t0["objects"][obj]["pos_m"])
        carriage = max(0.1, float(tgt[2]) + 0.2)
        robot = sc.robot.model_copy(update={"x_m": float(tgt[0] - standoff_m), "y_m": float(tgt[1]), "yaw_deg": 0.0,
                                            "carriage_height_m": carriage})
        w = SimWorld(sc.model_copy(update={"robot": robot}))
        scan, body = sim_tilt_scan(w, GRASP_SCAN, carriage_height_m=carriage, with_truth=True)
        truth = w.truth()
        ids = {int(w.m.body(n).id): i for i, n in enumerate(names)}
        w.close()
        label = np.array([ids.get(int(b), -1) for b in body])
        click = np.array(truth["objects"][obj]["pos_m"]) - [truth["robot"]["x_m"], truth["robot"]["y_m"], -0.01]
        m = voi_mask(scan.points_base, click, cfg.voi)
        v, lab_v = scan.points_base[m], label[m]
        s = detect_surface(v, cfg.surface)
        target = lab_v == oi
        res = {}
        for filt in FILTERS:
            seg = segment_objects(v, s, cfg.segmentation.model_copy(update={"noise_filter": filt}))
            phantom = sum(1 for o in seg.objects if np.mean(lab_v[o.index] >= 0) < 0.5)
            k = closest_object(seg.objects, v, click)
            hit = k is not None and np.mean(lab_v[seg.objects[k].index] == oi) > 0.5
            res[filt] = (round(best_segment_f1(seg.labels, target), 3), len(seg.objects), phantom, bool(hit))
        rows.append((name, obj, int(target.sum()), res))
        print(name, obj, int(target.sum()), res, flush=True)
    return rows


def main(argv: list[str] | None = None) -> None:
    for name in (sys.argv[1:] if argv is None else argv):
        compare(name)


if __name__ == "__main__":
    main()
