"""Test configuration: coroutine tests run on a fresh event loop; the loopback router fixture.

Tiers: tests/unit (pure functions), tests/contract (one service alone on a real loopback Zenoh
router), tests/integration (whole stacks). The harness is `tests.harness`.
"""

from __future__ import annotations

import asyncio
import inspect
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from tests.harness import LoopbackRouter  # noqa: E402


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
    r = LoopbackRouter()
    yield r
    r.close()


@pytest.fixture
def namespace(request) -> str:
    """A namespace of its own for each test, so tests sharing the router never see each other."""
    import re

    return "t_" + re.sub(r"[^A-Za-z0-9_]", "_", request.node.name)[:40] + f"_{os.getpid()}"
