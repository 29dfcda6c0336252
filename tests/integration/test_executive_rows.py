"""Four rows of the behaviour table (003 Fig. 2, DESIGN sec 1) on the whole stack under the
supervisor, from clicks as `elle click` publishes them, each outcome checked against the sim's
truth (issue 12). One stack, one room (scenario ``clickable_rows``), the clicks in the order a user
would make them:

1. empty-handed, the bare floor ahead -> Follow_Laserpoint: the front of the footprint reaches the
   spot (003 Fig. 8);
2. the cell phone on the floor -> Grasp_On_Floor (Coarse, Fine, the 001 overhead grasp, back away
   and turn 180 deg): the phone is off the floor between both fingers;
3. holding it, the floor ahead -> Follow_Laserpoint, still holding;
4. holding it, the low table ahead -> Deliver_To_Table: the phone rests on the table top, out of
   the gripper.

The demo's test covers Grasp_On_Table and Deliver_To_Person; Reachout_And_Touch has its own.
The test plays the user: it aims its clicks from the truth (where the phone and the table are),
as a person looking at the room would; the robot only gets the click.
"""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from schemas.click import ClickRequest
from schemas.sim import Truth
from schemas.manipulation import GripperStatus
from services.common.bus import Fifo, Latest
from tests.helpers.stack import FullStack

FOOTPRINT_FRONT_M = 0.20     # half the 0.40 m footprint (services.common.robot)
TABLE_TOP_M = 0.57           # rect_table_5
TABLE_EDGE_X_M = -1.25       # its front edge in world (the scenario)


def _phone(w: Truth) -> np.ndarray:
    return np.asarray(next(o for o in w.objects if o.category == "cellphone").pose.position_m, float)


def _touching(w: Truth) -> set[str]:
    """The fingers in contact with the phone."""
    name = next(o for o in w.objects if o.category == "cellphone").name
    return {c.finger for c in w.gripper_contacts if c.body == name}


def _front(w: Truth) -> np.ndarray:
    r = w.robot
    return np.array([r.x_m + FOOTPRINT_FRONT_M * math.cos(r.theta_rad), r.y_m + FOOTPRINT_FRONT_M * math.sin(r.theta_rad)])


async def _row(st: FullStack, target_world, behaviour: str, timeout_s: float = 400.0):
    """Click the world point (aimed from the truth at that instant); answer the robot's requests
    for a second click (the two-step rule, 002 sec 4.2) by clicking it again from where it stands."""
    requests = st.bus.subscribe(st.bus.keys.click_request, ClickRequest, Fifo(8))

    async def answer() -> None:
        while True:
            req = await requests.get()
            w = await st.truth.get(timeout=10)
            st.click(tuple(float(v) for v in w.world_to_base(target_world)), request_id=req.id)
            print(f"    (second click asked: {req.reason})")

    w = await st.truth.get(timeout=10)
    c = st.click(tuple(float(v) for v in w.world_to_base(target_world)))
    answering = asyncio.ensure_future(answer())
    try:
        out = await st.outcome(timeout_s)
    finally:
        answering.cancel()
        requests.close()
    print(f"{behaviour}: {out.outcome} in {out.duration_s:.0f} s robot: {out.reason}")
    for s in out.steps:
        print(f"    {s.started_s:7.1f} s  {s.name:28s} {s.outcome} {s.detail}")
    assert out.click_id == c.id, out
    assert out.behaviour == behaviour and out.outcome == "succeeded", (out, st.output()[-4000:])
    return out


@pytest.mark.timeout(900)
async def test_follow_grasp_on_floor_follow_holding_and_deliver_to_table(tmp_path):
    async with FullStack(tmp_path, "clickable_rows") as st:
        await st.ready()
        # the gripper's state as the robot senses it, printed on change (what a failure is read against)
        last = {"state": ""}

        def on_gripper(g: GripperStatus) -> None:
            if g.state != last["state"]:
                last["state"] = g.state
                print(f"    [{g.header.stamp_s:7.1f} s] gripper {g.state} ({g.left_force_n:.1f} / {g.right_force_n:.1f} N, "
                      f"{100 * g.aperture_m:.1f} cm) {g.reason}")

        st.bus.subscribe(st.bus.keys.service("manipulation", "gripper"), GripperStatus, Latest(), on_gripper)
        w0 = await st.truth.get(timeout=10)

        # 1. Follow_Laserpoint, empty-handed: a bare floor spot 0.45 m ahead, off the phone's line
        spot_w = np.array([w0.robot.x_m + 0.45, w0.robot.y_m + 0.30, 0.0])
        await _row(st, spot_w, "Follow_Laserpoint")
        w1 = await st.truth.get(timeout=10)
        err = float(np.linalg.norm(_front(w1) - spot_w[:2]))
        print(f"row 1: the footprint's front {100 * err:.1f} cm from the spot")
        assert err < 0.08, f"the front stopped {err:.2f} m from the floor spot"

        # 2. Grasp_On_Floor: the phone
        phone_w = _phone(w1)
        await _row(st, (phone_w[0], phone_w[1], 0.01), "Grasp_On_Floor")
        t = st.bus.clock.now()
        w2 = await st.truth.wait_for(lambda w: w.header.stamp_s > t + 1.0, 20)
        held = _touching(w2)
        print(f"row 2: the phone {100 * _phone(w2)[2]:.0f} cm up, touched by {sorted(held)}")
        assert _phone(w2)[2] > 0.05 and held == {"left", "right"}, (w2.gripper_contacts, _phone(w2))
        where = w2.world_to_base((phone_w[0], phone_w[1], 0.0))
        assert where[0] < -0.3 and abs(where[1]) < 0.25, f"backed away and turned about (002 sec 4.5): the phone's spot at {where} in base"

        # 3. Follow_Laserpoint, holding: the floor 0.5 m ahead of the front, toward the table
        spot_w = np.array([*(_front(w2) + 0.5 * np.array([math.cos(w2.robot.theta_rad), math.sin(w2.robot.theta_rad)])), 0.0])
        out = await _row(st, spot_w, "Follow_Laserpoint")
        assert out.robot_state_after == "Object_In_Gripper"
        w3 = await st.truth.get(timeout=10)
        err = float(np.linalg.norm(_front(w3) - spot_w[:2]))
        held = _touching(w3)
        print(f"row 3: the front {100 * err:.1f} cm from the spot, still held by {sorted(held)}")
        assert err < 0.08 and held == {"left", "right"}

        # 4. Deliver_To_Table: a spot on the low table 12 cm behind its edge
        goal_w = np.array([TABLE_EDGE_X_M - 0.12, float(np.clip(w3.robot.y_m, -0.4, 0.4)), TABLE_TOP_M])  # on the 1.2 m wide top
        out = await _row(st, goal_w, "Deliver_To_Table")
        assert out.robot_state_after == "Free_To_Grasp"
        t = st.bus.clock.now()
        w4 = await st.truth.wait_for(lambda w: w.header.stamp_s > t + 1.0, 20)
        p = _phone(w4)
        touching = _touching(w4)
        print(f"row 4: the phone at {np.round(p, 3).tolist()}, {100 * np.linalg.norm(p[:2] - goal_w[:2]):.1f} cm "
              f"from the clicked spot, gripper contacts {len(touching)}")
        assert abs(p[2] - TABLE_TOP_M) < 0.03 and p[0] < TABLE_EDGE_X_M, f"the phone is not on the table: {p}"
        assert not touching, "released"
