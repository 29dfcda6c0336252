"""``elle bench chaos [--json]``: kill -9 / SIGSTOP each service in turn in the middle of what it
does; does the rest fail promptly with a reason, stop the robot, and come back? (issue 14)

A private stack (sim, interface, perception, navigation under the real supervisor, `elle up` on a
free port and namespace, hung-service bound 3 s) runs ``--rounds`` passes over the victims. In
each round one behaviour is started and, once it runs, its victim gets the signal:

| victim | behaviour |
|---|---|
| sim | a perception scan (the hardware driver dies mid-scan) |
| interface | a click request with the user's laser pointer on (killed while watching / aiming) |
| perception | a perception scan |
| navigation | a drive (a turn in place) |

SIGKILL, then SIGSTOP (the process is frozen: the supervisor sees no heartbeat, kills and
restarts it; SIGCONT is never sent). Figures per round and summed:

- ``restarted``: the victim is alive again with a new pid within 40 s (wall); ``restart_s``.
- ``stopped_within_0_5s``: base, arm, zenither and tilt at rest (sim state) within 0.5 s of robot
  time after the signal — counted where the sim survives (``stop_applicable``).
- ``actions_failed_promptly``: the behaviour's action / request ended with a reason (failed, or a
  click status not accepted) within 5 s (wall) of the signal, not by its own timeout; a request
  answered later, but with a reason, counts in ``actions_failed_with_reason``.
- ``collateral_crashes``: another service whose pid changed during the round (must be 0).

    elle bench chaos --json
    elle bench chaos --rounds 2 --signals kill
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from schemas.click import ClickRequest, ClickStatus
from schemas.common import Heartbeat
from schemas.hw import ArmState, Odometry, TiltState, ZenitherState
from schemas.navigation import DriveGoal
from schemas.perception import ScanGoal
from schemas.sim import LaserPointerCmd
from schemas.specs import NAV_DRIVE_TO, PERCEPTION_SCAN

from services.common.actions import ActionClient
from services.common.bus import Bus, BusOptions, Fifo, Latest
from services.common.clock import Clock as RobotClock
from services.common.local_stack import free_port

REPO = Path(__file__).resolve().parents[2]
SERVICES = ("sim", "interface", "perception", "navigation")
BEHAVIOUR = {"sim": "scan", "interface": "click", "perception": "scan", "navigation": "drive"}
PROMPT_S = 5.0
REST_SPEED = 0.02


def _stack_file(port: int, ns: str) -> str:
    svc = "\n".join(f"""
[services.{name}]
module = "services.{name}"
restart = "always"
max_restarts = 20
backoff_initial_s = 0.2
backoff_max_s = 1.0
heartbeat_timeout_s = 3.0
{'depends_on = ["sim"]' if name != "sim" else 'env = { MUJOCO_GL = "egl" }' + chr(10) + 'start_timeout_s = 60.0'}
""" for name in SERVICES)
    return f'''name = "chaos"
namespace = "{ns}"

[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
{svc}
[services.sim.config]
scenario = "empty_chair"
speed = 1.0
'''


class Watch:
    """Heartbeats (pid per service) and the sim's actuator states."""

    def __init__(self, bus: Bus):
        self.pids: dict[str, int] = {}
        self.pid_at: dict[str, float] = {}
        bus.subscribe(f"{bus.keys.ns}/*/heartbeat", Heartbeat, Fifo(1024), self._hb)
        self.odom = bus.subscribe(bus.keys.base_odom, Odometry, Fifo(256))
        self.arm = bus.subscribe(bus.keys.arm_state, ArmState, Latest())
        self.zen = bus.subscribe(bus.keys.zenither_state, ZenitherState, Latest())
        self.tilt = bus.subscribe(bus.keys.tilt_state, TiltState, Latest())

    def _hb(self, hb: Heartbeat) -> None:
        if self.pids.get(hb.service) != hb.pid:
            self.pids[hb.service] = hb.pid
            self.pid_at[hb.service] = time.monotonic()

    def at_rest(self) -> bool:
        o, a, z, t = self.odom.latest, self.arm.latest, self.zen.latest, self.tilt.latest
        return (o is not None and abs(o.linear_mps) < REST_SPEED and abs(o.angular_radps) < REST_SPEED
                and (a is None or float(np.max(np.abs(a.velocities_radps))) < REST_SPEED)
                and (z is None or abs(z.velocity_mps) < REST_SPEED) and (t is None or abs(t.velocity_radps) < REST_SPEED))


async def _healthy(watch: Watch, bus: Bus, timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        alive = set(await bus.alive(f"{bus.keys.ns}/live/*", timeout=1.0))
        if all(f"{bus.keys.ns}/live/{s}" in alive for s in SERVICES) and all(s in watch.pids for s in SERVICES):
            return True
        await asyncio.sleep(0.3)
    return False


async def _start(bus: Bus, behaviour: str, clients: dict) -> Any:
    """Start the behaviour; return an awaitable of (ended_with_reason: bool, reason: str)."""
    if behaviour == "scan":
        handle = await clients["scan"].send(ScanGoal(preset="edge"), timeout_s=60)
        fb = await asyncio.wait_for(handle.feedback.get(), 20)
        while fb.phase == "positioning":
            fb = await asyncio.wait_for(handle.feedback.get(), 20)

        async def done():
            res = await handle.result()
            return res.state != "succeeded" and bool(res.reason), f"{res.state}: {res.reason}"
        return done()
    if behaviour == "drive":
        handle = await clients["drive"].send(DriveGoal(x_m=0.0, y_m=0.0, theta_rad=3.0, frame="base", speed_mps=0.3), timeout_s=60)
        await asyncio.wait_for(handle.feedback.get(), 20)

        async def done():
            res = await handle.result()
            return res.state != "succeeded" and bool(res.reason), f"{res.state}: {res.reason}"
        return done()
    # click: the user's pointer on the floor in front, a request with a long timeout
    statuses = bus.subscribe(bus.keys.click_status, ClickStatus, Fifo(64))
    req = ClickRequest(reason="chaos: point", timeout_s=300)
    bus.publish(bus.keys.sim_laser_pointer, LaserPointerCmd(on=True, target_world_m=(1.5, 0.3, 0.0)))
    bus.publish(bus.keys.click_request, req)
    await asyncio.sleep(1.5)  # wall: the interface is watching (and maybe aiming)

    async def done():
        st = await statuses.wait_for(lambda s: s.id == req.id, 60)
        statuses.close()
        return (not st.accepted) and bool(st.reason), st.reason
    return done()


async def _round(bus: Bus, watch: Watch, clock: RobotClock, victim: str, sig: int, clients: dict) -> dict:
    out: dict[str, Any] = {"victim": victim, "signal": signal.Signals(sig).name, "behaviour": BEHAVIOUR[victim]}
    if not await _healthy(watch, bus, 90):
        out["error"] = "the stack was not healthy before the round"
        return out
    pids_before = dict(watch.pids)
    try:
        pending = await _start(bus, BEHAVIOUR[victim], clients)
    except Exception as exc:  # the behaviour did not start: the round measures nothing
        out["error"] = f"the behaviour did not start: {exc!r}"
        return out
    task = asyncio.ensure_future(pending)
    t_sig_robot, t_sig = clock.now(), time.monotonic()
    os.kill(pids_before[victim], sig)
    # stopped within 0.5 s of robot time (only while the sim lives)
    stop_applicable = victim != "sim"
    stopped = False
    if stop_applicable:
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end and clock.now() < t_sig_robot + 0.5:
            if watch.at_rest():
                stopped = True
                break
            await asyncio.sleep(0.005)
    try:
        ended_with_reason, reason = await asyncio.wait_for(asyncio.shield(task), 45)
        t_end_action = time.monotonic() - t_sig
    except (asyncio.TimeoutError, Exception) as exc:
        ended_with_reason, reason, t_end_action = False, f"no end: {exc!r}", None
        task.cancel()
    # restarted: a new pid for the victim
    t_end = time.monotonic() + 40
    while time.monotonic() < t_end and watch.pids.get(victim) == pids_before[victim]:
        await asyncio.sleep(0.1)
    restarted = watch.pids.get(victim) != pids_before[victim]
    await _healthy(watch, bus, 60)
    collateral = [s for s in SERVICES if s != victim and watch.pids.get(s) != pids_before.get(s)]
    bus.publish(bus.keys.sim_laser_pointer, LaserPointerCmd(on=False))
    out.update(restarted=restarted, restart_s=round(watch.pid_at[victim] - t_sig, 2) if restarted else None,
               stop_applicable=stop_applicable, stopped_within_0_5s=stopped if stop_applicable else None,
               ended_with_reason=ended_with_reason, failed_promptly=bool(ended_with_reason and t_end_action is not None
                                                                          and t_end_action <= PROMPT_S),
               end_s=round(t_end_action, 2) if t_end_action is not None else None, reason=reason[:200],
               collateral=collateral)
    return out


async def _measure(args: argparse.Namespace) -> dict:
    port = free_port()
    ns = f"chaos{os.getpid()}"
    tmp = Path(tempfile.mkdtemp(prefix="elle-chaos-"))
    stack = tmp / "chaos.toml"
    stack.write_text(_stack_file(port, ns))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    log = open(tmp / "supervisor.log", "w")
    sup = subprocess.Popen([sys.executable, "-m", "services.cli", "up", str(stack), "--no-colour"], cwd=REPO, env=env,
                           stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    rounds: list[dict] = []
    sigs = {"kill": signal.SIGKILL, "stop": signal.SIGSTOP}
    try:
        async with Bus(BusOptions(namespace=ns, connect=[f"tcp/127.0.0.1:{port}"], connect_timeout_s=30), name="chaos") as bus:
            clock = RobotClock(bus)
            bus.clock = clock
            watch = Watch(bus)
            clients = {"scan": ActionClient(bus, PERCEPTION_SCAN, clock=clock), "drive": ActionClient(bus, NAV_DRIVE_TO, clock=clock)}
            if not await _healthy(watch, bus, 120):
                raise RuntimeError(f"the chaos stack did not come up; see {tmp / 'supervisor.log'}")
            for _ in range(args.rounds):
                for sig_name in args.signals:
                    for victim in args.victims:
                        r = await _round(bus, watch, clock, victim, sigs[sig_name], clients)
                        rounds.append(r)
                        print(f"chaos round: {r}", file=sys.stderr)  # progress (the figures go to stdout)
            for c in clients.values():
                await c.close()
    finally:
        sup.send_signal(signal.SIGINT)
        try:
            sup.wait(30)
        except subprocess.TimeoutExpired:
            sup.kill()
        log.close()
    ok = [r for r in rounds if "error" not in r]
    applicable = [r for r in ok if r["stop_applicable"]]
    return {
        "rounds": len(rounds),
        "rounds_measured": len(ok),
        "restarted": sum(r["restarted"] for r in ok),
        "stop_applicable": len(applicable),
        "stopped_within_0_5s": sum(bool(r["stopped_within_0_5s"]) for r in applicable),
        "actions_failed_promptly": sum(r["failed_promptly"] for r in ok),
        "actions_failed_with_reason": sum(r["ended_with_reason"] for r in ok),
        "collateral_crashes": sum(len(r["collateral"]) for r in ok),
        "restart_s_p50": float(np.median([r["restart_s"] for r in ok if r["restart_s"] is not None])) if any(
            r["restart_s"] is not None for r in ok) else None,
        "details": rounds,
        "logs": str(tmp),
    }


def run(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="elle bench chaos")
    p.add_argument("--rounds", type=int, default=1, help="passes over every victim and signal")
    p.add_argument("--signals", nargs="+", choices=["kill", "stop"], default=["kill", "stop"])
    p.add_argument("--victims", nargs="+", choices=list(SERVICES), default=list(SERVICES))
    return asyncio.run(_measure(p.parse_args(argv)))


def report(r: dict) -> str:
    lines = [f"{r['rounds']} rounds ({r['rounds_measured']} measured): restarted {r['restarted']}, "
             f"stopped within 0.5 s {r['stopped_within_0_5s']} of {r['stop_applicable']}, "
             f"failed promptly with a reason {r['actions_failed_promptly']} (with a reason at all {r['actions_failed_with_reason']}), "
             f"collateral crashes {r['collateral_crashes']}, restart p50 {r['restart_s_p50']} s"]
    for d in r["details"]:
        if "error" in d:
            lines.append(f"  {d['victim']:<10} {d['signal']:<7} {d['error']}")
            continue
        lines.append(f"  {d['victim']:<10} {d['signal']:<7} {d['behaviour']:<5} restarted {d['restarted']} ({d['restart_s']} s) "
                     f"stopped {d['stopped_within_0_5s']} ended {d['end_s']} s: {d['reason'][:90]}"
                     + (f" COLLATERAL {d['collateral']}" if d["collateral"] else ""))
    lines.append(f"logs: {r['logs']}")
    return "\n".join(lines)
