"""The ``elle`` command: start and watch stacks, talk to the bus, run benchmarks.

    elle up [compose/sim.toml]      start a stack under the supervisor (Ctrl-C stops it all)
    elle secure init; elle up --secure   the secure stack: mutual TLS, access control
    elle status [--json]            the services of the running stack
    elle down | elle restart NAME
    elle echo elle/hw/base/odom     print decoded messages
    elle list                       live services and the keys seen
    elle click 1.2 0.0 0.75         publish a 3D click (base frame)
    elle schemas [NAME]             JSON Schema of every message
    elle bench bus [--json]         benchmarks (bus, sim, perception, interface)

Commands that talk to a running stack connect to ``$ELLE_CONNECT`` (default
``tcp/127.0.0.1:7447``, the default stack's router) under ``$ELLE_NAMESPACE`` (default ``elle``);
to a secure stack with ``$ELLE_SECURE_DIR`` set and ``ELLE_CONNECT=tls/127.0.0.1:7447``, as
``$ELLE_IDENTITY`` (default ``operator``).
"""

from __future__ import annotations

import argparse
import asyncio
import importlib
import json
import os
import pkgutil
import sys
import time
from typing import Any

from pydantic import ValidationError

from services.common.client import with_bus

SERVICES = ("sim", "interface", "perception", "navigation", "manipulation", "executive")


# -- up / status / down / restart ------------------------------------------------------------------
def cmd_up(args: argparse.Namespace) -> int:
    from services.common.service import setup_logging
    from services.supervisor.stack import load_stack
    from services.supervisor.supervisor import Supervisor

    from services.common.security import SecurityError

    setup_logging(os.environ.get("ELLE_LOG_LEVEL", "WARNING"))
    try:
        stack = load_stack(args.stack, listen=args.listen)
        if args.stack_namespace:
            stack.namespace = args.stack_namespace
        for item in args.set or []:
            name, _, rest = item.partition(".")
            if name not in stack.services or "=" not in rest:
                raise ValueError(f"--set {item!r}: expected SERVICE.KEY=VALUE with SERVICE one of {', '.join(stack.services)}")
            from services.common.service import apply_overrides

            spec = stack.services[name]
            stack.services[name] = spec.model_copy(update={"config": apply_overrides(spec.config, [rest])})
        if args.secure or args.secure_dir:  # the secure stack: its router on TLS (tcp/ endpoints become tls/)
            stack.security.enabled = True
            if args.secure_dir:
                stack.security.dir = args.secure_dir
            stack.zenoh.listen = [("tls/" + e[4:]) if e.startswith("tcp/") else e for e in stack.zenoh.listen]
        if args.insecure_listen:
            stack.zenoh.insecure_listen = True
    except (OSError, ValueError) as exc:
        print(f"elle up: cannot load stack {args.stack or 'compose/sim.toml'}: {exc}", file=sys.stderr)
        return 2
    try:
        stack.check_listen()
    except SecurityError as exc:
        print(f"elle up: {exc}", file=sys.stderr)
        return 2
    sup = Supervisor(stack, colour=False if args.no_colour else None)
    try:
        return asyncio.run(sup.run())
    except SecurityError as exc:
        print(f"elle up: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # the router could not listen: another stack on that port, most often
        reason = str(exc).split(" at /")[0]
        print(f"elle up: cannot start the stack's router on {', '.join(stack.zenoh.listen)}: {reason}\n"
              f"  is another stack running there? `elle status` / `elle down`, or pick a port with --listen",
              file=sys.stderr)
        return 2


def _format_age(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}s"


def _print_status_table(st: Any) -> None:
    rows = [("SERVICE", "STATE", "HEALTH", "PID", "UPTIME", "RESTARTS", "HANGS", "HEARTBEAT", "LAG", "DROPS", "DECODE-ERR", "NOTE")]
    for s in st.services:
        note = "; ".join([r for r in [s.reason] if r] + list(s.lifecycle_reasons)
                         + ([f"{s.link_losses} link(s) to the router lost"] if s.link_losses else []))
        rows.append((
            s.name, s.state, s.lifecycle or "-", str(s.pid or "-"), f"{s.uptime_s:.0f}s", str(s.restarts), str(s.hangs),
            _format_age(s.last_heartbeat_age_s) + " ago" if s.last_heartbeat_age_s is not None else "-",
            "-" if s.loop_lag_ms is None else f"{s.loop_lag_ms:.1f}ms", str(s.dropped), str(s.decode_errors), note,
        ))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    print(f"stack {st.stack}   logs: {st.run_dir}")
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())


def cmd_status(args: argparse.Namespace) -> int:
    from schemas.common import Empty
    from schemas.supervisor import StackStatus
    from services.common.bus import QueryError

    async def run(bus) -> int:
        try:
            st = await bus.query(bus.keys.supervisor("status"), Empty(), StackStatus, timeout=args.timeout)
        except QueryError as exc:
            print(f"elle status: no supervisor answered ({exc.reason})", file=sys.stderr)
            return 1
        if args.json:
            print(json.dumps([s.model_dump() for s in st.services], indent=2))
        else:
            _print_status_table(st)
        return 0

    return asyncio.run(with_bus(args, run))


def cmd_down(args: argparse.Namespace) -> int:
    from schemas.common import Ack, Empty
    from services.common.bus import QueryError

    async def run(bus) -> int:
        try:
            ack = await bus.query(bus.keys.supervisor("down"), Empty(), Ack, timeout=args.timeout)
        except QueryError as exc:
            print(f"elle down: {exc.reason}", file=sys.stderr)
            return 1
        print(ack.reason)
        if args.wait:  # until the supervisor's liveliness token is gone
            gone = asyncio.Event()
            bus.watch_liveliness(bus.keys.live("supervisor"), lambda _k, alive: None if alive else gone.set())
            try:
                await asyncio.wait_for(gone.wait(), 30)
            except asyncio.TimeoutError:
                print("elle down: the supervisor is still alive after 30 s", file=sys.stderr)
                return 1
        return 0

    return asyncio.run(with_bus(args, run))


def cmd_restart(args: argparse.Namespace) -> int:
    from schemas.common import Ack
    from schemas.supervisor import ServiceRequest
    from services.common.bus import QueryError

    async def run(bus) -> int:
        try:
            ack = await bus.query(bus.keys.supervisor("restart"), ServiceRequest(service=args.service), Ack, timeout=30)
        except QueryError as exc:
            print(f"elle restart: {exc.reason}", file=sys.stderr)
            return 1
        print(ack.reason)
        return 0

    return asyncio.run(with_bus(args, run))


# -- echo / list / click ----------------------------------------------------------------------------
def _decode_any(key: str, enc: str, data: bytes) -> tuple[str, Any]:
    """Decode by the schema the encoding names; returns (schema, printable)."""
    from schemas import registry
    from schemas.codec import DecodeError, _unpack, decode, to_jsonable

    schema = enc.partition(";")[2]
    name = schema.rsplit("/", 1)[0]
    model = registry().get(name)
    if model is None:
        for candidate in registry().values():  # generics are registered on first use
            if candidate.schema_name() == name:
                model = candidate
    if model is not None:
        try:
            return schema, to_jsonable(decode(model, data, key=key, encoding=enc))
        except DecodeError as exc:
            return schema, {"decode_error": exc.reason}
    try:
        obj = _unpack(data)
        return schema or "?", obj if isinstance(obj, (dict, list, int, float, str)) else repr(obj)[:200]
    except Exception:
        return schema or "?", f"<{len(data)} bytes, not msgpack>"


def cmd_echo(args: argparse.Namespace) -> int:
    import zenoh

    async def run(bus) -> int:
        q: asyncio.Queue = asyncio.Queue(maxsize=1000)

        def on_sample(sample: Any) -> None:
            try:
                item = (str(sample.key_expr), str(sample.encoding), sample.payload.to_bytes())
            except Exception:
                return

            def put() -> None:
                if not q.full():
                    q.put_nowait(item)

            bus._hand_over(put)

        try:
            sub = bus.session.declare_subscriber(args.key, zenoh.handlers.Callback(on_sample, indirect=False))
        except Exception as exc:  # an invalid key expression ('', 'a//b', 'ns/**/')
            print(f"elle echo: {args.key!r} is not a valid key expression ({exc})", file=sys.stderr)
            return 2
        n = 0
        try:
            while args.count is None or n < args.count:
                try:
                    key, enc, data = await asyncio.wait_for(q.get(), args.timeout) if args.timeout else await q.get()
                except asyncio.TimeoutError:
                    print(f"elle echo: nothing on {args.key} for {args.timeout:.0f} s", file=sys.stderr)
                    return 1
                schema, obj = _decode_any(key, enc, data)
                n += 1
                if args.json:
                    print(json.dumps({"key": key, "schema": schema, "msg": obj}, default=str), flush=True)
                else:
                    print(f"--- {key} [{schema}]")
                    print(json.dumps(obj, indent=2, default=str), flush=True)
        finally:
            sub.undeclare()
        return 0

    try:
        return asyncio.run(with_bus(args, run))
    except KeyboardInterrupt:
        return 0


def cmd_list(args: argparse.Namespace) -> int:
    import zenoh

    async def run(bus) -> int:
        seen: dict[str, tuple[str, int]] = {}

        def on_sample(sample: Any) -> None:
            try:
                k, e = str(sample.key_expr), str(sample.encoding)
            except Exception:
                return

            def add() -> None:
                prev = seen.get(k, (e, 0))
                seen[k] = (e, prev[1] + 1)

            bus._hand_over(add)

        # cameras are rendered only while someone subscribes: leave them out unless --cameras
        tops = ("sim", "interface", "perception", "navigation", "manipulation", "executive", "supervisor", "echo")
        exprs = [bus.keys.everything] if args.cameras else (
            [f"{bus.keys.ns}/hw/*", f"{bus.keys.ns}/hw/*/*"] + [f"{bus.keys.ns}/{top}/**" for top in tops]
        )
        subs = [bus.session.declare_subscriber(e, zenoh.handlers.Callback(on_sample, indirect=False)) for e in exprs]
        live: dict[str, bool] = {}
        bus.watch_liveliness(bus.keys.live("*"), lambda k, alive: live.__setitem__(k, alive))
        await asyncio.sleep(args.seconds)
        for sub in subs:
            sub.undeclare()
        live = sorted(k for k, alive in live.items() if alive)  # type: ignore[assignment]
        print("live services:")
        for k in live:
            print(f"  {k.rsplit('/', 1)[-1]}")
        print(f"keys seen in {args.seconds:.1f} s:")
        for k in sorted(seen):
            enc, n = seen[k]
            print(f"  {k:<48} {n / args.seconds:7.1f} Hz  {enc.partition(';')[2]}")
        return 0

    return asyncio.run(with_bus(args, run))


def cmd_click(args: argparse.Namespace) -> int:
    from schemas.click import Click, ClickStatus
    from schemas.common import Header
    from services.common.bus import Fifo

    async def run(bus) -> int:
        click = Click(header=Header(stamp_s=time.time(), frame=args.frame), point_m=(args.x, args.y, args.z), source="cli")
        status = bus.subscribe(bus.keys.click_status, ClickStatus, Fifo(16))
        bus.publish(bus.keys.click_in, click)
        print(f"click {click.id}: ({args.x:.3f}, {args.y:.3f}, {args.z:.3f}) m in {args.frame} -> {bus.keys.click_in}")
        if args.no_wait:
            return 0
        try:
            st = await status.wait_for(lambda s: s.id == click.id, args.timeout)
        except asyncio.TimeoutError:
            print(f"no answer from the interface within {args.timeout:.0f} s (is it running?)", file=sys.stderr)
            return 1
        print("accepted" if st.accepted else f"rejected: {st.reason}")
        return 0 if st.accepted else 3

    return asyncio.run(with_bus(args, run))


# -- schemas / bench -----------------------------------------------------------------------------
def cmd_schemas(args: argparse.Namespace) -> int:
    from schemas import json_schemas, registry

    models = registry()
    if args.name:
        if args.name not in models:
            print(f"elle schemas: no schema {args.name!r}; known: {', '.join(sorted(models))}", file=sys.stderr)
            return 2
        models = {args.name: models[args.name]}
    out = json_schemas(models.values())
    if args.list:
        for sid, sch in sorted(out.items()):
            print(f"{sid:<28} {sch['x-zenoh-encoding']}")
        return 0
    print(json.dumps(out, indent=2))
    return 0


def cmd_bench(args: argparse.Namespace, rest: list[str]) -> int:
    """``elle bench NAME``: ``eval.bench.NAME.run(rest) -> dict`` (and ``report(dict) -> str``)."""
    modname = f"eval.bench.{args.name.replace('-', '_')}"
    try:
        mod = importlib.import_module(modname)
    except ModuleNotFoundError as exc:
        if exc.name != modname:
            raise
        known = sorted(m.name for m in pkgutil.iter_modules(importlib.import_module("eval.bench").__path__))
        print(f"elle bench: no benchmark {args.name!r}; known: {', '.join(known)}", file=sys.stderr)
        return 2
    result = mod.run(rest)
    if args.json:
        print(json.dumps(result))
    else:
        report = getattr(mod, "report", None)
        print(report(result) if report else json.dumps(result, indent=2))
    return 0


def cmd_io(args: argparse.Namespace) -> int:
    from pathlib import Path

    from services.common.io import readme_with_io, service_io

    names = [args.service] if args.service else list(SERVICES)
    for name in names:
        if name not in SERVICES:
            print(f"elle io: no service {name!r}; known: {', '.join(SERVICES)}", file=sys.stderr)
            return 2
        io = service_io(name)
        if args.update_readme:
            if io is None:
                continue
            path = Path(__file__).resolve().parents[1] / name / "README.md"
            new = readme_with_io(path.read_text(), name, io)
            if new != path.read_text():
                path.write_text(new)
                print(f"updated {path}")
            continue
        if len(names) > 1:
            print(f"## {name}\n")
        print(io.markdown() if io is not None else "(declares no keys yet)\n")
    return 0


# -- estop -----------------------------------------------------------------------------------------
def cmd_estop(args: argparse.Namespace) -> int:
    """Engage the estop (anyone may), or release it (``--release``: hw/estop/release, the
    operator's key), and print the latch's state."""
    from schemas.hw import EStop, EStopRelease, EStopState
    from services.common.bus import Latest

    async def run(bus) -> int:
        state = bus.subscribe(bus.keys.estop_state, EStopState, Latest())
        if args.release:
            bus.publish(bus.keys.estop_release, EStopRelease(operator=os.environ.get("USER", "cli"), reason=args.reason))
        else:
            bus.publish(bus.keys.estop, EStop(engaged=True, reason=args.reason or "elle estop"), lane="safety")
        try:
            st = await state.wait_for(lambda s: s.engaged != args.release, args.timeout)
        except asyncio.TimeoutError:
            print(f"elle estop: no estop state within {args.timeout:.0f} s (is the sim or the hardware driver running?)", file=sys.stderr)
            return 1
        print(f"estop engaged: {st.reason}" if st.engaged else "estop released")
        return 0

    return asyncio.run(with_bus(args, run))


# -- parser ---------------------------------------------------------------------------------------
def finite_number(text: str) -> float:
    """An argparse type: a finite number (no nan, no inf)."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r}: a finite number is needed")
    return v


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a count must be at least 1")
    return v


def positive_seconds(text: str) -> float:
    """An argparse type: a finite number of seconds > 0."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a timeout must be a positive number of seconds")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="elle", description="EL-E on Zenoh: start, watch and talk to the robot's services.")
    p.add_argument("--connect", action="append", help="Zenoh endpoint of the stack's router (default $ELLE_CONNECT or tcp/127.0.0.1:7447)")
    p.add_argument("--namespace", default=os.environ.get("ELLE_NAMESPACE", "elle"))
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("up", help="start a stack under the supervisor")
    s.add_argument("stack", nargs="?", help="stack file (default compose/sim.toml)")
    s.add_argument("--listen", action="append", help="router endpoint(s), overriding the stack file")
    s.add_argument("--stack-namespace", help="namespace of the stack's keys, overriding the stack file")
    s.add_argument("--set", action="append", metavar="SERVICE.KEY=VALUE",
                   help="override a service's config, e.g. --set sim.speed=max --set sim.scenario=person_and_wall")
    s.add_argument("--no-colour", action="store_true")
    s.add_argument("--secure", action="store_true",
                   help="the secure stack: TLS with a certificate per service, access control (see `elle secure init`)")
    s.add_argument("--secure-dir", help="credentials folder of the secure stack (implies --secure; default "
                   "$ELLE_SECURE_DIR or ~/.config/elle/secure)")
    s.add_argument("--insecure-listen", action="store_true",
                   help="let a stack without security listen beyond loopback (anyone who reaches it can drive the robot)")
    s.set_defaults(fn=cmd_up)

    s = sub.add_parser("status", help="services of the running stack")
    s.add_argument("--json", action="store_true")
    s.add_argument("--timeout", type=positive_seconds, default=3.0)
    s.set_defaults(fn=cmd_status)

    s = sub.add_parser("down", help="stop the running stack")
    s.add_argument("--timeout", type=positive_seconds, default=3.0)
    s.add_argument("--wait", action="store_true", help="return once the supervisor is gone")
    s.set_defaults(fn=cmd_down)

    s = sub.add_parser("restart", help="restart one service")
    s.add_argument("service")
    s.set_defaults(fn=cmd_restart)

    s = sub.add_parser("echo", help="print decoded messages on a key expression")
    s.add_argument("key")
    s.add_argument("-n", "--count", type=positive_int)
    s.add_argument("--timeout", type=positive_seconds, default=None, help="give up after this many seconds without a message")
    s.add_argument("--json", action="store_true", help="one JSON object per line")
    s.set_defaults(fn=cmd_echo)

    s = sub.add_parser("list", help="live services and the keys seen")
    s.add_argument("--seconds", type=positive_seconds, default=1.0)
    s.add_argument("--cameras", action="store_true", help="also subscribe to camera images (makes the sim render them)")
    s.set_defaults(fn=cmd_list)

    s = sub.add_parser("click", help="publish a 3D click")
    s.add_argument("x", type=finite_number)
    s.add_argument("y", type=finite_number)
    s.add_argument("z", type=finite_number)
    s.add_argument("--frame", default="base")
    s.add_argument("--timeout", type=positive_seconds, default=5.0)
    s.add_argument("--no-wait", action="store_true", help="do not wait for the interface's answer")
    s.set_defaults(fn=cmd_click)

    s = sub.add_parser("estop", help="engage the estop, or release it (--release: the operator's key hw/estop/release)")
    s.add_argument("reason", nargs="?", default="")
    s.add_argument("--release", action="store_true")
    s.add_argument("--timeout", type=positive_seconds, default=3.0)
    s.set_defaults(fn=cmd_estop)

    s = sub.add_parser("schemas", help="JSON Schema of every message")
    s.add_argument("name", nargs="?")
    s.add_argument("--list", action="store_true", help="names and encodings only")
    s.set_defaults(fn=cmd_schemas)

    s = sub.add_parser("io", help="the keys a service reads and writes (its ServiceIO, as its README's table)")
    s.add_argument("service", nargs="?")
    s.add_argument("--update-readme", action="store_true", help="rewrite the table in services/<name>/README.md")
    s.set_defaults(fn=cmd_io)

    s = sub.add_parser("bench", help="benchmarks: bus, sim, perception, interface")
    s.add_argument("name")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_bench, takes_rest=True)

    from eval import demo  # plays the user and referees from the sim's truth: evaluation code, in eval/

    demo.register(sub)
    from services.supervisor import secure_cli  # elle secure init

    secure_cli.register(sub)
    from eval.harness import run as eval_run  # `elle eval`: the papers' experiments (issue 13)

    eval_run.register(sub)
    for name in SERVICES:  # service-specific subcommands: services.<name>.cli.register(sub)
        try:
            mod = importlib.import_module(f"services.{name}.cli")
        except ModuleNotFoundError as exc:
            if exc.name != f"services.{name}.cli":
                raise
            continue
        mod.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if rest and not getattr(args, "takes_rest", False):
        parser.error(f"unrecognised arguments: {' '.join(rest)}")
    try:
        if getattr(args, "takes_rest", False):
            return args.fn(args, rest)
        return args.fn(args)
    except KeyboardInterrupt:
        return 130
    except ValidationError as exc:  # a value the messages refuse: one line, not a traceback
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err.get("loc", ())) or "input"
        print(f"elle {args.command}: bad input: {where}: {err.get('msg', exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `elle status | head -1`: the reader left; say nothing more
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except OSError:
            pass
        return 0


if __name__ == "__main__":
    sys.exit(main())
