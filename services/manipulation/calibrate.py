"""The force plate's collision-free model (001 sec 4.6.3): a calibration run of collision-free
overhead motions over the grasp workspace, recording the plate's wrench against the arm's
configuration at sensor rate; the nearest-neighbour table goes to ``monitor.table_path``.

Run it with the space in front of the robot empty (the arm sweeps the whole workspace, from the
top of its reach down to 1 cm below the carriage's surface height):

    elle manip calibrate                        # on a running stack (the manipulation service idle)
    elle manip calibrate --radii 6 --bearings 7 --out services/manipulation/data/forceplate_table.json.gz

For each bearing of the workspace (-45..45 deg) and each radius (10-35 cm) it runs the actions'
own collision-free motions there (001 sec 4.6.3: "a large number of collision-free overhead
grasps covering the workspace"):

- **001's overhead grasp**: from the stowed pose (joint space, as the actions move) above the
  point, descend the grasp's 21 cm at the grasp's 5 cm/s, rise half way (where a grasp's lift
  ends), up to the top at the clearing speed (`_clear_above`: twice the lift's);
- **002's eye-in-hand grasp** (``eye_in_hand``, default on): from there to the look pose (the
  hand camera 30 cm above the surface over the point, `solve_camera_over`), at rest for the
  settle time, over to the overhead pose above the point at the camera's fingertip height (the
  align), descend to the bottom, rise by 002's 4 cm lift, up to the top at the clearing speed.
  The fingers' yaw alternates between across and along the bearing from one point to the next,
  so the camera's offset from the fingertips (which side the wrist sits on) is sampled both ways;
- back to the stowed pose.

Then (``place_visits``, default 3; added 2026-12-24) **the place's approach**: a place follows a
grasp elsewhere in the workspace, and its approach is a joint move from the top above where the
grasp lifted to the top above the place point (`behaviours.place`). Those moves pass through
configurations up to 0.26 rad from every vertical line above (0.11 rad p50 over random pairs of
workspace points), where a held object's place had its false alarms. The tour
(`monitor.place_tour`, seeded) visits every grid point's top ``place_visits`` times in a random
order, one joint move from each to the next, the finger yaw drawn per move. ``grasps=False``
records the tour alone and ``append_to`` adds it to an existing table (``--place-tour-only
--append``: how the committed table got its tour).

Each recorded wrench is the median of the last 5 ticks' samples (50 Hz), stored when a joint
moved 0.005 rad since the last one. A control tick longer than ``late_tick_factor`` periods
(robot time: a loaded machine, or the sim faster than real time) changes the streamed
set-point's slew speed in a step (or lets the set-point run out, and the servos stop and start
again): that jolt is not the motion's wrench, so the samples around it are dropped (the window
restarts) and counted in the table's ``meta``. Run it with the
sim at a speed the controller keeps up with (``--set sim.speed=2`` or less on a shared machine):
every dropped tick is a gap in the table.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np

from services.common.robot import RobotDescription
from services.manipulation.arm import Abort, ArmIO, ArmSession
from services.manipulation.config import ManipulationConfig
from services.manipulation.kinematics import OutsideWorkspace, fingertips_in_base, solve_camera_over, solve_overhead
from services.manipulation.monitor import TABLE_JOINTS, CalibrationRecorder, ForcePlateTable, place_tour, workspace_grid, workspace_midpoints

log = logging.getLogger("elle.manip.calibrate")


async def calibrate(bus, clock, cfg: ManipulationConfig, out_path, *, n_radii: int = 6, n_bearings: int = 7,
                    speed_mps: float = 0.05, eye_in_hand: bool = True, late_tick_factor: float = 2.5,
                    place_visits: int = 3, grasps: bool = True, midpoints: bool = False, overhead: bool = True, append_to: ForcePlateTable | None = None,
                    seed: int = 0, holder: str = "manip_calibrate", progress=print) -> ForcePlateTable:
    rd = RobotDescription.default()
    io = ArmIO(bus, clock, cfg, rd, log)
    await io.arm.wait_fresh(10.0)
    await io.plate.wait_fresh(10.0)
    await io.gripper.wait_fresh(10.0)
    await io.zen.wait_fresh(10.0)
    rec = CalibrationRecorder(late_tick_factor / cfg.motion.rate_hz)
    g, w, e = cfg.grasp, cfg.workspace, cfg.eye_in_hand
    clear_mps = 2 * g.lift_speed_mps   # behaviours._clear_above's speed
    skipped: list[str] = []
    t0, rt0 = time.monotonic(), clock.now()
    async with ArmSession(io, holder, ["arm", "gripper"], None) as sess:
        s = io.snapshot()
        carriage = s.carriage_m
        surface = carriage - w.laser_above_surface_m
        top = surface + g.start_above_surface_m
        bottom = surface - g.descend_below_surface_m
        ab = rd.arm_base_in_base(carriage)[:3, 3]
        sess.gripper_to(rd.gripper.max_aperture_m, g.close_effort_n)

        async def stow() -> None:
            rec.restart()
            await sess.move_joints(cfg.motion.stow_q_rad, "calibrate", record=rec)

        grid = (workspace_midpoints if midpoints else workspace_grid)(w.radius_min_m, w.radius_max_m, w.half_angle_deg,
                                                                      n_radii, n_bearings)
        for i, (r, a) in enumerate(grid if grasps else []):
            xy = (ab[0] + r * math.cos(a), ab[1] + r * math.sin(a))
            yaw = (a + math.pi / 2) % math.pi
            where = f"r={r:.2f} m, {math.degrees(a):+.0f} deg"
            try:
                start = solve_overhead(xy, top, yaw, carriage, rd)
            except OutsideWorkspace as exc:
                progress(f"  skip {where}: {exc.reason}")
                continue
            if overhead:   # False: the eye-in-hand grasp's motions alone (--eye-in-hand-only)
                try:   # 001 sec 4.4.1: approach, descend, lift, clear
                    rec.restart()
                    await sess.move_joints(start.q_rad, "calibrate", record=rec)
                    await sess.line(xy, bottom, yaw, speed_mps, "calibrate", record=rec)
                    await sess.line(xy, (top + bottom) / 2, yaw, speed_mps, "calibrate", record=rec)
                    await sess.line(xy, top, yaw, clear_mps, "calibrate", record=rec)
                except Abort as exc:  # a point the arm did not reach is left out (and said so)
                    skipped.append(f"{where}: {exc.reason}")
                    progress(f"  skipped {skipped[-1]}")
                    await stow()
            if eye_in_hand:
                eyaw = yaw if i % 2 == 0 else a % math.pi
                try:   # 002 sec 4.4: the look pose, the align, descend, lift 4 cm, clear
                    look = solve_camera_over(xy, surface + e.camera_above_surface_m, eyaw, carriage, rd)
                    tips_z = float(fingertips_in_base(look.q_rad, carriage, rd)[2])
                    above = solve_overhead(xy, tips_z, eyaw, carriage, rd)
                    rec.restart()
                    await sess.move_joints(look.q_rad, "calibrate", record=rec)
                    await sess.wait(e.settle_s, "calibrate")
                    rec.restart()
                    await sess.move_joints(above.q_rad, "calibrate", record=rec)
                    await sess.line(xy, bottom, eyaw, speed_mps, "calibrate", record=rec)
                    await sess.line(xy, surface + e.lift_m, eyaw, g.lift_speed_mps, "calibrate", record=rec)
                    await sess.line(xy, top, eyaw, clear_mps, "calibrate", record=rec)
                except (OutsideWorkspace, Abort) as exc:
                    skipped.append(f"{where} (eye-in-hand): {getattr(exc, 'reason', exc)}")
                    progress(f"  skipped {skipped[-1]}")
            await stow()
            progress(f"  {i + 1}/{len(grid)}: {where}, {len(rec.qs)} configurations, {rec.late_ticks} late ticks "
                     f"of {rec.ticks}")
        await stow()
        tour = place_tour(len(grid), place_visits, seed)
        rng = np.random.default_rng(seed + 1)
        n_before = len(rec.qs)
        rec.restart()
        for k, i in enumerate(tour):   # the place's approach: top above one point -> top above another
            r, a = grid[i]
            xy = (ab[0] + r * math.cos(a), ab[1] + r * math.sin(a))
            try:
                to = solve_overhead(xy, top, float(rng.uniform(0.0, math.pi)), carriage, rd)
                await sess.move_joints(to.q_rad, "calibrate", record=rec)
            except (OutsideWorkspace, Abort) as exc:
                skipped.append(f"place tour r={r:.2f} m, {math.degrees(a):+.0f} deg: {getattr(exc, 'reason', exc)}")
                progress(f"  skipped {skipped[-1]}")
                await stow()
                rec.restart()
            if (k + 1) % len(grid) == 0 or k + 1 == len(tour):
                progress(f"  place tour {k + 1}/{len(tour)}: {len(rec.qs) - n_before} configurations, {rec.late_ticks} "
                         f"late ticks of {rec.ticks}")
        await stow()
    meta = {
        "what": "collision-free force-plate wrenches over arm configurations (001 sec 4.6.3)",
        "carriage_m": round(carriage, 3), "n_radii": n_radii, "n_bearings": n_bearings, "speed_mps": speed_mps,
        "eye_in_hand": eye_in_hand and grasps, "grasps": grasps, "midpoints": midpoints, "overhead": overhead and grasps, "place_visits": place_visits, "seed": seed,
        "late_tick_s": round(rec.late_s, 4), "late_ticks": rec.late_ticks, "ticks": rec.ticks,
        "robot_time_s": round(clock.now() - rt0, 1), "skipped": skipped, "wall_s": round(time.monotonic() - t0, 1)}
    nj = TABLE_JOINTS
    qs, ws = np.array(rec.qs, float).reshape(-1, len(cfg.motion.stow_q_rad))[:, :nj], np.array(rec.ws, float).reshape(-1, 6)
    if append_to is not None:   # the runs one after the other, each run's meta kept
        runs = append_to.meta.get("runs") or [append_to.meta]
        meta = {"what": meta["what"], "runs": [*runs, meta]}
        qs, ws = np.vstack([append_to.q, qs]), np.vstack([append_to.w, ws])
    table = ForcePlateTable(qs, ws, meta)
    table.save(out_path)
    return table


async def calibrate_and_report(bus, cfg: ManipulationConfig, out_path, args) -> int:
    """Both entry points' run (`elle manip calibrate` on a running stack, ``main`` on a private one):
    the robot clock, the calibration with the command line's grid, and one line saying what it wrote."""
    from services.common.clock import Clock

    bus.clock = Clock(bus)
    before = ForcePlateTable.load(out_path) if args.append and Path(out_path).exists() else None
    table = await calibrate(bus, bus.clock, cfg, out_path, n_radii=args.radii, n_bearings=args.bearings,
                            eye_in_hand=not args.no_eye_in_hand, place_visits=args.place_tour,
                            grasps=not args.place_tour_only, midpoints=args.midpoints,
                            overhead=not args.eye_in_hand_only, append_to=before)
    last = (table.meta.get("runs") or [table.meta])[-1]
    added = len(table) - (len(before) if before is not None else 0)
    print(f"wrote {len(table)} collision-free configurations to {out_path} ({added} recorded now; {last['late_ticks']} "
          f"late control ticks of {last['ticks']} not recorded)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m services.manipulation.calibrate``: the calibration on a private stack of its own
    (the sim alone, scenario ``manip_calibrate``, at ``--sim-speed``), written to ``--out``
    (default: config ``monitor.table_path``). This is how the committed table was recorded."""
    import argparse
    import asyncio
    import os

    from services.common.local_stack import local_stack
    from services.manipulation.service import table_path

    ap = argparse.ArgumentParser(prog="python -m services.manipulation.calibrate", description=main.__doc__.splitlines()[0])
    ap.add_argument("--out", default=None)
    ap.add_argument("--radii", type=int, default=6)
    ap.add_argument("--bearings", type=int, default=7)
    ap.add_argument("--sim-speed", default="2", help="the sim's speed (a number or max); the controller must keep up")
    from services.manipulation.cli import add_tour_args

    add_tour_args(ap)
    ap.add_argument("--no-eye-in-hand", action="store_true", help="001's motions only (the table before 2026-12-21)")
    args = ap.parse_args(argv)
    cfg = ManipulationConfig()
    out = args.out or table_path(cfg)
    speed = args.sim_speed if args.sim_speed == "max" else float(args.sim_speed)

    async def run() -> int:
        async with local_stack({"sim": {"scenario": "manip_calibrate", "speed": speed}},
                               namespace=f"calibrate{os.getpid()}") as bus:
            return await calibrate_and_report(bus, cfg, out, args)

    return asyncio.run(run())


if __name__ == "__main__":
    raise SystemExit(main())
