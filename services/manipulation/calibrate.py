"""The force plate's collision-free model (001 sec 4.6.3): a calibration run of collision-free
overhead motions over the grasp workspace, recording the plate's wrench against the arm's
configuration at sensor rate; the nearest-neighbour table goes to ``monitor.table_path``.

Run it with the space in front of the robot empty (the arm sweeps the whole workspace, from the
top of its reach down to 1 cm below the carriage's surface height):

    elle manip calibrate                        # on a running stack (the manipulation service idle)
    elle manip calibrate --radii 6 --bearings 7 --out services/manipulation/data/forceplate_table.json

For each bearing of the workspace (-45..45 deg) and each radius (10-35 cm) it moves from the
stowed pose (joint space, as the actions do) above the point, descends the grasp's 21 cm at the
grasp's 5 cm/s, rises half way (where a grasp's lift ends) and goes back to the stowed pose; each recorded wrench is the median
of the last 5 samples (100 Hz), stored when a joint moved 0.005 rad since the last one.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from services.common.robot import RobotDescription
from services.manipulation.arm import Abort, ArmIO, ArmSession, Snapshot
from services.manipulation.config import ManipulationConfig
from services.manipulation.kinematics import OutsideWorkspace, solve_overhead
from services.manipulation.monitor import ForcePlateTable, workspace_grid

log = logging.getLogger("elle.manip.calibrate")


async def calibrate(bus, clock, cfg: ManipulationConfig, out_path, *, n_radii: int = 6, n_bearings: int = 7,
                    speed_mps: float = 0.05, holder: str = "manip_calibrate", progress=print) -> ForcePlateTable:
    rd = RobotDescription.default()
    io = ArmIO(bus, clock, cfg, rd, log)
    await io.arm.wait_fresh(10.0)
    await io.plate.wait_fresh(10.0)
    await io.gripper.wait_fresh(10.0)
    await io.zen.wait_fresh(10.0)
    qs: list[np.ndarray] = []
    ws: list[np.ndarray] = []

    recent: list[np.ndarray] = []

    def record(s: Snapshot) -> None:
        recent.append(s.plate.copy())
        del recent[:-5]  # the median of the last 5 samples: the sensor's noise and servo jolts out
        if qs and np.max(np.abs(qs[-1][:4] - s.q_rad[:4])) < 0.005:
            return
        qs.append(s.q_rad.copy())
        ws.append(np.median(np.array(recent), axis=0))

    g, w = cfg.grasp, cfg.workspace
    skipped: list[str] = []
    t0 = time.monotonic()
    async with ArmSession(io, holder, ["arm", "gripper"], None) as sess:
        s = io.snapshot()
        carriage = s.carriage_m
        top = carriage + g.start_above_surface_m - w.laser_above_surface_m
        bottom = carriage - w.laser_above_surface_m - g.descend_below_surface_m
        ab = rd.arm_base_in_base(carriage)[:3, 3]
        sess.gripper_to(rd.gripper.max_aperture_m, g.close_effort_n)
        grid = workspace_grid(w.radius_min_m, w.radius_max_m, w.half_angle_deg, n_radii, n_bearings)
        for i, (r, a) in enumerate(grid):
            xy = (ab[0] + r * math.cos(a), ab[1] + r * math.sin(a))
            yaw = (a + math.pi / 2) % math.pi
            try:
                start = solve_overhead(xy, top, yaw, carriage, rd)
            except OutsideWorkspace as exc:
                progress(f"  skip r={r:.2f} m, {math.degrees(a):+.0f} deg: {exc.reason}")
                continue
            try:
                await sess.move_joints(start.q_rad, "calibrate", record=record)
                await sess.line(xy, bottom, yaw, speed_mps, "calibrate", record=record)
                await sess.line(xy, (top + bottom) / 2, yaw, speed_mps, "calibrate", record=record)
            except Abort as exc:  # a point the arm did not reach is left out (and said so)
                skipped.append(f"r={r:.2f} m, {math.degrees(a):+.0f} deg: {exc.reason}")
                progress(f"  skipped {skipped[-1]}")
            await sess.move_joints(cfg.motion.stow_q_rad, "calibrate", record=record)
            progress(f"  {i + 1}/{len(grid)}: r={r:.2f} m, {math.degrees(a):+.0f} deg, {len(qs)} configurations")
        await sess.move_joints(cfg.motion.stow_q_rad, "calibrate", record=record)
    table = ForcePlateTable(np.array(qs), np.array(ws), {
        "what": "collision-free force-plate wrenches over arm configurations (001 sec 4.6.3)",
        "carriage_m": round(carriage, 3), "n_radii": n_radii, "n_bearings": n_bearings, "speed_mps": speed_mps,
        "robot_time_s": round(clock.now(), 1), "skipped": skipped, "wall_s": round(time.monotonic() - t0, 1)})
    table.save(out_path)
    return table
