"""A few services on a private loopback router, for benchmarks and scripts.

    async with local_stack({"sim": {"speed": 1.0}, "interface": {}}) as bus:
        ...   # every service is alive; bus is a client of the same router

Each service runs as its own process (``python -m services.<name> --config-json ...``) with its
output in a temporary log (kept, one file per service, in the folder ``$ELLE_STACK_LOGS`` names when
set: `ELLE_STACK_LOGS=runs/logs elle bench manipulation ...`); leaving the block stops them (SIGTERM, then SIGKILL) and closes the
router. `elle up` is the supervisor for real stacks; this is the small, self-contained version a
benchmark needs, on a free port and a namespace of its own so it never meets a running stack.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import AsyncIterator

import zenoh

from services.common.bus import Bus, BusOptions

REPO = Path(__file__).resolve().parents[2]
KEEP_LOGS_ENV = "ELLE_STACK_LOGS"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.asynccontextmanager
async def local_stack(services: dict[str, dict], *, namespace: str | None = None,
                      start_timeout_s: float = 60.0) -> AsyncIterator[Bus]:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    ns = namespace or f"local{os.getpid()}"
    router = zenoh.open(BusOptions(mode="router", connect=[], listen=[endpoint]).zenoh_config())
    procs: list[tuple[str, subprocess.Popen, object]] = []
    env = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    bus = Bus(BusOptions(namespace=ns, connect=[endpoint]), name="local")
    try:
        await bus.open()
        keep = os.environ.get(KEEP_LOGS_ENV, "")
        if keep:
            Path(keep).mkdir(parents=True, exist_ok=True)
        for name, config in services.items():
            log = (open(Path(keep) / f"{name}-{ns}.log", "w") if keep else  # noqa: SIM115 - closed in the finally
                   tempfile.NamedTemporaryFile("w", prefix=f"{name}-", suffix=".log", delete=False))
            cmd = [sys.executable, "-m", f"services.{name}", "--namespace", ns, "--connect", endpoint,
                   "--config-json", json.dumps(config)]
            procs.append((name, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                                 env=env, cwd=REPO), log))
            if not await bus.wait_alive(bus.keys.live(name), start_timeout_s):
                raise RuntimeError(f"{name} did not start; see {log.name}")
        yield bus
    finally:
        for _name, proc, _log in reversed(procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for _name, proc, log in procs:
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
            log.close()
            if not keep:
                os.unlink(log.name)
        await bus.close()
        router.close()
