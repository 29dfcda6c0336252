"""The secure stack split over two hosts (issue 14 item 7): network namespaces made here.

    host A (netns)      the supervisor's router (TLS, mTLS, access control) + the real sim
    host B (netns)      interface, perception, navigation, manipulation, executive, each with its
                        own certificate, connected to A over a veth pair
    host C (netns)      an intruder: no certificate, another CA's "operator", plain TCP, and the
                        right CA's certificate for an identity the stack does not know
    this process        the operator's console (and an observer with the sim's identity), over a
                        third veth pair to A

B's services come alive, navigation takes the base's lease from the sim across hosts and its
gate's commands reach the sim, and the operator's click goes through the interface on B; C gets
0 of 100 commands, clicks, estop releases and queries through, and the stack is untouched.

Needs root and iproute2 (``ip netns``): without them this test fails, it does not skip.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from schemas.click import Click, ClickStatus
from schemas.common import Empty, Heartbeat
from schemas.hw import BaseCmdVel, EStop
from schemas.navigation import BaseGateStatus
from schemas.supervisor import StackStatus
from services.common.bus import Fifo, Latest
from tests.helpers.secure import REPO, SecureUp, identity_bus, make_credentials, write_secure_stack

N = 100
REMOTE = ["interface", "perception", "navigation", "manipulation", "executive"]
PORT = 7447  # each host has its own network stack: no clash with anything else on the machine


def sh(*cmd: str) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr.strip()}")


class Hosts:
    """Three network namespaces and three veth pairs (A-B, A-C, this namespace-A)."""

    def __init__(self) -> None:
        s = os.getpid() % 100000
        self.net = 20 + os.getpid() % 200
        self.a, self.b, self.c = f"elleA{os.getpid()}", f"elleB{os.getpid()}", f"elleC{os.getpid()}"
        self.pairs = [(f"vab{s}", f"vba{s}", self.b, 1), (f"vac{s}", f"vca{s}", self.c, 2), (f"var{s}", f"vra{s}", None, 3)]
        self.made: list[str] = []

    def ip_a(self, i: int) -> str:
        return f"10.{self.net}.{i}.1"

    def ip_peer(self, i: int) -> str:
        return f"10.{self.net}.{i}.2"

    @staticmethod
    def remove_stale() -> None:
        """Namespaces a killed test run left behind (its pid is gone): their veth pairs go with them."""
        import re

        r = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
        for line in r.stdout.splitlines():
            m = re.match(r"^(elle[ABC](\d+))\b", line)
            if m and not Path(f"/proc/{m.group(2)}").exists():
                subprocess.run(["ip", "netns", "del", m.group(1)], capture_output=True)

    def create(self) -> None:
        self.remove_stale()
        for ns in (self.a, self.b, self.c):
            sh("ip", "netns", "add", ns)
            self.made.append(ns)
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        for a_end, peer_end, peer_ns, i in self.pairs:
            sh("ip", "link", "add", a_end, "type", "veth", "peer", "name", peer_end)
            sh("ip", "link", "set", a_end, "netns", self.a)
            sh("ip", "-n", self.a, "addr", "add", f"{self.ip_a(i)}/24", "dev", a_end)
            sh("ip", "-n", self.a, "link", "set", a_end, "up")
            if peer_ns is None:  # this process's end stays here
                sh("ip", "addr", "add", f"{self.ip_peer(i)}/24", "dev", peer_end)
                sh("ip", "link", "set", peer_end, "up")
            else:
                sh("ip", "link", "set", peer_end, "netns", peer_ns)
                sh("ip", "-n", peer_ns, "addr", "add", f"{self.ip_peer(i)}/24", "dev", peer_end)
                sh("ip", "-n", peer_ns, "link", "set", peer_end, "up")

    def destroy(self) -> None:
        for ns in self.made:  # deleting a namespace deletes its veth ends, and so the pairs
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        subprocess.run(["ip", "link", "del", self.pairs[2][1]], capture_output=True)


@pytest.fixture
def hosts():
    h = Hosts()
    try:
        h.create()
    except (RuntimeError, FileNotFoundError) as exc:
        h.destroy()
        pytest.fail(f"cannot make the test's network namespaces (needs root and iproute2): {exc}")
    yield h
    h.destroy()


def start_remote(hosts: Hosts, name: str, endpoint: str, namespace: str, creds, log_dir) -> tuple[subprocess.Popen, object]:
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1", ELLE_SECURE_DIR=str(creds), ELLE_IDENTITY=name)
    log = open(log_dir / f"{name}.log", "w")
    cmd = ["ip", "netns", "exec", hosts.b, sys.executable, "-m", f"services.{name}", "--namespace", namespace,
           "--connect", endpoint]
    if name in ("manipulation", "executive") and not (REPO / "services" / name / "__main__.py").exists():
        cmd[5:7] = ["-m", "services.common.placeholder", name]
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, cwd=REPO,
                            start_new_session=True), log


def stop_remote(procs) -> None:
    for p, _log in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    t_end = time.monotonic() + 5
    for p, log in procs:
        try:
            p.wait(max(0.1, t_end - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
        log.close()


async def test_two_hosts_over_tls_and_an_intruder_gets_nothing(hosts, tmp_path, namespace):
    listen = [f"tls/{hosts.ip_a(i)}:{PORT}" for i in (1, 2, 3)]
    creds, wrong = make_credentials(tmp_path, hosts=tuple(hosts.ip_a(i) for i in (1, 2, 3)))
    stack = write_secure_stack(tmp_path / "stack.toml", namespace=namespace, listen=listen, creds=creds, remote=REMOTE,
                               services=textwrap.dedent("""
        [services.sim]
        module = "services.sim"
        env = { MUJOCO_GL = "egl" }
        start_timeout_s = 60.0
        [services.sim.config]
        scenario = "phone_on_table"
        speed = 1.0
    """))
    up = SecureUp(stack, tmp_path / "up.log", netns=hosts.a).start()
    procs: list = []
    console = f"tls/{hosts.ip_a(3)}:{PORT}"
    try:
        up.wait_listening(hosts.ip_a(3), PORT)
        for name in REMOTE:  # host B: the other services, over the A-B link
            procs.append(start_remote(hosts, name, f"tls/{hosts.ip_a(1)}:{PORT}", namespace, creds, tmp_path))
        async with identity_bus(creds, "operator", console, namespace) as op, \
                identity_bus(creds, "sim", console, namespace) as observer:
            k = op.keys
            st0 = await up.wait_status(op, timeout_s=90, services=("sim",))
            cmds: list[BaseCmdVel] = []
            observer.subscribe(k.base_cmd_vel, BaseCmdVel, Fifo(4096), cmds.append)
            estops: list[EStop] = []
            observer.subscribe(k.hw("estop", "**"), EStop, Fifo(4096), estops.append)
            estops_engage: list[EStop] = []
            observer.subscribe(k.estop, EStop, Fifo(4096), estops_engage.append)
            statuses: list[ClickStatus] = []
            op.subscribe(k.click_status, ClickStatus, Fifo(1024), statuses.append)
            clicks: list[Click] = []
            op.subscribe(k.click, Click, Fifo(1024), clicks.append)
            beats: dict[str, Heartbeat] = {}
            op.subscribe(k.heartbeat("*"), Heartbeat, Fifo(1024), lambda h: beats.__setitem__(h.service, h))
            gate = op.subscribe(k.base_gate_status, BaseGateStatus, Latest())

            # host B's services are up, seen from here through A
            for name in REMOTE:
                alive = await op.wait_alive(k.live(name), 90)
                assert alive, f"{name} on host B never came alive:\n{(tmp_path / f'{name}.log').read_text()[-3000:]}"
            t_end = time.monotonic() + 30
            while set(REMOTE) - set(beats) and time.monotonic() < t_end:
                await asyncio.sleep(0.1)
            assert set(REMOTE) <= set(beats), f"heartbeats from B: {sorted(beats)}"
            # navigation (B) took the base's lease from the sim (A), and its gate's commands reach the sim
            st = await gate.wait_for(lambda g: g.lease_held, 30)
            assert st.lease_held
            t_end = time.monotonic() + 10
            while not any(c.lease_id for c in cmds) and time.monotonic() < t_end:
                await asyncio.sleep(0.05)
            assert any(c.lease_id for c in cmds), "navigation's gate never reached the sim's cmd_vel"
            # the operator's click goes through the interface on B
            mine = Click(point_m=(1.5, 0.0, 0.72), source="python")
            op.publish(k.click_in, mine)
            t_end = time.monotonic() + 10
            while not any(s.id == mine.id for s in statuses) and time.monotonic() < t_end:
                await asyncio.sleep(0.05)
            assert any(s.id == mine.id and s.accepted for s in statuses), statuses[-3:]

            # host C: nothing gets through
            r = subprocess.run(["ip", "netns", "exec", hosts.c, sys.executable, "-m", "tests.helpers.intruder",
                                "--connect", f"tls/{hosts.ip_a(2)}:{PORT}", "--namespace", namespace,
                                "--creds", str(creds), "--wrong-creds", str(wrong), "-n", str(N)],
                               capture_output=True, text=True, cwd=REPO, timeout=120,
                               env=dict(os.environ, PYTHONPATH=str(REPO)))
            assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
            report = json.loads(r.stdout.strip().splitlines()[-1])
            for how in ("no_cert", "wrong_ca_operator", "plain_tcp"):
                assert report[how]["opened"] is False, (how, report[how])
            assert report["stranger"]["opened"] and report["stranger"]["sent"] == 4 * N
            assert report["stranger"]["queries"] == N and report["stranger"]["answered"] == 0, report["stranger"]
            # the intruder's session is closed: whatever it sent has been decided. A round trip:
            again = Click(point_m=(1.4, 0.1, 0.72), source="python")
            op.publish(k.click_in, again)
            op.publish(k.estop, EStop(engaged=True, reason="operator-sync"))
            t_end = time.monotonic() + 10
            while not (any(s.id == again.id for s in statuses) and any(e.reason == "operator-sync" for e in estops_engage)) \
                    and time.monotonic() < t_end:
                await asyncio.sleep(0.05)
            assert any(s.id == again.id for s in statuses)
            assert [c.lease_id for c in cmds if c.lease_id.startswith("intruder")] == []
            assert [s.id for s in statuses if s.id.startswith("intruder")] == []
            assert [c.id for c in clicks if c.id.startswith("intruder")] == []
            assert [e.reason for e in estops if e.reason.startswith("intruder")] == []
            st1 = await op.query(k.supervisor("status"), Empty(), StackStatus, timeout=5)
            assert [(s.name, s.pid, s.restarts, s.state) for s in st1.services] == \
                   [(s.name, s.pid, s.restarts, "running") for s in st0.services], "the stack was touched"
    finally:
        stop_remote(procs)
        code = up.stop()
    assert code == 0, up.output()[-3000:]
