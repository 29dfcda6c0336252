"""The whole simulated robot (compose/sim.toml) under the supervisor, for whole-stack tests:
``elle up`` on a free loopback port and its own namespace, the sim at max speed on a scenario,
and a bus client with the robot clock.

    async with FullStack(tmp_path, "phone_on_table") as st:
        await st.ready()                       # every service alive, the executive waiting
        st.click((1.5, 0.0, 0.72))             # as `elle click` does
        pid = await st.pid("navigation")

Several tests may share one stack (its start-up is the costly part): a module-scoped fixture
starts a `StackProcess` and each test attaches its own bus to it, ``FullStack(process=proc)``.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from schemas.click import Click
from schemas.common import Empty
from schemas.executive import BehaviourOutcome, ExecutiveState
from schemas.sim import Truth
from schemas.supervisor import StackStatus
from services.common.bus import Bus, BusOptions, Fifo, Latest, QueryError
from services.common.clock import Clock
from services.common.local_stack import free_port

REPO = Path(__file__).resolve().parents[2]


class StackProcess:
    """``elle up`` as a subprocess (synchronous, so a module-scoped fixture can own it)."""

    def __init__(self, tmp_path: Path, scenario: str, *, speed: str = "2", sets: tuple[str, ...] = ()):
        self.port = free_port()
        self.ns = f"fs{os.getpid()}x{self.port}"
        self.log = Path(tmp_path) / "stack.log"
        self.args = [sys.executable, "-m", "services.cli", "up", "--no-colour", "--listen", f"tcp/127.0.0.1:{self.port}",
                     "--stack-namespace", self.ns, "--set", f"sim.scenario={scenario}", "--set", f"sim.speed={speed}"]
        for s in sets:
            self.args += ["--set", s]
        self.proc: subprocess.Popen | None = None
        self._fh = None

    def start(self) -> "StackProcess":
        self._fh = open(self.log, "w")
        self.proc = subprocess.Popen(self.args, stdout=self._fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env=dict(os.environ, PYTHONPATH=str(REPO)), cwd=REPO, start_new_session=True)
        return self

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(25)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""


class FullStack:
    def __init__(self, tmp_path: Path, scenario: str = "", *, speed: str = "2", sets: tuple[str, ...] = (),
                 process: StackProcess | None = None):
        self.owned = process is None
        self.process = process or StackProcess(tmp_path, scenario, speed=speed, sets=sets)
        self.port, self.ns, self.log = self.process.port, self.process.ns, self.process.log
        self.bus: Bus | None = None

    @property
    def proc(self) -> subprocess.Popen | None:
        return self.process.proc

    async def __aenter__(self) -> "FullStack":
        if self.owned:
            self.process.start()
        t_end = time.monotonic() + 30
        while True:
            try:
                self.bus = Bus(BusOptions(namespace=self.ns, connect=[f"tcp/127.0.0.1:{self.port}"], connect_timeout_s=2),
                               name="test")
                await self.bus.open()
                break
            except Exception:
                if time.monotonic() > t_end or self.proc.poll() is not None:
                    raise AssertionError(f"the stack's router did not come up:\n{self.output()[-3000:]}")
                await asyncio.sleep(0.3)
        self.bus.clock = Clock(self.bus)
        k = self.bus.keys
        self.state = self.bus.subscribe(k.service("executive", "state"), ExecutiveState, Latest())
        self.outcomes = self.bus.subscribe(k.service("executive", "outcome"), BehaviourOutcome, Fifo(16))
        self.truth = self.bus.subscribe(k.sim_truth("state"), Truth, Latest())
        return self

    async def __aexit__(self, *exc: Any) -> None:
        if self.bus is not None:
            with contextlib.suppress(Exception):
                await self.bus.close()
        if self.owned:
            self.process.stop()

    def output(self) -> str:
        return self.process.output()

    async def status(self) -> StackStatus:
        return await self.bus.query(self.bus.keys.supervisor("status"), Empty(), StackStatus, timeout=3)

    async def pid(self, name: str) -> int:
        st = await self.status()
        return next(s.pid for s in st.services if s.name == name)

    async def wait_status(self, predicate, timeout: float, what: str) -> StackStatus:
        t_end = time.monotonic() + timeout
        last = None
        while time.monotonic() < t_end:
            with contextlib.suppress(QueryError):
                last = await self.status()
                if predicate({s.name: s for s in last.services}):
                    return last
            await asyncio.sleep(0.2)
        raise AssertionError(f"timed out waiting for {what}; last status {last}\n{self.output()[-3000:]}")

    async def ready(self, timeout: float = 120.0) -> ExecutiveState:
        """Every service alive and the executive waiting for a click with a known robot state."""
        await self.wait_status(lambda s: all(x.alive for x in s.values()), timeout, "every service alive")
        try:
            return await self.state.wait_for(lambda s: s.mode == "waiting" and s.robot_state != "unknown", timeout)
        except asyncio.TimeoutError:
            raise AssertionError(f"the executive never became ready: {self.state.latest}\n{self.output()[-3000:]}") from None

    def click(self, point_base_m, **kw) -> Click:
        c = Click(point_m=tuple(float(v) for v in point_base_m), source="test", **kw)
        self.bus.publish(self.bus.keys.click_in, c)
        return c

    async def outcome(self, timeout: float = 300.0) -> BehaviourOutcome:
        try:
            return await self.outcomes.get(timeout=timeout)
        except asyncio.TimeoutError:
            raise AssertionError(f"no behaviour outcome in {timeout} s; state {self.state.latest}\n"
                                 f"{self.output()[-4000:]}") from None
