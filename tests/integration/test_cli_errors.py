"""Every bad input of issue 14's CLI paragraph gets a readable error and a non-zero exit, never a
traceback: each case runs the real command line (``python -m services.cli``, a service's
``python -m services.<name>``) as its own process against the test router."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

ELLE_CASES = {
    "pointer nan": (["sim", "pointer", "nan", "0", "0"], "finite"),
    "pointer words": (["sim", "pointer", "a", "b", "c"], "finite"),
    "click nan": (["click", "nan", "0", "0"], "finite"),
    "click inf": (["click", "1", "inf", "0"], "finite"),
    "echo empty key": (["echo", ""], "key"),
    "echo bad key expression": (["echo", "ns/**/"], "key"),
    "echo negative timeout": (["echo", "elle/x", "--timeout", "-1"], "positive"),
    "echo zero count": (["echo", "elle/x", "-n", "0"], "at least 1"),
    "status negative timeout": (["status", "--timeout", "-5"], "positive"),
    "list negative seconds": (["list", "--seconds", "-1"], "positive"),
    "estop nan timeout": (["estop", "--timeout", "nan"], "positive"),
}

SERVICE_CASES = {
    "placeholder unknown key": (["services.executive", "--set", "bogus=1", "--print-config"], "bogus"),
    "manipulation unknown key": (["services.manipulation", "--set", "typo_s=2", "--print-config"], "typo_s"),
    "sim nested unknown key": (["services.sim", "--set", "engine.bogus=1", "--print-config"], "bogus"),
    "interface unknown key": (["services.interface", "--set", "nope=1", "--print-config"], "nope"),
}


def _run(args: list[str], timeout: float = 180.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL="egl")
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, cwd=REPO, env=env, timeout=timeout)


def _check(proc: subprocess.CompletedProcess, words: str) -> None:
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, f"exit 0 on bad input:\n{out}"
    assert "Traceback" not in out, out
    lines = [line for line in proc.stderr.splitlines() if line.strip() and not line.startswith("usage:") and not line.startswith("  ")]
    assert lines and words in lines[-1], f"no readable error naming {words!r}:\n{out}"


async def test_every_bad_input_gets_one_readable_line(router, namespace):
    """All cases at once (a few processes at a time): each must fail readably on its own."""
    gate = asyncio.Semaphore(4)
    cases = {name: ["services.cli", "--connect", router.endpoint, "--namespace", namespace, *args]
             for name, (args, _) in ELLE_CASES.items()}
    cases.update({name: args for name, (args, _) in SERVICE_CASES.items()})
    words = {name: w for name, (_, w) in {**ELLE_CASES, **SERVICE_CASES}.items()}

    async def one(args: list[str]) -> subprocess.CompletedProcess:
        async with gate:
            return await asyncio.to_thread(_run, args)

    results = dict(zip(cases, await asyncio.gather(*(one(a) for a in cases.values()))))
    failures = []
    for name, proc in results.items():
        try:
            _check(proc, words[name])
            if name in SERVICE_CASES:
                assert proc.returncode == 2, f"exit {proc.returncode}"
        except AssertionError as exc:
            failures.append(f"{name}: {exc}")
    assert not failures, "\n".join(failures)


def test_up_on_a_busy_port_and_a_reader_that_leaves():
    """The issue's last two CLI cases: a second `elle up` on a port a router already listens on
    (here: a router of this test's own), and `elle ... | head -1` (the reader leaves before the
    output is written: BrokenPipeError). One readable line and exit 2; nothing at all and exit 0."""
    import socket

    from services.common.local_stack import free_port

    port = free_port()
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", port))
        busy.listen()
        proc = _run(["services.cli", "up", "compose/placeholders.toml", "--listen", f"tcp/127.0.0.1:{port}"], timeout=60)
    _check(proc, "cannot start the stack's router")
    assert proc.returncode == 2, proc.returncode
    r, w = os.pipe()
    os.close(r)  # `| head -1` gone before the first line
    try:
        env = dict(os.environ, PYTHONPATH=str(REPO))
        proc = subprocess.run([sys.executable, "-m", "services.cli", "io", "sim"], stdout=w, stderr=subprocess.PIPE,
                              text=True, cwd=REPO, env=env, timeout=60)
    finally:
        os.close(w)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr and "Error" not in proc.stderr, proc.stderr
