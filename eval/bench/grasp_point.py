"""Benchmark: how far the overhead grasp's point lands from the object (001 sec 4.4.2), per veil filter.

For each object of 001 Table 3 (25 kinds) on a table and on the floor, the robot stands where Fine
Navigation puts it (the manipulator 17 cm from the object's nearest point, facing it), the
service's grasp scan is taken in-process (``eval.simscan``: `scan.TiltSweep` against the MuJoCo
sim, no bus), segmented by the 2009 pipeline, and the grasp feature is computed three ways:

- ``none``: the paper's, from every return of the segmented target;
- ``shadows``: without the scan's veil points (`services.perception.veil`, ``grasp.veil_filter``);
- ``truth``: from the target's returns whose noise-free beam hit the object (the sim's ray truth):
  what a perfect veil filter would leave, the bound.

The error is the grasp point's horizontal distance from the centre of the object's true
bounding box (its geoms' boxes, top-down), in cm; the summary leaves out the objects the catalog
marks not graspable from above (book, plate) and the bowl (grasped at its rim by design). ``rule_flips``: trials whose centroid /
raised-point rule differs from the ``truth`` variant's; ``overhead_vetoes``: trials whose
overhead check (001 sec 4.4.3, with the laser origins the service passes) vetoes the grasp.

    elle bench grasp-point --json            # 25 kinds x table/floor x 2 seeds (~5 min)
    elle bench grasp-point --kinds cup,pill_bottle --seeds 4
    elle bench grasp-point --image-min-cell-fraction 0    # 001's binary image (the default leaves sparse cells out)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from services.perception.config import GRASP_SCAN, PerceptionConfig
from services.perception.grasp import grasp_feature
from services.perception.pipeline import plan_grasp

VARIANTS = ("none", "shadows", "truth")


def _trial(kind: str, where: str, seed: int, cfg: PerceptionConfig) -> dict | None:
    from eval import perception_tables as pt
    from eval.simscan import sim_tilt_scan
    from services.perception.veil import veil_mask
    from services.sim.scenario import RobotStart

    sc, h = pt._single(kind, where)
    sc = sc.model_copy(update={"seed": seed})
    w = pt._world(sc)
    w.step_for(0.3)
    x, y, yaw = pt.fine_nav_pose(w, kind, np.array([sc.robot.x_m, sc.robot.y_m]))
    carriage = min(h + pt.LASER_ABOVE_SURFACE_M, w.rd.zenither.max_height_m)
    w.close()
    w = pt._world(sc.model_copy(update={"robot": RobotStart(x_m=x, y_m=y, yaw_deg=math.degrees(yaw), carriage_height_m=carriage)}))
    try:
        w.step_for(0.3)
        scan, body = sim_tilt_scan(w, GRASP_SCAN, carriage_height_m=carriage, with_truth=True)
        obj = int(w.m.body(kind).id)
        corners = pt._object_extent_xy(w, obj)
        centre_w = (corners.min(axis=0) + corners.max(axis=0)) / 2
        centre = pt._to_base(w, np.array([centre_w[0], centre_w[1], 0.0]))[:2]
        top = pt._to_base(w, np.asarray(w.truth()["objects"][kind]["pos_m"]))
        manip = w.rd.arm_base_in_base(carriage)[:2, 3]
        click = np.array([top[0], top[1], h + 0.02])
        veil = veil_mask(scan, math.radians(cfg.grasp.veil_min_angle_deg), cfg.grasp.veil_neighbour_px)
        out: dict = {"kind": kind, "where": where, "seed": seed}
        plans = {}
        origins = scan.row_transforms[scan.point_row][:, :3, 3]   # as the service passes them
        for v in ("none", "shadows"):
            c = cfg.model_copy(update={"grasp": cfg.grasp.model_copy(update={"veil_filter": v})})
            plans[v] = plan_grasp(scan.points_base, click, manip, c, origins_base=origins, veil_base=veil)
        sc0 = plans["none"].scene
        if sc0.target is None:
            out["segmented"] = False
            return out
        mask = sc0.target_mask()
        on = mask & (body == obj)
        if on.sum() < 0.5 * mask.sum():
            out["segmented"] = False  # the target is not this object (a segmentation miss, not a grasp point)
            return out
        out["segmented"] = True
        out["veil_points"] = int((mask & veil).sum())
        out["target_points"] = int(mask.sum())
        out["off_object_points"] = int((mask & (body != obj)).sum())
        out["overhead_clear"] = {v: bool(plans[v].overhead.is_clear) for v in ("none", "shadows")}
        feats = {v: plans[v].feature for v in ("none", "shadows")}
        feats["truth"] = grasp_feature(scan.points_base[on], manip, cfg.grasp)
        for v, f in feats.items():
            d = f.position_base[:2] - centre
            out[v] = {"error_cm": round(float(np.hypot(*d)) * 100, 2), "dx_cm": round(float(d[0]) * 100, 2),
                      "dy_cm": round(float(d[1]) * 100, 2), "rule": f.rule, "width_cm": round(f.width_minor_m * 100, 1)}
        return out
    finally:
        w.close()


def _stats(errs: list[float]) -> dict:
    if not errs:
        return {"n": 0}
    e = np.asarray(errs)
    return {"n": int(len(e)), "mean_cm": round(float(e.mean()), 2), "median_cm": round(float(np.median(e)), 2),
            "p90_cm": round(float(np.percentile(e, 90)), 2), "max_cm": round(float(e.max()), 2),
            "over_2cm": int((e > 2.0).sum())}


def run(argv: list[str] | None = None) -> dict:
    from services.sim.objects import OBJECTS, TABLE3_CATEGORIES

    ap = argparse.ArgumentParser(prog="elle bench grasp-point")
    ap.add_argument("--kinds", default=",".join(TABLE3_CATEGORIES))
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--image-min-cell-fraction", type=float, default=None,
                    help="perception's grasp.image_min_cell_fraction (default: the config's, 0.25; 0 = 001's binary image)")
    args = ap.parse_args(argv or [])
    cfg = PerceptionConfig()
    if args.image_min_cell_fraction is not None:
        cfg = cfg.model_copy(update={"grasp": cfg.grasp.model_copy(update={"image_min_cell_fraction": args.image_min_cell_fraction})})
    t0 = time.monotonic()
    trials = []
    for kind in args.kinds.split(","):
        for where in ("table", "floor"):
            for seed in range(args.seeds):
                r = _trial(kind, where, seed, cfg)
                if r is not None:
                    r["graspable"] = bool(OBJECTS[kind].graspable)
                    trials.append(r)
    seg = [t for t in trials if t.get("segmented")]
    # the catalog's graspable: fits the 12 cm gripper from above (the book and the plate do not; the
    # bowl is grasped at its rim by design, so its centre is no target either)
    narrow = [t for t in seg if t["graspable"] and t["kind"] != "bowl"]
    res = {"trials": len(trials), "segmented": len(seg), "narrow": len(narrow),
           "veil_filter_default": cfg.grasp.veil_filter, "veil_min_angle_deg": cfg.grasp.veil_min_angle_deg,
           "veil_neighbour_px": cfg.grasp.veil_neighbour_px, "image_min_cell_fraction": cfg.grasp.image_min_cell_fraction,
           "error": {v: _stats([t[v]["error_cm"] for t in narrow]) for v in VARIANTS},
           "mean_dx_cm": {v: round(float(np.mean([t[v]["dx_cm"] for t in narrow])), 2) if narrow else None for v in VARIANTS},
           "rule_flips": {v: sum(t[v]["rule"] != t["truth"]["rule"] for t in seg) for v in ("none", "shadows")},
           "overhead_vetoes": {v: sum(not t["overhead_clear"][v] for t in seg) for v in ("none", "shadows")},
           "wall_s": round(time.monotonic() - t0, 1), "per_trial": trials}
    return res


def report(res: dict) -> str:
    lines = [f"grasp point vs the object's true centre: {res['narrow']} trials of objects narrower than the gripper "
             f"({res['segmented']} segmented of {res['trials']}), {res['wall_s']} s",
             "variant   n   mean  median  p90   max  >2cm  mean dx (away from the robot)  rule flips"]
    for v in VARIANTS:
        s = res["error"][v]
        if not s.get("n"):
            continue
        flips = res["rule_flips"].get(v, "-")
        lines.append(f"{v:8s} {s['n']:3d} {s['mean_cm']:5.2f} {s['median_cm']:6.2f} {s['p90_cm']:5.2f} {s['max_cm']:5.2f} "
                     f"{s['over_2cm']:4d}  {res['mean_dx_cm'][v]:+.2f} cm{'':20s}{flips}")
    lines.append(f"overhead-check vetoes of the object itself: none {res['overhead_vetoes']['none']}, "
                 f"shadows {res['overhead_vetoes']['shadows']} (of {res['segmented']})")
    worst = sorted((t for t in res["per_trial"] if t.get("segmented")), key=lambda t: -t["none"]["error_cm"])[:8]
    lines.append("largest errors (none -> shadows / truth, cm): " + "; ".join(
        f"{t['kind']} {t['where']} s{t['seed']} {t['none']['error_cm']:.1f} -> {t['shadows']['error_cm']:.1f} / {t['truth']['error_cm']:.1f}"
        for t in worst))
    return "\n".join(lines)


def main() -> None:
    res = run(sys.argv[1:])
    print(json.dumps(res) if "--json" in sys.argv else report(res))


if __name__ == "__main__":
    main()
