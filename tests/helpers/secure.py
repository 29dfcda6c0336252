"""Helpers of the secure-stack tests: credentials in a temporary folder, a bus of a given
identity, and ``elle up`` of a secure stack as a subprocess."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from schemas.common import Empty
from schemas.supervisor import StackStatus
from services.common.bus import Bus, BusOptions, QueryError
from services.common.security import Credentials, init_credentials

REPO = Path(__file__).resolve().parents[2]


def make_credentials(root: Path, hosts: tuple[str, ...] = ()) -> tuple[Path, Path]:
    """The stack's credentials (plus a ``stranger``: a certificate of the right CA for an identity
    the stack does not know; a second operator console ``operator-tablet``; and ``operator-lost``,
    revoked after a thief copied its files to ``root/stolen``) and a second, unrelated CA's
    (wrong credentials)."""
    import shutil

    from services.common.security import revoke_identity

    good, wrong = root / "creds", root / "wrong-ca"
    init_credentials(good, ["stranger", "operator-tablet", "operator-lost"], hosts, days=2)
    stolen = root / "stolen"
    stolen.mkdir(mode=0o700)
    for name in ("ca.pem", "operator-lost.pem", "operator-lost.key"):
        shutil.copy2(good / name, stolen / name)
    revoke_identity(good, "operator-lost")
    init_credentials(wrong, [], hosts, days=2)
    return good, wrong


def identity_bus(creds: Path | None, identity: str, endpoint: str, namespace: str, timeout_s: float = 5.0) -> Bus:
    cred = None if creds is None else Credentials(dir=str(creds), identity=identity)
    opts = BusOptions(namespace=namespace, connect=[endpoint], connect_timeout_s=timeout_s, credentials=cred)
    return Bus(opts, name=identity)


def write_secure_stack(path: Path, *, namespace: str, listen: list[str], creds: Path, services: str,
                       remote: list[str]) -> Path:
    path.write_text(textwrap.dedent(f"""
        name = "secure-test"
        namespace = "{namespace}"
        [zenoh]
        listen = {listen!r}
        [security]
        enabled = true
        dir = "{creds}"
        remote = {remote!r}
    """).replace("'", '"') + textwrap.dedent(services))
    return path


class SecureUp:
    """``elle up <stack>`` as a subprocess (optionally inside a network namespace)."""

    def __init__(self, stack: Path, log: Path, *, netns: str | None = None, args: tuple[str, ...] = ()):
        self.stack, self.log_path, self.netns, self.args = stack, log, netns, args
        self.proc: subprocess.Popen | None = None

    def start(self) -> "SecureUp":
        env = dict(os.environ, PYTHONPATH=str(REPO))
        for k in ("ELLE_SECURE_DIR", "ELLE_IDENTITY"):
            env.pop(k, None)
        cmd = [sys.executable, "-m", "services.cli", "up", str(self.stack), "--no-colour", *self.args]
        if self.netns:
            cmd = ["ip", "netns", "exec", self.netns, *cmd]
        self._fh = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=self._fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env=env, cwd=REPO, start_new_session=True)
        return self

    def wait_listening(self, host: str, port: int, timeout_s: float = 30.0) -> None:
        """Until the router accepts TCP connections on ``host:port`` (the supervisor is up)."""
        import socket

        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            assert self.proc is not None
            if self.proc.poll() is not None:
                raise AssertionError(f"elle up exited with {self.proc.returncode}:\n{self.output()[-3000:]}")
            try:
                with socket.create_connection((host, port), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.1)
        raise AssertionError(f"the router did not listen on {host}:{port} within {timeout_s} s:\n{self.output()[-3000:]}")

    def output(self) -> str:
        return self.log_path.read_text() if self.log_path.exists() else ""

    async def wait_status(self, bus: Bus, timeout_s: float = 60.0, services: tuple[str, ...] = ()) -> StackStatus:
        """The supervisor's status once it answers (and ``services`` are running and alive)."""
        t_end = time.monotonic() + timeout_s
        last: object = None
        while time.monotonic() < t_end:
            assert self.proc is not None
            if self.proc.poll() is not None:
                raise AssertionError(f"elle up exited with {self.proc.returncode}:\n{self.output()[-3000:]}")
            try:
                st = await bus.query(bus.keys.supervisor("status"), Empty(), StackStatus, timeout=2.0)
                by = {s.name: s for s in st.services}
                if all(n in by and by[n].state == "running" and by[n].alive for n in services):
                    return st
                last = st
            except QueryError as exc:
                last = exc
            await asyncio.sleep(0.2)
        raise AssertionError(f"the secure stack did not come up in {timeout_s} s ({last!r}):\n{self.output()[-3000:]}")

    def stop(self, timeout_s: float = 20.0) -> int | None:
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._fh.close()
        return self.proc.returncode
