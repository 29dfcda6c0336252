"""Benchmark: surface + segmentation + grasp feature on ~42k and ~64k point clouds (001 sec 4.2).

EL-E's behaviors start from clouds of ~42,000 to 64,000 points (001 sec 4.2). The bench takes
the service's edge and grasp scans (320 x 133 and 320 x 200: 80 deg along the line x 40 / 60 deg
of tilt, `scan.TiltSweep` in-process through eval.simscan, no bus; `--source synthetic` uses
the analytic box world instead) of a phone and a pill on rect_table_4 in the MuJoCo sim
(`n_points_edge_scan` ~42k, `n_points_grasp_scan` ~64k less the beams with no return) and times the 2009 pipeline on the whole cloud:
VOI crop, z histogram, 3D grid components, grasp feature of the object closest to the click.
It reports p50/p99 in ms and the segmentation accuracy against the sim's ray truth (the body
each beam hit).

accuracy (documented): for each true object, the point-level F1 of the segment that overlaps it
most (0 if none), averaged over objects; `surface_error_mm` is |z_top - true height|.

Open3D (`segment_plane` + `cluster_dbscan`) is an optional bench-only comparison: install the
`open3d-cpu` 0.20 extra. Without it the Open3D fields are null and `open3d_note` says why.

    python -m eval.bench.perception --json
    elle bench perception --json
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import numpy as np

from services.perception.config import EDGE_SCAN, GRASP_SCAN, PerceptionConfig
from services.perception.grasp import grasp_feature
from services.perception.segmentation import closest_object, segment_objects
from services.perception.surface import detect_surface, voi_mask
from eval.synthetic import Box, floor_box, object_box, simulate_tilt_scan, table_boxes

TABLE_H = 0.735
CLICK = np.array([0.40, 0.0, TABLE_H + 0.02])


def bench_scene(preset, seed: int = 0):
    """A table with three objects in a room, scanned with a preset of the service."""
    boxes = [floor_box(), *table_boxes(TABLE_H, 0.25),
             object_box((0.40, 0.00), (0.05, 0.15, 0.03), TABLE_H, "phone"),
             object_box((0.45, 0.12), (0.06, 0.06, 0.10), TABLE_H, "pill_bottle"),
             object_box((0.35, -0.13), (0.18, 0.045, 0.02), TABLE_H, "remote"),
             Box((2.5, -3, 0), (2.6, 3, 2.5), "wall"), Box((-3, 1.5, 0), (3, 1.6, 2.5), "wall"),
             Box((-3, -1.6, 0), (3, -1.5, 2.5), "wall")]
    return simulate_tilt_scan(boxes, preset, carriage_height_m=TABLE_H + 0.2, seed=seed)


@dataclass
class BenchCloud:
    """A cloud with per-point truth: `point_label` indexes `labels` (-1 = none)."""

    points_base: np.ndarray
    point_label: np.ndarray
    labels: list[str]
    click_base: np.ndarray
    surface_height_m: float
    image_shape: tuple[int, int] = (0, 0)  # the range image (rows, cols) the cloud came from


def synthetic_cloud(preset) -> BenchCloud:
    sim = bench_scene(preset)
    return BenchCloud(sim.points_base, sim.point_box, [b.label for b in sim.boxes], CLICK, TABLE_H,
                      tuple(sim.scan.range_image_m.shape))


def sim_cloud(preset) -> BenchCloud:
    """The service's scan (eval.simscan: scan.TiltSweep) of the phone and pill on rect_table_4 in the sim."""
    from eval.simscan import sim_tilt_scan
    from services.sim.scenario import load
    from services.sim.world import SimWorld

    sc = load("table1_rect_table_4")
    robot = sc.robot.model_copy(update={"x_m": 0.9, "carriage_height_m": TABLE_H + 0.2})
    w = SimWorld(sc.model_copy(update={"robot": robot}))
    scan, body = sim_tilt_scan(w, preset, carriage_height_m=TABLE_H + 0.2, with_truth=True)
    truth = w.truth()
    names = list(truth["objects"])
    ids = {int(w.m.body(n).id): i for i, n in enumerate(names)}
    label = np.array([ids.get(int(b), -1) for b in body])
    phone = np.array(truth["objects"]["cordless_phone"]["pos_m"]) - [truth["robot"]["x_m"], truth["robot"]["y_m"], 0.0]
    w.close()
    return BenchCloud(scan.points_base, label, names, phone + [0.0, 0.0, 0.02], TABLE_H, tuple(scan.range_image_m.shape))


def pipeline(points_base: np.ndarray, cfg: PerceptionConfig, click: np.ndarray = CLICK):
    """The timed work: VOI, surface (4.2.1), segmentation (4.2.2), grasp feature (4.4.2)."""
    m = voi_mask(points_base, click, cfg.voi)
    v = points_base[m]
    s = detect_surface(v, cfg.surface)
    seg = segment_objects(v, s, cfg.segmentation)
    k = closest_object(seg.objects, v, click)
    g = grasp_feature(v[seg.objects[k].index], (0.0, 0.0), cfg.grasp) if k is not None else None
    return m, s, seg, g


def best_segment_f1(labels: np.ndarray, truth_mask: np.ndarray) -> float:
    """The point-level F1 of the segment (``labels`` >= 0) that overlaps the true object
    (``truth_mask``) best; 0 if none does."""
    best = 0.0
    for lab in np.unique(labels[truth_mask]):
        if lab < 0:
            continue
        p = labels == lab
        tp = float(np.sum(p & truth_mask))
        best = max(best, 2 * tp / (p.sum() + truth_mask.sum()))
    return best


def accuracy(cloud: BenchCloud, voi_m: np.ndarray, labels: np.ndarray) -> float:
    """Mean over true objects in the VOI of the point-level F1 of the best-overlapping segment."""
    truth = cloud.point_label[voi_m]
    scores = []
    for i, name in enumerate(cloud.labels):
        if name in ("floor", "table", "wall"):
            continue
        t = truth == i
        if t.sum() == 0:
            continue
        scores.append(best_segment_f1(labels, t))
    return float(np.mean(scores)) if scores else 0.0


def _open3d(points_base: np.ndarray, repeats: int, click: np.ndarray = CLICK):
    try:
        import open3d as o3d  # noqa: PLC0415 - optional bench extra
    except ImportError:
        return None, None, "open3d not installed: add the bench extra open3d-cpu==0.20"
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_base.astype(np.float64)))
    times = []
    labels = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        m = voi_mask(points_base, click)
        sub = pcd.select_by_index(np.nonzero(m)[0].tolist())
        _, inliers = sub.segment_plane(distance_threshold=0.01, ransac_n=3, num_iterations=200)
        rest_idx = np.setdiff1d(np.arange(int(m.sum())), inliers)
        rest = sub.select_by_index(rest_idx.tolist())
        lab = np.asarray(rest.cluster_dbscan(eps=0.015, min_points=5))
        times.append((time.perf_counter() - t0) * 1e3)
        labels = np.full(int(m.sum()), -1)
        labels[rest_idx] = lab
    return np.array(times), labels, None


def run(argv: list[str] | None = None) -> dict:
    """Time the pipeline on ~42k and ~64k clouds; `elle bench perception` prints the dict."""
    ap = argparse.ArgumentParser(prog="elle bench perception")
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--source", choices=("sim", "synthetic"), default="sim",
                    help="MuJoCo sim scans (default) or the analytic box world")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv or [])
    cfg = PerceptionConfig()
    make = sim_cloud if args.source == "sim" else synthetic_cloud
    out: dict = {"source": args.source,
                 "accuracy": {"definition": "mean over true objects in the VOI of the point F1 of the best segment"}}
    for tag, preset in (("42k", EDGE_SCAN), ("64k", GRASP_SCAN)):
        cloud = make(preset)
        pts, click = cloud.points_base, cloud.click_base
        pipeline(pts, cfg, click)  # warm-up
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            m, s, seg, _ = pipeline(pts, cfg, click)
            times.append((time.perf_counter() - t0) * 1e3)
        t = np.array(times)
        out[f"n_points_{tag}"] = int(len(pts))
        out[f"n_points_{preset.name}_scan"] = int(len(pts))  # the service's own preset, 320 x rows
        out[f"image_{preset.name}_scan"] = list(cloud.image_shape)  # [rows, cols]: [200, 320] and [133, 320]
        out[f"p50_ms_{tag}"] = round(float(np.percentile(t, 50)), 3)
        out[f"p99_ms_{tag}"] = round(float(np.percentile(t, 99)), 3)
        out[f"surface_error_mm_{tag}"] = round(abs(s.height_m - cloud.surface_height_m) * 1e3, 2)
        out["accuracy"][f"elle_{tag}"] = round(accuracy(cloud, m, seg.labels), 4)
        o3d_t, o3d_lab, note = _open3d(pts, max(3, args.repeats // 10), click)
        if o3d_t is None:
            out[f"open3d_p50_ms_{tag}"] = None
            out[f"speedup_{tag}"] = None
            out["accuracy"][f"open3d_{tag}"] = None
            out["open3d_note"] = note
        else:
            p50 = float(np.percentile(o3d_t, 50))
            out[f"open3d_p50_ms_{tag}"] = round(p50, 3)
            out[f"speedup_{tag}"] = round(p50 / out[f"p50_ms_{tag}"], 2)
            out["accuracy"][f"open3d_{tag}"] = round(accuracy(cloud, m, o3d_lab), 4)
    return out


def report(result: dict) -> str:
    """Human-readable summary for `elle bench perception` without --json."""
    lines = []
    for tag in ("42k", "64k"):
        o3d = result.get(f"open3d_p50_ms_{tag}")
        lines.append(f"{result[f'n_points_{tag}']:>6} points: p50 {result[f'p50_ms_{tag}']:.2f} ms, "
                     f"p99 {result[f'p99_ms_{tag}']:.2f} ms, accuracy {result['accuracy'][f'elle_{tag}']:.3f}, "
                     f"surface error {result[f'surface_error_mm_{tag}']:.1f} mm"
                     + (f"; open3d p50 {o3d:.2f} ms (x{result[f'speedup_{tag}']})" if o3d is not None else ""))
    if result.get("open3d_note"):
        lines.append(result["open3d_note"])
    return "\n".join(lines)


def main() -> None:
    import sys

    res = run(sys.argv[1:])
    print(json.dumps(res) if "--json" in sys.argv else report(res))


if __name__ == "__main__":
    main()
