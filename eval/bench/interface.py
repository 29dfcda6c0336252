"""``elle bench interface [--json]``: laser clicks against the sim's truth.

The sim (``person_and_wall``: floor, a low table, a wall, a seated person) and the interface run
on a private loopback router. The simulated user aims the laser at >= 30 seeded random points on
the floor, the table top and the wall, 1-4 m from the robot; for each, the interface is told to
listen and the click it publishes is scored in ``base``:

- ``error_p50_m`` (p90, mean): against the *aimed point* -- where the jitter-free laser lands
  (the point, or the surface in front of it), what a person pointing means -- with the sim's
  camera extrinsic error on (``--extrinsic-error off`` for the calibrated-perfect cameras);
- ``error_to_spot_p50_m``: against where the wobbling spot truly was at the click's stamp;
- ``detection_rate_visible``: over the points the robot's cameras could see at all (line of
  sight from the sim's truth, `eval.visibility`: in the front omni view, unoccluded from the omni
  camera and from both stereo cameras turned to it). The others (floor behind the seated person,
  wall above the omni view) are reported apart (``not_visible``) and not counted as misses there;
  ``detection_rate`` over all points is kept.

Then the laser stays off for ``--quiet-s`` of sim time with the interface listening: every click
in that window is a false click. Latency is wall time from laser-on to the click.

    elle bench interface --json                    # 30 points
    elle bench interface --points 60 --seed 2
    elle bench interface --extrinsic-error off     # cameras calibrated perfectly
    elle bench interface --legacy-stereo           # the stereo stage before issue 9 (no temporal cue, first pair)
"""

from __future__ import annotations

import argparse
import asyncio
import math
import time

import numpy as np

from schemas.click import Click
from schemas.interface import ListenCmd
from schemas.sim import Clock, LaserPointerCmd, Truth

from services.common.bus import Fifo, Latest
from services.common.local_stack import local_stack
from eval.accuracy import Trial, summarize

TARGET_P50_M = 0.03
TARGET_DETECTION_VISIBLE = 0.95  # issue 9: over the points the robot's cameras can see
PAPER_MEAN_M = 0.10  # 001 sec 4.1, citing Kemp et al 2008


def targets(n: int, seed: int) -> list[tuple[str, tuple[float, float, float]]]:
    """Seeded random aim points in ``world`` of person_and_wall, 1-4 m from the robot at the origin."""
    rng = np.random.default_rng(seed)
    out: list[tuple[str, tuple[float, float, float]]] = []
    kinds = ["floor", "table", "wall"]
    while len(out) < n:
        kind = kinds[len(out) % 3]
        if kind == "floor":
            x, y = rng.uniform(1.0, 3.5), rng.uniform(-1.0, 1.2)
            if abs(y) < 0.5 and 1.8 < x < 2.7:  # the seated person and the chair
                continue
            p = (x, y, 0.0)
        elif kind == "table":  # rect_table_2 (0.40 m) centred at (1.2, -1.3)
            p = (1.2 + rng.uniform(-0.3, 0.3), -1.3 + rng.uniform(-0.25, 0.25), 0.40)
        else:  # the wall along y = 1.5 (its face toward the robot)
            p = (rng.uniform(0.6, 3.0), 1.5, rng.uniform(0.3, 1.7))
        if 1.0 <= math.hypot(p[0], p[1]) <= 4.0:
            out.append((kind, p))
    return out


async def _measure(args: argparse.Namespace) -> dict:
    from eval.visibility import visibility
    from services.sim.world import SimWorld

    aims = targets(args.points, args.seed)
    w = SimWorld("person_and_wall")
    vis = [visibility(w, p) for _, p in aims]
    w.close()
    trials: list[Trial] = []          # against the aimed point, every target
    trials_vis: list[Trial] = []      # the same, visible targets only
    to_spot: list[Trial] = []         # against the true spot at the click's stamp
    per_kind: dict[str, list[float]] = {"floor": [], "table": [], "wall": []}
    misses: dict[str, int] = {"floor": 0, "table": 0, "wall": 0}
    not_visible: list[dict] = []
    cams = {"extrinsic_error": args.extrinsic_error == "on"}
    if args.msaa_samples is not None:   # every camera (the omni views and the stereo pair)
        cams["msaa_samples"] = {}
        cams["msaa_samples_default"] = args.msaa_samples
    sim_cfg = {"scenario": "person_and_wall", "speed": 1.0, "engine": {"cameras": cams}}
    iface_cfg = {}
    if args.legacy_stereo:
        iface_cfg = {"algorithms": {"stereo": {"temporal_cue": False, "dwell_estimate": "first", "dwell_pairs": 1}}}
    async with local_stack({"sim": sim_cfg, "interface": iface_cfg}) as bus:
        k = bus.keys
        truth = bus.subscribe(k.sim_truth("state"), Truth, Fifo(256))
        clicks = bus.subscribe(k.click, Click, Fifo(16))
        clock = bus.subscribe(k.sim_clock, Clock, Latest())
        await clock.get(timeout=30)
        for i, ((kind, target), v) in enumerate(zip(aims, vis)):
            while truth.get_nowait() is not None:
                pass
            while clicks.get_nowait() is not None:
                pass
            bus.publish(k.interface_listen, ListenCmd(on=True, reason="bench"))
            t0 = time.monotonic()
            bus.publish(k.sim_laser_pointer, LaserPointerCmd(on=True, target_world_m=target))
            try:
                click = await clicks.get(timeout=args.timeout_s)
                latency = time.monotonic() - t0
            except asyncio.TimeoutError:
                click = None
            bus.publish(k.sim_laser_pointer, LaserPointerCmd(on=False))
            bus.publish(k.interface_listen, ListenCmd(on=False))
            history = []
            while (t := truth.get_nowait()) is not None:
                history.append(t)
            if not history:
                history.append(await truth.get(timeout=5))
            aim_base = history[-1].world_to_base(tuple(v.aim_point_world))
            if not v.visible:
                not_visible.append({"kind": kind, "target_world_m": list(target), "clicked": click is not None})
            if click is None:
                trials.append(Trial(aim_base, None))
                if v.visible:
                    misses[kind] += 1
                    trials_vis.append(Trial(aim_base, None))
                print(f"  {i + 1:3d} {kind:5s} {np.round(target, 2)}: no click{'' if v.visible else ' (not visible)'}",
                      flush=True) if args.verbose else None
                continue
            trials.append(Trial(aim_base, click.point_m, latency))
            err = float(np.linalg.norm(np.asarray(click.point_m) - aim_base))
            if v.visible:
                trials_vis.append(Trial(aim_base, click.point_m, latency))
                per_kind[kind].append(err)
            best = min((t for t in history if t.laser_spot_world_m is not None), key=lambda t: abs(t.header.stamp_s - click.header.stamp_s), default=None)
            if best is not None:
                to_spot.append(Trial(best.world_to_base(best.laser_spot_world_m), click.point_m))
            if args.verbose:
                print(f"  {i + 1:3d} {kind:5s} {np.round(target, 2)}: error {err * 100:.1f} cm, {latency:.1f} s"
                      f"{'' if v.visible else ' (not visible)'}", flush=True)
            await asyncio.sleep(0.3)  # let the head's last pair leave before the next aim
        # quiet window: listening, no laser; any click is a false click
        while clicks.get_nowait() is not None:
            pass
        t_start = (await clock.get(timeout=5)).sim_time_s
        bus.publish(k.interface_listen, ListenCmd(on=True, reason="bench quiet window"))
        await clock.wait_for(lambda c: c.sim_time_s >= t_start + args.quiet_s, args.quiet_s * 10 + 30)
        false_clicks = 0
        while clicks.get_nowait() is not None:
            false_clicks += 1
    out = summarize(trials, false_clicks)
    vis_sum = summarize(trials_vis)
    spot_sum = summarize(to_spot)
    out.update({
        # the error over the visible points, against the aimed point (the extrinsic error as configured)
        "error_p50_m": vis_sum["error_p50_m"], "error_p90_m": vis_sum["error_p90_m"], "error_mean_m": vis_sum["error_mean_m"],
        "error_all_p50_m": out["error_p50_m"],
        "error_to_spot_p50_m": spot_sum["error_p50_m"], "error_to_spot_p90_m": spot_sum["error_p90_m"],
        "visible": len(trials_vis), "detected_visible": vis_sum["detected"],
        "detection_rate_visible": vis_sum["detection_rate"],
        "not_visible": not_visible,
        "extrinsic_error": args.extrinsic_error == "on",
        "stereo": "legacy (single frame, first pair)" if args.legacy_stereo else "dwell (temporal cue, median)",
        "targets": {"error_p50_m_max": TARGET_P50_M, "paper_mean_error_m": PAPER_MEAN_M,
                    "detection_rate_visible_min": TARGET_DETECTION_VISIBLE},
        "meets_target": bool(vis_sum["error_p50_m"] is not None and vis_sum["error_p50_m"] <= TARGET_P50_M
                             and vis_sum["detection_rate"] >= TARGET_DETECTION_VISIBLE),
        "by_surface": {kind: {"detected": len(v), "misses": misses[kind],
                              "error_p50_m": float(np.median(v)) if v else None} for kind, v in per_kind.items()},
        "quiet_window_s": args.quiet_s,
        "msaa_samples": args.msaa_samples,
        "scenario": "person_and_wall",
        "seed": args.seed,
    })
    return out


def run(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="elle bench interface")
    p.add_argument("--points", type=int, default=30)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--timeout-s", type=float, default=15.0, help="wall seconds to wait for each click")
    p.add_argument("--quiet-s", type=float, default=60.0, help="sim seconds with the laser off, for false clicks")
    p.add_argument("--extrinsic-error", choices=("on", "off"), default="on",
                   help="the sim's camera calibration error (on: the default sim; off: poses exact but for the encoders)")
    p.add_argument("--legacy-stereo", action="store_true",
                   help="the stereo stage before issue 9: single-frame candidates, the first pair's point")
    p.add_argument("--msaa-samples", type=int, default=None,
                   help="every sim camera's anti-aliasing samples (default: the sim's, sim.engine.cameras.msaa_samples)")
    p.add_argument("--verbose", action="store_true")
    return asyncio.run(_measure(p.parse_args(argv)))


def report(r: dict) -> str:
    def cm(v):
        return "-" if v is None else f"{v * 100:.1f} cm"

    lines = [f"laser clicks on person_and_wall: {r['detected_visible']}/{r['visible']} visible points detected "
             f"({r['detection_rate_visible']:.0%}, target >= {TARGET_DETECTION_VISIBLE:.0%}); {len(r['not_visible'])} points no camera "
             f"could see; {r['detected']}/{r['trials']} overall; {r['false_clicks']} false clicks in {r['quiet_window_s']:.0f} s "
             f"without the laser",
             f"3D error to the aimed point p50 {cm(r['error_p50_m'])}, p90 {cm(r['error_p90_m'])}, mean {cm(r['error_mean_m'])} "
             f"(extrinsic error {'on' if r['extrinsic_error'] else 'off'}; target p50 <= {TARGET_P50_M * 100:.0f} cm; "
             f"the paper's interface ~{PAPER_MEAN_M * 100:.0f} cm); to the spot at the click's instant p50 "
             f"{cm(r['error_to_spot_p50_m'])}; stereo {r['stereo']}",
             f"latency laser-on -> click p50 {r['latency_p50_s'] or float('nan'):.2f} s, p90 {r['latency_p90_s'] or float('nan'):.2f} s"]
    for kind, v in r["by_surface"].items():
        lines.append(f"  {kind:5s}: {v['detected']} detected, {v['misses']} missed, p50 {cm(v['error_p50_m'])}")
    return "\n".join(lines)
