"""The harness's side of the bus: a stack under the supervisor, the sim's truth over time, and the
simulated user with the laser pointer.

``EvalStack`` starts ``elle up`` on a free loopback port (as ``elle demo`` does) from a compose
file written into the run folder: compose/sim.toml with the sim at ``speed = "max"``, truth at
60 Hz (so a click can be refereed against the spot at its own timestamp) and the protocol's
executive settings. Per trial it resets the sim to the trial's scenario and seed (``sim/reset``);
a stack whose services died or restarted is restarted before the next trial.
"""

from __future__ import annotations

import asyncio
import bisect
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from eval.harness.core import REPO, TRUTH_HZ, Aim, compose_for_eval, human_button_world, spot_note, spot_on_aim
from schemas.click import Click, ClickRequest
from schemas.common import Empty
from schemas.interface import InterfaceState
from schemas.sim import LaserPointerCmd, ResetRequest, SnapshotReply, SnapshotRequest, Truth
from schemas.supervisor import StackStatus
from services.common.bus import Bus, BusOptions, Fifo, Latest, QueryError
from services.common.local_stack import free_port



class TruthLog:
    """Every Truth sample (sim time) of the run, to look up the world at a robot timestamp."""

    def __init__(self, bus: Bus) -> None:
        self.samples: deque[Truth] = deque(maxlen=int(TRUTH_HZ * 1200))
        self.sub = bus.subscribe(bus.keys.sim_truth("state"), Truth, Fifo(4096), callback=self.samples.append)
        self.changed = asyncio.Event()

    @property
    def latest(self) -> Truth | None:
        return self.samples[-1] if self.samples else None

    def at(self, t_s: float) -> Truth | None:
        """The last sample at or before ``t_s`` (sim time), else the first after it."""
        if not self.samples:
            return None
        stamps = [s.header.stamp_s for s in self.samples]
        i = bisect.bisect_right(stamps, t_s) - 1
        return self.samples[max(i, 0)]

    async def wait(self, predicate, timeout_s: float, what: str = "the condition") -> Truth:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            s = self.latest
            if s is not None and predicate(s):
                return s
            await asyncio.sleep(0.05)
        raise asyncio.TimeoutError(f"no truth sample of {what} within {timeout_s:.0f} s")

    def clear(self) -> None:
        self.samples.clear()


# How a person uses the pointer (ours, not the papers'): the interface sees a spot by its *appearing*
# (002 sec 4.1; services/interface/spot.py), so a spot already on when the robot begins to watch, or
# when its view changes and it re-learns the background (the carriage moving the arm through the omni
# image), is part of the background and never clicks. A person points when the robot shows it is
# ready, and when nothing happens turns the laser off and on again.
READY_TIMEOUT_S = 10.0    # wall s to wait for the robot's "ready" (watching, a frame seen); then points anyway
REPOINT_AFTER_S = 10.0    # robot s of the laser on, the robot watching, no click: off and on again
LASER_OFF_S = 1.0         # robot s the laser stays off before it comes back


class Pointer:
    """The user's hand on the laser pointer: on, off, wait for the robot's ready, re-point."""

    def __init__(self, bus: Bus, truth: TruthLog) -> None:
        self.bus, self.truth = bus, truth
        self.state = bus.subscribe(bus.keys.interface_state, InterfaceState, Latest())
        self.repoints = 0   # times the user turned the laser off and on again for want of a click

    def on(self, target_world_m) -> None:
        self.bus.publish(self.bus.keys.sim_laser_pointer, LaserPointerCmd(on=True, target_world_m=tuple(float(v) for v in target_world_m)))

    def off(self) -> None:
        self.bus.publish(self.bus.keys.sim_laser_pointer, LaserPointerCmd(on=False))

    def _robot_now(self) -> float | None:
        t = self.truth.latest
        return None if t is None else t.header.stamp_s

    def _watching(self) -> bool:
        st = self.state.latest
        return st is not None and st.listening and st.mode == "watching"

    async def ready(self, timeout_s: float = READY_TIMEOUT_S) -> bool:
        """Until the interface watches and has fed a frame to its detectors since (so a spot that
        appears now rises over a background); False after ``timeout_s`` wall, at most
        `READY_TIMEOUT_S` (the user points anyway)."""
        t_end = time.monotonic() + min(READY_TIMEOUT_S, timeout_s)
        frames0 = None
        while time.monotonic() < t_end:
            st = self.state.latest
            if st is not None and st.listening:
                if frames0 is None:
                    frames0 = st.omni_frames_watched
                elif st.omni_frames_watched > frames0:
                    return True
            else:
                frames0 = None
            await asyncio.sleep(0.05)
        return False

    async def wait_click(self, clicks, target_world_m, timeout_s: float, accept=None) -> Click | None:
        """The next click ``accept`` takes (any, by default) within ``timeout_s`` wall, the laser on
        at the target; after `REPOINT_AFTER_S` of robot time watched without one, off for
        `LASER_OFF_S` and on again. None at the timeout (the laser is left on: the caller's pictures)."""
        t_end = time.monotonic() + timeout_s
        t_on = self._robot_now()
        while (left := t_end - time.monotonic()) > 0:
            try:
                click = await clicks.get(timeout=min(0.25, left))
                if accept is None or accept(click):
                    return click
                continue
            except asyncio.TimeoutError:
                pass
            now = self._robot_now()
            if now is None or t_on is None:
                t_on = now
                continue
            if now - t_on >= REPOINT_AFTER_S and self._watching():
                self.off()
                try:
                    await self.truth.wait(lambda t, t0=now: t.header.stamp_s >= t0 + LASER_OFF_S, min(10.0, max(0.1, left)), "the laser off")
                except asyncio.TimeoutError:
                    pass
                self.on(target_world_m)
                self.repoints += 1
                t_on = self._robot_now()
        return None


class User:
    """The simulated user: aims the laser at what a trial names, until the robot takes the click."""

    def __init__(self, bus: Bus, truth: TruthLog, object_heights_m: dict[str, float] | None = None,
                 snapshot_dir: Path | str | None = None) -> None:
        self.bus = bus
        self.truth = truth
        self.heights = object_heights_m or {}
        self.snapshot_dir = snapshot_dir   # pictures of a click that never came (None: none)
        self.missed = 0
        self.pictures: list[str] = []
        self.clicks = bus.subscribe(bus.keys.click, Click, Fifo(16))
        self.pointer = Pointer(bus, truth)

    async def _spot_now(self, settle_s: float = 0.1, timeout_s: float = 2.0):
        """The true laser spot in a Truth sample at least ``settle_s`` of robot time after now."""
        now = self.truth.latest
        t0 = -math.inf if now is None else now.header.stamp_s
        try:
            tr = await self.truth.wait(lambda t: t.header.stamp_s >= t0 + settle_s, timeout_s, "the laser's spot")
        except asyncio.TimeoutError:
            return None
        return tr.laser_spot_world_m

    async def _visible(self, target: np.ndarray, alternatives_m) -> np.ndarray:
        """A user who sees their spot land on something else (the robot, after it drove closer)
        points at another spot of the same thing they mean (another place on the table top), as
        a person would: the first of target, *alternatives whose spot lands on it; else target."""
        for cand in (target, *(np.asarray(a, float) for a in alternatives_m)):
            if cand is not target:
                self._point_at(cand)
            if spot_on_aim(await self._spot_now(), cand):
                return cand
        self._point_at(target)
        return target

    async def _picture_missed(self) -> None:
        """A click that never came: the robot's omni view and the chase camera with the laser still
        on, into ``snapshot_dir``/missed_click<n> (whether the spot was in view, or what hid it)."""
        if self.snapshot_dir is None:
            return
        self.missed += 1
        out = Path(self.snapshot_dir) / f"missed_click{self.missed}"
        try:
            rep = await self.bus.query(self.bus.keys.sim_snapshot, SnapshotRequest(out_dir=str(out), cameras=["chase", "omni"]),
                                       SnapshotReply, timeout=60)
            self.pictures.extend(rep.paths)
        except Exception:  # noqa: BLE001 - a picture is not a verdict
            pass

    def _point_at(self, target) -> None:
        """The laser on, at a world point."""
        self.pointer.on(target)

    def target_world(self, aim: Aim, scenario) -> np.ndarray:
        """Where the user aims: an object's centre (its bottom centre + half its height), a point,
        the seated person's face, a Post-it."""
        if aim.kind == "point":
            return np.asarray(aim.point_m, float)
        if aim.kind == "object":
            tr = self.truth.latest
            o = next((o for o in tr.objects if o.name == aim.name), None)
            if o is None:
                raise KeyError(f"no object {aim.name!r} in the sim's truth")
            return np.asarray(o.pose.position_m) + (0.0, 0.0, self.heights.get(aim.name, 0.0) / 2)
        if aim.kind == "face":
            # the human button (003 sec IV: a cylinder of radius t_f around the face): the user points at
            # the floor at their feet, as `elle demo` does (eval.fetch.SELF_LOCAL_M). Not at their own face:
            # the sim's pointer ray passes through the user's body (so their hand and arm never block
            # it), so a spot aimed at their face lands behind them, out of the button, or nowhere
            return human_button_world(scenario.person)
        if aim.kind == "postit":
            w = scenario.walls[aim.wall]
            s, zt = w.targets_m[aim.index]
            d = np.subtract(w.end_m, w.start_m)
            length = float(np.hypot(*d))
            u = d / length
            nrm = np.array([-u[1], u[0]])                     # the front is on the left of start -> end
            xy = np.asarray(w.start_m) + u * s + nrm * (w.thickness_m / 2 + 0.001)
            return np.array([xy[0], xy[1], zt])
        raise ValueError(f"unknown aim {aim.kind!r}")

    async def click(self, aim: Aim, scenario, *, ask: bool, timeout_s: float = 90.0) -> tuple[Click | None, np.ndarray, str]:
        """Shine the laser at the aim until the interface publishes a click (or the timeout).
        ``ask``: the user first asks the robot to watch (a ClickRequest, as the demo does); a
        second click answers the robot's own request. Returns (click or None, aimed world point, why not)."""
        k = self.bus.keys
        while self.clicks.get_nowait() is not None:
            pass
        target = self.target_world(aim, scenario)
        if ask:
            self.bus.publish(k.click_request, ClickRequest(reason="the evaluation's user points", timeout_s=timeout_s))
        t_end = time.monotonic() + timeout_s
        repoints0 = self.pointer.repoints
        await self.pointer.ready(timeout_s)
        self._point_at(target)
        try:
            if aim.alternatives_m:
                target = await self._visible(target, aim.alternatives_m)
            click = await self.pointer.wait_click(self.clicks, target, max(1.0, t_end - time.monotonic()))
            if click is not None:
                return click, target, ""
            await self._picture_missed()
            return None, target, (f"no click within {timeout_s:.0f} s of the laser on ({self.pointer.repoints - repoints0} time(s) "
                                  "off and on again)") + spot_note(None if self.truth.latest is None else self.truth.latest.laser_spot_world_m, target)
        finally:
            self.pointer.off()


class EvalStack:
    """A whole stack under the supervisor, for one protocol run."""

    def __init__(self, run_dir: Path, scenario: str, executive: dict[str, Any] | None = None,
                 base: Path = REPO / "compose" / "sim.toml", speed: float | str = "max", without: tuple[str, ...] = (),
                 scenario_dirs: tuple[str, ...] = (), ident: int = 0) -> None:
        self.speed, self.without, self.scenario_dirs = speed, without, scenario_dirs
        self.ident = ident                 # several stacks of one run (--parallel) each get their own files and namespace
        self.run_dir = run_dir
        self.scenario = scenario
        self.executive = executive or {}
        self.base = base
        self.proc: subprocess.Popen | None = None
        self.bus: Bus | None = None
        self.starts = 0
        self.fresh = False                 # started and no trial run on it yet
        self.restarts_seen: dict[str, int] = {}
        self.truth: TruthLog | None = None

    async def start(self, timeout_s: float = 120.0) -> StackStatus:
        self.port = free_port()
        self.ns = f"eval{os.getpid()}s{self.ident}x{self.starts}"
        self.starts += 1
        tag = "" if self.ident == 0 else f"-{self.ident}"
        compose = self.run_dir / f"stack{tag}.toml"
        compose.write_text(compose_for_eval(self.base, self.scenario, self.executive, self.speed, self.without,
                                            self.scenario_dirs))
        self.log = open(self.run_dir / f"stack{tag}{'-' if tag else ''}{self.starts}.log", "w")
        env = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
        self.proc = subprocess.Popen([sys.executable, "-m", "services.cli", "up", str(compose), "--no-colour",
                                      "--listen", f"tcp/127.0.0.1:{self.port}", "--stack-namespace", self.ns],
                                     stdout=self.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, cwd=REPO)
        t_end = time.monotonic() + 30
        while True:
            try:
                bus = Bus(BusOptions(namespace=self.ns, connect=[f"tcp/127.0.0.1:{self.port}"], connect_timeout_s=2), name="eval")
                await bus.open()
                break
            except Exception:
                if time.monotonic() > t_end or self.proc.poll() is not None:
                    raise RuntimeError(f"the supervisor's router did not come up (see {self.log.name})") from None
                await asyncio.sleep(0.3)
        self.bus = bus
        self.truth = TruthLog(bus)         # the sim's truth over this stack's life
        st = await self.wait_alive(timeout_s)
        self.restarts_seen = {s.name: s.restarts for s in st.services}
        self.fresh = True
        return st

    async def status(self) -> StackStatus:
        return await self.bus.query(self.bus.keys.supervisor("status"), Empty(), StackStatus, timeout=5)

    async def wait_alive(self, timeout_s: float) -> StackStatus:
        t_end = time.monotonic() + timeout_s
        last: StackStatus | None = None
        while time.monotonic() < t_end:
            try:
                last = await self.status()
                if all(s.alive for s in last.services):
                    return last
            except QueryError:
                pass
            if self.proc.poll() is not None:
                break
            await asyncio.sleep(0.25)
        dead = [s.name for s in last.services if not s.alive] if last else ["(no status)"]
        raise RuntimeError(f"the stack was not alive within {timeout_s:.0f} s: {', '.join(dead)}")

    async def health(self) -> str:
        """'' when every service is alive and none restarted since the last look; else why not."""
        try:
            st = await self.status()
        except QueryError as exc:
            return f"the supervisor does not answer ({exc})"
        bad = [f"{s.name} ({s.state})" for s in st.services if not s.alive]
        restarted = [s.name for s in st.services if s.restarts > self.restarts_seen.get(s.name, 0)]
        self.restarts_seen = {s.name: s.restarts for s in st.services}
        if bad:
            return "not alive: " + ", ".join(bad)
        if restarted:
            return "restarted: " + ", ".join(restarted)
        return ""

    async def settle_executive(self, timeout_s: float = 30.0) -> bool:
        """Stop what the executive still runs before the next trial (a late click of the last one
        started a behaviour, or it still waits for a second click): the next trial starts with it
        waiting. False when it never came back to waiting."""
        from schemas.executive import ExecutiveState, StopRequest

        k = self.bus.keys
        sub = self.bus.subscribe(k.service("executive", "state"), ExecutiveState, Latest())
        try:
            st = await sub.wait_for(lambda s: True, 5)
            if st.mode == "waiting" and not st.waiting_for_click:
                return True
            self.bus.publish(k.service("executive", "stop"), StopRequest(reason="the evaluation's next trial"))
            await sub.wait_for(lambda s: s.mode == "waiting" and not s.waiting_for_click, timeout_s)
            return True
        except asyncio.TimeoutError:
            return False
        finally:
            sub.close()

    async def reset(self, scenario: str, seed: int) -> str:
        from schemas.common import Ack

        ack = await self.bus.query(self.bus.keys.sim_reset, ResetRequest(scenario=scenario, seed=seed), Ack, timeout=60)
        return ack.reason

    async def stop(self) -> None:
        if self.bus is not None:
            try:
                await self.bus.close()
            except Exception:
                pass
            self.bus = None
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                await asyncio.to_thread(self.proc.wait, 30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        if self.proc is not None:
            self.log.close()
        self.proc = None

    async def restart(self) -> StackStatus:
        await self.stop()
        return await self.start()
