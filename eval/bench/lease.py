"""``elle bench lease [--json]``: how late do lease renewals get under load? (issue 14)

Navigation's base lease (1 s TTL, renewed every TTL/4 of robot time) lapsed mid-drive a few times
with the machine at load 6-15 on 2 cores. This runs the sim (the lease driver, speed 1) on a
private router, holds a 1 s lease on the base from this process with `services.common.lease.Lease`
(as navigation does), and for each ``--busy`` count starts that many CPU-bound processes and, with
``--handler-ms``, a handler in the holder's own event loop that blocks it that long every 100 ms
(a busy service). Figures per load:

- ``renew_rtt_ms``: p50 / p99 / max of the renewal query's round trip (holder -> sim -> holder);
- ``renew_gap_s_max``: the longest wall time between two granted renewals (the lease lapses when
  both this and the robot-time gap pass the TTL);
- ``holder_loop_lag_ms``: p99 / max lateness of a 10 ms sleep in the holder's loop (starvation);
- ``sim_clock_gap_s_max``: the longest wall gap between two of the sim's clock messages (its loop);
- ``lost``: the lease lapsed or a renewal was refused; with ``--retake`` (``retake_lapsed``, as
  navigation holds the base) ``retaken`` counts the lapses taken back instead.

    elle bench lease --json [--busy 0 4 8] [--seconds 20] [--handler-ms 0]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import subprocess
import sys
import time

import numpy as np

from schemas.sim import Clock
from services.common.bus import Fifo
from services.common.clock import Clock as RobotClock
from services.common.lease import Lease
from services.common.local_stack import local_stack

BUSY = "while True:\n    pass\n"


def _pct(xs: list[float], q: float) -> float | None:
    return round(float(np.percentile(xs, q)), 1) if xs else None


async def _one(bus, clock: RobotClock, busy: int, seconds: float, handler_ms: float, ttl_s: float, retake: bool,
               hog_nice: int | None = None) -> dict:
    def at_nice() -> None:  # the hogs above (or below) the stack in priority, like other work on the machine
        if hog_nice is not None:
            os.setpriority(os.PRIO_PROCESS, 0, hog_nice)

    hogs = [subprocess.Popen([sys.executable, "-c", BUSY], preexec_fn=at_nice) for _ in range(busy)]
    rtts: list[float] = []
    granted_at: list[float] = []
    lags: list[float] = []
    ticks: list[float] = []
    sub = bus.subscribe(bus.keys.sim_clock, Clock, Fifo(100_000), lambda _c: ticks.append(time.monotonic()))
    real_ask = bus.ask

    async def timed_ask(spec, req, timeout=None):
        t0 = time.monotonic()
        rep = await real_ask(spec, req, timeout=timeout)
        if req.op == "renew":
            rtts.append((time.monotonic() - t0) * 1e3)
            if rep.granted:
                granted_at.append(time.monotonic())
        return rep

    bus.ask = timed_ask
    stop = asyncio.Event()

    async def lag_probe() -> None:
        while not stop.is_set():
            t0 = time.monotonic()
            await asyncio.sleep(0.01)  # wall on purpose: this measures the holder's loop
            lags.append((time.monotonic() - t0 - 0.01) * 1e3)

    async def handler() -> None:  # a busy service's handlers: block the loop handler_ms every 100 ms
        while not stop.is_set():
            t_end = time.monotonic() + handler_ms / 1e3
            while time.monotonic() < t_end:
                pass
            await asyncio.sleep(0.1)

    tasks = [asyncio.ensure_future(lag_probe())] + ([asyncio.ensure_future(handler())] if handler_ms > 0 else [])
    try:
        await asyncio.sleep(1.0)  # the hogs get going
        lease = await Lease(bus, clock, "bench", ["base"], ttl_s=ttl_s, retake_lapsed=retake).acquire()
        granted_at.append(time.monotonic())
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end and not lease.lost.is_set():
            await asyncio.sleep(0.1)
        lost = lease.lost.is_set()
        reason = lease.lost_reason
        retaken = lease.retaken
        await lease.release()
    finally:
        stop.set()
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        bus.ask = real_ask
        sub.close()
        for h in hogs:
            h.kill()
        for h in hogs:
            h.wait()
    gaps = np.diff(granted_at) if len(granted_at) > 1 else np.array([])
    tg = np.diff(ticks) if len(ticks) > 1 else np.array([])
    return {
        "busy_processes": busy, "hog_nice": hog_nice, "stack_nice": os.getpriority(os.PRIO_PROCESS, 0), "handler_ms": handler_ms, "renewals": len(rtts),
        "renew_rtt_ms": {"p50": _pct(rtts, 50), "p99": _pct(rtts, 99), "max": _pct(rtts, 100)},
        "renew_gap_s_max": round(float(gaps.max()), 3) if gaps.size else None,
        "holder_loop_lag_ms": {"p99": _pct(lags, 99), "max": _pct(lags, 100)},
        "sim_clock_gap_s_max": round(float(tg.max()), 3) if tg.size else None,
        "lost": lost, "lost_reason": reason[:160], "retake_lapsed": retake, "retaken": retaken,
    }


async def _measure(a: argparse.Namespace) -> dict:
    async with local_stack({"sim": {"speed": 1.0, "scenario": "empty_chair", "cameras": []}}) as bus:
        clock = RobotClock(bus)
        bus.clock = clock
        await asyncio.sleep(1.0)  # the clock has its first sim time
        runs = [await _one(bus, clock, n, a.seconds, a.handler_ms, a.ttl_s, a.retake, a.hog_nice) for n in a.busy]
    return {"ttl_s": a.ttl_s, "seconds": a.seconds, "runs": runs}


def run(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="elle bench lease")
    p.add_argument("--busy", type=int, nargs="+", default=[0, 4, 8], help="CPU-bound processes per measurement")
    p.add_argument("--seconds", type=float, default=20.0, help="wall seconds per measurement")
    p.add_argument("--handler-ms", type=float, default=0.0, help="block the holder's loop this long every 100 ms")
    p.add_argument("--ttl-s", type=float, default=1.0, help="the lease TTL (navigation's base lease: 1 s)")
    p.add_argument("--hog-nice", type=int, default=None, help="the busy processes' niceness (default: this process's)")
    p.add_argument("--retake", action="store_true", help="Lease(retake_lapsed=True), as navigation holds the base")
    p.add_argument("--json", action="store_true", help="(handled by the cli; accepted here too)")
    return asyncio.run(_measure(p.parse_args(argv)))


def report(r: dict) -> str:
    lines = [f"lease TTL {r['ttl_s']} s, {r['seconds']} s per load"]
    for x in r["runs"]:
        lines.append(f"  busy {x['busy_processes']:>2} (nice {x['hog_nice']}, stack {x['stack_nice']}) handler {x['handler_ms']:>4.0f} ms: renew rtt p50/p99/max "
                     f"{x['renew_rtt_ms']['p50']}/{x['renew_rtt_ms']['p99']}/{x['renew_rtt_ms']['max']} ms, longest gap "
                     f"{x['renew_gap_s_max']} s, holder loop lag p99/max {x['holder_loop_lag_ms']['p99']}/"
                     f"{x['holder_loop_lag_ms']['max']} ms, sim clock gap {x['sim_clock_gap_s_max']} s"
                     + (f", taken back {x['retaken']}x" if x["retaken"] else "")
                     + (f", LOST: {x['lost_reason']}" if x["lost"] else ""))
    return "\n".join(lines)


if __name__ == "__main__":
    import json

    print(json.dumps(run(sys.argv[1:]), indent=2))
