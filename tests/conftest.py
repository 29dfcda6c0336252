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


# `make test` runs the sim, contract and integration tiers on two pytest-xdist workers
# (`--dist loadgroup`). A whole robot at sim speed 2 takes about one of the machine's two cores, so
# the longest whole-stack files share one worker ("stack": one after the other, never two of them at
# once), and start first; the other worker takes every other file, whole (one module = one group, so
# a module-scoped fixture is made once), the longer ones first. Without xdist the order is the same.
STACK_GROUP = ("test_executive_rows.py", "test_demo.py", "test_executive_arm_faults.py", "test_navigation_behaviours.py",
               "test_manipulation_sim.py", "test_navigation_point_behaviours.py", "test_executive_faults.py",
               "test_navigation_drive.py")
LONG_FIRST = ("test_interface_sim.py", "test_touch_sim.py", "test_eval_smoke.py", "test_navigation_2008.py",
              "test_multihost.py", "test_supervisor.py", "test_sim_accuracy.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        tier = tier_of(item.path)
        if tier in TIERS:
            item.add_marker(getattr(pytest.mark, tier))
        stack = item.path.name in STACK_GROUP and tier == "integration"  # (names are unique within a tier)
        item.add_marker(pytest.mark.xdist_group("stack" if stack else str(item.path)))

    def rank(item: pytest.Item) -> tuple[int, int]:
        name = item.path.name
        if name in STACK_GROUP and tier_of(item.path) == "integration":
            return 0, STACK_GROUP.index(name)
        return (1, LONG_FIRST.index(name)) if name in LONG_FIRST else (2, 0)

    items.sort(key=rank)   # stable: a module's tests keep their order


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
