"""Compare the segmentation noise filters (perception `segmentation.noise_filter`: none = 001 literal,
column_fraction = default) on sim grasp scans: the target object's point F1, segments in the VOI,
phantom segments (< 50% of their points on any object), and whether the object closest to the
click is the target. Robot 0.5 m in front of each of the first 4 objects of each scenario.

    python -m eval.compare_segmentation clickable_rows table1_tiled_floor floor_objects
"""
import sys, json
import numpy as np

from eval.simscan import sim_tilt_scan
from services.sim.scenario import load
from services.sim.world import SimWorld
from services.perception.config import GRASP_SCAN, PerceptionConfig
from services.perception.surface import detect_surface, voi_mask
from services.perception.segmentation import segment_objects, closest_object

def run(name, obj_index=0, standoff=0.5):
    sc = load(name)
    w0 = SimWorld(sc); t0 = w0.truth(); w0.close()
    names = list(t0["objects"])
    if not names: return []
    rows = []
    for oi in range(len(names))[:4]:
        tgt = np.array(t0["objects"][names[oi]]["pos_m"])
        rx, ry = tgt[0] - standoff, tgt[1]
        h = float(tgt[2])
        robot = sc.robot.model_copy(update={"x_m": float(rx), "y_m": float(ry), "yaw_deg": 0.0, "carriage_height_m": max(0.1, h + 0.2)})
        w = SimWorld(sc.model_copy(update={"robot": robot}))
        scan, body = sim_tilt_scan(w, GRASP_SCAN, carriage_height_m=max(0.1, h + 0.2), with_truth=True)
        truth = w.truth()
        ids = {int(w.m.body(n).id): i for i, n in enumerate(names)}
        label = np.array([ids.get(int(b), -1) for b in body])
        pos = np.array(truth["objects"][names[oi]]["pos_m"]) - [truth["robot"]["x_m"], truth["robot"]["y_m"], 0.0]
        w.close()
        click = pos + [0, 0, 0.01]
        m = voi_mask(scan.points_base, click, PerceptionConfig().voi)
        v = scan.points_base[m]; lab_v = label[m]
        s = detect_surface(v, PerceptionConfig().surface)
        res = {}
        for filt in ("none", "column_fraction"):
            cfg = PerceptionConfig().segmentation.model_copy(update={"noise_filter": filt})
            seg = segment_objects(v, s, cfg)
            t = lab_v == oi
            best = 0.0
            for L in np.unique(seg.labels[t]):
                if L < 0: continue
                p = seg.labels == L
                best = max(best, 2 * float(np.sum(p & t)) / (p.sum() + t.sum()))
            # phantom: segments with < 50% of their points on any object
            phantom = sum(1 for k, o in enumerate(seg.objects) if np.mean(lab_v[o.index] >= 0) < 0.5)
            k = closest_object(seg.objects, v, click)
            hit = k is not None and np.mean(lab_v[seg.objects[k].index] == oi) > 0.5
            res[filt] = (round(best, 3), len(seg.objects), phantom, bool(hit))
        rows.append((name, names[oi], int(t.sum()), res))
        print(name, names[oi], int(t.sum()), res, flush=True)
    return rows

for n in sys.argv[1:]:
    run(n)
