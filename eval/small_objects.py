"""Why perception's grasp feature finds nothing near the click for the small / flat objects of
001 Table 3 (pill, straw, keys, dollar bill, plastic fork) in the manipulation bench's scenes.

Each scene is the bench's own (``eval.bench.manipulation``: the object where Fine Navigation
leaves it on the tiled floor or on rect_table_1, the same per-trial seeds), scanned in-process
with the service's grasp scan (`eval.simscan.sim_tilt_scan`, the laser 20 cm above the surface).
Per scene, from the sim's truth (the body each pixel's beam hit):

- the surface of 001 sec 4.2.1 in the VOI: ``z_top`` and the cut ``top_bound`` above the true
  surface height, and the surface returns' own spread (sd of the z of the surface's pixels);
- the object's top above the surface (the catalog's geometry) and its pixels: how many, how many
  read above the cut, their z above the surface (median, max);
- what 001 sec 4.2.2 segments in the VOI with either noise filter (objects, and whether the one
  closest to the click is the target).

    MUJOCO_GL=egl python -m eval.small_objects                       # the 5 objects, floor + table, 2 trials
    MUJOCO_GL=egl python -m eval.small_objects --objects pill,cellphone --surfaces floor --json
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from eval.bench.manipulation import DEFAULT_OBJECTS, TABLE_H, _obj_xy, _scenario  # noqa: E402
from eval.simscan import sim_tilt_scan  # noqa: E402
from services.common.robot import RobotDescription  # noqa: E402
from services.perception.config import GRASP_SCAN, PerceptionConfig  # noqa: E402
from services.perception.segmentation import closest_object, segment_objects  # noqa: E402
from services.perception.surface import detect_surface, voi_mask  # noqa: E402
from services.sim.objects import OBJECTS  # noqa: E402
from services.sim.scenario import load  # noqa: E402
from services.sim.world import SimWorld  # noqa: E402

SMALL = ("pill", "straw", "keys", "dollar_bill", "plastic_fork")
RD = RobotDescription.default()


def bench_seeds(objects, surfaces, trials: int, seed: int = 11) -> dict[tuple[str, str], list[int]]:
    """The bench's per-trial seeds (``_main``: one running counter over objects x surfaces x trials)."""
    out: dict[tuple[str, str], list[int]] = {}
    for kind in objects:
        for surface in surfaces:
            for _ in range(trials):
                seed += 1
                out.setdefault((kind, surface), []).append(seed)
    return out


def _catalog_top_m(kind: str) -> float:
    """The object's height as it lies (the sim's catalog: boxes, lying capsules, upright cylinders)."""
    top = 0.0
    for p in OBJECTS[kind].parts:
        if p.type == "box":
            h = p.size[2]
        elif p.type == "capsule" and any(p.euler):
            h = p.size[0]
        elif p.type in ("cylinder", "capsule"):
            h = p.size[1] + (p.size[0] if p.type == "capsule" else 0.0)
        else:
            h = p.size[2] if p.type == "ellipsoid" else p.size[0]
        top = max(top, p.pos[2] + h)
    return top


def scene_figures(kind: str, surface: str, seed: int, tmp: Path) -> dict:
    srng = np.random.default_rng([seed, 5])   # as eval.bench.manipulation._trial (near = True)
    yaw = float(srng.uniform(0, 180))
    xy = _obj_xy(srng, surface, True, kind, yaw)
    path = tmp / f"{kind}_{surface}_{seed}.toml"
    path.write_text(_scenario(kind, surface, xy, yaw, seed))
    sc = load(path)
    s_h = TABLE_H if surface == "table" else 0.0
    w = SimWorld(sc)
    try:
        w.step_for(0.5)
        truth = w.truth()
        name = next(n for n in truth["objects"] if n.startswith(kind))
        p0 = np.array(truth["objects"][name]["pos_m"], float)
        scan, body = sim_tilt_scan(w, GRASP_SCAN, carriage_height_m=s_h + 0.20, with_truth=True)
        obj_id = int(w.m.body(name).id)
    finally:
        w.close()
    obj_top = s_h + _catalog_top_m(kind)
    cfg = PerceptionConfig()
    click = np.array([p0[0], p0[1], s_h + 0.01])
    m = voi_mask(scan.points_base, click, cfg.voi)
    v, b = scan.points_base[m], body[m]
    s = detect_surface(v, cfg.surface)
    tgt = b == obj_id
    surf = (b >= 0) & ~tgt
    z_rel = v[:, 2] - s_h
    out = {"object": kind, "surface": surface, "seed": seed,
           "object_top_mm": round(1000 * (obj_top - s_h), 1),
           "z_top_mm": round(1000 * (s.z_top_m - s_h), 1), "top_bound_mm": round(1000 * (s.top_bound_m - s_h), 1),
           "surface_sd_mm": round(1000 * float(np.std(z_rel[surf])), 1) if surf.any() else None,
           "surface_p99_mm": round(1000 * float(np.percentile(z_rel[surf], 99)), 1) if surf.any() else None,
           "object_pixels": int(tgt.sum()),
           "object_pixels_above_cut": int((tgt & (v[:, 2] > s.top_bound_m)).sum()),
           "object_z_median_mm": round(1000 * float(np.median(z_rel[tgt])), 1) if tgt.any() else None,
           "object_z_max_mm": round(1000 * float(np.max(z_rel[tgt])), 1) if tgt.any() else None}
    for filt in ("none", "column_fraction"):
        seg = segment_objects(v, s, cfg.segmentation.model_copy(update={"noise_filter": filt}))
        k = closest_object(seg.objects, v, click)
        hit = k is not None and float(np.mean(b[seg.objects[k].index] == obj_id)) > 0.5
        out[f"segments_{filt}"] = len(seg.objects)
        out[f"target_found_{filt}"] = bool(hit)
        out[f"components_{filt}"] = int(seg.n_components)
    return out


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(prog="python -m eval.small_objects", description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default=",".join(SMALL))
    ap.add_argument("--surfaces", default="floor,table")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--seed", type=int, default=11, help="the bench's --seed (the per-trial seeds follow from it)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    objects = [o for o in args.objects.split(",") if o]
    surfaces = [s for s in args.surfaces.split(",") if s]
    seeds = bench_seeds(DEFAULT_OBJECTS, ("floor", "table"), args.trials, args.seed)
    rows = []
    with tempfile.TemporaryDirectory(prefix="small-objects-") as tmpd:
        for kind in objects:
            for surface in surfaces:
                for sd in seeds[(kind, surface)]:
                    r = scene_figures(kind, surface, sd, Path(tmpd))
                    rows.append(r)
                    if not args.json:
                        print(" ".join(f"{k}={v}" for k, v in r.items()), flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
