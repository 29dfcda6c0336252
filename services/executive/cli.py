"""``elle watch`` and ``elle stop``: what the robot is doing, live, and the stop.

    elle watch                 one live line: robot state, mode, behaviour, step, progress, last reason
    elle watch --once          print the current state and exit
    elle watch --until-idle    exit 0 when the running behaviour ends (1 if it did not succeed)
    elle stop [REASON]         cancel the running behaviour (the actions' owners stop their actuators)
"""

from __future__ import annotations

import argparse
import asyncio
import shutil
import sys


def register(sub: argparse._SubParsersAction) -> None:
    w = sub.add_parser("watch", help="the executive's state, live (robot state, behaviour, step, progress, last reason)")
    w.add_argument("--once", action="store_true", help="print the state once and exit")
    w.add_argument("--until-idle", action="store_true", help="exit when the running behaviour ends (0 if it succeeded)")
    w.add_argument("--timeout", type=float, default=0.0, help="give up after this many wall seconds (0: never)")
    w.set_defaults(fn=_watch)
    s = sub.add_parser("stop", help="stop the running behaviour")
    s.add_argument("reason", nargs="?", default="stop requested from the command line")
    s.set_defaults(fn=_stop)


def _bar(p: float, width: int = 16) -> str:
    n = int(round(max(0.0, min(1.0, p)) * width))
    return "[" + "#" * n + "-" * (width - n) + "]"


def format_state(st) -> str:
    """One line for a person (also used by the demo and the eval harness)."""
    what = st.behaviour or "-"
    step = f" / {st.step}" if st.step else ""
    last = f"  last: {st.last_outcome} - {st.last_reason}" if st.last_outcome else ""
    faults = f"  FAULT: {'; '.join(st.faults)}" if st.faults else ""
    ask = "  (waiting for your click)" if st.waiting_for_click else ""
    return f"{st.robot_state:17s} {st.mode:8s} {what}{step} {_bar(st.progress)}{ask}{faults}{last}"


def _watch(args) -> int:
    from schemas.executive import ExecutiveState
    from services.common.bus import Latest
    from services.common.client import with_bus

    async def run(bus) -> int:
        k = bus.keys
        states = bus.subscribe(k.service("executive", "state"), ExecutiveState, Latest())
        loop = asyncio.get_running_loop()
        t_end = loop.time() + args.timeout if args.timeout > 0 else None
        tty = sys.stdout.isatty()
        cols = shutil.get_terminal_size((120, 20)).columns
        last_line = ""
        seen_busy = False
        while True:
            rem = None if t_end is None else t_end - loop.time()
            if rem is not None and rem <= 0:
                print("\nno executive state in time" if not last_line else "\ntimed out", file=sys.stderr)
                return 2
            try:
                st = await asyncio.wait_for(states.get(), min(rem, 1.0) if rem is not None else 1.0)
            except asyncio.TimeoutError:
                continue
            line = format_state(st)
            if line != last_line:
                if tty:
                    print("\r" + line[:cols - 1].ljust(min(len(last_line), cols - 1)), end="", flush=True)
                else:
                    print(line, flush=True)
                last_line = line
            if args.once:
                if tty:
                    print()
                return 0
            seen_busy = seen_busy or st.mode in ("busy", "stopping")
            if args.until_idle and seen_busy and st.mode not in ("busy", "stopping"):
                if tty:
                    print()
                return 0 if st.last_outcome == "succeeded" else 1

    return asyncio.run(with_bus(args, run))


def _stop(args) -> int:
    from schemas.executive import StopRequest
    from services.common.client import with_bus

    async def run(bus) -> int:
        bus.publish(bus.keys.service("executive", "stop"), StopRequest(reason=args.reason[:200]), lane="safety")
        await asyncio.sleep(0.1)  # let the put leave before the session closes
        print("stop sent")
        return 0

    return asyncio.run(with_bus(args, run))
