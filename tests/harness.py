"""The contract-test harness: a loopback router, a service under test as a subprocess, typed
inputs and awaited outputs, and the bad-payload sweep every subscriber must survive.

    async def test_my_service(router, namespace):
        async with router.bus(namespace) as bus, ServiceUnderTest("perception", router, namespace) as svc:
            out = bus.subscribe(bus.keys.click, Click)
            bus.publish(bus.keys.click_in, Click(point_m=(1, 0, 0.7)))
            msg = await out.get(timeout=5)
            report = await bad_payload_sweep(bus, svc, [bus.keys.click_in])
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, AsyncIterator, Iterable

import msgpack
import numpy as np
import zenoh

from schemas.common import Heartbeat
from services.common.bus import Bus, BusOptions, Latest
from services.common.local_stack import free_port  # noqa: F401  (re-exported for tests)

REPO = Path(__file__).resolve().parents[1]


class LoopbackRouter:
    """A router-mode Zenoh session on ``tcp/127.0.0.1:<free port>`` (multicast scouting off)."""

    def __init__(self) -> None:
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        opts = BusOptions(mode="router", connect=[], listen=[self.endpoint])
        self.session = zenoh.open(opts.zenoh_config())

    def options(self, namespace: str = "elle") -> BusOptions:
        return BusOptions(namespace=namespace, connect=[self.endpoint], connect_timeout_s=5.0)

    @contextlib.asynccontextmanager
    async def bus(self, namespace: str = "elle") -> AsyncIterator[Bus]:
        bus = Bus(self.options(namespace), name="test")
        await bus.open()
        try:
            yield bus
        finally:
            await bus.close()

    def close(self) -> None:
        self.session.close()


class ServiceUnderTest:
    """``python -m services.<name>`` (or any module) on the test router, as its own process.

    Entering waits for its liveliness token; leaving sends SIGTERM and checks it stops within
    ``stop_within_s`` with exit code 0 (``expect_clean_exit=False`` skips that check for tests
    that kill it). Its output is kept in ``self.output``.
    """

    def __init__(
        self,
        module: str,
        router: LoopbackRouter,
        namespace: str,
        *,
        name: str | None = None,
        args: Iterable[str] = (),
        config: dict | None = None,
        env: dict[str, str] | None = None,
        start_timeout_s: float = 30.0,
        stop_within_s: float = 2.5,
        expect_clean_exit: bool = True,
    ):
        self.module = module if "." in module else f"services.{module}"
        self.name = name or module.rsplit(".", 1)[-1]
        self.router, self.namespace = router, namespace
        self.args = list(args)
        self.config = config
        self.env = env or {}
        self.start_timeout_s = start_timeout_s
        self.stop_within_s = stop_within_s
        self.expect_clean_exit = expect_clean_exit
        self.proc: subprocess.Popen | None = None
        self.output = ""
        self.stop_duration_s: float | None = None
        self._log_path: Path | None = None

    def command(self) -> list[str]:
        cmd = [sys.executable, "-u", "-m", self.module, *self.args, "--namespace", self.namespace, "--connect", self.router.endpoint]
        if self.config:
            cmd += ["--config-json", json.dumps(self.config)]
        return cmd

    async def __aenter__(self) -> "ServiceUnderTest":
        env = dict(os.environ, PYTHONUNBUFFERED="1", **self.env)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH", "")]))
        import tempfile

        fd, path = tempfile.mkstemp(prefix=f"svc-{self.name}-", suffix=".log")
        self._log_path = Path(path)
        self._log = os.fdopen(fd, "w")
        self.proc = subprocess.Popen(self.command(), stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, cwd=REPO)
        async with self.router.bus(self.namespace) as bus:
            ok = await bus.wait_alive(bus.keys.live(self.name), self.start_timeout_s)
        if not ok:
            self._terminate()
            raise AssertionError(f"{self.module} did not come alive within {self.start_timeout_s} s:\n{self.read_output()}")
        return self

    def read_output(self) -> str:
        if self._log_path and self._log_path.exists():
            self.output = self._log_path.read_text(errors="replace")
        return self.output

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def _terminate(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)

    async def stop(self) -> int:
        assert self.proc is not None
        t0 = time.monotonic()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        deadline = t0 + 10
        while self.proc.poll() is None and time.monotonic() < deadline:
            await asyncio.sleep(0.02)
        self.stop_duration_s = time.monotonic() - t0
        self._terminate()
        return self.proc.returncode

    async def __aexit__(self, *exc: Any) -> None:
        code = await self.stop()
        self._log.close()
        out = self.read_output()
        if self._log_path:
            self._log_path.unlink(missing_ok=True)
        if exc[0] is not None:  # the test failed: show what the service said (pytest prints it)
            print(f"\n----- {self.module} output (last 60 lines) -----\n" + "\n".join(out.splitlines()[-60:]))
        if self.expect_clean_exit and exc[0] is None:
            assert code == 0, f"{self.module} exited with {code}:\n{out[-4000:]}"
            assert self.stop_duration_s is not None and self.stop_duration_s <= self.stop_within_s, (
                f"{self.module} took {self.stop_duration_s:.2f} s to stop (limit {self.stop_within_s} s)"
            )


async def heartbeat(bus: Bus, service: str, timeout: float = 3.0, newer_than: float | None = None) -> Heartbeat:
    """The next heartbeat of ``service`` (optionally one stamped after ``newer_than`` uptime)."""
    sub = bus.subscribe(bus.keys.heartbeat(service), Heartbeat, Latest())
    try:
        if newer_than is None:
            return await sub.get(timeout=timeout)
        return await sub.wait_for(lambda hb: hb.uptime_s > newer_than, timeout)
    finally:
        sub.close()


def garbage_payloads(rng: np.random.Generator | None = None) -> list[tuple[str, bytes, str | None]]:
    """(label, payload, encoding) of the kinds every subscriber must survive: random bytes, the
    wrong schema, wrong dtype/shape arrays, absurd sizes, truncation."""
    rng = rng or np.random.default_rng(0)
    small = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
    arr_bad_dtype = {"dtype": "<i8", "shape": [3], "data": b"\0" * 24}
    arr_lie = {"dtype": "<f4", "shape": [1_000_000_000, 3], "data": b"\0" * 12}
    return [
        ("random bytes", small, None),
        ("empty", b"", None),
        ("msgpack list", msgpack.packb([1, 2, 3]), None),
        ("msgpack map of nonsense", msgpack.packb({"foo": "bar", "x": [1, {"y": None}]}), None),
        ("wrong schema by encoding", msgpack.packb({"reason": "hello"}), "application/msgpack;ErrorReply/1"),
        ("wrong encoding", b'{"json": true}', "application/json"),
        ("array wrong dtype", msgpack.packb({"ranges_m": arr_bad_dtype, "positions_rad": arr_bad_dtype, "points_m": arr_bad_dtype}), None),
        ("array lies about its size", msgpack.packb({"ranges_m": arr_lie, "positions_rad": arr_lie, "points_m": arr_lie}), None),
        ("NaN everywhere", msgpack.packb({"linear_mps": float("nan"), "height_m": float("nan"), "point_m": [float("nan")] * 3, "angle_rad": float("inf")}), None),
        ("absurd size", b"\xc6" + (70 * 1024 * 1024).to_bytes(4, "big") + b"\0" * 16, None),
        ("truncated", msgpack.packb({"a": "x" * 100})[:20], None),
    ]


async def bad_payload_sweep(bus: Bus, svc: ServiceUnderTest, keys: Iterable[str]) -> dict:
    """Send every garbage payload to every key, then assert the service is still alive and its
    heartbeat counted at least one decode error per payload sent. Returns the counts."""
    keys = list(keys)
    before = await heartbeat(bus, svc.name, timeout=5.0)
    sent = 0
    for key in keys:
        for _label, payload, enc in garbage_payloads():
            bus.publish_bytes(key, payload, enc)
            sent += 1
    expected = before.decode_errors + sent

    async def counted() -> Heartbeat:
        sub = bus.subscribe(bus.keys.heartbeat(svc.name), Heartbeat, Latest())
        try:
            return await sub.wait_for(lambda hb: hb.decode_errors >= expected, 10.0)
        finally:
            sub.close()

    try:
        after = await counted()
    except asyncio.TimeoutError:
        last = await heartbeat(bus, svc.name, timeout=5.0)
        raise AssertionError(
            f"{svc.name} counted {last.decode_errors - before.decode_errors} decode errors for {sent} bad payloads on {keys}"
        ) from None
    assert svc.alive, f"{svc.name} died under bad payloads:\n{svc.read_output()[-3000:]}"
    # a liveliness subscriber with history reports the token as soon as the router answers; 10 s
    # only bounds a busy link (the big garbage payloads just sent are put with congestion control
    # BLOCK). A liveliness *get* with 1 s, then 5 s, came back empty beside a whole stack's test
    # (test_manipulation_sim.py, 2026-12-24: 2 of 2 runs at 5caa33a), the subscriber reported it (2 of 2)
    alive = await bus.wait_alive(bus.keys.live(svc.name), timeout=10.0)
    assert alive, f"{svc.name}'s liveliness token is gone after bad payloads"
    return {"sent": sent, "decode_errors": after.decode_errors - before.decode_errors}
