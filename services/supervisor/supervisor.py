"""The process supervisor behind ``elle up``: router, start order, logs, restarts, clean stop.

It opens the router session (loopback by default), starts each service of a stack file as its
own process (``python -m <module>``) once the services it depends on are alive, prefixes and
colours their output and keeps one log file per service in the run folder, restarts crashed
services per their policy with exponential backoff up to ``max_restarts``, and on SIGINT/SIGTERM
(or an ``elle down``) stops them in reverse order: SIGTERM, then SIGKILL of the whole process
group for what has not stopped in ``stop_timeout_s``. Every child arms PR_SET_PDEATHSIG
(`services.supervisor.launch`), so not
even a ``kill -9`` of the supervisor leaves orphans.

It serves, under ``<ns>/supervisor/``: ``status`` (`StackStatus`), ``restart`` and ``down``
(`ServiceRequest` -> `Ack`).

A stack with ``[security] enabled`` (compose/secure.toml, ``elle up --secure``) runs the router
on TLS with mutual authentication and Zenoh access control, and gives each service its own
certificate (services.common.security). A plain stack listens on loopback only, unless its
``[zenoh] insecure_listen`` (``elle up --insecure-listen``) says otherwise, loudly.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from schemas.common import Ack, Empty, Header, Heartbeat
from schemas.supervisor import ServiceRequest, ServiceStatus, StackStatus

from services.common.aio import within
from services.common.bus import Bus, BusOptions, Latest, RequestError
from services.supervisor.lines import MAX_LINE_CHARS, sanitize_line
from services.supervisor.stack import REPO_ROOT, ServiceSpec, Stack

log = logging.getLogger("elle.supervisor")

COLOURS = ["\033[36m", "\033[33m", "\033[35m", "\033[32m", "\033[34m", "\033[91m", "\033[96m", "\033[93m"]
RESET = "\033[0m"


@dataclass
class Proc:
    name: str
    spec: ServiceSpec
    colour: str
    state: str = "pending"
    process: asyncio.subprocess.Process | None = None
    started_at: float = 0.0
    restarts: int = 0
    restart_times: list[float] = field(default_factory=list)
    exit_code: int | None = None
    alive: bool = False
    alive_event: asyncio.Event = field(default_factory=asyncio.Event)
    heartbeat: Heartbeat | None = None
    heartbeat_at: float | None = None
    reason: str = ""
    log_file: TextIO | None = None
    stopping: bool = False
    next_backoff_s: float = 0.0
    hangs: int = 0
    hung_reason: str = ""
    lock: asyncio.Lock = field(default_factory=asyncio.Lock)  # serialises stop/start of this service


class Supervisor:
    def __init__(self, stack: Stack, run_dir: Path | None = None, *, colour: bool | None = None, echo: bool = True):
        self.stack = stack
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.run_dir = run_dir or (REPO_ROOT / "runs" / f"{stack.name}-{stamp}-{os.getpid()}")
        self.colour = sys.stdout.isatty() if colour is None else colour
        self.echo = echo
        enabled = stack.enabled()
        self.procs = {n: Proc(n, spec, COLOURS[i % len(COLOURS)]) for i, (n, spec) in enumerate(enabled.items())}
        self.order = [n for n in stack.start_order() if n in self.procs]
        self.bus: Bus | None = None
        self._stopping = asyncio.Event()
        self._tasks: set[asyncio.Task] = set()
        self.width = max([len(n) for n in self.procs] + [10])

    # -- output -------------------------------------------------------------------------------
    def _print(self, name: str, line: str, colour: str = "") -> None:
        if not self.echo:
            return
        prefix = f"{name:<{self.width}} | "
        if self.colour and colour:
            prefix = f"{colour}{prefix}{RESET}"
        sys.stdout.write(prefix + line + "\n")
        sys.stdout.flush()

    def say(self, msg: str) -> None:
        log.info(msg)
        self._print("supervisor", msg, "\033[1m")

    async def _pump(self, proc: Proc, stream: asyncio.StreamReader) -> None:
        """Copy a service's output to its log file and the terminal, line by line, until EOF.

        It cannot die on the output it reads: it reads chunks, not `readline` (whose 64 KiB limit
        raised on one long line, after which nobody drained the pipe and the service blocked
        writing to it), bounds every line (`MAX_LINE_CHARS`, with a marker) and escapes control
        characters, so a payload with a newline cannot forge a log line."""
        buf = b""
        while True:
            try:
                chunk = await stream.read(65536)
            except Exception as exc:  # a broken pipe: the process is going away
                log.warning("output of %s: %r", proc.name, exc)
                chunk = b""
            if not chunk:
                if buf:
                    self._emit(proc, buf)
                return
            buf += chunk
            *lines, buf = buf.split(b"\n")
            for raw in lines:
                self._emit(proc, raw)
            if len(buf) > MAX_LINE_CHARS * 4:  # a line with no end yet: emit what we have
                self._emit(proc, buf)
                buf = b""

    def _emit(self, proc: Proc, raw: bytes) -> None:
        line = sanitize_line(raw.decode("utf-8", "replace"))
        try:
            if proc.log_file:
                proc.log_file.write(line + "\n")
                proc.log_file.flush()
            self._print(proc.name, line, proc.colour)
        except Exception as exc:  # a full disk, a closed terminal: keep draining the pipe
            log.warning("cannot write the output of %s: %r", proc.name, exc)

    # -- bus side -----------------------------------------------------------------------------
    def _on_live(self, key: str, alive: bool) -> None:
        name = key.rsplit("/", 1)[-1]
        proc = self.procs.get(name)
        if proc is None:
            return
        proc.alive = alive
        if alive:
            proc.alive_event.set()
            if proc.state == "starting":
                proc.state = "running"
        else:
            proc.alive_event.clear()

    def _on_heartbeat(self, hb: Heartbeat) -> None:
        proc = self.procs.get(hb.service)
        # only the current process's heartbeats count (not a predecessor's last words)
        if proc is not None and proc.process is not None and hb.pid == proc.process.pid:
            proc.heartbeat = hb
            proc.heartbeat_at = time.monotonic()

    def _heartbeat_overdue(self, proc: Proc, now: float) -> str | None:
        """Why ``proc`` counts as hung, or None. A process that never sent a heartbeat gets its
        start timeout on top of the bound."""
        bound = proc.spec.heartbeat_timeout_s
        if bound is None or proc.process is None or proc.process.returncode is not None or proc.stopping:
            return None
        if proc.state not in ("running", "starting"):
            return None
        if proc.heartbeat_at is None:
            age, limit = now - proc.started_at, bound + proc.spec.start_timeout_s
            if age > limit:
                return f"no heartbeat {age:.1f} s after start (bound {limit:.1f} s)"
            return None
        age = now - proc.heartbeat_at
        if age > bound:
            return f"no heartbeat for {age:.1f} s (bound {bound:.1f} s): hung"
        return None

    async def _hang_watch(self) -> None:
        """Kill services whose heartbeat went stale (a hung loop keeps its liveliness token but
        stops its heartbeat); `_watch` then restarts them per their policy."""
        while True:
            await asyncio.sleep(0.25)
            now = time.monotonic()
            for proc in self.procs.values():
                why = self._heartbeat_overdue(proc, now)
                if why is None:
                    continue
                proc.hangs += 1
                proc.hung_reason = why
                proc.state = "hung"
                proc.reason = why
                self.say(f"{proc.name} {why}: killing it (SIGKILL)")
                assert proc.process is not None
                self._kill_group(proc.process.pid)

    def status(self) -> StackStatus:
        now = time.monotonic()
        out = []
        for n in self.order:
            p = self.procs[n]
            running = p.process is not None and p.process.returncode is None
            out.append(
                ServiceStatus(
                    name=n,
                    state=p.state,  # type: ignore[arg-type]
                    pid=p.process.pid if running and p.process else None,
                    uptime_s=(now - p.started_at) if running else 0.0,
                    restarts=p.restarts,
                    exit_code=p.exit_code,
                    last_heartbeat_age_s=(now - p.heartbeat_at) if p.heartbeat_at else None,
                    loop_lag_ms=p.heartbeat.loop_lag_ms if p.heartbeat else None,
                    dropped=p.heartbeat.dropped if p.heartbeat else 0,
                    decode_errors=p.heartbeat.decode_errors if p.heartbeat else 0,
                    link_losses=p.heartbeat.link_losses if p.heartbeat else 0,
                    alive=p.alive,
                    reason=p.reason,
                    lifecycle=p.heartbeat.state if p.heartbeat and running else "",
                    lifecycle_reasons=list(p.heartbeat.reasons) if p.heartbeat and running else [],
                    hangs=p.hangs,
                )
            )
        return StackStatus(header=Header(stamp_s=time.time()), stack=self.stack.name, run_dir=str(self.run_dir), services=out)

    async def _restart_request(self, req: ServiceRequest) -> Ack:
        proc = self.procs.get(req.service)
        if proc is None:
            raise RequestError(f"no service {req.service!r} in stack {self.stack.name}")
        if proc.lock.locked():
            raise RequestError(f"{req.service} is already being restarted")
        async with proc.lock:  # one process per service, always
            self.say(f"restart of {req.service} requested")
            await self._stop_proc(proc)
            proc.restarts += 1
            proc.state = "pending"
            proc.stopping = False
            await self._launch(proc)
        return Ack(ok=True, reason=f"{req.service} restarted")

    async def _down_request(self, req: Empty) -> Ack:
        self.say("down requested")
        asyncio.get_running_loop().call_later(0.1, self._stopping.set)
        return Ack(ok=True, reason="stopping the stack")

    # -- processes ------------------------------------------------------------------------------
    def _command(self, proc: Proc) -> list[str]:
        cmd = [sys.executable, "-u", "-m", "services.supervisor.launch", str(os.getpid()), proc.spec.module]
        cmd += list(proc.spec.args)  # first: a module may take positional arguments
        cmd += ["--namespace", self.stack.namespace]
        for ep in self.stack.connect:
            cmd += ["--connect", ep]
        if proc.spec.config:
            cmd += ["--config-json", json.dumps(proc.spec.config)]
        return cmd

    async def _launch(self, proc: Proc) -> None:
        env = dict(os.environ)
        env.update(proc.spec.env)
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get("PYTHONPATH", "")]))
        env["ELLE_SERVICE"] = proc.name
        # what must survive a restart (the sim's clock promise, the estop latch); the sim confines its snapshots to it
        env["ELLE_RUN_DIR"] = str(self.run_dir)
        env.pop("ELLE_SECURE_DIR", None)
        env.pop("ELLE_IDENTITY", None)
        if self.stack.security.enabled:  # each service presents its own certificate (mutual TLS)
            env["ELLE_SECURE_DIR"] = str(self.stack.security.resolved_dir())
            env["ELLE_IDENTITY"] = proc.name
        if proc.log_file is None:
            proc.log_file = open(self.run_dir / f"{proc.name}.log", "a", encoding="utf-8")
        cmd = self._command(proc)
        proc.log_file.write(f"# {time.strftime('%H:%M:%S')} start: {' '.join(cmd)}\n")
        proc.process = await asyncio.create_subprocess_exec(
            *cmd,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.STDOUT,
            stdin=asyncio.subprocess.DEVNULL,
            env=env,
            cwd=str(REPO_ROOT),
            start_new_session=True,  # its own process group: killed as a whole on stop
        )
        proc.started_at = time.monotonic()
        proc.heartbeat, proc.heartbeat_at = None, None
        proc.exit_code = None
        proc.state = "running" if proc.alive else "starting"
        proc.reason = ""
        self.say(f"started {proc.name} (pid {proc.process.pid})")
        self._spawn(self._watch(proc, proc.process))

    def _spawn(self, coro: Any) -> None:
        t = asyncio.ensure_future(coro)
        self._tasks.add(t)
        t.add_done_callback(self._tasks.discard)

    async def _watch(self, proc: Proc, process: asyncio.subprocess.Process) -> None:
        assert process.stdout is not None
        await self._pump(proc, process.stdout)
        code = await process.wait()
        if proc.process is not process:  # replaced by a restart meanwhile
            return
        proc.exit_code = code
        proc.alive = False
        proc.alive_event.clear()
        if proc.stopping or self._stopping.is_set():
            proc.state = "stopped"
            return
        hung, proc.hung_reason = proc.hung_reason, ""
        self.say(f"{proc.name} exited with code {code}" + (f" (killed: {hung})" if hung else ""))
        policy = proc.spec.restart
        if hung and policy == "on-failure":
            code = code if code not in (0, None) else -9  # a hang is a failure whatever the exit code
        if policy == "never" or (policy == "on-failure" and code == 0):
            proc.state = "exited"
            proc.reason = f"exit code {code}, restart policy {policy}"
            return
        now = time.monotonic()
        proc.restart_times = [t for t in proc.restart_times if now - t < proc.spec.restart_window_s]
        if len(proc.restart_times) >= proc.spec.max_restarts:
            proc.state = "failed"
            proc.reason = f"crashed {len(proc.restart_times) + 1} times within {proc.spec.restart_window_s:.0f} s (max_restarts {proc.spec.max_restarts})"
            self.say(f"{proc.name} failed: {proc.reason}; not restarting")
            return
        n = len(proc.restart_times)
        delay = min(proc.spec.backoff_initial_s * (2 ** n), proc.spec.backoff_max_s)
        proc.next_backoff_s = delay
        proc.state = "backoff"
        proc.reason = f"restarting in {delay:.1f} s after " + (f"a hang ({hung})" if hung else f"exit code {code}")
        self.say(f"{proc.name}: {proc.reason}")
        try:
            await within(self._stopping.wait(), delay)
            return  # the stack is stopping: do not restart
        except asyncio.TimeoutError:
            pass
        async with proc.lock:
            if proc.process is not process:  # restarted by request meanwhile: one process, always
                return
            proc.restart_times.append(time.monotonic())
            proc.restarts += 1
            await self._launch(proc)

    async def _stop_proc(self, proc: Proc) -> None:
        proc.stopping = True
        process = proc.process
        if process is None or process.returncode is not None:
            proc.state = "stopped" if proc.state not in ("failed", "exited") else proc.state
            return
        proc.state = "stopping"
        try:
            process.send_signal(signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            await within(process.wait(), proc.spec.stop_timeout_s)
        except asyncio.TimeoutError:
            self.say(f"{proc.name} did not stop in {proc.spec.stop_timeout_s:.1f} s: killing it")
        self._kill_group(process.pid)
        try:
            await within(process.wait(), 2.0)
        except asyncio.TimeoutError:
            pass
        proc.exit_code = process.returncode
        proc.state = "stopped"

    @staticmethod
    def _kill_group(pid: int) -> None:
        try:
            os.killpg(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass

    # -- the whole stack ------------------------------------------------------------------------
    async def run(self) -> int:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, self._stopping.set)
            except (NotImplementedError, RuntimeError):
                pass
        for warning in self.stack.check_listen():  # raises SecurityError where it may not listen
            log.warning("%s", warning)
            self._print("supervisor", f"*** {warning} ***", "\033[1;91m")
        opts = BusOptions(namespace=self.stack.namespace, mode="router", connect=[], listen=self.stack.zenoh.listen,
                          **self._router_security())
        self.bus = Bus(opts, name="supervisor")
        await self.bus.open()
        try:
            k = self.bus.keys
            self.bus.watch_liveliness(k.live("*"), self._on_live)
            self.bus.subscribe(k.heartbeat("*"), Heartbeat, Latest(), self._on_heartbeat)
            self.bus.serve(k.supervisor("status"), Empty, StackStatus, lambda _req: self.status())
            self.bus.serve(k.supervisor("restart"), ServiceRequest, Ack, self._restart_request)
            self.bus.serve(k.supervisor("down"), Empty, Ack, self._down_request)
            self.bus.declare_token(k.live("supervisor"))
            (self.run_dir / "stack.json").write_text(
                json.dumps({"stack": self.stack.name, "path": self.stack.path, "connect": self.stack.connect, "pid": os.getpid(), "namespace": self.stack.namespace})
            )
            self.say(f"stack {self.stack.name}: router on {', '.join(self.stack.zenoh.listen)}; logs in {self.run_dir}")
            starter = asyncio.ensure_future(self._start_all())
            self._spawn(self._hang_watch())
            await self._stopping.wait()
            starter.cancel()
            await asyncio.gather(starter, return_exceptions=True)
            await self.stop_all()
        finally:
            for t in list(self._tasks):
                t.cancel()
            await asyncio.gather(*self._tasks, return_exceptions=True)
            for p in self.procs.values():
                if p.log_file:
                    p.log_file.close()
            await self.bus.close()
        failed = [p.name for p in self.procs.values() if p.state == "failed"]
        return 1 if failed else 0

    def _router_security(self) -> dict[str, Any]:
        """The router's credentials and access control for a secure stack (services.common.security):
        every service's certificate must be there before anything starts."""
        from services.common.security import (
            ROUTER, Credentials, SecurityError, access_control, extra_operators, revoked_identities,
        )

        if not self.stack.security.enabled:
            return {"credentials": None}
        d = str(self.stack.security.resolved_dir())
        revoked = revoked_identities(d)
        problems = [f"{n}'s identity is revoked ({d}/revoked.txt): make a new CA (`elle secure init --force`)"
                    for n in self.procs if n in revoked]
        for ident in [ROUTER, *self.procs]:
            try:
                Credentials(dir=d, identity=ident).check()
            except SecurityError as exc:
                problems.append(str(exc))
        if problems:
            raise SecurityError("the secure stack cannot start: " + "; ".join(problems))
        return {"credentials": Credentials(dir=d, identity=ROUTER),
                "access_control": access_control(self.stack.namespace, {
                    n: _service_io(n) for n in [*self.procs, *self.stack.security.remote]},
                    operators=extra_operators(d), revoked=revoked)}

    async def _start_all(self) -> None:
        for name in self.order:
            proc = self.procs[name]
            for dep in proc.spec.depends_on:
                dp = self.procs.get(dep)
                if dp is None:
                    continue
                if not dp.alive:
                    self.say(f"{name} waits for {dep} to be alive")
                try:
                    await within(dp.alive_event.wait(), dp.spec.start_timeout_s)
                except asyncio.TimeoutError:
                    self.say(f"{dep} not alive after {dp.spec.start_timeout_s:.0f} s; starting {name} anyway")
            await self._launch(proc)

    async def stop_all(self) -> None:
        self.say("stopping the stack")
        for name in reversed(self.order):
            proc = self.procs[name]
            proc.stopping = True
        # stop dependants before their dependencies, but do not wait one by one longer than needed
        await asyncio.gather(*(self._stop_proc(self.procs[n]) for n in reversed(self.order)))
        self.say("all services stopped")


def _service_io(name: str) -> Any:
    """The `ServiceIO` of the service named ``name`` in a stack (None: the runtime's keys only)."""
    from services.common.io import service_io

    try:
        return service_io(name)
    except Exception as exc:  # an io module that does not import: its keys stay closed
        log.warning("no key declaration for %s (%r): it may write its heartbeat and liveliness only", name, exc)
        return None
