"""``elle manip ...``: the manipulation behaviours from the command line, feedback printed as it
goes; Ctrl-C cancels the goal (the arm is held where it is).

    elle manip grasp 0.50 0.05 0.715 --yaw 1.57 --surface 0.715   overhead grasp at a point (base), 001 sec 4.4.1
    elle manip place 0.50 -0.10 --surface 0.57                      lower until > 2 N, release, retreat (001 sec 4.5)
    elle manip stow                                                 the driving pose (keeps what it holds)
    elle manip deliver 0.9 -0.4 0.9 --release either --after 5      hold out to a person (003 sec IV-B)
    elle manip touch 0.6 0.0 0.9 --normal -1 0                      reach out and touch a wall point (003 sec IV-A)
    elle manip state                                                the gripper's state (holding / empty)
    elle manip calibrate                                            record the force plate's collision-free table
"""

from __future__ import annotations

import argparse
import asyncio


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("manip", help="manipulation behaviours (grasp, place, stow, deliver, touch) and the gripper state")
    ss = p.add_subparsers(dest="manip_command", required=True)
    g = ss.add_parser("grasp", help="the overhead grasp at a point in base (001 sec 4.4.1)")
    for a in ("x", "y", "z"):
        g.add_argument(a, type=float, help="m (base)")
    g.add_argument("--yaw", type=float, default=0.0, help="the fingers' closing axis yaw (rad, base)")
    g.add_argument("--surface", type=float, required=True, help="the surface's height (m)")
    g.add_argument("--rule", choices=("centroid", "raised_point"), default="centroid")
    g.add_argument("--method", choices=("overhead_2009", "eye_in_hand_2008"), default="overhead_2009",
                   help="001 sec 4.4.1's overhead grasp or 002 sec 4.4's eye-in-hand grasp")
    g.add_argument("--object-height", type=float, default=None, help="the object's height above the surface (m; the "
                   "eye-in-hand view is projected onto its top)")
    g.add_argument("--timeout", type=float, default=90.0, help="robot seconds")
    g.set_defaults(fn=_action, action="grasp")
    pl = ss.add_parser("place", help="place what the gripper holds at a point in base (001 sec 4.5)")
    pl.add_argument("x", type=float)
    pl.add_argument("y", type=float)
    pl.add_argument("--surface", type=float, required=True, help="the surface's height (m)")
    pl.add_argument("--timeout", type=float, default=90.0)
    pl.set_defaults(fn=_action, action="place")
    st = ss.add_parser("stow", help="fold the arm into its driving pose")
    st.add_argument("--timeout", type=float, default=90.0, help="robot seconds (a stow from a low place takes ~32 s)")
    st.set_defaults(fn=_action, action="stow")
    d = ss.add_parser("deliver", help="hold the object out toward a person (003 sec IV-B)")
    for a in ("x", "y", "z"):
        d.add_argument(a, type=float)
    d.add_argument("--release", choices=("timer", "pull", "either"), default="either")
    d.add_argument("--after", type=float, default=None, help="release after this many robot seconds")
    d.add_argument("--timeout", type=float, default=90.0)
    d.set_defaults(fn=_action, action="deliver")
    t = ss.add_parser("touch", help="reach out and touch a wall point along its normal (003 sec IV-A)")
    for a in ("x", "y", "z"):
        t.add_argument(a, type=float)
    t.add_argument("--normal", type=float, nargs=2, default=(-1.0, 0.0), help="the wall's normal (toward the robot)")
    t.add_argument("--timeout", type=float, default=60.0)
    t.set_defaults(fn=_action, action="touch")
    s = ss.add_parser("state", help="print the gripper's state")
    s.set_defaults(fn=_state)
    c = ss.add_parser("calibrate", help="record the force plate's collision-free wrenches (001 sec 4.6.3)")
    c.add_argument("--out", default=None, help="the table's path (default: config monitor.table_path)")
    c.add_argument("--radii", type=int, default=6)
    c.add_argument("--bearings", type=int, default=7)
    c.add_argument("--no-eye-in-hand", action="store_true", help="001's motions only, not 002's look poses")
    add_tour_args(c)
    c.set_defaults(fn=_calibrate)


def _goal(args):
    from schemas.manipulation import DeliverGoal, GraspGoal, PlaceGoal, StowGoal, TouchGoal
    from schemas.specs import MANIP_DELIVER, MANIP_GRASP, MANIP_PLACE, MANIP_STOW, MANIP_TOUCH

    a = args.action
    if a == "grasp":
        return MANIP_GRASP, GraspGoal(grasp_m=(args.x, args.y, args.z), finger_yaw_rad=args.yaw,
                                      surface_height_m=args.surface, rule=args.rule, method=args.method,
                                      object_height_m=args.object_height)
    if a == "place":
        return MANIP_PLACE, PlaceGoal(place_m=(args.x, args.y, args.surface), surface_height_m=args.surface)
    if a == "stow":
        return MANIP_STOW, StowGoal()
    if a == "deliver":
        return MANIP_DELIVER, DeliverGoal(target_m=(args.x, args.y, args.z), release=args.release,
                                          release_after_s=args.after)
    return MANIP_TOUCH, TouchGoal(point_m=(args.x, args.y, args.z), normal_xy=tuple(args.normal))


def _action(args) -> int:
    from services.common.actions import ActionClient
    from services.common.client import with_bus

    spec, goal = _goal(args)

    async def run(bus) -> int:
        client = ActionClient(bus, spec)
        try:
            async with client.goal(goal, timeout_s=args.timeout) as h:
                print(f"{args.action} {h.goal_id}")
                res_task = asyncio.ensure_future(h.result())
                while not res_task.done():
                    fb_task = asyncio.ensure_future(h.feedback.get())
                    done, _ = await asyncio.wait({res_task, fb_task}, return_when=asyncio.FIRST_COMPLETED)
                    if fb_task not in done:
                        fb_task.cancel()
                        continue
                    fb = fb_task.result()
                    print(f"  {fb.step:9s} {fb.text}  [fingers {fb.left_force_n:5.2f} / {fb.right_force_n:5.2f} N, "
                          f"aperture {100 * fb.aperture_m:4.1f} cm, carriage {fb.carriage_m:.3f} m]")
                res = res_task.result()
        finally:
            await client.close()
        r = res.result
        if r is not None:
            print(f"{res.state}: {r.outcome} at step {r.step or '-'}{'' if not r.reason else ': ' + r.reason}")
            for k, v in r.model_dump().items():
                if k not in ("header", "outcome", "reason", "step"):
                    print(f"  {k}: {v}")
        else:
            print(f"{res.state}: {res.reason}")
        return 0 if res.state == "succeeded" else 1

    return asyncio.run(with_bus(args, run))


def _state(args) -> int:
    from schemas.manipulation import GripperStatus
    from services.common.bus import Latest
    from services.common.client import with_bus

    async def run(bus) -> int:
        sub = bus.subscribe(bus.keys.service("manipulation", "gripper"), GripperStatus, Latest())
        try:
            st = await sub.get(timeout=3.0)
        except asyncio.TimeoutError:
            print("no gripper status within 3 s: is the manipulation service running?")
            return 1
        print(f"{st.state}: {st.reason}  (fingers {st.left_force_n:.2f} / {st.right_force_n:.2f} N, aperture "
              f"{100 * st.aperture_m:.1f} cm{', busy with ' + st.action if st.busy else ''})")
        return 0

    return asyncio.run(with_bus(args, run))


def add_tour_args(ap) -> None:
    """The place tour's options, shared by `elle manip calibrate` and ``main``."""
    ap.add_argument("--place-tour", type=int, default=3, metavar="N",
                    help="visits per grid point of the tour of joint moves between tops (the place's approach); 0: none")
    ap.add_argument("--place-tour-only", action="store_true", help="record the tour alone, not the grasps' motions")
    ap.add_argument("--append", action="store_true", help="add to the table at --out rather than replace it")
    ap.add_argument("--midpoints", action="store_true",
                    help="the grasps' motions at the points between the grid's (monitor.workspace_midpoints), e.g. "
                         "with --append --place-tour 0 --no-eye-in-hand")
    ap.add_argument("--eye-in-hand-only", action="store_true",
                    help="002's eye-in-hand grasp's motions at each point, not 001's (e.g. with --midpoints --append)")


def _calibrate(args) -> int:
    from services.common.client import with_bus
    from services.manipulation.calibrate import calibrate_and_report
    from services.manipulation.config import ManipulationConfig
    from services.manipulation.service import table_path

    cfg = ManipulationConfig()
    out = args.out or table_path(cfg)

    return asyncio.run(with_bus(args, lambda bus: calibrate_and_report(bus, cfg, out, args)))
