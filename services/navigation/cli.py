"""``elle nav ...``: the navigation service's behaviours from the command line, feedback printed
as it goes; Ctrl-C cancels the goal (and so stops the base).

    elle nav drive 1.0 0.0 --frame base            turn, drive straight, turn (001 sec 4.3)
    elle nav drive 0.5 0.2 --theta 1.57 --frame odom
    elle nav drive 0.3 0 --contact "dock to the table edge"   the safety screen off, reduced speed (logged)
    elle nav coarse 1.6 0.0 0.72                    Coarse Navigation toward a click in base (001 sec 4.3.1)
    elle nav medium 1.1 0.0 0.72                    Medium Navigation (001 sec 4.3.2)
    elle nav fine 0.7 0.0 0.72 --surface 0.715      Fine Navigation (001 sec 4.3.3); --place: the placement variant
    elle nav follow 1.5 0.3 0.0                     Follow_Laserpoint: the front just reaches the floor point (003 Fig. 8)
    elle nav back-away [--distance 0.4 --turn 180]  back away 40 cm, turn 180 deg (002 sec 4.5)
    elle nav approach-person 2.1 0.0 1.3            to 35 cm from the face, facing it (002 sec 4.5)
    elle nav align-wall 1.5 1.5 0.9                 perpendicular to the wall at the arm's reach (003 sec IV-A)
    elle nav dock 0.9 0 0.72                        zenither sweep (h1*, h2*), dock until the edge is 12 cm away (002 sec 4.3.1)
    elle nav approach2008 2.5 0.3 0.0               the potential field to within 1.0 m, then asks for a second click (002 sec 4.2)
    elle nav approach2008 0.6 0 0 --second-click    the laser-guided second step to 15 cm from the object (floor)
    elle nav approach2008 0.55 0 0.75 --second-click --surface 0.71 --edge 0.42 0 0.71   ... on a docked surface
    elle nav gate                                   the base-command gate: sources, stops
"""

from __future__ import annotations

import argparse
import asyncio
import math


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("nav", help="navigation behaviours (drive_to) and the base-command gate")
    ss = p.add_subparsers(dest="nav_command", required=True)
    d = ss.add_parser("drive", help="drive to a pose: turn, move straight ahead, turn (001 sec 4.3)")
    d.add_argument("x", type=float, help="m")
    d.add_argument("y", type=float, help="m")
    d.add_argument("--theta", type=float, default=None, help="final heading (rad) in the goal's frame")
    d.add_argument("--frame", choices=("base", "odom"), default="base")
    d.add_argument("--speed", type=float, default=None, help="cruise speed cap (m/s)")
    d.add_argument("--contact", default="", metavar="REASON",
                   help="permit contact for this goal: the safety screen is off (logged), the speed reduced")
    d.add_argument("--timeout", type=float, default=60.0, help="robot seconds")
    d.set_defaults(fn=_drive)
    c = ss.add_parser("coarse", help="Coarse Navigation toward a click: face it, scan, drive (001 sec 4.3.1)")
    c.add_argument("x", type=float, help="m")
    c.add_argument("y", type=float, help="m")
    c.add_argument("z", type=float, help="m")
    c.add_argument("--frame", choices=("base", "odom"), default="base")
    c.add_argument("--timeout", type=float, default=180.0, help="robot seconds")
    c.set_defaults(fn=_behaviour, behaviour="coarse")
    for name, what in (("medium", "Medium Navigation: edge scan, 40 cm from the front edge, face the click (001 sec 4.3.2)"),
                       ("fine", "Fine Navigation: grasp scan, the manipulator 17 cm from p_close (001 sec 4.3.3)")):
        b = ss.add_parser(name, help=what)
        b.add_argument("x", type=float, help="m")
        b.add_argument("y", type=float, help="m")
        b.add_argument("z", type=float, help="m")
        b.add_argument("--frame", choices=("base", "odom"), default="base")
        b.add_argument("--timeout", type=float, default=240.0, help="robot seconds")
        if name == "fine":
            b.add_argument("--surface", type=float, default=None, help="surface height (m), from Medium Navigation")
            b.add_argument("--place", action="store_true", help="the placement variant: approach the click")
        b.set_defaults(fn=_behaviour, behaviour=name)
    for name, what, point in (
            ("follow", "Follow_Laserpoint: drive so the front just reaches the floor point (003 Fig. 8)", "floor point"),
            ("approach-person", "to 35 cm from the face, facing it (002 sec 4.5)", "face"),
            ("align-wall", "face the wall perpendicular at the arm's reach (003 sec IV-A)", "wall click")):
        b = ss.add_parser(name, help=what)
        b.add_argument("x", type=float, help=f"m: the {point}")
        b.add_argument("y", type=float, help="m")
        b.add_argument("z", type=float, help="m")
        b.add_argument("--frame", choices=("base", "odom"), default="base")
        b.add_argument("--distance", type=float, default=None,
                       help="m: to the face (approach-person) or the wall (align-wall); default: config")
        b.add_argument("--timeout", type=float, default=180.0, help="robot seconds")
        b.set_defaults(fn=_behaviour, behaviour=name)
    for name, what in (("dock", "dock to a table edge: zenither sweep, the laser at h2* to 12 cm from the edge (002 sec 4.3.1)"),
                       ("approach2008", "the 2008 two-step approach: potential field to 1.0 m; --second-click: to 15 cm "
                                        "from the object (002 sec 4.2)")):
        b = ss.add_parser(name, help=what)
        b.add_argument("x", type=float, help="m: the click")
        b.add_argument("y", type=float, help="m")
        b.add_argument("z", type=float, help="m")
        b.add_argument("--frame", choices=("base", "odom"), default="base")
        if name == "approach2008":
            b.add_argument("--second-click", action="store_true", help="the second step (after the second click)")
            b.add_argument("--surface", type=float, default=None, help="m: a docked surface's h2* (the dock's result)")
            b.add_argument("--edge", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                           help="m: the docked edge's point (the dock's target), in --frame")
        b.add_argument("--timeout", type=float, default=180.0, help="robot seconds")
        b.set_defaults(fn=_behaviour, behaviour=name)
    b = ss.add_parser("back-away", help="back away and turn in place (002 sec 4.5)")
    b.add_argument("--distance", type=float, default=0.40, help="m backward (blind, slow)")
    b.add_argument("--turn", type=float, default=180.0, help="deg, then")
    b.add_argument("--timeout", type=float, default=60.0, help="robot seconds")
    b.set_defaults(fn=_behaviour, behaviour="back-away", x=0.0, y=0.0, z=0.0, frame="base")
    g = ss.add_parser("gate", help="print the base-command gate's status")
    g.set_defaults(fn=_gate)


def _drive(args) -> int:
    from schemas.navigation import DriveGoal
    from schemas.specs import NAV_DRIVE_TO
    from services.common.actions import ActionClient
    from services.common.client import with_bus

    goal = DriveGoal(x_m=args.x, y_m=args.y, theta_rad=args.theta, frame=args.frame, speed_mps=args.speed,
                     contact_permitted=bool(args.contact), contact_reason=args.contact)

    async def run(bus) -> int:
        client = ActionClient(bus, NAV_DRIVE_TO)
        try:
            async with client.goal(goal, timeout_s=args.timeout) as h:
                print(f"drive_to {h.goal_id}: ({args.x:.3f}, {args.y:.3f}"
                      f"{'' if args.theta is None else f', {args.theta:.3f} rad'}) in {args.frame}")
                res_task = asyncio.ensure_future(h.result())
                while not res_task.done():
                    fb_task = asyncio.ensure_future(h.feedback.get())
                    done, _ = await asyncio.wait({res_task, fb_task}, return_when=asyncio.FIRST_COMPLETED)
                    if fb_task in done:
                        fb = fb_task.result()
                        print(f"  {fb.phase:10s} pose ({fb.pose.x_m:+.3f}, {fb.pose.y_m:+.3f}, "
                              f"{math.degrees(fb.pose.theta_rad):+6.1f} deg)  {fb.distance_m:.3f} m to go  "
                              f"v {fb.linear_mps:+.2f} m/s  w {fb.angular_radps:+.2f} rad/s  screen: {fb.screen}")
                    else:
                        fb_task.cancel()
                res = res_task.result()
        finally:
            await client.close()
        r = res.result
        if r is not None:
            print(f"{res.state}: {r.outcome} at ({r.pose.x_m:+.3f}, {r.pose.y_m:+.3f}, "
                  f"{math.degrees(r.pose.theta_rad):+.1f} deg) in odom, {r.distance_to_goal_m:.3f} m from the goal, "
                  f"travelled {r.travelled_m:.3f} m{'' if not res.reason else ': ' + res.reason}")
        else:
            print(f"{res.state}: {res.reason}")
        return 0 if res.state == "succeeded" else 1

    return asyncio.run(with_bus(args, run))


def _behaviour(args) -> int:
    from schemas.navigation import (
        AlignWallGoal, Approach2008Goal, ApproachPersonGoal, BackAwayGoal, CoarseGoal, DockGoal, FineGoal, FollowGoal,
        MediumGoal,
    )
    from schemas.specs import (
        NAV_ALIGN_WALL, NAV_APPROACH_2008, NAV_APPROACH_PERSON, NAV_BACK_AWAY, NAV_COARSE, NAV_DOCK, NAV_FINE, NAV_FOLLOW,
        NAV_MEDIUM,
    )
    from services.common.actions import ActionClient
    from services.common.client import with_bus

    click = (args.x, args.y, args.z)
    spec, goal = {
        "coarse": lambda: (NAV_COARSE, CoarseGoal(click_m=click, frame=args.frame)),
        "medium": lambda: (NAV_MEDIUM, MediumGoal(click_m=click, frame=args.frame)),
        "fine": lambda: (NAV_FINE, FineGoal(click_m=click, frame=args.frame, surface_height_m=args.surface,
                                            place=args.place)),
        "follow": lambda: (NAV_FOLLOW, FollowGoal(point_m=click, frame=args.frame)),
        "approach-person": lambda: (NAV_APPROACH_PERSON, ApproachPersonGoal(face_m=click, frame=args.frame,
                                                                            distance_m=args.distance)),
        "align-wall": lambda: (NAV_ALIGN_WALL, AlignWallGoal(click_m=click, frame=args.frame, standoff_m=args.distance)),
        "dock": lambda: (NAV_DOCK, DockGoal(click_m=click, frame=args.frame)),
        "approach2008": lambda: (NAV_APPROACH_2008, Approach2008Goal(click_m=click, frame=args.frame,
                                                                     second_click=args.second_click,
                                                                     surface_height_m=args.surface,
                                                                     edge_m=None if args.edge is None else tuple(args.edge))),
        "back-away": lambda: (NAV_BACK_AWAY, BackAwayGoal(distance_m=args.distance, turn_rad=math.radians(args.turn))),
    }[args.behaviour]()

    async def run(bus) -> int:
        client = ActionClient(bus, spec)
        try:
            async with client.goal(goal, timeout_s=args.timeout) as h:
                if args.behaviour == "back-away":
                    print(f"back-away {h.goal_id}: {args.distance:.2f} m back, turn {args.turn:.0f} deg")
                else:
                    print(f"{args.behaviour} {h.goal_id}: ({args.x:.3f}, {args.y:.3f}, {args.z:.3f}) m in {args.frame}")
                res_task = asyncio.ensure_future(h.result())
                last = ""
                while not res_task.done():
                    fb_task = asyncio.ensure_future(h.feedback.get())
                    done, _ = await asyncio.wait({res_task, fb_task}, return_when=asyncio.FIRST_COMPLETED)
                    if fb_task not in done:
                        fb_task.cancel()
                        continue
                    fb = fb_task.result()
                    line = f"  {fb.phase:8s} {fb.text}"
                    if fb.drive is not None:
                        line += f"  [{fb.drive.phase} {fb.drive.distance_m:.3f} m to go, screen: {fb.drive.screen}]"
                    if line != last:
                        print(line)
                        last = line
                res = res_task.result()
        finally:
            await client.close()
        r = res.result
        if r is not None:
            fields = {k: v for k, v in r.model_dump().items() if k not in ("header", "drive", "outcome", "reason")}
            print(f"{res.state}: {r.outcome}{'' if not res.reason else ': ' + res.reason}")
            for k, v in fields.items():
                print(f"  {k}: {v}")
        else:
            print(f"{res.state}: {res.reason}")
        return 0 if res.state == "succeeded" else 1

    return asyncio.run(with_bus(args, run))


def _gate(args) -> int:
    from schemas.common import Empty
    from schemas.specs import BASE_GATE_STATUS
    from services.common.client import with_bus

    async def run(bus) -> int:
        st = await bus.ask(BASE_GATE_STATUS, Empty(), timeout=3.0)
        print(f"active: {st.active_source or '-'}  v {st.linear_mps:+.2f} m/s  w {st.angular_radps:+.2f} rad/s  "
              f"stopped: {st.stopped}  lease: {st.lease_held}  refused: {st.refused}")
        for r in st.reasons:
            print(f"  {r}")
        for s in st.sources:
            age = "-" if s.age_s is None else f"{s.age_s:.2f} s"
            print(f"  source {s.name:12s} prio {s.priority:4d}  fresh {s.fresh!s:5s}  age {age}")
        return 0

    return asyncio.run(with_bus(args, run))
