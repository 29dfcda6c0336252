"""``elle bench bus [--json]``: round-trip time over the Bus beside raw zenoh-python, same run.

A router runs in this process and an echo peer in a subprocess. For each payload (64 B, 64 KB,
1 MB of bytes, and a 64k-point `PointCloud`), the Bus side publishes a typed message and awaits
the typed echo (encode, asyncio hand-over and decode on both ends); the raw side does the same
with zenoh-python puts and callbacks on bytes only (the echo takes the payload out as
``bytes`` and puts it back, as any Python consumer must; the pinger waits on a thread event). Blocks of the two alternate so machine
noise hits both alike; the figure to read is the ratio. Also times the codec on the cloud.

    elle bench bus --json
    elle bench bus --quick      # fewer round trips
    elle bench bus --shm on     # with Zenoh's shared-memory transport (the Bus default is off)

Session growth (issue 14): short-lived client sessions in subprocesses each put a few payloads of
4 KB (above Zenoh's 3 KB shared-memory threshold) and 2 KB on a key this process subscribes to;
the figure is this process's RSS growth per session (it hosts the router, like the supervisor).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np
import zenoh
from pydantic import Field

from schemas.codec import Message, decode, encode
from schemas.common import Header
from schemas.perception import PointCloud

from services.common.bus import Bus, BusOptions, Fifo
from services.common.local_stack import free_port

PAYLOADS = {"64B": 64, "64KB": 64 * 1024, "1MB": 1024 * 1024, "cloud64k": None}
TARGET_RTT_RATIO = 1.3
TARGET_CODEC_MS = 0.5


class Blob(Message):
    """Opaque bytes, for the benchmark."""

    header: Header = Header()
    data: bytes = Field(default=b"")


def _cloud(n: int = 65536) -> PointCloud:
    rng = np.random.default_rng(0)
    return PointCloud(points_m=rng.random((n, 3), dtype=np.float32))


# -- the echo peer (subprocess) --------------------------------------------------------------------
async def _echo_main(endpoint: str, ns: str) -> None:
    opts = BusOptions(namespace=ns, connect=[endpoint])
    async with Bus(opts, name="bench-echo") as bus:
        raw = bus.session
        raw_pubs = {name: raw.declare_publisher(f"{ns}/bench/raw/pong/{name}") for name in PAYLOADS}

        def raw_echo(name: str):
            pub = raw_pubs[name]

            def cb(sample: Any) -> None:
                # what any Python consumer does: take the bytes out, then send them back
                pub.put(sample.payload.to_bytes())

            return cb

        for name in PAYLOADS:
            raw.declare_subscriber(f"{ns}/bench/raw/ping/{name}", zenoh.handlers.Callback(raw_echo(name), indirect=False))
        loop = asyncio.get_running_loop()
        async_pubs = {name: raw.declare_publisher(f"{ns}/bench/rawasync/pong/{name}") for name in PAYLOADS}

        def async_echo(name: str):
            pub = async_pubs[name]

            def cb(sample: Any) -> None:  # the Bus's own architecture, without the Bus: hand over, then put
                loop.call_soon_threadsafe(pub.put, sample.payload.to_bytes())

            return cb

        for name in PAYLOADS:
            raw.declare_subscriber(f"{ns}/bench/rawasync/ping/{name}", zenoh.handlers.Callback(async_echo(name), indirect=False))
        for name in PAYLOADS:
            model = PointCloud if name == "cloud64k" else Blob
            pub = bus.publisher(f"{ns}/bench/bus/pong/{name}", model)
            bus.subscribe(f"{ns}/bench/bus/ping/{name}", model, Fifo(4), pub.put)
        bus.declare_token(f"{ns}/live/bench-echo")
        await asyncio.Event().wait()


# -- the measuring side ------------------------------------------------------------------------------
class _RawPinger:
    def __init__(self, session: Any, ns: str, name: str):
        self.pub = session.declare_publisher(f"{ns}/bench/raw/ping/{name}")
        self.event = threading.Event()
        self.sub = session.declare_subscriber(f"{ns}/bench/raw/pong/{name}", zenoh.handlers.Callback(self._on, indirect=False))

    def _on(self, sample: Any) -> None:
        sample.payload.to_bytes()
        self.event.set()

    def rtt(self, payload: bytes, timeout: float = 5.0) -> float:
        self.event.clear()
        t = time.perf_counter()
        self.pub.put(payload)
        if not self.event.wait(timeout):
            raise TimeoutError("raw echo did not answer")
        return time.perf_counter() - t


class _AsyncRawPinger:
    """zenoh-python in an asyncio program, as the DESIGN asks of every service: the callback copies
    the payload out and hands it to the loop; no typing, no codec."""

    def __init__(self, session: Any, ns: str, name: str):
        self.loop = asyncio.get_running_loop()
        self.pub = session.declare_publisher(f"{ns}/bench/rawasync/ping/{name}")
        self.fut: asyncio.Future | None = None
        self.sub = session.declare_subscriber(f"{ns}/bench/rawasync/pong/{name}", zenoh.handlers.Callback(self._on, indirect=False))

    def _set(self, data: bytes) -> None:
        if self.fut is not None and not self.fut.done():
            self.fut.set_result(data)

    def _on(self, sample: Any) -> None:
        self.loop.call_soon_threadsafe(self._set, sample.payload.to_bytes())

    async def rtt(self, payload: bytes, timeout: float = 5.0) -> float:
        self.fut = self.loop.create_future()
        t = time.perf_counter()
        self.pub.put(payload)
        await asyncio.wait_for(self.fut, timeout)
        return time.perf_counter() - t


async def _bus_rtt(pub: Any, sub: Any, msg: Message) -> float:
    t = time.perf_counter()
    pub.put(msg)
    await sub.get(timeout=5.0)
    return time.perf_counter() - t


def _pct(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs) * 1e6, q))


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


_SESSION_SCRIPT = """
import json, sys, time, zenoh
c = zenoh.Config()
c.insert_json5("mode", '"client"')
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("transport/shared_memory/enabled", sys.argv[4])
s = zenoh.open(c)
for _ in range(5):
    s.put(sys.argv[2], bytes(int(sys.argv[3])))
time.sleep(0.2)
s.close()
"""


async def _session_growth(bus: Bus, endpoint: str, ns: str, size: int, sessions: int, shm: bool) -> dict:
    """RSS growth of this process (router + a subscriber) per short-lived client session that
    puts ``size``-byte payloads."""
    got = [0]
    sub = bus.session.declare_subscriber(f"{ns}/bench/mem/{size}", lambda _s: got.__setitem__(0, got[0] + 1))
    try:
        await asyncio.sleep(0.3)
        r0 = _rss_mb()
        after: list[float] = []  # this process's RSS after each session
        for _ in range(sessions):
            await asyncio.to_thread(subprocess.run, [sys.executable, "-c", _SESSION_SCRIPT, endpoint, f"{ns}/bench/mem/{size}",
                                                     str(size), "true" if shm else "false"], timeout=60, check=False)
            await asyncio.sleep(0.2)
            after.append(_rss_mb())
        await asyncio.sleep(0.5)
        growth = _rss_mb() - r0
    finally:
        sub.undeclare()
    half = sessions // 2
    # does it level off? the growth over the second half of the sessions, per session
    late = (after[-1] - after[half - 1]) / (sessions - half) if half >= 1 else float("nan")
    return {"payload_bytes": size, "sessions": sessions, "received": got[0], "rss_growth_mb": round(growth, 2),
            "rss_growth_mb_per_session": round(growth / sessions, 2),
            "rss_growth_mb_per_session_second_half": round(late, 3),
            "rss_mb_after_each_session": [round(x - r0, 2) for x in after]}


async def _measure(args: argparse.Namespace) -> dict:
    if args.shm is not None:
        os.environ["ELLE_ZENOH_SHM"] = "1" if args.shm == "on" else "0"  # BusOptions' default, here and in the echo peer
    shm = os.environ.get("ELLE_ZENOH_SHM", "0") == "1"
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    ns = f"bench{os.getpid()}"
    router = zenoh.open(BusOptions(mode="router", connect=[], listen=[endpoint]).zenoh_config())
    env = dict(os.environ)
    echo = subprocess.Popen([sys.executable, "-m", "eval.bench.bus", "--echo", endpoint, "--ns", ns], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        async with Bus(BusOptions(namespace=ns, connect=[endpoint]), name="bench") as bus:
            if not await bus.wait_alive(f"{ns}/live/bench-echo", 20):
                raise RuntimeError("the echo peer did not start")
            counts = {"64B": 2000, "64KB": 1000, "1MB": 200, "cloud64k": 200}
            if args.quick:
                counts = {k: max(20, v // 10) for k, v in counts.items()}
            bus_p50, bus_p99, raw_p50, raw_p99, thr_p50, thr_p99 = {}, {}, {}, {}, {}, {}
            for name, size in PAYLOADS.items():
                if size is None:
                    msg: Message = _cloud()
                    raw_payload = encode(msg)  # the same bytes on the wire
                    model: type[Message] = PointCloud
                else:
                    raw_payload = os.urandom(size)
                    msg = Blob(data=raw_payload)
                    model = Blob
                pinger = _RawPinger(bus.session, ns, name)
                apinger = _AsyncRawPinger(bus.session, ns, name)
                pub = bus.publisher(f"{ns}/bench/bus/ping/{name}", model)
                sub = bus.subscribe(f"{ns}/bench/bus/pong/{name}", model, Fifo(4))
                for _ in range(20):  # warm up until every path answers
                    try:
                        await asyncio.to_thread(pinger.rtt, raw_payload, 0.5)
                        await apinger.rtt(raw_payload, 0.5)
                        await _bus_rtt(pub, sub, msg)
                    except (TimeoutError, asyncio.TimeoutError):
                        continue
                thr_t: list[float] = []
                raw_t: list[float] = []
                bus_t: list[float] = []
                block = max(10, counts[name] // 10)
                while len(bus_t) < counts[name]:  # alternate blocks: noise hits all three alike
                    for _ in range(block):
                        thr_t.append(pinger.rtt(raw_payload))  # blocking on purpose: no loop at all
                    for _ in range(block):
                        raw_t.append(await apinger.rtt(raw_payload))
                    for _ in range(block):
                        bus_t.append(await _bus_rtt(pub, sub, msg))
                bus_p50[name], bus_p99[name] = _pct(bus_t, 50), _pct(bus_t, 99)
                raw_p50[name], raw_p99[name] = _pct(raw_t, 50), _pct(raw_t, 99)
                thr_p50[name], thr_p99[name] = _pct(thr_t, 50), _pct(thr_t, 99)
                sub.close()
            n_sessions = args.sessions or (3 if args.quick else 6)
            growth = [await _session_growth(bus, endpoint, ns, size, n_sessions, shm) for size in (4096, 2048)]
    finally:
        echo.kill()
        echo.wait(5)
        router.close()

    cloud = _cloud()
    codec_t = []
    for _ in range(50 if args.quick else 300):
        t = time.perf_counter()
        decode(PointCloud, encode(cloud))
        codec_t.append(time.perf_counter() - t)
    ratio = {k: bus_p50[k] / raw_p50[k] for k in PAYLOADS}
    codec_ms = float(np.percentile(codec_t, 50) * 1e3)
    return {
        "bus_rtt_p50_us": bus_p50,
        "bus_rtt_p99_us": bus_p99,
        "raw_rtt_p50_us": raw_p50,
        "raw_rtt_p99_us": raw_p99,
        "raw_thread_rtt_p50_us": thr_p50,
        "raw_thread_rtt_p99_us": thr_p99,
        "rtt_ratio_p50": ratio,
        "rtt_ratio_vs_thread_p50": {k: bus_p50[k] / thr_p50[k] for k in PAYLOADS},
        "cloud_codec_ms": codec_ms,
        "shared_memory": shm,
        "session_growth": growth,
        "targets": {"rtt_ratio_max": TARGET_RTT_RATIO, "cloud_codec_ms_max": TARGET_CODEC_MS},
        "meets_targets": bool(all(r <= TARGET_RTT_RATIO for r in ratio.values()) and codec_ms <= TARGET_CODEC_MS),
        "machine": {"cpus": os.cpu_count()},
    }


def run(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="elle bench bus")
    p.add_argument("--quick", action="store_true", help="a tenth of the round trips")
    p.add_argument("--shm", choices=["on", "off"], default=None, help="Zenoh shared memory (default: $ELLE_ZENOH_SHM, else off)")
    p.add_argument("--sessions", type=int, default=0, help="client sessions per payload size for the session growth "
                   "(default 6, --quick 3); more show whether the growth levels off")
    args = p.parse_args(argv)
    return asyncio.run(_measure(args))


def report(r: dict) -> str:
    lines = ["Bus vs raw zenoh-python round trip over a loopback router (microseconds)",
             f"{'payload':<10} {'bus p50':>9} {'raw p50':>9} {'ratio':>6} {'thread p50':>11} {'ratio':>6} {'bus p99':>9} {'raw p99':>9}"]
    for k in PAYLOADS:
        lines.append(f"{k:<10} {r['bus_rtt_p50_us'][k]:>9.0f} {r['raw_rtt_p50_us'][k]:>9.0f} {r['rtt_ratio_p50'][k]:>6.2f}"
                     f" {r['raw_thread_rtt_p50_us'][k]:>11.0f} {r['rtt_ratio_vs_thread_p50'][k]:>6.2f}"
                     f" {r['bus_rtt_p99_us'][k]:>9.0f} {r['raw_rtt_p99_us'][k]:>9.0f}")
    lines.append(f"cloud64k encode+decode: {r['cloud_codec_ms']:.3f} ms (target <= {TARGET_CODEC_MS} ms)")
    lines.append(f"targets met: {r['meets_targets']} (ratio <= {TARGET_RTT_RATIO})")
    lines.append(f"shared memory {'on' if r['shared_memory'] else 'off'}; this process's RSS growth per client session:")
    for g in r["session_growth"]:
        lines.append(f"  {g['payload_bytes']:>5} B payloads: {g['rss_growth_mb_per_session']:.2f} MB/session "
                     f"({g['sessions']} sessions, {g['received']} payloads received; second half "
                     f"{g['rss_growth_mb_per_session_second_half']:.3f} MB/session)")
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--echo", required=True)
    ap.add_argument("--ns", required=True)
    a = ap.parse_args()
    asyncio.run(_echo_main(a.echo, a.ns))
