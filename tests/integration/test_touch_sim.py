"""Reachout_And_Touch from a click (issue 12, 003 sec IV-A and Fig. 9), the whole stack: an
empty-handed robot, a click on a Post-it on a wall (above 0.3 m, as `elle click` publishes it);
the executive's cascade classifies the wall (Coarse Navigation, zenither sweep, the table-vs-wall
classifier), navigation lines the robot up with the wall, manipulation reaches out and touches,
the arm is stowed. Refereed from the sim's truth: a fingertip touched the wall within the Post-it
(003 Fig. 9: success = touching the 7.7 cm square), the behaviour succeeded, and the arm is back,
off the wall."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.hw import ArmState
from schemas.sim import Truth
from services.common.bus import Fifo, Latest
from services.common.robot import RobotDescription
from services.sim.scenario import load as load_scenario
from tests.helpers.stack import FullStack

POSTIT_HALF_M = 0.038   # the 3 in Post-it (services/sim/model.py POSTIT_SIZE_M / 2)


def _postit(sc) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(the Post-it's centre in world, the wall's unit direction, its unit normal toward the robot)."""
    w = sc.walls[0]
    a, b = np.asarray(w.start_m, float), np.asarray(w.end_m, float)
    u = (b - a) / np.linalg.norm(b - a)
    n = np.array([-u[1], u[0]])  # the front is on the left of start -> end
    s, z = w.targets_m[0]
    return np.array([*(a + s * u), z]), u, n


@pytest.mark.timeout(300)
async def test_a_click_on_a_wall_touches_it_where_it_was_clicked(tmp_path):
    sc = load_scenario("touch_wall")
    target, u, n = _postit(sc)
    assert sc.robot.x_m == 0 and sc.robot.y_m == 0 and sc.robot.yaw_deg == 0  # world = base at the start
    async with FullStack(tmp_path, "touch_wall") as st:
        ready = await st.ready()
        assert ready.robot_state == "Free_To_Grasp", ready
        bus = st.bus
        touches: list[tuple[float, np.ndarray, float]] = []

        def on_truth(t: Truth) -> None:
            for c in t.gripper_contacts:
                if c.body.startswith("wall") and c.position_m is not None:
                    touches.append((t.header.stamp_s, np.asarray(c.position_m, float), c.normal_force_n))

        bus.subscribe(bus.keys.sim_truth("state"), Truth, Fifo(256), on_truth)
        arm = bus.subscribe(bus.keys.arm_state, ArmState, Latest())
        c = st.click(tuple(float(v) for v in target))   # as `elle click` does, in base
        out = await st.outcome(240)
        assert out.click_id == c.id, out
        assert out.behaviour == "Reachout_And_Touch", out
        assert out.outcome == "succeeded", (out.reason, [(s.name, s.outcome, s.detail) for s in out.steps],
                                            st.output()[-3000:])
        # the referee: the fingertips touched the wall (pressed, not grazed), within the Post-it
        pressed = [(t, p) for t, p, f in touches if f > 0.5]
        assert pressed, f"truth: no finger touched the wall ({len(touches)} grazing contacts)"
        pts = np.array([p for _, p in pressed])
        d = pts - target
        along = np.abs(d[:, :2] @ u)
        up = np.abs(d[:, 2])
        off_face = np.abs(d[:, :2] @ n)
        print(f"touched at {np.round(pts.mean(axis=0), 3).tolist()} (Post-it {np.round(target, 3).tolist()}): "
              f"{100 * along.mean():.1f} cm along the wall, {100 * up.mean():.1f} cm in height; "
              f"{pressed[-1][0] - pressed[0][0]:.1f} s in contact; {out.duration_s:.0f} s robot time in all")
        assert np.all(off_face < 0.02), "a contact away from the wall's face"
        assert along.mean() < POSTIT_HALF_M and up.mean() < POSTIT_HALF_M, \
            f"touched {100 * along.mean():.1f} cm along / {100 * up.mean():.1f} cm up from the Post-it's centre"
        # ... then the arm retracted: off the wall and folded into its driving pose
        t_end = st.truth.latest.header.stamp_s
        later = await st.truth.wait_for(lambda w: w.header.stamp_s > t_end + 0.5, 10)
        assert not any(x.body.startswith("wall") for x in later.gripper_contacts), later.gripper_contacts
        q = np.asarray((await arm.get(timeout=5)).positions_rad, float)
        stow = np.asarray(RobotDescription.default().arm.q_home_rad, float)
        assert np.max(np.abs(q - stow)) < 0.05, f"the arm is not stowed: {np.round(q, 3).tolist()}"
        names = [s.name for s in out.steps]
        assert names.index("face the wall") < names.index("touch") < names.index("stow the arm"), names
        assert math.isfinite(out.duration_s)


MANIP_WALL_POINT = (0.71, 0.0, 0.9)   # the Post-it of scenario manip_wall (its wall's face at x 0.71 m, base = world)


@pytest.mark.timeout(120)
async def test_the_touch_action_presses_the_fingertips_on_the_wall_and_retracts(router, namespace):
    """The sim and manipulation alone, the robot where align_wall leaves it (manip_wall): the
    touch ends succeeded with the contact point it reports near the wall point; by truth both
    fingertips pressed on the wall there for most of the hold (no other contact), and none is
    left after the retract. Fails on the touch before the horizontal reach: it refused the point
    (the overhead pose cannot reach a wall at the alignment's standoff)."""
    from schemas.manipulation import TouchGoal
    from schemas.specs import MANIP_TOUCH
    from services.common.actions import ActionClient
    from services.common.clock import Clock
    from tests.harness import ServiceUnderTest

    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 2.0, "scenario": "manip_wall"},
                             env={"MUJOCO_GL": "egl"}, start_timeout_s=60), \
            ServiceUnderTest("manipulation", router, namespace) as manip:
        bus.clock = Clock(bus)
        samples: list[Truth] = []
        bus.subscribe(bus.keys.sim_truth("state"), Truth, Fifo(256), samples.append)
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        await truth.get(timeout=20)
        res = await ActionClient(bus, MANIP_TOUCH).run(TouchGoal(point_m=MANIP_WALL_POINT, normal_xy=(-1.0, 0.0)),
                                                       timeout_s=90)
        assert res.state == "succeeded", (res.reason, manip.read_output()[-3000:])
        r = res.result
        assert r.outcome == "succeeded" and r.step == "retract" and r.contact_m is not None
        assert np.linalg.norm(np.subtract(r.contact_m, MANIP_WALL_POINT)) < 0.02, r.contact_m
        assert r.contact_force_n >= 1.5
        walls = [(t.header.stamp_s, c) for t in samples for c in t.gripper_contacts if c.body.startswith("wall")]
        others = [c for t in samples for c in t.gripper_contacts if not c.body.startswith("wall")]
        assert not others, others
        pressed = [(ts, c) for ts, c in walls if c.normal_force_n > 0.5]
        assert {c.finger for _, c in pressed} == {"left", "right"}, walls
        err = [np.linalg.norm(np.subtract(c.position_m, MANIP_WALL_POINT)) for _, c in pressed]
        assert max(err) < POSTIT_HALF_M, err
        in_contact = {round(ts, 2) for ts, _ in pressed}
        assert len(in_contact) >= 5, f"pressed in only {len(in_contact)} truth samples (10 Hz) of the 1 s hold"
        t_done = bus.clock.now()
        later = await truth.wait_for(lambda w: w.header.stamp_s > t_done + 0.3, 10)
        assert not later.gripper_contacts, later.gripper_contacts
