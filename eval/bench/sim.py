"""``elle bench sim``: real-time factor of the engine with the laser streaming, and with a camera.

Measures, on the ``phone_on_table`` scenario (issue 3, Performance):

- ``step_us``: wall time per 2 ms physics step (controller included, no sensors);
- ``rtf_laser``: sim seconds per wall second with a laser line every 1/40 s (UTM-30LX rate);
- ``rtf_camera``: the same plus one camera (``--camera``, default omni) at its rate;
- ``render_ms``: wall time per rendered camera frame; ``laser_line_us`` per laser line;
- ``render_load``: the sim *service* at speed 1 while it renders (issue 14 item 5): the longest
  wall gap between two of its clock messages (``clock_gap_max_s``: a physics-loop stall; the
  clock is due every 10 ms) while 10 ``sim/snapshot`` queries arrive at once (cold: the first
  renderers are made then, unless ``--renderers-at-start``), and while four cameras stream
  (frames per second received each).

    MUJOCO_GL=egl python -m eval.bench.sim [--seconds 10] [--camera omni] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

from services.sim.world import SimWorld  # noqa: E402


def _run(w: SimWorld, seconds: float, laser_hz: float, camera: str | None, camera_hz: float) -> tuple[float, int, float, int]:
    """Advance ``seconds`` of sim time with the given sensor load; returns wall time and counters."""
    dt = w.m.opt.timestep
    t_end = w.time_s + seconds
    next_line = w.time_s + (1.0 / laser_hz if laser_hz > 0 else float("inf"))
    next_frame = w.time_s + (1.0 / camera_hz if camera else float("inf"))
    n_lines = n_frames = 0
    render_s = 0.0
    t0 = time.perf_counter()
    while w.time_s < t_end - dt / 2:
        w.set_base_cmd(0.2, 0.1)
        nxt = min(t_end, next_line, next_frame)
        w.step(max(1, round((nxt - w.time_s) / dt)))
        if w.time_s >= next_line - dt / 2:
            w.laser_line()
            n_lines += 1
            next_line += 1.0 / laser_hz
        if w.time_s >= next_frame - dt / 2:
            tr = time.perf_counter()
            w.render(camera)
            render_s += time.perf_counter() - tr
            n_frames += 1
            next_frame += 1.0 / camera_hz
    return time.perf_counter() - t0, n_lines, render_s, n_frames


def run(argv: list[str]) -> dict:
    ap = argparse.ArgumentParser(prog="elle bench sim", description="real-time factor of the MuJoCo engine")
    ap.add_argument("--seconds", type=float, default=10.0, help="sim seconds per measurement")
    ap.add_argument("--scenario", default="phone_on_table")
    ap.add_argument("--camera", default="omni")
    ap.add_argument("--laser-hz", type=float, default=40.0)
    ap.add_argument("--json", action="store_true", help="(handled by the cli; accepted here too)")
    ap.add_argument("--no-service", action="store_true", help="skip the measurement of the sim service over the bus")
    ap.add_argument("--render-only", action="store_true", help="only the sim service's render-load figures")
    ap.add_argument("--renderers-at-start", action="store_true", help="render load with the sim's renderers_at_start")
    a = ap.parse_args(argv)
    if a.render_only:
        return {"scenario": a.scenario, "render_load": _service_render_load(a.scenario, at_start=a.renderers_at_start)}
    w = SimWorld(a.scenario)
    w.step_for(0.5)                                       # settle, build renderers lazily below
    wall, *_ = _run(w, a.seconds, 0.0, None, 0.0)
    step_us = wall / (a.seconds / w.m.opt.timestep) * 1e6
    wall_l, n_lines, _, _ = _run(w, a.seconds, a.laser_hz, None, 0.0)
    t = time.perf_counter()
    for _ in range(100):
        w.laser_line()
    line_us = (time.perf_counter() - t) / 100 * 1e6
    w.render(a.camera)                                    # create the renderer outside the timing
    cam_hz = w.cameras.rates_hz[a.camera]
    wall_c, _, render_s, n_frames = _run(w, a.seconds, a.laser_hz, a.camera, cam_hz)
    w.close()
    return {
        "scenario": a.scenario,
        "sim_seconds": a.seconds,
        "step_us": round(step_us, 1),
        "laser_line_us": round(line_us, 1),
        "rtf_laser": round(a.seconds / wall_l, 2),
        "laser_lines": n_lines,
        "camera": a.camera,
        "camera_hz": cam_hz,
        "rtf_camera": round(a.seconds / wall_c, 2),
        "render_ms": round(render_s / max(n_frames, 1) * 1e3, 2),
        "camera_frames": n_frames,
        "target_rtf_laser": 20.0,
        **({} if a.no_service else _service_rtf(a.scenario, a.seconds)),
        **({} if a.no_service else {"render_load": _service_render_load(a.scenario, at_start=a.renderers_at_start)}),
    }


def _service_rtf(scenario: str, seconds: float) -> dict:
    """The sim *service* (its own process, speed "max") with a client subscribed to the laser:
    sim seconds per wall second, from its published clock. Everything it publishes costs here;
    unsubscribed sensors are neither computed nor sent (matching status)."""
    import asyncio

    from schemas.hw import LaserScan
    from schemas.sim import Clock
    from services.common.bus import Latest
    from services.common.local_stack import local_stack

    async def measure() -> dict:
        async with local_stack({"sim": {"speed": "max", "scenario": scenario}}) as bus:
            clock = bus.subscribe(bus.keys.sim_clock, Clock, Latest())
            laser = bus.subscribe(bus.keys.laser_scan, LaserScan, Latest())
            await laser.get(timeout=30)
            c0, t0 = await clock.get(timeout=10), time.monotonic()
            while clock.latest.sim_time_s - c0.sim_time_s < seconds:
                await asyncio.sleep(0.1)
            c1, t1 = clock.latest, time.monotonic()
            return {"rtf_service_laser": round((c1.sim_time_s - c0.sim_time_s) / (t1 - t0), 2), "laser_lines_received": laser.received}

    return asyncio.run(measure())


def _service_render_load(scenario: str, stream_s: float = 5.0, at_start: bool = False) -> dict:
    """The sim service at speed 1 under render load: physics-loop stalls (wall gaps between
    clock messages) and the sim time's pace during a burst of 10 snapshot queries, then during
    ``stream_s`` of four cameras streaming, with each camera's received frame rate."""
    import asyncio
    import shutil
    import tempfile

    from schemas.hw import Image
    from schemas.sim import Clock, SnapshotReply, SnapshotRequest
    from services.common.bus import Fifo, QueryError
    from services.common.local_stack import local_stack

    out = tempfile.mkdtemp(prefix="bench-sim-snap-")
    cams = ("omni", "stereo_left", "stereo_right", "hand")

    async def measure() -> dict:
        cfg = {"speed": 1.0, "scenario": scenario, "snapshot_dirs": [out], "renderers_at_start": at_start}
        async with local_stack({"sim": cfg}) as bus:
            ticks: list[tuple[float, float]] = []  # (wall, sim) of each clock message
            bus.subscribe(bus.keys.sim_clock, Clock, Fifo(100_000), lambda c: ticks.append((time.monotonic(), c.sim_time_s)))
            while len(ticks) < 50:
                await asyncio.sleep(0.05)

            def window(t0: float, t1: float) -> dict:
                tk = [x for x in ticks if t0 <= x[0] <= t1]
                gaps = [b[0] - a[0] for a, b in zip(tk, tk[1:])]
                pace = (tk[-1][1] - tk[0][1]) / max(tk[-1][0] - tk[0][0], 1e-9) if len(tk) > 1 else 0.0
                return {"clock_gap_max_s": round(max(gaps), 3) if gaps else None,
                        "clock_gap_p99_s": round(sorted(gaps)[int(0.99 * (len(gaps) - 1))], 3) if gaps else None,
                        "sim_pace": round(pace, 2)}

            async def snap():
                try:
                    return await bus.query(bus.keys.sim_snapshot, SnapshotRequest(out_dir=out), SnapshotReply, timeout=120)
                except QueryError as exc:
                    return exc.reason

            t0 = time.monotonic()
            results = await asyncio.gather(*(snap() for _ in range(10)))
            t1 = time.monotonic()
            await asyncio.sleep(0.3)
            burst = {"wall_s": round(t1 - t0, 2), "served": sum(isinstance(r, SnapshotReply) for r in results),
                     "refused": sum(isinstance(r, str) for r in results), **window(t0, t1)}
            t_idle = time.monotonic()
            await asyncio.sleep(2.0)
            idle = window(t_idle, time.monotonic())
            subs = {c: bus.subscribe(bus.keys.camera_image(c), Image, Fifo(4)) for c in cams}
            first = {c: await s.get(timeout=60) for c, s in subs.items()}  # every renderer exists
            n0 = {c: s.received for c, s in subs.items()}
            t2 = time.monotonic()
            await asyncio.sleep(stream_s)
            t3 = time.monotonic()
            n1 = {c: s.received for c, s in subs.items()}
            stream = {"camera_fps": {c: round((n1[c] - n0[c]) / (t3 - t2), 2) for c in cams},
                      "camera_hz_asked": 10.0, **window(t2, t3)}
            del first
            return {"renderers_at_start": at_start, "idle": idle, "snapshot_burst": burst, "cameras_streaming": stream}

    try:
        return asyncio.run(measure())
    finally:
        shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    import sys

    print(json.dumps(run(sys.argv[1:]), indent=2))
