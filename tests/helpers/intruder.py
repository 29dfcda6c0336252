"""A client of a secure stack that should get nothing through (the multi-host test's third host).

    python -m tests.helpers.intruder --connect tls/10.0.2.1:7447 --namespace ns \
        --creds DIR --wrong-creds DIR2 -n 100

Tries to open a session with no certificate, with a certificate of another CA (claiming to be
the operator), over plain TCP on the TLS port, and with a certificate of the right CA for an
identity the stack does not know (``stranger``); with whatever session opens it sends ``n``
base commands, ``n`` clicks, ``n`` estop releases and ``n`` control queries. Prints one JSON
object: which sessions opened, what was sent, how many queries got an answer.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys

from schemas.click import Click
from schemas.common import Ack, Empty
from schemas.hw import BaseCmdVel, EStop
from schemas.sim import ResetRequest
from schemas.supervisor import ServiceRequest, StackStatus
from services.common.bus import QueryError
from tests.helpers.secure import identity_bus


async def attempt(creds, identity: str, endpoint: str, ns: str, n: int) -> dict:
    bus = identity_bus(creds, identity, endpoint, ns, timeout_s=2.0)
    try:
        await bus.open()
    except Exception as exc:
        return {"opened": False, "error": str(exc).split(" at /")[0][:200], "sent": 0, "answered": 0}
    k = bus.keys
    try:
        for i in range(n):
            bus.publish(k.base_cmd_vel, BaseCmdVel(linear_mps=0.5, angular_radps=0.0, lease_id=f"intruder-{identity}-{i}"))
            bus.publish(k.click_in, Click(point_m=(1.5, 0.0, 0.7), id=f"intruder-{identity}-{i}", source="python"))
            bus.publish(k.hw("estop", "release"), EStop(engaged=False, reason=f"intruder-{identity}-{i}"))
            bus.publish(k.estop, EStop(engaged=True, reason=f"intruder-{identity}-{i}"))
        queries = [(k.supervisor("status"), Empty(), StackStatus), (k.supervisor("down"), Empty(), Ack),
                   (k.supervisor("restart"), ServiceRequest(service="sim"), Ack),
                   (k.sim_reset, ResetRequest(scenario="empty_chair"), Ack), (f"{k.ns}/**", Empty(), Ack)]

        async def one(i: int) -> int:
            key, req, model = queries[i % len(queries)]
            try:
                await bus.query(key, req, model, timeout=2.0)
                return 1
            except QueryError:
                return 0

        answered = sum(await asyncio.gather(*(one(i) for i in range(n))))
        return {"opened": True, "sent": 4 * n, "queries": n, "answered": answered}
    finally:
        await bus.close()


async def main(args: argparse.Namespace) -> dict:
    ep, ns, n = args.connect, args.namespace, args.n
    return {
        "no_cert": await attempt(None, "operator", ep, ns, n),
        "wrong_ca_operator": await attempt(args.wrong_creds, "operator", ep, ns, n),
        "plain_tcp": await attempt(None, "operator", ep.replace("tls/", "tcp/"), ns, n),
        "stranger": await attempt(args.creds, "stranger", ep, ns, n),
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--namespace", required=True)
    ap.add_argument("--creds", required=True)
    ap.add_argument("--wrong-creds", required=True)
    ap.add_argument("-n", type=int, default=100)
    a = ap.parse_args()
    print(json.dumps(asyncio.run(main(a))))
    sys.stdout.flush()
