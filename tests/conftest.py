"""Test configuration: the tiers' markers and the unit tier's guard; coroutine tests run on a
fresh event loop; the loopback router fixture.

Tiers (tests/tiers.py): tests/unit (pure functions, no MuJoCo, no Zenoh), tests/sim (MuJoCo
in-process, no bus), tests/contract (one service alone on a real loopback Zenoh router),
tests/integration (whole stacks). Each test is marked with its tier (``pytest -m unit``). When
a run collects only tests/unit (`make test-fast`), importing mujoco or zenoh raises. The harness
is `tests.harness`; this file imports it lazily so that the unit tier never loads zenoh.
"""

from __future__ import annotations

import asyncio
import inspect
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("ELLE_STRICT_IO", "1")  # services under test refuse keys outside their ServiceIO

from tests.tiers import TIERS, HeavyImportGuard, tier_of  # noqa: E402

UNIT_GUARD = HeavyImportGuard()


def _unit_only(config: pytest.Config) -> bool:
    paths = [a.split("::", 1)[0] for a in config.args] or list(config.getini("testpaths"))
    return bool(paths) and all(tier_of(os.path.join(str(config.invocation_params.dir), p)) == "unit" for p in paths)


def pytest_configure(config: pytest.Config) -> None:
    if _unit_only(config):
        UNIT_GUARD.install()
    # A test run started in the background of a non-interactive shell (`make test &`, CI runners,
    # nohup) inherits SIGINT *ignored*, and so would every process a test starts: `elle nav drive`
    # then shrugged off the test's Ctrl-C and drove on to its goal (2.78 s), and `elle up` would
    # wait out its stop timeout. The tests send SIGINT on purpose, so their children get the
    # default disposition (exec resets a caught signal to default; an ignored one stays ignored).
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        tier = tier_of(item.path)
        if tier in TIERS:
            item.add_marker(getattr(pytest.mark, tier))


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem):
    """Run ``async def test_...`` functions with asyncio.run (no plugin needed)."""
    if inspect.iscoroutinefunction(pyfuncitem.obj):
        funcargs = pyfuncitem.funcargs
        args = {name: funcargs[name] for name in pyfuncitem._fixtureinfo.argnames}
        asyncio.run(asyncio.wait_for(pyfuncitem.obj(**args), timeout=pyfuncitem.get_closest_marker("timeout").args[0] if pyfuncitem.get_closest_marker("timeout") else 120))
        return True
    return None


@pytest.fixture(scope="session")
def router():
    """A Zenoh router on a free loopback port for the whole test session."""
    from tests.harness import LoopbackRouter

    r = LoopbackRouter()
    yield r
    r.close()


@pytest.fixture
def namespace(request) -> str:
    """A namespace of its own for each test, so tests sharing the router never see each other."""
    import re

    return "t_" + re.sub(r"[^A-Za-z0-9_]", "_", request.node.name)[:40] + f"_{os.getpid()}"
