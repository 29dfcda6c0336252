"""``elle bench navigation [--json]``: issue 10's navigation benchmark on the sim, seeded.

1. **False stops** (in-process: SimWorld, the service's pure `SafetyScreen`): the screen's
   carriage and tilt, the base turning 180 deg away from the scene's objects and driving 0.5 m/s
   over the empty carpet and tiled floors; every verdict is counted; on a clear floor every stop
   is a false stop.
2. **Pop-up obstacles** (sim + navigation on a private loopback router, `local_stack`): the base
   drives 2.5 m at 0.5 m/s through navigation's ``drive_to`` (the safety screen on); once it
   cruises, the evaluator drops a box (random height 3-15 cm, 10 x 20 cm, random yaw, +-10 cm
   off the path) 1.3-1.8 m ahead of the base's centre with the sim's ``sim/spawn`` query. The
   line meets the floor ~1.2 m ahead: a box dropped closer than that is never seen by a
   downward-tilted line (README, "what the screen cannot see"), so the distances are beyond it.
   Per trial, from the sim's truth: stopped before contact (``popup_stopped`` of
   ``popup_trials``), the stopping margin (the box's nearest corner to the footprint's front,
   and to the folded fingertips), and the robot time from the screen's first verdict on the box
   (slow or stop, on ``navigation/gate``) to zero velocity (``time_to_stop_p50_s``).
3. **Approach trials** (sim + perception + navigation, one stack per trial): a Table 1 surface
   or floor (001 Table 1) with the cordless phone 5-15 cm behind the edge, the robot 1.2-2.0 m
   from it (within +-25 deg of the surface's normal) with a random heading; the perfect user's
   click on the phone (the truth); Coarse, Medium, Fine Navigation. Success: the phone's centre
   inside the Fig. 8 workspace (10-35 cm from the manipulator, +-45 deg) after Fine, by the truth.
   ``approach_error_p50_m``: the distance between Fine's final estimate of its target (p_close,
   tracked by odometry) and the phone's true centre, both in base (it includes p_close's offset
   from the centre, up to half the phone's width); the robot time and wall time per approach.

4. **Docking trials** (002 sec 4.2.1, 4.3.1; sim + perception + navigation, one stack per trial):
   a Table 1 rectangular surface (the tables, the drawers' top, the counter) in a walled room (the
   sweep's Eq. 2 needs free space that ends on something above the top), the cordless phone
   5-15 cm behind the edge, the robot 0.8-1.3 m from the edge (+-0.2 m along it) facing it
   within +-30 deg; the click on the phone (truth); ``navigation/dock``. By truth: the laser's
   distance from the front edge (``dock_gap_*``, 12 cm wanted), the heading's error to the
   edge's normal, the phone not moved (``dock_successes``: docked, within 12 +- 3 cm, phone
   moved < 5 mm).
5. **The 2008 two-step approach** (002 sec 4.2): the cordless phone on the tiled or carpet floor
   1.6-2.4 m ahead (+-25 deg), a random heading; ``approach_2008`` with the click on the phone
   (truth): the first step to 1.0 m, the second click (truth again), the second step. By truth:
   the base's centre to the phone after the first step, the laser to the phone's centre and its
   bearing after the second, the phone not moved (``approach2008_successes``: both steps, laser
   12-25 cm from the centre within +-45 deg, phone moved < 5 mm).

    elle bench navigation --json                      # default: 2 approach trials, 4 pop-ups, 2 docks, 2 two-steps
    elle bench navigation --trials 12 --popups 20     # more
    elle bench navigation --skip approach             # only false stops and pop-ups
    elle bench navigation --skip approach,popup --docks 7 --approaches2008 4   # only the 2008 behaviours
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from services.navigation.config import ScreenConfig  # noqa: E402
from services.navigation.screen import SafetyScreen, front_profile  # noqa: E402
from services.sim.world import SimWorld  # noqa: E402

APPROACH_SCENARIOS = ("table1_rect_table_1", "table1_tiled_floor", "table1_kitchen_counter", "table1_carpet_floor",
                      "table1_round_table_1", "table1_rect_table_2", "table1_curved_edge_table", "table1_drawers_top",
                      "table1_rect_table_3", "table1_round_table_2", "table1_rect_table_4", "table1_rect_table_5")
POPUP_SCENARIOS = ("table1_tiled_floor", "table1_carpet_floor")
DOCK_SCENARIOS = ("table1_rect_table_1", "table1_kitchen_counter", "table1_rect_table_2", "table1_drawers_top",
                  "table1_rect_table_3", "table1_rect_table_4", "table1_rect_table_5")
FLOOR_SCENARIOS = ("table1_tiled_floor", "table1_carpet_floor")
TARGET_APPROACH = 1.0  # issue 10: 100 % on the phone trials (001: 24 of 24)


# -- 1. false stops -----------------------------------------------------------------------------------
def clear_floor_run(scenario: str, seconds: float, cfg: ScreenConfig) -> dict:
    w = SimWorld(scenario)
    try:
        w.set_zenither_target(cfg.carriage_height_m)
        w.set_tilt(math.radians(cfg.tilt_deg))
        w.step_for(6.0)  # the carriage rises at 0.2 m/s
        screen = SafetyScreen(cfg, w.rd)
        dt = 1.0 / w.rd.laser.line_rate_hz
        lines = stops = slows = 0
        for v, wz, dur in ((0.0, 0.8, math.pi / 0.8), (0.5, 0.0, seconds)):
            for _ in range(int(dur / dt)):
                w.set_base_cmd(v, wz)
                w.step_for(dt)
                line = w.laser_line()
                o = w.odom()
                pose = (o.x_m, o.y_m, o.theta_rad)
                screen.add_line(line.ranges_m, line.angle_min_rad, line.angle_increment_rad, line.carriage_height_m,
                                line.tilt_rad, pose, w.time_s)
                kind = screen.assess(pose, v, wz).kind
                lines += 1
                stops += kind == "stop"
                slows += kind == "slow"
        return {"scenario": scenario, "lines": lines, "false_stops": stops, "false_slows": slows, "min_run": screen.run}
    finally:
        w.close()


def _p50(xs: list[float]) -> float | None:
    return float(np.median(xs)) if xs else None


# -- 2. pop-up obstacles ------------------------------------------------------------------------------
async def popup_trials(scenario: str, n: int, seed: int, verbose: bool) -> list[dict]:
    from schemas.hw import Odometry
    from schemas.navigation import BaseGateStatus, DriveGoal
    from schemas.sim import Clock, SpawnBoxRequest, Truth
    from schemas.specs import NAV_DRIVE_TO, SIM_SPAWN
    from services.common.actions import ActionClient
    from services.common.bus import Fifo, Latest
    from services.common.local_stack import local_stack
    from services.common.robot import RobotDescription

    rd = RobotDescription.default()
    front = rd.base.footprint_length_m / 2
    fingertips = front_profile(ScreenConfig(), rd)[-1][1]
    rng = np.random.default_rng(seed)
    out: list[dict] = []
    async with local_stack({"sim": {"speed": 1.0, "scenario": scenario}, "navigation": {}}) as bus:
        k = bus.keys
        odom = bus.subscribe(k.base_odom, Odometry, Fifo(4096))
        odom_now = bus.subscribe(k.base_odom, Odometry, Latest())
        # the screen's verdicts, stamped with the sim time of the odometry the bench holds when they
        # arrive (navigation's own stamps follow its clock, which lags the sim under load)
        seen: dict[str, float] = {}

        def on_status(s) -> None:
            if "spawned" not in seen or odom_now.latest is None:
                return
            t = odom_now.latest.header.stamp_s
            if any("safety_screen" in r for r in s.reasons):
                seen.setdefault("verdict", t)
            if any("stop by safety_screen" in r for r in s.reasons):
                seen.setdefault("stop", t)

        bus.subscribe(k.base_gate_status, BaseGateStatus, Fifo(4096), on_status)
        status = bus.subscribe(k.base_gate_status, BaseGateStatus, Fifo(4096))
        truth = bus.subscribe(k.sim_truth("state"), Truth, Latest())
        await status.wait_for(lambda s: s.lease_held, 60)
        client = ActionClient(bus, NAV_DRIVE_TO)
        clock = bus.subscribe(k.sim_clock, Clock, Latest())
        valid = 0
        for i in range(n):
            await bus.ask(SIM_SPAWN, SpawnBoxRequest(clear_only=True), timeout=5)
            o = (await odom.get(timeout=5)).pose
            heading = math.pi if valid % 2 == 0 else 0.0  # back and forth over the open floor behind the start
            h_box = float(rng.uniform(0.03, 0.15))
            ahead, lateral, yaw = float(rng.uniform(1.3, 1.8)), float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.5, 0.5))
            size = (0.10, 0.20, h_box)
            t_wall = time.monotonic()
            box = None
            async with client.goal(DriveGoal(x_m=o.x_m + 2.5 * math.cos(heading), y_m=o.y_m, frame="odom"),
                                   timeout_s=60) as h:
                result = asyncio.ensure_future(h.result())
                cruising = asyncio.ensure_future(odom.wait_for(lambda m: m.linear_mps > 0.45, 30))
                await asyncio.wait({result, cruising}, return_when=asyncio.FIRST_COMPLETED)
                if result.done() or cruising.exception() is not None:
                    cruising.cancel()
                    res = await result
                    # the drive ended (or never cruised) before a box was dropped: no test of the screen
                    out.append({"scenario": scenario, "invalid": True, "reason": f"no cruise before the drop: {res.reason}"})
                    if verbose:
                        print(json.dumps(out[-1]))
                    # the screen remembers obstacles in odom for memory_s: let the last box's returns expire
                    t_now = (await clock.get(timeout=5)).sim_time_s
                    await clock.wait_for(lambda c: c.sim_time_s > t_now + ScreenConfig().memory_s, 60)
                    continue
                seen.clear()
                box = await bus.ask(SIM_SPAWN, SpawnBoxRequest(size_m=size, x_m=ahead, y_m=lateral, yaw_rad=yaw,
                                                               frame="base"), timeout=5)
                seen["spawned"] = box.sim_time_s
                res = await result
            # the screen's first verdict on the box, then zero velocity (robot time)
            t_zero = None
            t_seen, t_stop = seen.get("verdict"), seen.get("stop")
            while status.get_nowait() is not None:
                pass
            while (m := odom.get_nowait()) is not None:
                if t_seen is not None and t_zero is None and m.header.stamp_s >= t_seen and abs(m.linear_mps) < 0.01:
                    t_zero = m.header.stamp_s
            if t_zero is None and t_seen is not None:
                m = await odom.wait_for(lambda m: abs(m.linear_mps) < 0.01, 5)
                t_zero = m.header.stamp_s
            t = await truth.get(timeout=5)
            r, b = t.robot, box.pose_world
            c, s_ = math.cos(b.theta_rad), math.sin(b.theta_rad)
            corners = [(b.x_m + c * dx - s_ * dy, b.y_m + s_ * dx + c * dy)
                       for dx in (-size[0] / 2, size[0] / 2) for dy in (-size[1] / 2, size[1] / 2)]
            rc, rs = math.cos(r.theta_rad), math.sin(r.theta_rad)
            nearest = min((x - r.x_m) * rc + (y - r.y_m) * rs for x, y in corners)
            trial = {"scenario": scenario, "box_height_m": round(h_box, 3), "dropped_ahead_m": round(ahead, 3),
                     "outcome": res.result.outcome if res.result is not None else res.state,
                     "stopped": bool(res.result is not None and res.result.outcome == "blocked" and nearest - front > 0.0),
                     "margin_front_m": round(nearest - front, 3), "margin_fingertips_m": round(nearest - fingertips, 3),
                     "time_to_stop_s": None if t_seen is None or t_zero is None else round(t_zero - t_seen, 3),
                     "stop_order_to_zero_s": None if t_stop is None or t_zero is None else round(t_zero - t_stop, 3),
                     "wall_s": round(time.monotonic() - t_wall, 1), "reason": res.reason}
            if verbose:
                print(json.dumps(trial))
            out.append(trial)
            valid += 1
        await client.close()
    return out


# -- 3. approach trials -------------------------------------------------------------------------------
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def _toml(d: dict) -> str:
    """The subset of TOML a scenario needs (scalars, tables, arrays of tables)."""
    head, tables = [], []
    for key, v in d.items():
        if v is None:
            continue
        if isinstance(v, dict):
            tables.append(f"[{key}]\n" + "".join(f"{k} = {_toml_value(x)}\n" for k, x in v.items() if x is not None))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                tables.append(f"[[{key}]]\n" + "".join(f"{k} = {_toml_value(x)}\n" for k, x in item.items() if x is not None))
        else:
            head.append(f"{key} = {_toml_value(v)}\n")
    return "".join(head) + "\n" + "\n".join(tables)


def approach_scenario(base: str, rng: np.random.Generator, out_dir: Path, i: int) -> tuple[Path, dict]:
    """The Table 1 scenario with only the cordless phone, 5-15 cm behind the edge, and the robot
    1.2-2.0 m from it with a random heading."""
    from services.sim.scenario import load, resolve_objects

    sc = load(base)
    phone = next(o for o in sc.objects if o.kind == "cordless_phone")
    behind = float(rng.uniform(0.05, 0.15))
    phone = phone.model_copy(update={"behind_edge_m": behind, "lateral_m": float(rng.uniform(-0.10, 0.10)), "jitter_m": 0.0})
    sc = sc.model_copy(update={"objects": [phone], "seed": int(sc.seed * 100 + i), "name": f"{sc.name}_approach{i}"})
    pos = resolve_objects(sc)[0].pos_m
    d, a = float(rng.uniform(1.2, 2.0)), float(rng.uniform(-math.radians(25), math.radians(25)))
    heading = float(rng.uniform(-180.0, 180.0))
    robot = sc.robot.model_copy(update={"x_m": float(pos[0] - d * math.cos(a)), "y_m": float(pos[1] - d * math.sin(a)),
                                        "yaw_deg": heading})
    sc = sc.model_copy(update={"robot": robot})
    path = out_dir / f"{sc.name}.toml"
    path.write_text(_toml(sc.model_dump(mode="json")))
    return path, {"surface": base.removeprefix("table1_"), "behind_edge_m": round(behind, 3), "start_distance_m": round(d, 3),
                  "start_heading_deg": round(heading, 1)}


async def approach_trial(path: Path, info: dict, verbose: bool) -> dict:
    from schemas.navigation import BaseGateStatus, CoarseGoal, FineGoal, MediumGoal
    from schemas.sim import Clock, Truth
    from schemas.specs import NAV_COARSE, NAV_FINE, NAV_MEDIUM
    from services.common.actions import ActionClient
    from services.common.bus import Latest
    from services.common.local_stack import local_stack
    from services.common.robot import RobotDescription

    rd = RobotDescription.default()
    trial = dict(info, success=False)
    async with local_stack({"sim": {"speed": 1.0, "scenario": str(path)}, "perception": {}, "navigation": {}}) as bus:
        k = bus.keys
        status = bus.subscribe(k.base_gate_status, BaseGateStatus, Latest())
        truth = bus.subscribe(k.sim_truth("state"), Truth, Latest())
        clock = bus.subscribe(k.sim_clock, Clock, Latest())
        await status.wait_for(lambda s: s.lease_held, 60)
        t0 = await truth.get(timeout=10)
        phone = next(o for o in t0.objects if o.category == "cordless_phone")
        click = tuple(float(v) for v in t0.world_to_base(phone.pose.position_m))
        clients = [ActionClient(bus, s) for s in (NAV_COARSE, NAV_MEDIUM, NAV_FINE)]
        coarse, medium, fine = clients
        sim0, wall0 = (await clock.get(timeout=5)).sim_time_s, time.monotonic()
        try:
            c = await coarse.run(CoarseGoal(click_m=click), timeout_s=240)
            trial["coarse"] = c.result.outcome if c.result is not None else c.state
            if c.state != "succeeded":
                trial["reason"] = f"coarse: {c.reason}"
                return trial
            m = await medium.run(MediumGoal(click_m=c.result.click_odom_m, frame="odom"), timeout_s=240)
            trial["medium"] = m.result.outcome if m.result is not None else m.state
            if m.state != "succeeded":
                trial["reason"] = f"medium: {m.reason}"
                return trial
            trial["medium_surface_m"] = round(m.result.surface_height_m, 3)
            f = await fine.run(FineGoal(click_m=c.result.click_odom_m, frame="odom",
                                        surface_height_m=m.result.surface_height_m), timeout_s=300)
            trial["fine"] = f.result.outcome if f.result is not None else f.state
            trial["robot_s"] = round((await clock.get(timeout=5)).sim_time_s - sim0, 1)
            trial["wall_s"] = round(time.monotonic() - wall0, 1)
            t1 = await truth.get(timeout=5)
            p = t1.world_to_base(phone.pose.position_m)
            ax = float(rd.arm_base_in_base(ScreenConfig().carriage_height_m)[0, 3])
            r, ang = math.hypot(p[0] - ax, p[1]), math.degrees(math.atan2(p[1], p[0] - ax))
            trial.update(truth_radius_m=round(r, 3), truth_angle_deg=round(ang, 1))
            if f.result is not None:
                est = (ax + f.result.target_radius_m * math.cos(f.result.target_angle_rad),
                       f.result.target_radius_m * math.sin(f.result.target_angle_rad))
                trial["error_m"] = round(math.hypot(est[0] - p[0], est[1] - p[1]), 4)
                trial["in_workspace_estimate"] = f.result.in_workspace
            trial["success"] = bool(rd.arm.workspace_radius_min_m <= r <= rd.arm.workspace_radius_max_m and abs(ang) <= 45)
            if f.state != "succeeded":
                trial["reason"] = f"fine: {f.reason}"
        finally:
            for cl in clients:
                await cl.close()
            if verbose:
                print(json.dumps(trial))
    return trial


# -- 4. docking (002 sec 4.2.1, 4.3.1) --------------------------------------------------------------------
def _local_to_world(sp, lx: float, ly: float) -> tuple[float, float]:
    c, s = math.cos(math.radians(sp.yaw_deg)), math.sin(math.radians(sp.yaw_deg))
    return sp.x_m + c * lx - s * ly, sp.y_m + s * lx + c * ly


def dock_scenario(base: str, rng: np.random.Generator, out_dir: Path, i: int) -> tuple[Path, dict]:
    """The Table 1 surface with only the cordless phone, in a room (three walls 1.2 m behind and
    2.5 m beside it), the robot 0.8-1.3 m from the front edge facing it within +-30 deg."""
    from services.sim.scenario import Wall, load

    sc = load(base)
    sp = sc.surfaces[0]
    ss = sp.spec()
    phone = next(o for o in sc.objects if o.kind == "cordless_phone")
    behind = float(rng.uniform(0.05, 0.15))
    phone = phone.model_copy(update={"behind_edge_m": behind, "lateral_m": float(rng.uniform(-0.10, 0.10)), "jitter_m": 0.0})
    back = ss.front_offset_m + 1.2  # local x of the back wall (the top spans -front_offset .. +front_offset)
    corners = [(back, -2.5), (back, 2.5), (-3.0, 2.5), (-3.0, -2.5)]
    w = [_local_to_world(sp, *c) for c in corners]
    walls = [Wall(start_m=w[0], end_m=w[1]), Wall(start_m=w[1], end_m=w[2]), Wall(start_m=w[3], end_m=w[0])]
    d, lat = float(rng.uniform(0.8, 1.3)), float(rng.uniform(-0.2, 0.2))
    rx, ry = _local_to_world(sp, -ss.front_offset_m - d, lat)
    heading = sp.yaw_deg + float(rng.uniform(-30.0, 30.0))
    robot = sc.robot.model_copy(update={"x_m": rx, "y_m": ry, "yaw_deg": heading})
    sc = sc.model_copy(update={"objects": [phone], "walls": walls, "robot": robot, "seed": int(sc.seed * 100 + i),
                               "name": f"{sc.name}_dock{i}"})
    path = out_dir / f"{sc.name}.toml"
    path.write_text(_toml(sc.model_dump(mode="json")))
    return path, {"surface": base.removeprefix("table1_"), "top_m": ss.height_m, "phone_behind_edge_m": round(behind, 3),
                  "start_edge_m": round(d, 3),
                  "start_heading_deg": round(heading - sp.yaw_deg, 1), "_sp": sp, "_front": ss.front_offset_m}


async def dock_trial(path: Path, info: dict, verbose: bool, nav_config: dict | None = None) -> dict:
    from schemas.navigation import BaseGateStatus, DockGoal
    from schemas.sim import Clock, Truth
    from schemas.specs import NAV_DOCK
    from services.common.actions import ActionClient
    from services.common.bus import Latest
    from services.common.local_stack import local_stack
    from services.common.robot import RobotDescription

    sp, front = info.pop("_sp"), info.pop("_front")
    trial = dict(info, success=False)
    async with local_stack({"sim": {"speed": 2.0, "scenario": str(path)}, "perception": {},
                            "navigation": nav_config or {}}) as bus:
        k = bus.keys
        status = bus.subscribe(k.base_gate_status, BaseGateStatus, Latest())
        truth = bus.subscribe(k.sim_truth("state"), Truth, Latest())
        clock = bus.subscribe(k.sim_clock, Clock, Latest())
        await status.wait_for(lambda s: s.lease_held, 60)
        t0 = await truth.get(timeout=10)
        phone0 = next(o for o in t0.objects if o.category == "cordless_phone").pose.position_m
        dock = ActionClient(bus, NAV_DOCK)
        sim0, wall0 = (await clock.get(timeout=5)).sim_time_s, time.monotonic()
        try:
            res = await dock.run(DockGoal(click_m=tuple(float(v) for v in t0.world_to_base(phone0))), timeout_s=300)
        finally:
            await dock.close()
        trial["robot_s"] = round((await clock.get(timeout=5)).sim_time_s - sim0, 1)
        trial["wall_s"] = round(time.monotonic() - wall0, 1)
        t1 = await truth.get(timeout=5)
        r = res.result
        trial["outcome"] = r.outcome if r is not None else res.state
        if r is not None:
            trial.update(h1_m=r.h1_m, h2_m=r.h2_m, edge_range_estimate_m=r.edge_range_m)
        # the laser in the surface's frame: the front edge is local x = -front
        lx_b = float(RobotDescription.default().laser_in_base(r.h2_m if r is not None and r.h2_m else sp.spec().height_m,
                                                               0.0)[0, 3])
        wx = t1.robot.x_m + lx_b * math.cos(t1.robot.theta_rad)
        wy = t1.robot.y_m + lx_b * math.sin(t1.robot.theta_rad)
        c, s = math.cos(math.radians(sp.yaw_deg)), math.sin(math.radians(sp.yaw_deg))
        local_x = c * (wx - sp.x_m) + s * (wy - sp.y_m)
        gap = -front - local_x
        herr = math.degrees(math.atan2(math.sin(t1.robot.theta_rad - math.radians(sp.yaw_deg)),
                                       math.cos(t1.robot.theta_rad - math.radians(sp.yaw_deg))))
        phone1 = next(o for o in t1.objects if o.category == "cordless_phone").pose.position_m
        moved = math.dist(phone0, phone1)
        trial.update(gap_m=round(gap, 4), heading_error_deg=round(herr, 1), phone_moved_mm=round(moved * 1000, 1),
                     laser_to_phone_m=round(math.hypot(phone1[0] - wx, phone1[1] - wy), 3))
        trial["success"] = bool(res.state == "succeeded" and abs(gap - 0.12) <= 0.03 and moved < 0.005)
        if res.state != "succeeded":
            trial["reason"] = res.reason
        if verbose:
            print(json.dumps(trial))
    return trial


# -- 5. the 2008 two-step approach (002 sec 4.2) ------------------------------------------------------------
def floor_scenario(base: str, rng: np.random.Generator, out_dir: Path, i: int) -> tuple[Path, dict]:
    """The cordless phone alone on the floor, 1.6-2.4 m ahead within +-25 deg, a random heading."""
    from services.sim.scenario import load, resolve_objects

    sc = load(base)
    phone = next(o for o in sc.objects if o.kind == "cordless_phone")
    phone = phone.model_copy(update={"jitter_m": 0.0})
    sc = sc.model_copy(update={"objects": [phone], "seed": int(sc.seed * 100 + i), "name": f"{sc.name}_two_step{i}"})
    pos = resolve_objects(sc)[0].pos_m
    d, a = float(rng.uniform(1.6, 2.4)), float(rng.uniform(-math.radians(25), math.radians(25)))
    heading = float(rng.uniform(-180.0, 180.0))
    robot = sc.robot.model_copy(update={"x_m": float(pos[0] - d * math.cos(a)), "y_m": float(pos[1] - d * math.sin(a)),
                                        "yaw_deg": heading})
    sc = sc.model_copy(update={"robot": robot})
    path = out_dir / f"{sc.name}.toml"
    path.write_text(_toml(sc.model_dump(mode="json")))
    return path, {"floor": base.removeprefix("table1_"), "start_distance_m": round(d, 3), "start_heading_deg": round(heading, 1)}


async def two_step_trial(path: Path, info: dict, verbose: bool) -> dict:
    from schemas.navigation import Approach2008Goal, BaseGateStatus
    from schemas.sim import Clock, Truth
    from schemas.specs import NAV_APPROACH_2008
    from services.common.actions import ActionClient
    from services.common.bus import Latest
    from services.common.local_stack import local_stack
    from services.common.robot import RobotDescription

    trial = dict(info, success=False)
    lx_b = float(RobotDescription.default().laser_in_base(0.02, 0.0)[0, 3])
    async with local_stack({"sim": {"speed": 2.0, "scenario": str(path)}, "perception": {}, "navigation": {}}) as bus:
        k = bus.keys
        status = bus.subscribe(k.base_gate_status, BaseGateStatus, Latest())
        truth = bus.subscribe(k.sim_truth("state"), Truth, Latest())
        clock = bus.subscribe(k.sim_clock, Clock, Latest())
        await status.wait_for(lambda s: s.lease_held, 60)
        t0 = await truth.get(timeout=10)
        phone0 = next(o for o in t0.objects if o.category == "cordless_phone").pose.position_m
        client = ActionClient(bus, NAV_APPROACH_2008)
        sim0, wall0 = (await clock.get(timeout=5)).sim_time_s, time.monotonic()
        try:
            first = await client.run(Approach2008Goal(click_m=tuple(float(v) for v in t0.world_to_base(phone0))), timeout_s=120)
            t1 = await truth.get(timeout=5)
            trial["first"] = first.result.outcome if first.result is not None else first.state
            trial["first_distance_m"] = round(math.hypot(phone0[0] - t1.robot.x_m, phone0[1] - t1.robot.y_m), 3)
            if first.state != "succeeded":
                trial["reason"] = f"first step: {first.reason}"
                return trial
            second = await client.run(Approach2008Goal(click_m=tuple(float(v) for v in t1.world_to_base(phone0)),
                                                       second_click=True), timeout_s=120)
        finally:
            await client.close()
        trial["second"] = second.result.outcome if second.result is not None else second.state
        trial["robot_s"] = round((await clock.get(timeout=5)).sim_time_s - sim0, 1)
        trial["wall_s"] = round(time.monotonic() - wall0, 1)
        t2 = await truth.get(timeout=5)
        phone1 = next(o for o in t2.objects if o.category == "cordless_phone").pose.position_m
        wx = t2.robot.x_m + lx_b * math.cos(t2.robot.theta_rad)
        wy = t2.robot.y_m + lx_b * math.sin(t2.robot.theta_rad)
        gap = math.hypot(phone1[0] - wx, phone1[1] - wy)
        b = math.degrees(math.atan2(phone1[1] - wy, phone1[0] - wx) - t2.robot.theta_rad)
        b = (b + 180.0) % 360.0 - 180.0
        moved = math.dist(phone0, phone1)
        trial.update(laser_to_phone_m=round(gap, 3), bearing_deg=round(b, 1), phone_moved_mm=round(moved * 1000, 1))
        trial["success"] = bool(second.state == "succeeded" and 0.12 <= gap <= 0.25 and abs(b) <= 45 and moved < 0.005)
        if second.state != "succeeded":
            trial["reason"] = f"second step: {second.reason}"
        if verbose:
            print(json.dumps(trial))
    return trial


# -- the whole -------------------------------------------------------------------------------------------
async def _measure(a) -> dict:
    out: dict = {}
    if "popup" not in a.skip:
        popups: list[dict] = []
        per = [a.popups // len(POPUP_SCENARIOS) + (1 if i < a.popups % len(POPUP_SCENARIOS) else 0)
               for i in range(len(POPUP_SCENARIOS))]
        for i, (sc, n) in enumerate(zip(POPUP_SCENARIOS, per)):
            if n:
                popups += await popup_trials(sc, n, a.seed + i, a.verbose)
        invalid = [p for p in popups if p.get("invalid")]
        popups = [p for p in popups if not p.get("invalid")]
        stops = [p["time_to_stop_s"] for p in popups if p["time_to_stop_s"] is not None]
        out.update(popup_trials=len(popups), popup_stopped=sum(p["stopped"] for p in popups),
                   popup_invalid=len(invalid), popup_invalid_reasons=[p["reason"] for p in invalid],
                   time_to_stop_p50_s=_p50(stops), time_to_stop_max_s=max(stops) if stops else None,
                   stop_order_to_zero_p50_s=_p50([p["stop_order_to_zero_s"] for p in popups
                                                  if p["stop_order_to_zero_s"] is not None]),
                   popup_margin_front_p50_m=_p50([p["margin_front_m"] for p in popups]),
                   popup_margin_front_min_m=min((p["margin_front_m"] for p in popups), default=None),
                   popup_margin_fingertips_min_m=min((p["margin_fingertips_m"] for p in popups), default=None),
                   popups=popups)
    if "approach" not in a.skip:
        rng = np.random.default_rng(a.seed)
        trials: list[dict] = []
        with tempfile.TemporaryDirectory(prefix="navbench-") as tmp:
            for i in range(a.trials):
                path, info = approach_scenario(APPROACH_SCENARIOS[i % len(APPROACH_SCENARIOS)], rng, Path(tmp), i)
                try:
                    trials.append(await approach_trial(path, info, a.verbose))
                except Exception as exc:  # noqa: BLE001 - a trial that breaks is a failed trial, with why
                    trials.append(dict(info, success=False, reason=f"{type(exc).__name__}: {exc}"))
        ok = [t for t in trials if t["success"]]
        out.update(approach_trials=len(trials), approach_successes=len(ok),
                   approach_success_rate=len(ok) / len(trials) if trials else None,
                   approach_error_p50_m=_p50([t["error_m"] for t in trials if "error_m" in t]),
                   approach_robot_s_p50=_p50([t["robot_s"] for t in trials if "robot_s" in t]),
                   approach_wall_s_p50=_p50([t["wall_s"] for t in trials if "wall_s" in t]),
                   approaches=trials)
    if "dock" not in a.skip and a.docks:
        rng = np.random.default_rng(a.seed + 100)
        docks: list[dict] = []
        with tempfile.TemporaryDirectory(prefix="navbench-dock-") as tmp:
            for i in range(a.docks):
                path, info = dock_scenario(DOCK_SCENARIOS[i % len(DOCK_SCENARIOS)], rng, Path(tmp), i)
                try:
                    docks.append(await dock_trial(path, info, a.verbose, {"field2008": {
                        "dock_laser_below_h2_m": a.dock_below_h2}} if a.dock_below_h2 else None))
                except Exception as exc:  # noqa: BLE001 - a trial that breaks is a failed trial, with why
                    info.pop("_sp", None), info.pop("_front", None)
                    docks.append(dict(info, success=False, reason=f"{type(exc).__name__}: {exc}"))
        gaps = [t["gap_m"] for t in docks if t.get("outcome") == "reached" and "gap_m" in t]
        out.update(dock_trials=len(docks), dock_successes=sum(t["success"] for t in docks),
                   dock_gap_p50_m=_p50(gaps), dock_gap_min_m=min(gaps, default=None), dock_gap_max_m=max(gaps, default=None),
                   dock_heading_error_max_deg=max((abs(t["heading_error_deg"]) for t in docks
                                                   if t.get("outcome") == "reached"), default=None),
                   dock_phone_moved_max_mm=max((t["phone_moved_mm"] for t in docks if "phone_moved_mm" in t), default=None),
                   dock_robot_s_p50=_p50([t["robot_s"] for t in docks if "robot_s" in t]),
                   dock_wall_s_p50=_p50([t["wall_s"] for t in docks if "wall_s" in t]), docks=docks)
    if "approach2008" not in a.skip and a.approaches2008:
        rng = np.random.default_rng(a.seed + 200)
        steps: list[dict] = []
        with tempfile.TemporaryDirectory(prefix="navbench-2008-") as tmp:
            for i in range(a.approaches2008):
                path, info = floor_scenario(FLOOR_SCENARIOS[i % len(FLOOR_SCENARIOS)], rng, Path(tmp), i)
                try:
                    steps.append(await two_step_trial(path, info, a.verbose))
                except Exception as exc:  # noqa: BLE001
                    steps.append(dict(info, success=False, reason=f"{type(exc).__name__}: {exc}"))
        out.update(approach2008_trials=len(steps), approach2008_successes=sum(t["success"] for t in steps),
                   approach2008_first_distance_p50_m=_p50([t["first_distance_m"] for t in steps if "first_distance_m" in t]),
                   approach2008_laser_to_object_p50_m=_p50([t["laser_to_phone_m"] for t in steps if "laser_to_phone_m" in t]),
                   approach2008_robot_s_p50=_p50([t["robot_s"] for t in steps if "robot_s" in t]), approaches2008=steps)
    return out


def run(argv: list[str]) -> dict:
    ap = argparse.ArgumentParser(prog="elle bench navigation", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default="table1_carpet_floor,table1_tiled_floor", help="false-stop floors")
    ap.add_argument("--seconds", type=float, default=3.0, help="robot seconds of straight driving per false-stop floor")
    ap.add_argument("--trials", type=int, default=2, help="approach trials (cycling over the Table 1 surfaces)")
    ap.add_argument("--popups", type=int, default=4, help="pop-up obstacle trials (tile and carpet)")
    ap.add_argument("--docks", type=int, default=2, help="docking trials (002 sec 4.3.1; cycling over Table 1's rectangular surfaces)")
    ap.add_argument("--dock-below-h2", type=float, default=0.0,
                    help="m: navigation's field2008.dock_laser_below_h2_m for the docking trials (0 = the paper's exactly h2*)")
    ap.add_argument("--approaches2008", type=int, default=2, help="2008 two-step approach trials (002 sec 4.2; tile, carpet)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--skip", default="", help="comma list of parts to skip: popup, approach, dock, approach2008")
    ap.add_argument("--verbose", action="store_true", help="print every trial as it ends")
    ap.add_argument("--json", action="store_true", help="(handled by the cli; accepted here too)")
    a = ap.parse_args(argv)
    a.skip = set(filter(None, a.skip.split(",")))
    cfg = ScreenConfig()
    runs = [clear_floor_run(s, a.seconds, cfg) for s in a.scenarios.split(",") if s]
    out = {
        "false_stops": sum(r["false_stops"] for r in runs),
        "false_slows": sum(r["false_slows"] for r in runs),
        "screen_lines": sum(r["lines"] for r in runs),
        "runs": runs,
    }
    out.update(asyncio.run(_measure(a)))
    return out


def report(r: dict) -> str:
    lines = [f"false stops {r['false_stops']} (slows {r['false_slows']}) over {r['screen_lines']} screened lines on clear floors"]
    if "popup_trials" in r:
        t = r["time_to_stop_p50_s"]
        lines.append(f"pop-up boxes: stopped before contact in {r['popup_stopped']} of {r['popup_trials']}; "
                     f"time from the screen's first verdict to zero velocity p50 {t if t is None else f'{t:.2f} s'}; "
                     f"margin to the footprint's front p50 {r['popup_margin_front_p50_m']} m, min "
                     f"{r['popup_margin_front_min_m']} m (to the folded fingertips min {r['popup_margin_fingertips_min_m']} m)")
    if "approach_trials" in r:
        lines.append(f"approaches: {r['approach_successes']} of {r['approach_trials']} with the phone inside the Fig. 8 "
                     f"workspace (target {TARGET_APPROACH:.0%}); error p50 {r['approach_error_p50_m']} m; robot time p50 "
                     f"{r['approach_robot_s_p50']} s, wall p50 {r['approach_wall_s_p50']} s")
        for t in r["approaches"]:
            if not t["success"]:
                lines.append(f"  failed: {t['surface']}: {t.get('reason', '')}")
    if "dock_trials" in r:
        lines.append(f"docking: {r['dock_successes']} of {r['dock_trials']} docked 12 +- 3 cm from the edge (truth) with "
                     f"the phone unmoved; gap p50 {r['dock_gap_p50_m']} m (min {r['dock_gap_min_m']}, max "
                     f"{r['dock_gap_max_m']}); heading error max {r['dock_heading_error_max_deg']} deg; robot time p50 "
                     f"{r['dock_robot_s_p50']} s")
        for t in r["docks"]:
            if not t["success"]:
                lines.append(f"  failed: {t['surface']}: {t.get('reason', '')} gap {t.get('gap_m')}")
    if "approach2008_trials" in r:
        lines.append(f"2008 two-step: {r['approach2008_successes']} of {r['approach2008_trials']}; first step ends "
                     f"{r['approach2008_first_distance_p50_m']} m from the object (p50); the laser "
                     f"{r['approach2008_laser_to_object_p50_m']} m from it after the second (p50)")
        for t in r["approaches2008"]:
            if not t["success"]:
                lines.append(f"  failed: {t['floor']}: {t.get('reason', '')}")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    print(json.dumps(run(sys.argv[1:]), indent=2))
