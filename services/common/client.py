"""Clients of a running stack: the ``elle`` command's bus helper and a synchronous click client.

    from services.common.client import send_click
    status = send_click(1.5, 0.0, 0.72)        # base frame, metres

    return asyncio.run(with_bus(args, run))    # in `elle` and its plugins (services.<name>.cli)

It connects to ``$ELLE_CONNECT`` (default ``tcp/127.0.0.1:7447``, the default stack's router);
with ``$ELLE_SECURE_DIR`` set, over mutual TLS as ``$ELLE_IDENTITY`` (default ``operator``): the
secure stack (services.common.security).
"""

from __future__ import annotations

import asyncio
import os
import sys
import time
from collections.abc import Awaitable, Callable
from typing import Any

from schemas.click import Click, ClickSource, ClickStatus
from schemas.common import Header

from services.common.bus import Bus, BusOptions, Fifo
from services.common.security import OPERATOR, Credentials


def client_options(connect: str | list[str] | None = None, namespace: str | None = None) -> BusOptions:
    """Bus options of a client of a running stack: ``connect`` or ``$ELLE_CONNECT`` (default the
    default stack's router), ``namespace`` or ``$ELLE_NAMESPACE`` (default ``elle``)."""
    endpoints = [connect] if isinstance(connect, str) else list(connect or [])
    return BusOptions(
        namespace=namespace or os.environ.get("ELLE_NAMESPACE", "elle"),
        connect=endpoints or [os.environ.get("ELLE_CONNECT", "tcp/127.0.0.1:7447")],
        connect_timeout_s=3.0,
        # the secure stack: $ELLE_SECURE_DIR's certificate of $ELLE_IDENTITY, the operator's by default
        credentials=Credentials.from_env(default_identity=OPERATOR),
    )


async def with_bus(args: Any, fn: Callable[[Bus], Awaitable[int]]) -> int:
    """Open a bus to the stack named by ``args.connect`` / ``args.namespace`` (the ``elle``
    command's global options), run ``fn(bus)`` and close the bus; returns ``fn``'s exit code, or 2
    with a hint on stderr when no stack answers. The one bus helper of ``elle`` and its plugins."""
    options = client_options(getattr(args, "connect", None), getattr(args, "namespace", None))
    try:
        bus = Bus(options, name="cli")
        await bus.open()
    except Exception as exc:
        print(f"elle: cannot reach the bus at {', '.join(options.connect)}: {exc}\n"
              f"  is a stack running? start one with `elle up`", file=sys.stderr)
        return 2
    try:
        return await fn(bus)
    finally:
        await bus.close()


async def send_click_async(
    x_m: float, y_m: float, z_m: float, *, frame: str = "base", source: ClickSource = "python",
    wait_s: float | None = 5.0, connect: str | None = None, namespace: str | None = None,
) -> ClickStatus | Click:
    """Publish a `Click`; with ``wait_s``, return the interface's `ClickStatus` (TimeoutError
    if none came), else the click that was sent."""
    async with Bus(client_options(connect, namespace), name="client") as bus:
        click = Click(header=Header(stamp_s=time.time(), frame=frame), point_m=(x_m, y_m, z_m), source=source)
        status = bus.subscribe(bus.keys.click_status, ClickStatus, Fifo(16))
        bus.publish(bus.keys.click_in, click)
        if wait_s is None:
            await asyncio.sleep(0.1)  # let the put leave before the session closes
            return click
        return await status.wait_for(lambda s: s.id == click.id, wait_s)


def send_click(x_m: float, y_m: float, z_m: float, **kwargs) -> ClickStatus | Click:
    """Blocking `send_click_async`."""
    return asyncio.run(send_click_async(x_m, y_m, z_m, **kwargs))
