"""``elle bench fuzz [--json]``: malformed payloads on every key a service subscribes to and every
query it serves; no crash, every query answered (issue 14).

The sim, interface, perception and navigation run on a private loopback router (`local_stack`).
For every input `Port` and every served query / action queryable of their `ServiceIO`s, payloads
of these families are sent (seeded, ``--payloads`` in all, >= 10,000 by default):

- ``random``: random bytes of random length, msgpack scalars and lists;
- ``wrong_schema``: a well-formed message of another type (with its own encoding), or maps of
  the right field names with values of the wrong type, or unknown fields;
- ``non_finite``: the target's own message with one field set to NaN, +-inf, 1e300, -1e300, a
  huge int, a 100 kB string or a control-character string;
- ``size_lie``: numpy fields whose shape does not match their bytes, absurd shapes, wrong dtypes,
  payloads claiming more bytes than they have;
- ``bad_image`` (image keys): compressed frames that do not decode, raw frames of the wrong size,
  NaN / zero / 1e300 camera poses.

Figures: ``payloads`` sent, ``crashes`` (a service that is no longer alive, or that restarted,
must be 0), ``unanswered_queries`` (a query with no reply at all within its timeout, must be
0), ``rss_growth_mb`` (the services' RSS after minus before, summed), ``decode_errors`` and
``errors`` (from the heartbeats), per-family counts.

    elle bench fuzz --json
    elle bench fuzz --payloads 2000 --seed 3
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import time
import typing
from typing import Any

import msgpack
import numpy as np
from pydantic import BaseModel

import schemas  # noqa: F401  (fills the registry)
from schemas.codec import NDArray, encode, registry
from schemas.common import Heartbeat
from schemas.interface import ListenCmd

from services.common.bus import Bus, Fifo
from services.common.io import service_io
from services.common.local_stack import local_stack

SERVICES = ("sim", "interface", "perception", "navigation")
FAMILIES = ("random", "wrong_schema", "non_finite", "size_lie", "bad_image")
QUERY_TIMEOUT_S = 5.0


# -- a wire template of any message: a valid-looking dict to mutate -----------------------------------
def _value_for(ann: Any, metadata: list[Any], depth: int = 0) -> Any:
    origin = typing.get_origin(ann)
    if origin is typing.Annotated:
        base, *extra = typing.get_args(ann)
        for e in extra:
            if isinstance(e, NDArray):
                return _array(e)
        return _value_for(base, metadata + list(extra), depth)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType")):
        args = [a for a in typing.get_args(ann) if a is not type(None)]
        return _value_for(args[0], metadata, depth) if args else None
    if origin is typing.Literal:
        return typing.get_args(ann)[0]
    if origin is tuple:
        return [_value_for(a, [], depth + 1) for a in typing.get_args(ann) if a is not Ellipsis]
    if origin is list:
        return []
    if origin is dict:
        return {}
    if ann is float:
        lo = next((float(getattr(m, "ge", getattr(m, "gt", 0.0)) or 0.0) for m in metadata if hasattr(m, "ge") or hasattr(m, "gt")), 0.0)
        return max(0.5, lo + 0.5) if lo >= 0 else 0.5
    if ann is int:
        return 1
    if ann is bool:
        return True
    if ann is str:
        return "fuzz"
    if ann is bytes:
        return b"\0" * 12
    if isinstance(ann, type) and issubclass(ann, BaseModel) and depth < 4:
        return template(ann, depth + 1)
    return None


def _array(spec: NDArray) -> dict:
    shape = [d if d is not None else 3 for d in spec.shape]
    data = np.eye(4).tobytes() if shape == [4, 4] else np.ones(shape, spec.dtype).tobytes()
    return {"dtype": spec.dtype.str, "shape": shape, "data": data}


def template(model: type[BaseModel], depth: int = 0) -> dict:
    out = {}
    for name, f in model.model_fields.items():
        nd = next((m for m in f.metadata if isinstance(m, NDArray)), None)
        out[name] = _array(nd) if nd is not None else _value_for(f.annotation, list(f.metadata), depth)
    return out


def _paths(d: dict, prefix: tuple = ()) -> list[tuple]:
    """Paths to the scalar / array leaves of a template."""
    out = []
    for k, v in d.items():
        p = prefix + (k,)
        if isinstance(v, dict) and "dtype" not in v:
            out += _paths(v, p)
        else:
            out.append(p)
    return out


def _set(d: dict, path: tuple, value: Any) -> dict:
    import copy

    d = copy.deepcopy(d)
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return d


BAD_VALUES = [float("nan"), float("inf"), -float("inf"), 1e300, -1e300, 2 ** 63 - 1, -(2 ** 63), "x" * 100_000, "a\nb\x1b[31m", None,
              [1, 2, 3] * 1000, {"nested": {"deep": [None]}}, b"\xff" * 10, -1, 0]


def payloads(model: type[BaseModel], key: str, rng: np.random.Generator, n: int) -> list[tuple[str, bytes, str | None]]:
    """``n`` malformed (family, payload, encoding) for ``model`` on ``key``."""
    enc = model.zenoh_encoding()
    tmpl = template(model)
    paths = _paths(tmpl) or [("x",)]
    others = [m for m in registry().values() if m is not model]
    image = model.__name__ == "Image"
    fams = list(FAMILIES if image else FAMILIES[:-1])
    out: list[tuple[str, bytes, str | None]] = []
    for i in range(n):
        fam = fams[i % len(fams)]
        if fam == "random":
            kind = rng.integers(4)
            if kind == 0:
                data = rng.bytes(int(rng.integers(0, 4096)))
            elif kind == 1:
                data = msgpack.packb(float(rng.normal()))
            elif kind == 2:
                data = msgpack.packb([int(x) for x in rng.integers(0, 100, int(rng.integers(0, 50)))])
            else:
                data = rng.bytes(8) + msgpack.packb(tmpl, use_bin_type=True)
            out.append((fam, data, [None, enc, "application/json"][int(rng.integers(3))]))
        elif fam == "wrong_schema":
            kind = rng.integers(3)
            if kind == 0:
                other = others[int(rng.integers(len(others)))]
                out.append((fam, msgpack.packb(template(other), use_bin_type=True), other.zenoh_encoding()))
            elif kind == 1:
                bad = {k: BAD_VALUES[int(rng.integers(len(BAD_VALUES)))] for k in tmpl}
                out.append((fam, msgpack.packb(bad, use_bin_type=True), enc))
            else:
                out.append((fam, msgpack.packb(dict(tmpl, unknown_field=1), use_bin_type=True), enc))
        elif fam == "non_finite":
            p = paths[int(rng.integers(len(paths)))]
            v = BAD_VALUES[int(rng.integers(len(BAD_VALUES)))]
            out.append((fam, msgpack.packb(_set(tmpl, p, v), use_bin_type=True), enc))
        elif fam == "size_lie":
            arrays = [p for p in _paths(tmpl) if isinstance(_get(tmpl, p), dict)]
            if arrays:
                p = arrays[int(rng.integers(len(arrays)))]
                arr = dict(_get(tmpl, p))
                kind = rng.integers(4)
                if kind == 0:
                    arr["shape"] = [10 ** 9] + list(arr["shape"][1:])
                elif kind == 1:
                    arr["dtype"] = "<i8" if arr["dtype"] != "<i8" else "<f8"
                elif kind == 2:
                    arr["data"] = arr["data"][: len(arr["data"]) // 2]
                else:
                    arr["data"] = np.full(len(arr["data"]) // np.dtype(arr["dtype"]).itemsize, np.nan,
                                          np.dtype(arr["dtype"])).tobytes() if np.dtype(arr["dtype"]).kind == "f" else arr["data"]
                    arr["shape"] = [-1] + list(arr["shape"][1:]) if rng.integers(2) else arr["shape"]
                data = msgpack.packb(_set(tmpl, p, arr), use_bin_type=True)
            else:  # a bin header claiming 70 MB
                data = b"\xc6" + (70 * 1024 * 1024).to_bytes(4, "big") + b"\0" * 16
            out.append((fam, data, enc))
        else:  # bad_image
            kind = rng.integers(4)
            img = dict(tmpl, width=8, height=6)
            if kind == 0:
                img.update(encoding="jpeg", data=b"\xff\xd8\xff" + rng.bytes(int(rng.integers(0, 200))))
            elif kind == 1:
                img.update(encoding="png", data=b"x")
            elif kind == 2:
                img.update(encoding="rgb8", data=bytes(8 * 6 * 3 - 1))
            else:
                T = [np.full((4, 4), np.nan), np.zeros((4, 4)), np.full((4, 4), 1e300)][int(rng.integers(3))]
                img.update(encoding="rgb8", data=bytes(8 * 6 * 3), T_camera_in_base={"dtype": "<f8", "shape": [4, 4], "data": T.tobytes()})
            out.append((fam, msgpack.packb(img, use_bin_type=True), enc))
    return out


def _get(d: dict, path: tuple) -> Any:
    for k in path:
        d = d[k]
    return d


# -- targets --------------------------------------------------------------------------------------------
def _concrete(key_rel: str) -> str:
    parts = key_rel.split("/")
    if parts[:2] == ["hw", "cam"]:
        return "/".join("omni" if p == "*" else p for p in parts)
    return "/".join("fuzz" if p in ("*", "**") else p for p in parts)


def targets(ns: str) -> tuple[list[tuple[str, str, type]], list[tuple[str, str, type]]]:
    """(service, key, model) of every subscribed key and every served query of the services."""
    from schemas.keys import Keys

    k = Keys(ns)
    subs, queries = [], []
    for svc in SERVICES:
        io = service_io(svc)
        if io is None:
            continue
        for port in io.inputs:
            subs.append((svc, f"{ns}/{_concrete(port.key)}", port.model))
        for q in io.serves:
            queries.append((svc, q.key(k), q.Request))
        for a in io.actions:
            from services.common.actions import _envelopes

            goal_req, _, _ = _envelopes(a)
            from schemas.action import CancelRequest, ResultRequest

            queries += [(svc, a.key(k, "goal"), goal_req), (svc, a.key(k, "cancel"), CancelRequest),
                        (svc, a.key(k, "get_result"), ResultRequest)]
    return subs, queries


# -- the run --------------------------------------------------------------------------------------------
def _rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


async def _raw_query(bus: Bus, key: str, data: bytes, enc: str | None, timeout: float) -> int:
    """Replies to a raw query (ok or error); 0 = unanswered."""
    import zenoh

    kwargs: dict[str, Any] = {"payload": data, "timeout": timeout}
    if enc is not None:
        kwargs["encoding"] = zenoh.Encoding(enc)
    replies = await bus._collect(lambda h: bus.session.get(key, h, **kwargs), lambda r: 1, timeout)
    return len(replies)


async def _measure(args: argparse.Namespace) -> dict:
    rng = np.random.default_rng(args.seed)
    configs = {"sim": {"speed": 1.0, "scenario": "phone_on_table"}, "interface": {}, "perception": {}, "navigation": {}}
    async with local_stack(configs, namespace=f"fuzz{os.getpid()}") as bus:
        ns = bus.keys.ns
        hbs: dict[str, list[Heartbeat]] = {s: [] for s in SERVICES}
        bus.subscribe(f"{ns}/*/heartbeat", Heartbeat, Fifo(4096), lambda hb: hbs.setdefault(hb.service, []).append(hb))
        bus.publish(bus.keys.interface_listen, ListenCmd(on=True, timeout_s=0, reason="fuzz"))  # cameras subscribed
        t_end = time.monotonic() + 10
        while not all(hbs[s] for s in SERVICES) and time.monotonic() < t_end:
            await asyncio.sleep(0.1)
        pids0 = {s: hbs[s][-1].pid for s in SERVICES if hbs[s]}
        await asyncio.sleep(1.0)
        rss0 = {s: _rss_mb(p) for s, p in pids0.items()}
        subs, queries = targets(ns)
        n_total = args.payloads
        n_q = max(len(queries), int(n_total * args.query_share))
        n_s = n_total - n_q
        per_sub = max(1, n_s // max(1, len(subs)))
        per_q = max(1, n_q // max(1, len(queries)))
        sent = 0
        by_family = {f: 0 for f in FAMILIES}
        unanswered = 0
        answered = 0
        gate = asyncio.Semaphore(16)

        async def ask(key: str, data: bytes, enc: str | None) -> None:
            nonlocal unanswered, answered
            async with gate:
                n = await _raw_query(bus, key, data, enc, QUERY_TIMEOUT_S)
            if n == 0:
                unanswered += 1
            else:
                answered += 1

        rss_by_round: list[dict[str, float]] = []
        jumps: list[tuple[float, int, str, str]] = []  # (MB, round, service, key) with --rss-by-key
        rss_prev = dict(rss0)

        async def after_key(round_: int, key: str, settle_s: float) -> None:
            """--rss-by-key: which key's payloads grew which service (a sub's lag: settle_s)."""
            nonlocal rss_prev
            if not args.rss_by_key:
                return
            await asyncio.sleep(settle_s)
            now = {s: _rss_mb(p) for s, p in pids0.items()}
            for s in now:
                if now[s] - rss_prev[s] >= 1.0:
                    jumps.append((round(now[s] - rss_prev[s], 1), round_, s, key[len(ns) + 1:]))
            rss_prev = now

        t0 = time.monotonic()
        for round_ in range(args.rounds):  # the same sweep again: does the memory level off?
            for _svc, key, model in subs:
                for fam, data, enc in payloads(model, key, rng, per_sub):
                    bus.publish_bytes(key, data, enc)
                    sent += 1
                    by_family[fam] += 1
                    if sent % 200 == 0:
                        await asyncio.sleep(0.02)  # wall: let the services drain (a flood tests drops, not decoding)
                await after_key(round_, key, 0.3)
            jobs = []
            for _svc, key, model in queries:
                key_jobs = []
                for fam, data, enc in payloads(model, key, rng, per_q):
                    key_jobs.append(ask(key, data, enc))
                    sent += 1
                    by_family[fam] += 1
                if args.rss_by_key:  # one key at a time, so a jump is that key's
                    await asyncio.gather(*key_jobs)
                    await after_key(round_, key, 0.1)
                else:
                    jobs += key_jobs
            await asyncio.gather(*jobs)
            if args.rounds > 1:
                await asyncio.sleep(1.0)
                rss_by_round.append({s: _rss_mb(p) for s, p in pids0.items()})
        duration = time.monotonic() - t0
        await asyncio.sleep(3.0)  # the last heartbeats
        alive = set(await bus.alive(f"{ns}/live/*", timeout=2.0))
        crashes = {}
        for s in SERVICES:
            pids = {hb.pid for hb in hbs.get(s, [])}
            gone = f"{ns}/live/{s}" not in alive
            if gone or len(pids) > 1:
                crashes[s] = "not alive" if gone else f"restarted ({len(pids)} pids)"
        rss1 = {s: _rss_mb(p) for s, p in pids0.items()}
        last = {s: hbs[s][-1] for s in SERVICES if hbs.get(s)}
    growth = {s: round(rss1[s] - rss0[s], 1) for s in rss0 if not math.isnan(rss1[s])}
    by_round = [round(sum(r[s] - rss0[s] for s in rss0 if not math.isnan(r[s])), 1) for r in rss_by_round]
    return {
        "payloads": sent,
        "subscribed_keys": len(subs),
        "queries": len(queries),
        "by_family": by_family,
        "crashes": len(crashes),
        "crashed": crashes,
        "unanswered_queries": unanswered,
        "answered_queries": answered,
        "rss_growth_mb": round(sum(growth.values()), 1),
        "rss_growth_mb_by_service": growth,
        "rounds": args.rounds,
        "rss_jumps": [{"mb": j[0], "round": j[1], "service": j[2], "key": j[3]} for j in sorted(jumps, reverse=True)[:20]],
        "rss_growth_mb_after_each_round": by_round,
        "rss_growth_mb_after_each_round_by_service": [
            {s: round(r[s] - rss0[s], 1) for s in rss0 if not math.isnan(r[s])} for r in rss_by_round],
        "decode_errors": {s: hb.decode_errors for s, hb in last.items()},
        "errors": {s: hb.errors for s, hb in last.items()},
        "last_error": {s: hb.last_error for s, hb in last.items() if hb.last_error},
        "refused": {s: hb.refused for s, hb in last.items()},
        "duration_s": round(duration, 1),
        "seed": args.seed,
    }


def run(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="elle bench fuzz")
    p.add_argument("--payloads", type=int, default=12_000, help="malformed payloads in all (>= 10,000 for the issue's figure)")
    p.add_argument("--query-share", type=float, default=0.15, help="the share of them sent as queries")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rss-by-key", action="store_true", help="sample the services' RSS after each key's payloads "
                   "(queries one key at a time): the keys that grew which service by 1 MB or more, in `rss_jumps`")
    p.add_argument("--rounds", type=int, default=1, help="send the sweep this many times (each --payloads), the RSS "
                   "after each round: does the growth level off?")
    return asyncio.run(_measure(p.parse_args(argv)))


def report(r: dict) -> str:
    lines = [f"{r['payloads']} malformed payloads on {r['subscribed_keys']} subscribed keys and {r['queries']} queries "
             f"in {r['duration_s']} s ({', '.join(f'{k} {v}' for k, v in r['by_family'].items())})",
             f"crashes: {r['crashes']} {r['crashed'] or ''}",
             f"unanswered queries: {r['unanswered_queries']} (answered {r['answered_queries']})",
             f"RSS growth: {r['rss_growth_mb']} MB {r['rss_growth_mb_by_service']}"
             + (f"; after each of {r['rounds']} rounds: {r['rss_growth_mb_after_each_round']} MB" if r.get("rss_growth_mb_after_each_round") else ""),
             f"decode errors: {r['decode_errors']}", f"handler errors: {r['errors']}", f"refused: {r['refused']}"]
    for s, e in r["last_error"].items():
        lines.append(f"  {s} last error: {e[:160]}")
    return "\n".join(lines)
