"""``elle bench lanes [--json]``: do small control samples survive a link full of camera frames?

The situation it stands for: the sim publishes the arm's state at 50 Hz (a few hundred bytes)
and a camera at 10 Hz (0.3-0.9 MB, hundreds of Zenoh batches) on one session, and a consumer of
both (the manipulation service and the hand camera) is starved of CPU for a moment, so it reads
its link slowly. Zenoh's queues towards it fill; a sample with congestion control DROP (every
sensor stream) that finds its queue full is dropped. Before the Bus had lanes, states and frames
shared one queue (priority DATA), and runs of consecutive arm states were lost: a hole longer
than the state's 0.2 s staleness bound stops a grasp (CI, stop 27).

A router runs in this process; a publisher subprocess puts, through `services.common.bus.Bus`,
a 50 Hz state stream and a camera-sized frame stream; a subscriber here takes both with raw
Zenoh callbacks, and its frame callback holds Zenoh's receive thread for ``--stall-ms`` per frame
(the starved consumer: while it holds, nothing is read from the link). Two modes alternate in
blocks, so machine noise hits both alike:

- ``one lane``: the state and the frames both at the default priority (the Bus before lanes);
- ``lanes``: the state on the "control" lane, the frames on "bulk" (the Bus now).

Figures per mode: states lost (%), the longest hole in the state stream (ms of stamps between two
received states, the figure a staleness bound sees), the state's p99 latency, frames received.

    elle bench lanes --json
    elle bench lanes --quick
"""

from __future__ import annotations

import argparse
import asyncio
import os
import subprocess
import sys
import time
from typing import Any

import numpy as np
from pydantic import Field

from schemas.codec import Message, decode
from schemas.common import Header

# Zenoh and the Bus are imported where they are used: the figures (`_figures`) are pure and unit-tested.

STATE_HZ = 50.0
FRAME_HZ = 10.0
FRAME_BYTES = 640 * 480 * 3  # an rgb8 VGA frame (0.92 MB): below the Bus's big-payload size, so DROP like any sensor
STATE_BOUND_S = 0.2  # the manipulation service's bound on hw/arm/state (motion.state_max_age_s)
MODES = ("one lane", "lanes")


class State(Message):
    """A numbered, stamped sample the size of an `ArmState`."""

    header: Header = Header()
    seq: int = 0
    positions: list[float] = Field(default_factory=lambda: [0.0] * 20)


class Frame(Message):
    header: Header = Header()
    seq: int = 0
    data: bytes = b""


# -- the publisher (subprocess) --------------------------------------------------------------------
async def _publish_main(endpoint: str, ns: str, mode: str, seconds: float) -> None:
    from services.common.bus import Bus, BusOptions

    lanes = mode == "lanes"
    async with Bus(BusOptions(namespace=ns, connect=[endpoint]), name="bench-lanes-pub") as bus:
        pub_state = bus.publisher(f"{ns}/bench/lanes/state", State, lane="control" if lanes else "data")
        pub_frame = bus.publisher(f"{ns}/bench/lanes/frame", Frame, lane="bulk" if lanes else "data")
        for _ in range(200):  # until the subscriber is matched
            if pub_state.matching and pub_frame.matching:
                break
            await asyncio.sleep(0.05)
        payload = os.urandom(FRAME_BYTES)
        t0 = time.monotonic()
        n_state = n_frame = 0
        while (now := time.monotonic() - t0) < seconds:
            while n_state / STATE_HZ <= now:
                pub_state.put(State(header=Header(stamp_s=n_state / STATE_HZ), seq=n_state))
                n_state += 1
            while n_frame / FRAME_HZ <= now:
                pub_frame.put(Frame(header=Header(stamp_s=n_frame / FRAME_HZ), seq=n_frame, data=payload))
                n_frame += 1
            await asyncio.sleep(0.002)
        print(n_state, n_frame, flush=True)  # how many were sent (stdout: a sample saying so could be dropped too)
        await asyncio.sleep(0.5)


# -- the starved subscriber (this process) ---------------------------------------------------------
class _Starved:
    def __init__(self, session: Any, ns: str, stall_s: float):
        self.states: list[tuple[int, float]] = []  # (seq, arrival monotonic)
        self.frames = 0
        self.sent: int | None = None  # states and frames the publisher sent (its stdout)
        self.frames_sent = 0
        self.t_first: float | None = None
        self.last_arrival = time.monotonic()
        self.stall_s = stall_s
        import zenoh

        cb = zenoh.handlers.Callback
        self._subs = [session.declare_subscriber(f"{ns}/bench/lanes/state", cb(self._on_state, indirect=False)),
                      session.declare_subscriber(f"{ns}/bench/lanes/frame", cb(self._on_frame, indirect=False))]

    def _on_state(self, sample: Any) -> None:
        msg = decode(State, bytes(sample.payload.to_bytes()))
        now = self.last_arrival = time.monotonic()
        if self.t_first is None and msg.seq == 0:
            self.t_first = now
        self.states.append((msg.seq, now))

    def _on_frame(self, _sample: Any) -> None:
        self.frames += 1
        time.sleep(self.stall_s)  # hold the receive thread: nothing more is read from the link meanwhile

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


def _figures(st: _Starved) -> dict:
    sent = st.sent or 0
    seqs = sorted({s for s, _ in st.states})
    got = len(seqs)
    holes = np.diff([-1] + seqs + [sent]) if sent else np.array([1])
    longest_hole_s = float(holes.max() / STATE_HZ)
    # latency: arrival minus the send schedule (the publisher sends seq n at n / STATE_HZ after its start,
    # and seq 0's arrival anchors the schedule)
    lat = []
    if st.t_first is not None:
        lat = [(t - st.t_first) - s / STATE_HZ for s, t in st.states]
    return {
        "states_sent": sent, "states_received": got,
        "states_lost_pct": round(100.0 * (sent - got) / sent, 2) if sent else float("nan"),
        "longest_state_hole_ms": round(1e3 * longest_hole_s, 1),
        "holes_over_bound": int(np.sum(holes / STATE_HZ > STATE_BOUND_S)) if sent else 0,
        "state_latency_p99_ms": round(float(np.percentile(lat, 99)) * 1e3, 1) if lat else float("nan"),
        "frames_sent": st.frames_sent, "frames_received": st.frames,
    }


async def _measure(args: argparse.Namespace) -> dict:
    import zenoh

    from services.common.bus import BusOptions
    from services.common.local_stack import free_port

    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    ns = f"lanes{os.getpid()}"
    router = zenoh.open(BusOptions(mode="router", connect=[], listen=[endpoint]).zenoh_config())
    sub_session = zenoh.open(BusOptions(namespace=ns, connect=[endpoint]).zenoh_config())
    per_mode: dict[str, list[dict]] = {m: [] for m in MODES}
    try:
        for _block in range(args.blocks):
            for mode in MODES:  # alternate: noise hits both alike
                st = _Starved(sub_session, ns, args.stall_ms / 1e3)
                proc = subprocess.Popen([sys.executable, "-m", "eval.bench.lanes", "--publish", endpoint, "--ns", ns,
                                         "--mode", mode, "--seconds", str(args.seconds)],
                                        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
                try:
                    out, err = await asyncio.to_thread(proc.communicate, None, args.seconds + 60.0)
                    if proc.returncode != 0 or not out.strip():
                        raise RuntimeError(f"the publisher ({mode}) failed: {err.decode(errors='replace')[-2000:]}")
                    st.sent, st.frames_sent = (int(v) for v in out.split()[-2:])
                    while time.monotonic() - st.last_arrival < 2.0:  # what is still in flight arrives
                        await asyncio.sleep(0.2)
                    per_mode[mode].append(_figures(st))
                finally:
                    st.close()
                    proc.wait(30)
    finally:
        sub_session.close()
        router.close()
    summary = {}
    for mode, runs in per_mode.items():
        sent = sum(r["states_sent"] for r in runs)
        got = sum(r["states_received"] for r in runs)
        summary[mode] = {
            "states_lost_pct": round(100.0 * (sent - got) / sent, 2) if sent else float("nan"),
            "longest_state_hole_ms": max(r["longest_state_hole_ms"] for r in runs),
            "holes_over_bound": sum(r["holes_over_bound"] for r in runs),
            "state_latency_p99_ms": max(r["state_latency_p99_ms"] for r in runs),
            "frames_received_pct": round(100.0 * sum(r["frames_received"] for r in runs)
                                         / max(1, sum(r["frames_sent"] for r in runs)), 1),
        }
    return {"summary": summary, "runs": per_mode, "stall_ms": args.stall_ms, "seconds_per_run": args.seconds,
            "blocks": args.blocks, "state_hz": STATE_HZ, "frame_hz": FRAME_HZ, "frame_bytes": FRAME_BYTES,
            "state_bound_ms": STATE_BOUND_S * 1e3, "machine": {"cpus": os.cpu_count()}}


def run(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="elle bench lanes")
    p.add_argument("--quick", action="store_true", help="one block of shorter runs")
    p.add_argument("--stall-ms", type=float, default=150.0,
                   help="how long the starved subscriber holds its receive thread per frame (ms)")
    p.add_argument("--seconds", type=float, default=0.0, help="seconds per run (default 12, --quick 8): the "
                   "subscriber falls behind by a third of the frames, so Zenoh's queues fill after the kernel's socket "
                   "buffers (a few MB on loopback), some 3-4 s into a run")
    p.add_argument("--blocks", type=int, default=0, help="blocks of (one lane, lanes) runs (default 2, --quick 1)")
    args = p.parse_args(argv)
    args.seconds = args.seconds or (8.0 if args.quick else 12.0)
    args.blocks = args.blocks or (1 if args.quick else 2)
    return asyncio.run(_measure(args))


def report(r: dict) -> str:
    lines = [f"A {r['state_hz']:.0f} Hz state beside {r['frame_hz']:.0f} Hz frames of {r['frame_bytes'] / 1e6:.2f} MB, to a "
             f"subscriber that holds its link {r['stall_ms']:.0f} ms per frame ({r['blocks']} x {r['seconds_per_run']:.0f} s per mode)",
             f"{'mode':<10} {'states lost':>12} {'longest hole':>13} {'holes > ' + str(int(r['state_bound_ms'])) + ' ms':>14} "
             f"{'state p99':>10} {'frames':>7}"]
    for mode, s in r["summary"].items():
        lines.append(f"{mode:<10} {s['states_lost_pct']:>11.2f}% {s['longest_state_hole_ms']:>10.0f} ms {s['holes_over_bound']:>14d} "
                     f"{s['state_latency_p99_ms']:>7.0f} ms {s['frames_received_pct']:>6.1f}%")
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--publish", required=True)
    ap.add_argument("--ns", required=True)
    ap.add_argument("--mode", choices=MODES, required=True)
    ap.add_argument("--seconds", type=float, required=True)
    a = ap.parse_args()
    asyncio.run(_publish_main(a.publish, a.ns, a.mode, a.seconds))
