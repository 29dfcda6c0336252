"""``elle demo``: the most complete end-to-end scenario that works so far, narrated.

It starts the simulated robot stack under the supervisor (``elle up`` on a free loopback port),
waits for every service to be alive, then plays a short scenario as a bus client — the
evaluation-harness role, so it may read the sim's ground truth to referee — and stops the stack.
It exits 0 when every step succeeded.

Steps now: drive the base with ``cmd_vel`` and compare wheel odometry with the true pose; raise
the zenither to the table height at the paper's speed; write snapshots of the scene and the
robot's cameras.

    elle demo [--out runs/demo] [--keep-up]
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from schemas.common import Empty
from schemas.hw import BaseCmdVel, Odometry, ZenitherCmd, ZenitherState
from schemas.sim import SnapshotReply, SnapshotRequest, Truth
from schemas.supervisor import StackStatus
from services.common.bus import Bus, BusOptions, Latest, QueryError

REPO = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Narrator:
    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.failures: list[str] = []

    def step(self, title: str) -> None:
        print(f"\n[{time.monotonic() - self.t0:6.1f} s] == {title}", flush=True)

    def info(self, text: str) -> None:
        print(f"           {text}", flush=True)

    def check(self, ok: bool, text: str) -> bool:
        print(f"           {'ok  ' if ok else 'FAIL'} {text}", flush=True)
        if not ok:
            self.failures.append(text)
        return ok


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the end-to-end demo (starts and stops its own stack)")
    p.add_argument("--out", default="runs/demo", help="where the pictures go")
    p.add_argument("--stack", default=str(REPO / "compose" / "sim.toml"))
    p.set_defaults(fn=main)


async def _wait_stack(bus: Bus, n: Narrator, timeout: float = 90.0) -> StackStatus | None:
    t_end = time.monotonic() + timeout
    last = None
    while time.monotonic() < t_end:
        try:
            last = await bus.query(bus.keys.supervisor("status"), Empty(), StackStatus, timeout=2)
            if all(s.alive for s in last.services):
                return last
        except QueryError:
            pass
        await asyncio.sleep(0.25)
    n.check(False, f"stack up within {timeout:.0f} s (last status: {last})")
    return None


async def _scenario(bus: Bus, n: Narrator, out: Path) -> None:
    k = bus.keys
    odom = bus.subscribe(k.base_odom, Odometry, Latest())
    truth = bus.subscribe(k.sim_truth("state"), Truth, Latest())
    zen = bus.subscribe(k.zenither_state, ZenitherState, Latest())
    o0 = await odom.get(timeout=10)
    t0 = await truth.get(timeout=10)

    n.step("drive: 0.5 m/s forward for 2 s, then a 90 degree turn (cmd_vel at 20 Hz)")
    async def drive(v: float, w: float, seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            bus.publish(k.base_cmd_vel, BaseCmdVel(linear_mps=v, angular_radps=w))
            await asyncio.sleep(0.05)

    await drive(0.5, 0.0, 2.0)
    await drive(0.0, math.pi / 4, 2.0)
    o1 = await odom.wait_for(lambda o: abs(o.linear_mps) < 0.01 and abs(o.angular_radps) < 0.01, 5)
    t1 = await truth.get(timeout=5)
    d_odom = math.hypot(o1.pose.x_m - o0.pose.x_m, o1.pose.y_m - o0.pose.y_m)
    d_true = math.hypot(t1.robot.x_m - t0.robot.x_m, t1.robot.y_m - t0.robot.y_m)
    turn_true = math.degrees((t1.robot.theta_rad - t0.robot.theta_rad + math.pi) % (2 * math.pi) - math.pi)
    n.info(f"odometry says {d_odom:.3f} m and {math.degrees(o1.pose.theta_rad - o0.pose.theta_rad):.1f} deg; "
           f"truth says {d_true:.3f} m and {turn_true:.1f} deg (wheel odometry drifts, as on the robot)")
    n.check(0.8 < d_true < 1.2, f"the base moved about 1 m ({d_true:.2f} m)")
    n.check(abs(d_odom - d_true) < 0.1, f"odometry within 10 cm of truth ({abs(d_odom - d_true) * 100:.1f} cm)")
    n.check(abs(o1.linear_mps) < 0.01, "the watchdog stopped the base when commands stopped")

    n.step("zenither: carriage to 0.75 m (the paper: 0.2 m/s up, 0.46 m/s down)")
    z0 = await zen.get(timeout=5)
    t_start = time.monotonic()
    bus.publish(k.zenither_cmd, ZenitherCmd(height_m=0.75))
    z1 = await zen.wait_for(lambda z: abs(z.height_m - 0.75) < 0.005 and not z.moving, 20)
    n.info(f"from {z0.height_m:.3f} m to {z1.height_m:.3f} m in {time.monotonic() - t_start:.1f} s wall")
    n.check(abs(z1.height_m - 0.75) < 0.005, "the carriage reached 0.75 m")

    n.step(f"snapshots of the scene and the robot's cameras -> {out}")
    rep = await bus.query(k.sim_snapshot, SnapshotRequest(out_dir=str(out)), SnapshotReply, timeout=60)
    for p in rep.paths:
        n.info(p)
    n.check(len(rep.paths) >= 5, "chase, omni, stereo pair and hand camera written")


def main(args: argparse.Namespace) -> int:
    n = Narrator()
    port = _free_port()
    ns = f"demo{os.getpid()}"
    out = Path(args.out)
    if not out.is_absolute():
        out = REPO / out
    out.mkdir(parents=True, exist_ok=True)
    n.step(f"starting the simulated robot stack ({args.stack}) on tcp/127.0.0.1:{port}")
    log_path = out / "stack.log"
    log = open(log_path, "w")
    env = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    up = subprocess.Popen([sys.executable, "-m", "services.cli", "up", args.stack, "--no-colour",
                           "--listen", f"tcp/127.0.0.1:{port}", "--stack-namespace", ns], stdout=log,
                          stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, cwd=REPO)

    async def run() -> None:
        t_end = time.monotonic() + 30
        while True:
            try:
                bus = Bus(BusOptions(namespace=ns, connect=[f"tcp/127.0.0.1:{port}"], connect_timeout_s=2), name="demo")
                await bus.open()
                break
            except Exception:
                if time.monotonic() > t_end or up.poll() is not None:
                    n.check(False, f"the supervisor's router came up (see {log_path})")
                    return
                await asyncio.sleep(0.3)
        try:
            st = await _wait_stack(bus, n)
            if st is None:
                return
            n.info("services: " + ", ".join(f"{s.name} (pid {s.pid})" for s in st.services))
            await _scenario(bus, n, out)
        except (asyncio.TimeoutError, QueryError) as exc:
            n.check(False, f"scenario step timed out or was refused: {exc!r}")
        finally:
            await bus.close()

    try:
        asyncio.run(run())
    finally:
        n.step("stopping the stack")
        if up.poll() is None:
            up.send_signal(signal.SIGINT)
            try:
                up.wait(20)
            except subprocess.TimeoutExpired:
                up.kill()
        log.close()
        n.info(f"stack log: {log_path}")
    if n.failures:
        print(f"\ndemo FAILED: {len(n.failures)} check(s) failed:", *n.failures, sep="\n  - ")
        return 1
    print(f"\ndemo passed in {time.monotonic() - n.t0:.0f} s; pictures in {out}")
    return 0
