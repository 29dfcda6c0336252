"""The sim service alone on a loopback bus: hardware keys at their rates, commands applied,
the base watchdog and estop, cameras only on demand, reset, bad payloads on every command key."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest
import zenoh

from schemas.common import Ack, Heartbeat
from schemas.hw import (
    ArmCmd, BaseCmdVel, EStop, EStopRelease, EStopState, GripperCmd, Image, LaserScan, Odometry, PanTiltCmd, TiltCmd, ZenitherCmd,
    ZenitherState,
)
from schemas.sim import Clock, ResetRequest
from schemas.hw import LeaseRequest
from schemas.specs import HW_LEASE
from services.common.bus import Fifo, Latest, QueryError
from services.common.clock import Clock as RobotClock
from services.common.lease import Lease, LeaseRefused
from tests.harness import ServiceUnderTest, bad_payload_sweep, heartbeat

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)


async def drive(bus, v: float, w: float, seconds: float, lease_id: str = "") -> int:
    """Send cmd_vel at 20 Hz (wall) for ``seconds``; returns how many were sent."""
    t_end = time.monotonic() + seconds
    n = 0
    while time.monotonic() < t_end:
        bus.publish(bus.keys.base_cmd_vel, BaseCmdVel(linear_mps=v, angular_radps=w, lease_id=lease_id))
        n += 1
        await asyncio.sleep(0.05)
    return n


async def test_sensors_cmd_vel_watchdog_estop(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("sim", router, namespace, config={"speed": 1.0}, **SIM):
        bus.clock = RobotClock(bus)
        lease = await Lease(bus, bus.clock, "test", ["base"]).acquire()
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        laser = bus.subscribe(bus.keys.laser_scan, LaserScan, Latest())
        clock = bus.subscribe(bus.keys.sim_clock, Clock, Latest())
        first = await odom.get(timeout=10)
        line = await laser.get(timeout=5)
        assert line.ranges_m.shape == (1081,) and abs(line.angle_increment_rad - np.radians(0.25)) < 1e-9
        assert (await clock.get(timeout=5)).sim_time_s > 0
        await drive(bus, 0.5, 0.0, 1.5, lease.id("base"))
        moving = await odom.get(timeout=2)
        assert moving.pose.x_m - first.pose.x_m > 0.3, "cmd_vel did not move odom"
        assert moving.linear_mps > 0.3
        # stop sending: the watchdog (0.25 s of sim time) stops the base
        stopped = await odom.wait_for(lambda o: abs(o.linear_mps) < 0.02, 3.0)
        x_stop = stopped.pose.x_m
        # and it stays stopped: an odometry sample 0.5 s of robot time later
        later = await odom.wait_for(lambda o: o.header.stamp_s >= stopped.header.stamp_s + 0.5, 5)
        assert abs(later.pose.x_m - x_stop) < 0.02
        # estop latches: commands are ignored until released
        estop = bus.subscribe(bus.keys.estop_state, EStopState, Latest())
        bus.publish(bus.keys.estop, EStop(engaged=True, reason="test"))
        await estop.wait_for(lambda s: s.engaged, 3)
        before = (await odom.get(timeout=2)).pose.x_m
        hbs = bus.subscribe(bus.keys.heartbeat("sim"), Heartbeat, Latest())
        prev = await hbs.get(timeout=3)
        hb0 = await hbs.wait_for(lambda h: h.uptime_s > prev.uptime_s, 3)  # stamped after the estop took hold
        sent = await drive(bus, 0.5, 0.0, 1.0, lease.id("base"))
        # first prove the sim took the commands in (its input count), then that it did not move
        await hbs.wait_for(lambda h: h.msgs_in >= hb0.msgs_in + sent, 5)
        t_cmds = (await clock.get(timeout=2)).sim_time_s
        after = await odom.wait_for(lambda o: o.header.stamp_s >= t_cmds, 5)
        assert abs(after.pose.x_m - before) < 0.02, "base moved under estop"
        bus.publish(bus.keys.estop_release, EStopRelease(operator="test"))
        await estop.wait_for(lambda s: not s.engaged, 3)
        await drive(bus, 0.5, 0.0, 1.0, lease.id("base"))
        assert (await odom.get(timeout=2)).pose.x_m - before > 0.2
        await lease.release()


async def test_one_owner_per_actuator(router, namespace):
    """A command without the actuator's lease is refused; a second service asking for a held
    lease gets a reason naming the holder; a lease that is not renewed lapses and the driver
    holds the actuator where it is."""
    async with router.bus(namespace) as bus, router.bus(namespace) as other, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0}, **SIM):
        bus.clock = RobotClock(bus)
        other.clock = RobotClock(other)
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        zen = bus.subscribe(bus.keys.zenither_state, ZenitherState, Latest())
        z0 = await zen.get(timeout=10)
        targets: list[float] = []
        bus.subscribe(bus.keys.zenither_state, ZenitherState, Latest(), lambda z: targets.append(round(z.target_m, 3)))
        async with Lease(bus, bus.clock, "manipulation", ["zenither"]) as mine:
            with pytest.raises(LeaseRefused, match="in use by manipulation"):
                await Lease(other, other.clock, "perception", ["zenither"]).acquire()
            # commands without the lease (none, or a made-up one) do nothing ...
            t_cmd = bus.clock.now()
            bus.publish(bus.keys.zenither_cmd, ZenitherCmd(height_m=0.5))
            bus.publish(bus.keys.zenither_cmd, ZenitherCmd(height_m=0.8, lease_id="forged"))
            await zen.wait_for(lambda z: z.header.stamp_s > t_cmd + 0.5, 10)  # states keep coming meanwhile
            # ... the holder's does; it was sent after them on the same session, so they were processed
            bus.publish(bus.keys.zenither_cmd, ZenitherCmd(height_m=0.45, lease_id=mine.id("zenither")))
            z = await zen.wait_for(lambda z: abs(z.height_m - 0.45) < 0.01 and not z.moving, 20)
            assert abs(z.target_m - 0.45) < 1e-6 and abs(z0.target_m - 0.45) > 1e-3, "the holder's command is applied"
            assert 0.5 not in targets and 0.8 not in targets, f"a command without the lease was applied: {sorted(set(targets))}"
        # released: the other may have it now
        async with Lease(other, other.clock, "perception", ["zenither"]) as theirs:
            assert theirs.id("zenither")
        # a lapsing lease (a dead owner that never renews) holds the base still
        rep = await bus.ask(HW_LEASE, LeaseRequest(actuator="base", holder="ghost", ttl_s=0.5))
        assert rep.granted
        first = await odom.get(timeout=5)
        t_end = time.monotonic() + 30
        moved = None
        while time.monotonic() < t_end:  # drive until the lease lapses (0.5 s robot time)
            bus.publish(bus.keys.base_cmd_vel, BaseCmdVel(linear_mps=0.3, lease_id=rep.lease_id))
            await asyncio.sleep(0.05)
            o = odom.latest
            if o is not None and o.pose.x_m - first.pose.x_m > 0.02:
                moved = o
            if moved is not None and bus.clock.now() > rep.expires_s + 0.5:
                break
        assert moved is not None, "the leased command moved the base"
        stopped = await odom.wait_for(lambda o: abs(o.linear_mps) < 0.01, 5)
        x = stopped.pose.x_m
        hbs = bus.subscribe(bus.keys.heartbeat("sim"), Heartbeat, Latest())
        hb0 = await hbs.get(timeout=3)
        sent = await drive(bus, 0.3, 0.0, 0.5, rep.lease_id)  # the lapsed lease commands nothing ...
        await hbs.wait_for(lambda h: h.msgs_in >= hb0.msgs_in + sent, 5)  # ... once the sim took them in
        t_cmds = bus.clock.now()
        after = await odom.wait_for(lambda o: o.header.stamp_s >= t_cmds, 5)
        assert abs(after.pose.x_m - x) < 0.01


async def test_a_holder_that_takes_a_lease_again_is_not_paused_as_silent(router, namespace):
    """The driver pauses the actuators of a holder whose `LeaseAlive` beats stopped (a frozen
    process). A holder that let its leases go (its beats stop with them) and asks again later is
    heard from by asking: before session 22 the driver took the last beat of its previous lease as
    its last sign of life and paused its actuators at each new lease until its first new beat came
    in (241 of the 244 pauses of a manipulation bench)."""
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": "max"}, **SIM) as sim:
        bus.clock = RobotClock(bus)
        zen = bus.subscribe(bus.keys.zenither_state, ZenitherState, Latest())
        await zen.get(timeout=10)
        for height_m in (0.5, 0.6, 0.5):
            async with Lease(bus, bus.clock, "manipulation", ["zenither"]) as lease:
                bus.publish(bus.keys.zenither_cmd, ZenitherCmd(height_m=height_m, lease_id=lease.id("zenither")))
                await zen.wait_for(lambda z: abs(z.height_m - height_m) < 0.01, 20)
            t_idle = time.monotonic()
            await zen.wait_for(lambda z: time.monotonic() > t_idle + 0.3, 1000)  # idle past the beats' 0.1 s bound (wall; at speed max that is seconds of robot time)
        out = sim.read_output()
        assert "lease on zenither granted to manipulation" in out
        assert "lease holder manipulation not heard from" not in out, out[-2000:]


async def test_zenither_cameras_on_demand_and_reset(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("sim", router, namespace, config={"speed": "max"}, **SIM):
        zen = bus.subscribe(bus.keys.zenither_state, ZenitherState, Latest())
        await zen.get(timeout=10)
        bus.clock = RobotClock(bus)
        lease = await Lease(bus, bus.clock, "test", ["zenither"]).acquire()
        bus.publish(bus.keys.zenither_cmd, ZenitherCmd(height_m=0.6, lease_id=lease.id("zenither")))
        reached = await zen.wait_for(lambda z: abs(z.height_m - 0.6) < 0.01 and not z.moving, 20)
        assert reached.target_m == 0.6
        hb0 = await heartbeat(bus, "sim")
        # the lanes (services.common.bus.LANES): control samples outrank camera frames on every link
        priorities: dict[str, set] = {}
        raw = [bus.session.declare_subscriber(key, zenoh.handlers.Callback(
            lambda smp: priorities.setdefault(str(smp.key_expr), set()).add(str(smp.priority)), indirect=False))
            for key in (bus.keys.arm_state, bus.keys.sim_clock, bus.keys.estop_state, bus.keys.camera_image("omni"))]
        cams = bus.subscribe(bus.keys.camera_image("omni"), Image, Latest())
        img = await cams.get(timeout=20)
        await bus.clock.sleep(1.1)  # the estop's state is published at 1 Hz
        for sub in raw:
            sub.undeclare()
        assert priorities == {bus.keys.arm_state: {str(zenoh.Priority.INTERACTIVE_HIGH)},
                              bus.keys.sim_clock: {str(zenoh.Priority.INTERACTIVE_HIGH)},
                              bus.keys.estop_state: {str(zenoh.Priority.REAL_TIME)},
                              bus.keys.camera_image("omni"): {str(zenoh.Priority.DATA_LOW)}}, priorities
        arr = img.to_array()
        assert arr.shape == (img.height, img.width, 3) and arr.std() > 5, "a rendered image has content"
        assert img.T_camera_in_base.shape == (4, 4) and img.intrinsics.fx > 0
        cams.close()
        ack = await bus.query(bus.keys.sim_reset, ResetRequest(scenario="empty_chair", seed=3), Ack, timeout=60)
        assert ack.ok and "empty_chair" in ack.reason
        try:
            await bus.query(bus.keys.sim_reset, ResetRequest(scenario="no_such_world"), Ack, timeout=10)
            raise AssertionError("a bad scenario must be refused")
        except QueryError as exc:
            assert "no_such_world" in exc.reason
        assert hb0.decode_errors == 0


async def test_bad_payloads_on_every_command_key(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("sim", router, namespace, config={"speed": 1.0}, **SIM) as svc:
        k = bus.keys
        keys = [k.base_cmd_vel, k.zenither_cmd, k.tilt_cmd, k.arm_cmd, k.gripper_cmd, k.pantilt_cmd, k.estop, k.sim_laser_pointer]
        report = await bad_payload_sweep(bus, svc, keys)
        assert report["decode_errors"] >= report["sent"]
        # still commands the hardware
        zen = bus.subscribe(k.zenither_state, ZenitherState, Latest())
        bus.clock = RobotClock(bus)
        lease = await Lease(bus, bus.clock, "test", ["zenither", "tilt", "arm", "gripper", "pantilt"]).acquire()
        bus.publish(k.zenither_cmd, ZenitherCmd(height_m=0.3, lease_id=lease.id("zenither")))
        await zen.wait_for(lambda z: z.target_m == 0.3, 5)
        # valid messages of every command type are accepted without errors
        for msg, key in ((TiltCmd(angle_rad=0.2, lease_id=lease.id("tilt")), k.tilt_cmd),
                         (ArmCmd(positions_rad=np.zeros(5), lease_id=lease.id("arm")), k.arm_cmd),
                         (GripperCmd(aperture_m=0.05, lease_id=lease.id("gripper")), k.gripper_cmd),
                         (PanTiltCmd(pan_rad=0.1, tilt_rad=0.2, lease_id=lease.id("pantilt")), k.pantilt_cmd)):
            bus.publish(key, msg)
        hb = await heartbeat(bus, "sim", timeout=3)
        assert hb.errors == 0


async def test_estop_discards_commands_and_survives_a_reset(router, namespace):
    """Commands sent while the estop is latched are discarded, not replayed on release; only an
    explicit `EStopRelease` on hw/estop/release releases it (EStop(engaged=False) is refused); a
    `sim/reset` keeps it latched and does not send the clock back."""
    from schemas.hw import ArmState

    async with router.bus(namespace) as bus, ServiceUnderTest("sim", router, namespace, config={"speed": 1.0}, **SIM):
        bus.clock = RobotClock(bus)
        arm = bus.subscribe(bus.keys.arm_state, ArmState, Latest())
        estop = bus.subscribe(bus.keys.estop_state, EStopState, Latest())
        a0 = await arm.get(timeout=10)
        lease = await Lease(bus, bus.clock, "test", ["arm"]).acquire()
        bus.publish(bus.keys.estop, EStop(engaged=True, reason="test latch"))
        st = await estop.wait_for(lambda s: s.engaged, 5)
        assert st.reason == "test latch", "the state must say why the robot is stopped"
        hbs = bus.subscribe(bus.keys.heartbeat("sim"), Heartbeat, Latest())
        hb0 = await hbs.get(timeout=3)
        far = a0.positions_rad + np.array([0.9, 0.5, -0.5, 0.3, 0.5])
        bus.publish(bus.keys.arm_cmd, ArmCmd(positions_rad=far, lease_id=lease.id("arm")))
        await hbs.wait_for(lambda h: h.msgs_in > hb0.msgs_in, 5)  # the sim took the command in
        # a client's EStop(engaged=False) is not a release: refused and counted
        bus.publish(bus.keys.estop, EStop(engaged=False))
        await hbs.wait_for(lambda h: h.errors > hb0.errors, 5)
        t_refused = bus.clock.now()
        st = await estop.wait_for(lambda s: s.header.stamp_s > t_refused, 5)
        assert st.engaged, "EStop(engaged=False) on hw/estop released the latch"
        bus.publish(bus.keys.estop_release, EStopRelease(operator="test", reason="done"))
        await estop.wait_for(lambda s: not s.engaged, 5)
        t_rel = bus.clock.now()
        later = await arm.wait_for(lambda a: a.header.stamp_s > t_rel + 1.0, 10)
        assert float(np.max(np.abs(later.target_rad - a0.positions_rad))) < 0.05, "the latched command was replayed"
        assert float(np.max(np.abs(later.velocities_radps))) < 0.01, "nothing moves after the release"
        # a reset keeps a latched estop, and the clock: time never goes back for the clients
        bus.publish(bus.keys.estop, EStop(engaged=True, reason="test"))
        await estop.wait_for(lambda s: s.engaged, 5)
        t_before = bus.clock.now()
        ack = await bus.query(bus.keys.sim_reset, ResetRequest(scenario="phone_on_table"), Ack, timeout=60)
        assert ack.ok
        clock = bus.subscribe(bus.keys.sim_clock, Clock, Latest())
        ticks = [(await clock.get(timeout=5)).sim_time_s for _ in range(20)]
        assert min(ticks) >= t_before - 1e-6, f"the reset sent sim time back: {t_before:.3f} -> {min(ticks):.3f}"
        st = await estop.wait_for(lambda s: s.header.stamp_s > ticks[0], 10)  # a state from after the reset
        assert st.engaged, "a reset must not release the estop"


@pytest.mark.parametrize("where", ["state_dir", "no_run_folder"])
async def test_restarted_sim_keeps_the_latch_and_the_clock(router, namespace, tmp_path, where):
    """kill -9 of the sim with the estop engaged: the next sim (same run folder) starts latched
    and at a sim time no earlier than any the first one published; only EStopRelease frees it.
    ``no_run_folder``: a sim started by hand (no supervisor, no $ELLE_RUN_DIR, no state_dir)
    keeps both in its stack's default folder under the temp folder (here TMPDIR=tmp_path); it
    used to start again at sim time 0 with the estop released (issue 14 item 4)."""
    from services.common.state_dir import default_state_dir

    cfg = {"speed": 1.0, "state_dir": str(tmp_path)} if where == "state_dir" else {"speed": 1.0}
    env = {**SIM["env"], "ELLE_RUN_DIR": ""} if where == "state_dir" else {**SIM["env"], "ELLE_RUN_DIR": "", "TMPDIR": str(tmp_path)}
    sim_kw = {**SIM, "env": env}
    folder = tmp_path if where == "state_dir" else None
    async with router.bus(namespace) as bus:
        clock = bus.subscribe(bus.keys.sim_clock, Clock, Latest())
        estop = bus.subscribe(bus.keys.estop_state, EStopState, Latest())
        last = 0.0
        for life in ("first", "restarted"):  # one sim, then the same service again after a kill -9
            svc = ServiceUnderTest("sim", router, namespace, config=cfg, expect_clean_exit=life == "restarted", **sim_kw)
            async with svc:
                if life == "first":
                    if folder is None:
                        import tempfile
                        folder = default_state_dir(namespace, [router.endpoint]).relative_to(tempfile.gettempdir())
                        folder = tmp_path / folder
                    bus.publish(bus.keys.estop, EStop(engaged=True, reason="person in the way"))
                    await estop.wait_for(lambda s: s.engaged, 5)
                    last = (await clock.wait_for(lambda c: c.sim_time_s > 1.0, 10)).sim_time_s
                    svc.proc.kill()  # kill -9
                    svc.proc.wait(5)
                    while True:  # the last tick it sent
                        try:
                            last = max(last, (await clock.get(timeout=0.5)).sim_time_s)
                        except asyncio.TimeoutError:
                            break
                    continue
                first = await clock.get(timeout=10)
                assert first.sim_time_s >= last, f"the restarted sim sent time back: {last:.3f} -> {first.sim_time_s:.3f}"
                st = await estop.wait_for(lambda s: s.header.stamp_s >= first.sim_time_s, 5)
                assert st.engaged and "person in the way" in st.reason, "a restart released the estop"
                bus.publish(bus.keys.estop_release, EStopRelease(operator="test"))
                await estop.wait_for(lambda s: not s.engaged, 5)
        assert (folder / "sim_clock.json").exists(), f"no clock promise in {folder}"
        assert not (folder / "estop_latched.json").exists()


async def test_snapshots_and_cameras_do_not_slow_the_physics(router, namespace):
    """issue 14 item 5: 10 `sim/snapshot` queries froze the physics loop 1.6-3.4 s, and four
    streaming cameras held the sim at speed 1 to 0.26 of real time (`elle bench sim
    --render-only`): every render ran on the physics loop. Renders now run in a thread of their
    own, so sim time keeps its pace (speed 1: one sim second per wall second) through a burst of
    snapshots and while four cameras stream (with ``camera_lockstep`` off: a camera skips a turn
    its last frame is still rendering; with it on, the default, the physics waits for the camera
    instead, next test); two snapshots are admitted (one renders, one waits), the rest refused
    with a reason."""
    import shutil
    from pathlib import Path

    from schemas.sim import SnapshotReply, SnapshotRequest

    out = Path("runs/snapshots") / namespace
    async with router.bus(namespace) as bus, ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "camera_lockstep": False}, **SIM):
        ticks: list[tuple[float, float]] = []
        bus.subscribe(bus.keys.sim_clock, Clock, Fifo(100_000), lambda c: ticks.append((time.monotonic(), c.sim_time_s)))
        while len(ticks) < 20:
            await asyncio.sleep(0.05)

        def pace(t0: float, t1: float) -> tuple[float, float]:
            """(sim seconds per wall second, the longest wall gap between clock messages) in [t0, t1]."""
            tk = [x for x in ticks if t0 <= x[0] <= t1]
            assert len(tk) > 10, f"{len(tk)} clock messages in {t1 - t0:.2f} s"
            gaps = [b[0] - a[0] for a, b in zip(tk, tk[1:])]
            return (tk[-1][1] - tk[0][1]) / (tk[-1][0] - tk[0][0]), max(gaps)

        async def snap():
            try:
                return await bus.query(bus.keys.sim_snapshot, SnapshotRequest(out_dir=str(out)), SnapshotReply, timeout=60)
            except QueryError as exc:
                return exc.reason

        try:
            # one snapshot first: it makes the renderers (both image sizes; MuJoCo holds the GIL
            # while it makes one: a stall once per size, unless `renderers_at_start`)
            assert isinstance(await snap(), SnapshotReply)
            t0 = time.monotonic()
            results = await asyncio.gather(*(snap() for _ in range(10)))
            burst = pace(t0, time.monotonic())
        finally:
            shutil.rmtree(Path(__file__).resolve().parents[2] / out, ignore_errors=True)
        done = [r for r in results if isinstance(r, SnapshotReply)]
        refused = [r for r in results if isinstance(r, str)]
        assert 1 <= len(done) <= 2 and all(len(r.paths) == 5 for r in done), results
        assert refused and all("snapshot refused" in r for r in refused), refused
        cams = {c: bus.subscribe(bus.keys.camera_image(c), Image, Latest()) for c in ("omni", "stereo_left", "stereo_right", "hand")}
        for sub in cams.values():
            await sub.get(timeout=30)
        n0 = {c: s.received for c, s in cams.items()}
        t1 = time.monotonic()
        await asyncio.sleep(3.0)
        t_end = time.monotonic() + 60
        while any(s.received < n0[c] + 2 for c, s in cams.items()) and time.monotonic() < t_end:
            await asyncio.sleep(0.1)  # at least two frames of each camera in the window (slow when loaded)
        assert all(s.received >= n0[c] + 2 for c, s in cams.items()), "a camera stopped streaming"
        streaming = pace(t1, time.monotonic())
    # the pace over seconds, not a gap: a stall under 0.5 s is caught up by the pacing, one on
    # the physics loop for every render is not (old code: 0.26 streaming, load 5)
    assert burst[0] > 0.8, f"sim time ran at {burst[0]:.2f} of real time during the snapshot burst (longest gap {burst[1]:.2f} s)"
    assert streaming[0] > 0.8, f"sim time ran at {streaming[0]:.2f} of real time with four cameras streaming"


async def test_camera_lockstep_keeps_every_camera_at_its_rate_in_robot_time(router, namespace):
    """At speed max the physics outruns the render thread; with ``camera_lockstep`` (the default)
    it waits at a camera's frame time for that camera's last frame, so the frames keep their
    robot-time period (10 Hz: one every 0.1 s of sim time, none skipped) and the first arrives
    within a period or two of the subscription, however slow the renders (with skipping, a first
    frame came ~2 robot s late at speed max: the eye-in-hand grasp's wait for a frame failed)."""
    async with router.bus(namespace) as bus, ServiceUnderTest("sim", router, namespace, config={"speed": "max"}, **SIM):
        clock = bus.subscribe(bus.keys.sim_clock, Clock, Latest())
        stamps: dict[str, list[float]] = {"hand": [], "omni": []}
        t_sub = (await clock.get(timeout=30)).sim_time_s
        for cam, got in stamps.items():
            bus.subscribe(bus.keys.camera_image(cam), Image, Fifo(256), lambda img, got=got: got.append(img.header.stamp_s))
        t_end = time.monotonic() + 90
        while any(len(v) < 15 for v in stamps.values()) and time.monotonic() < t_end:
            await asyncio.sleep(0.05)
        period = 1.0 / 10.0  # Rates.camera_hz
        skipped = (await clock.get(timeout=30)).camera_frames_skipped
        for cam, got in stamps.items():
            assert len(got) >= 15, f"{cam}: {len(got)} frames"
            # from the second frame: both cameras subscribed by then. Camera streams are put with
            # congestion control DROP (a later frame supersedes a lost one), so a loaded machine
            # may lose one on the bus (CI at 8b1be10: one 0.2 s gap in 13): what the sim owns is
            # the schedule, every frame on the robot-time grid and none skipped by the sim.
            gaps = np.diff(got[1:15])
            periods = np.round(gaps / period)
            assert np.all(periods >= 1) and np.allclose(gaps, periods * period, atol=1e-6), \
                f"{cam}: frame gaps {np.round(gaps, 3).tolist()} s (robot), off the {period} s grid"
            lost = int(periods.sum() - len(periods))
            assert lost <= 2, f"{cam}: {lost} of {int(periods.sum())} frames missing: gaps {np.round(gaps, 3).tolist()} s (robot)"
        assert skipped == 0, f"the sim skipped {skipped} camera turns"
        first = min(v[0] for v in stamps.values())
        assert first - t_sub < 5 * period, f"the first frame came {first - t_sub:.2f} s (robot) after the subscription"
