"""The Service base: typed config, explicit lifecycle, liveliness, heartbeat, graceful stop.

A service is a subclass with a ``name``, a pydantic ``Config`` and an ``async setup()`` that
wires its pure algorithms to keys; long-running loops are started with ``self.spawn()``:

    class Echo(Service):
        name = "echo"
        Config = EchoConfig

        async def setup(self) -> None:
            self.bus.subscribe(self.keys.click, Click, Fifo(), self.on_click)

    if __name__ == "__main__":
        run_service(Echo)           # python -m services.echo --set rate_hz=5

Lifecycle: ``async with svc:`` opens the bus, declares ``<ns>/live/<name>``, starts the clock
and the heartbeat, runs ``setup()``; leaving it (SIGTERM/SIGINT, or `stop()`) runs
``teardown()`` and closes everything within ``stop_timeout_s`` (2 s). A spawned task that
crashes stops the service with exit code 1, so the supervisor restarts it.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import os
import re
import signal
import sys
import time
from typing import Any, Awaitable, ClassVar

from pydantic import BaseModel, ConfigDict, ValidationError

from schemas.common import Header, Heartbeat

from services.common.aio import within
from services.common.bus import Bus, BusOptions
from services.common.clock import Clock

log = logging.getLogger("elle.service")

HEARTBEAT_PERIOD_S = 0.5
ERROR_LOG_INTERVAL_S = 5.0
"""A per-message failure is logged with its traceback at most once per kind per this (wall) interval;
every one is counted (the heartbeat's ``errors``, its ``last_error``)."""
STALL_REPORT_S = 2.0
"""A loop that has not run its heartbeat task for this long (wall) gets its stack logged once."""


class StallReporter:
    """A daemon thread that logs where the asyncio loop's thread is stuck when the loop stops
    ticking (a hung service: the supervisor will kill it; this says where it hung)."""

    def __init__(self, name: str, log: logging.Logger):
        import threading

        self.name, self.log = name, log
        self.loop_thread = threading.get_ident()
        self.tick = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"{name}-stall-reporter", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import traceback

        reported = False
        while not self._stop.wait(0.5):
            stalled = time.monotonic() - self.tick
            if stalled > STALL_REPORT_S and not reported:
                frame = sys._current_frames().get(self.loop_thread)
                stack = "".join(traceback.format_stack(frame)) if frame is not None else "(no frame)"
                self.log.error("event loop stalled for %.1f s; the loop thread is at:\n%s", stalled, stack)
                reported = True
            elif stalled <= STALL_REPORT_S:
                reported = False

    def stop(self) -> None:
        self._stop.set()


class EmptyConfig(BaseModel):
    """A service with nothing to configure (so any key given is an error)."""

    model_config = ConfigDict(extra="forbid")


class Service:
    name: ClassVar[str] = "service"
    Config: ClassVar[type[BaseModel]] = EmptyConfig
    IO: ClassVar[Any] = None  # its services.common.io.ServiceIO (the keys it reads and writes)
    stop_timeout_s: ClassVar[float] = 2.0

    def __init__(self, config: BaseModel | None = None, bus_options: BusOptions | None = None):
        self.config = config if config is not None else self.Config()
        self.bus_options = bus_options or BusOptions()
        self.bus = Bus(self.bus_options, name=self.name)
        self.keys = self.bus.keys
        self.log = logging.getLogger(f"elle.{self.name}")
        self.clock: Clock | None = None
        self.state = "starting"
        self.errors = 0
        self.last_error = ""
        self._error_log_at: dict[str, float] = {}
        self.loop_lag_ms = 0.0
        self._t0 = time.monotonic()
        self._stop = asyncio.Event()
        self._tasks: set[asyncio.Task] = set()
        self._failure: BaseException | None = None
        self._degraded: dict[str, str] = {}

    # -- lifecycle state ----------------------------------------------------------------------------
    def set_degraded(self, what: str, reason: str) -> None:
        """Mark the service degraded for ``what`` (e.g. "lease:zenither") with a readable reason;
        the heartbeat says so until `clear_degraded(what)`."""
        self._degraded[what] = reason

    def clear_degraded(self, what: str) -> None:
        self._degraded.pop(what, None)

    # -- per-message failures: counted and logged, never fatal ----------------------------------------
    def count_error(self, what: str, exc: BaseException) -> None:
        """Count one failed message or step (``what``: which handler); log it, with its traceback,
        at most once per ``what`` per `ERROR_LOG_INTERVAL_S`. The heartbeat reports the count and
        the last one."""
        self.errors += 1
        self.last_error = f"{what}: {exc!r}"[:300]
        now = time.monotonic()
        if now - self._error_log_at.get(what, -1e9) >= ERROR_LOG_INTERVAL_S:
            self._error_log_at[what] = now
            self.log.error("%s failed (%d errors so far; not fatal): %r", what, self.errors, exc, exc_info=exc)

    @contextlib.contextmanager
    def per_message(self, what: str):
        """``with self.per_message("omni frame"):`` around the handling of one input: an
        exception is counted and logged (`count_error`), and the service carries on."""
        try:
            yield
        except Exception as exc:  # CancelledError is a BaseException: it passes
            self.count_error(what, exc)

    async def keep_lease(self, lease: Any, actuators: list[str], *, ttl_s: float = 2.0, retake_lapsed: bool = False) -> Any:
        """A lease this service keeps for its lifetime: the one given if still held, else a new
        one (a lost lease is released first, e.g. after a sim reset), else None while another
        holds the actuators — the service is then degraded with the holder's name until it gets
        them. Call it before each use, or periodically."""
        from services.common.lease import Lease, LeaseRefused

        what = "lease:" + "+".join(actuators)
        if lease is not None and lease.held:
            return lease
        if lease is not None:
            await lease.release()
        try:
            lease = await Lease(self.bus, self.clock, self.name, actuators, ttl_s=ttl_s, retake_lapsed=retake_lapsed).acquire()
        except LeaseRefused as exc:
            if what not in self._degraded:
                self.log.warning("cannot hold %s: %s", "+".join(actuators), exc.reason)
            self.set_degraded(what, exc.reason)
            return None
        self.clear_degraded(what)
        self.log.info("holding the %s lease", "+".join(actuators))
        return lease

    def stale_inputs(self) -> list[str]:
        """Keys of the subscriptions declared with a staleness bound whose sample is too old."""
        return sorted(s.key for s in list(self.bus._subs) if s.max_age_s is not None and not s.is_fresh())

    def lifecycle(self) -> tuple[str, list[str], list[str]]:
        """(state, reasons, stale inputs) for the heartbeat."""
        stale = self.stale_inputs()
        reasons = list(self._degraded.values()) + [f"stale input {k}" for k in stale]
        state = self.state
        if state == "running" and reasons:
            state = "degraded"
        return state, reasons, stale

    # -- to override ----------------------------------------------------------------------------
    async def setup(self) -> None:
        """Declare subscriptions, publishers, queryables and actions; spawn loops."""

    async def teardown(self) -> None:
        """Release hardware, stop motion; called once on the way out."""

    # -- lifecycle --------------------------------------------------------------------------------
    async def __aenter__(self) -> "Service":
        self._stop = asyncio.Event()
        await self.bus.open()
        self.bus.io = self.IO
        self.bus.io_strict = os.environ.get("ELLE_STRICT_IO") == "1"
        self.clock = Clock(self.bus)
        self.bus.clock = self.clock  # subscriptions' staleness and waits in robot time
        self._hb_pub = self.bus.publisher(self.keys.heartbeat(self.name), Heartbeat, lane="control")
        await self.setup()
        self.bus.declare_token(self.keys.live(self.name))
        self.state = "running"
        self.spawn(self._heartbeat_loop(), name="heartbeat")
        self.log.info("%s running (pid %d)", self.name, os.getpid())
        return self

    async def __aexit__(self, *exc: Any) -> None:
        self.state = "stopping"
        try:
            await within(self._shutdown(), self.stop_timeout_s)
        except asyncio.TimeoutError:
            self.log.warning("shutdown took longer than %.1f s", self.stop_timeout_s)

    async def _shutdown(self) -> None:
        try:
            await self.teardown()
        except Exception:
            self.log.exception("teardown failed")
        # goals a teardown left running end canceled, their clean-up done and their result
        # published while the session is still open (their clients stop waiting at once)
        for server in list(self.bus.action_servers):
            try:
                await server.cancel_all()
            except Exception:
                self.log.exception("ending the goals of %s failed", server.spec.title)
        for task in list(self._tasks):
            task.cancel()
        if self._tasks:
            await asyncio.gather(*self._tasks, return_exceptions=True)
        try:
            self._publish_heartbeat()
        except Exception:
            pass
        await self.bus.close()

    def spawn(self, coro: Awaitable[Any], name: str = "") -> asyncio.Task:
        """Run a coroutine for the service's lifetime; if it crashes, the service stops (exit 1)."""
        task = asyncio.ensure_future(coro)
        if name:
            task.set_name(f"{self.name}:{name}")
        self._tasks.add(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task) -> None:
        self._tasks.discard(task)
        if task.cancelled():
            return
        exc = task.exception()
        if exc is not None:
            self.log.error("task %s crashed: %r", task.get_name(), exc, exc_info=exc)
            self._failure = exc
            self._stop.set()

    def stop(self) -> None:
        self._stop.set()

    async def wait_stopped(self) -> None:
        await self._stop.wait()
        if self._failure is not None:
            raise RuntimeError(f"{self.name} stopped because a task crashed") from self._failure

    # -- heartbeat --------------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock.now() if self.clock else time.time()

    def header(self, frame: str = "") -> Header:
        return Header(stamp_s=self.now(), frame=frame)

    def _publish_heartbeat(self) -> None:
        c = self.bus.counters
        state, reasons, stale = self.lifecycle()
        self._hb_pub.put(
            Heartbeat(
                header=self.header(),
                service=self.name,
                pid=os.getpid(),
                state=state,  # type: ignore[arg-type]
                reasons=[r[:300] for r in reasons[:20]],
                stale_inputs=stale[:20],
                uptime_s=time.monotonic() - self._t0,
                loop_lag_ms=self.loop_lag_ms,
                msgs_in=c.msgs_in,
                msgs_out=c.msgs_out,
                dropped=c.dropped,
                refused=c.refused_queries + c.refused_out,
                decode_errors=c.decode_errors,
                errors=c.handler_errors + self.errors,
                link_losses=c.link_losses,
                last_error=(self.last_error or c.last_error)[:300],
            )
        )

    async def _heartbeat_loop(self) -> None:
        # wall time on purpose: it measures the Python loop, not the robot
        stall = StallReporter(self.name, self.log)
        try:
            await self._beat(stall)
        finally:
            stall.stop()

    async def _beat(self, stall: "StallReporter") -> None:
        while True:
            t = time.monotonic()
            stall.tick = t
            await asyncio.sleep(HEARTBEAT_PERIOD_S)
            lag = (time.monotonic() - t - HEARTBEAT_PERIOD_S) * 1000.0
            self.loop_lag_ms = max(0.0, lag)
            self._publish_heartbeat()


# -- the command line of every service ------------------------------------------------------------
def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(base: dict, overrides: list[str]) -> dict:
    """``["a.b=1", "name=x"]`` applied onto a nested dict (values parsed as JSON when they are)."""
    out = json.loads(json.dumps(base))
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override {item!r} is not key=value")
        path, value = item.split("=", 1)
        node = out
        parts = path.strip().split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = _parse_value(value)
    return out


def build_arg_parser(service_cls: type[Service]) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python -m services.{service_cls.name}", description=service_cls.__doc__)
    p.add_argument("--config-json", default="{}", help="config as JSON (the supervisor passes the stack file's table)")
    p.add_argument("--config", help="config file (TOML or JSON)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    p.add_argument("--connect", action="append", help="Zenoh endpoint(s) to connect to (default tcp/127.0.0.1:7447)")
    p.add_argument("--listen", action="append", help="Zenoh endpoint(s) to listen on (peer mode only)")
    p.add_argument("--mode", choices=["client", "peer"], default="client", help="Zenoh session mode (default client of the router)")
    p.add_argument("--insecure-listen", action="store_true", help="let --listen go beyond loopback (no authentication: anyone can reach it)")
    p.add_argument("--namespace", default=os.environ.get("ELLE_NAMESPACE", "elle"))
    p.add_argument("--log-level", default=os.environ.get("ELLE_LOG_LEVEL", "INFO"))
    p.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    return p


def resolve_config(service_cls: type[Service], args: argparse.Namespace) -> BaseModel:
    data: dict = {}
    if args.config:
        with open(args.config, "rb") as fh:
            if args.config.endswith(".toml"):
                import tomllib

                data = tomllib.load(fh)
            else:
                data = json.load(fh)
    data.update(json.loads(args.config_json))
    data = apply_overrides(data, args.set)
    return service_cls.Config.model_validate(data)


_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def escape_control(text: str) -> str:
    """Control characters as visible escapes (a newline becomes ``\\n``): a value from the wire
    cannot start a forged log line."""
    return _CONTROL.sub(lambda m: {"\n": "\\n", "\r": "\\r", "\t": "\\t"}.get(m.group(), f"\\x{ord(m.group()):02x}"), text)


class EscapeArgs(logging.Filter):
    """Escapes control characters in a record's string arguments (the values; the format strings
    are ours). Tracebacks (exc_info) are formatted apart and keep their lines."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and args:
            record.args = tuple(escape_control(a) if isinstance(a, str) else a for a in args)
        elif isinstance(args, dict) and args:
            record.args = {k: escape_control(v) if isinstance(v, str) else v for k, v in args.items()}
        return True


def setup_logging(level: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        format="%(asctime)s.%(msecs)03d %(levelname)-7s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stderr,
    )
    for handler in logging.getLogger().handlers:
        if not any(isinstance(f, EscapeArgs) for f in handler.filters):
            handler.addFilter(EscapeArgs())


async def serve_forever(svc: Service) -> None:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            loop.add_signal_handler(sig, svc.stop)
        except (NotImplementedError, RuntimeError):
            pass
    async with svc:
        await svc.wait_stopped()


def run_service(service_cls: type[Service], argv: list[str] | None = None) -> int:
    """Entry point of ``python -m services.<name>``: parse, print the resolved config, run."""
    args = build_arg_parser(service_cls).parse_args(argv)
    setup_logging(args.log_level)
    try:
        config = resolve_config(service_cls, args)
    except (ValidationError, ValueError, OSError) as exc:
        print(f"{service_cls.name}: bad config: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        print(config.model_dump_json(indent=2))
        return 0
    bus_kwargs: dict[str, Any] = {"namespace": args.namespace, "mode": args.mode}
    if args.connect:
        bus_kwargs["connect"] = args.connect
    if args.listen:
        from services.common.security import SecurityError, check_listen

        try:  # a service's own listener has no access control: loopback only, unless said loudly
            for warning in check_listen(args.listen, secure=False, allow_insecure=args.insecure_listen):
                log.warning("%s", warning)
        except SecurityError as exc:
            print(f"{service_cls.name}: {exc}", file=sys.stderr)
            return 2
        bus_kwargs["listen"] = args.listen
    elif args.mode == "peer":
        bus_kwargs["listen"] = ["tcp/127.0.0.1:0"]
    options = BusOptions(**bus_kwargs)
    log.info("%s config: %s", service_cls.name, config.model_dump_json())
    log.info("%s bus: %s", service_cls.name, options.model_dump_json())
    try:
        asyncio.run(serve_forever(service_cls(config, options)))
    except RuntimeError as exc:
        log.error("%s", exc)
        return 1
    except KeyboardInterrupt:
        return 130
    return 0
