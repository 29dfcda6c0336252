"""Stack files: which services a stack runs, how, and how to restart them (TOML).

    name = "sim"
    namespace = "elle"

    [zenoh]
    listen = ["tcp/127.0.0.1:7447"]      # the supervisor's router; services connect here

    [services.sim]
    module = "services.sim"               # run as `python -m services.sim`
    args = ["--log-level", "INFO"]        # extra command-line arguments
    env = { MUJOCO_GL = "egl" }
    restart = "on-failure"                # never | on-failure | always
    max_restarts = 5                      # within restart_window_s, then the service is failed
    backoff_initial_s = 0.5               # doubled after each restart, up to backoff_max_s
    depends_on = []                       # started only once these are alive
    heartbeat_timeout_s = 10.0            # no heartbeat this long (wall s): hung -> killed, restarted
    [services.sim.config]                 # the service's typed config (its Config model)
    speed = "max"

Paths are resolved relative to the repository; ``elle up`` without a file runs
``compose/sim.toml``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

REPO_ROOT = Path(__file__).resolve().parents[2]
COMPOSE_DIR = REPO_ROOT / "compose"
DEFAULT_STACK = COMPOSE_DIR / "sim.toml"


class ZenohSection(BaseModel):
    model_config = ConfigDict(extra="forbid")
    listen: list[str] = ["tcp/127.0.0.1:7447"]
    insecure_listen: bool = Field(False, description=(
        "let a stack without [security] listen beyond loopback (logged loudly at start); without it such a "
        "stack refuses to start"))

    @field_validator("listen")
    @classmethod
    def _loopback_only_by_default(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("the router needs at least one listen endpoint")
        return v


class SecuritySection(BaseModel):
    """The secure stack (services.common.security): mutual TLS with a certificate per identity
    from ``dir`` (made by ``elle secure init``), and the router's access control."""

    model_config = ConfigDict(extra="forbid")
    enabled: bool = False
    dir: str = Field("", description="the credentials folder (default $ELLE_SECURE_DIR or ~/.config/elle/secure)")
    remote: list[str] = Field([], description=(
        "services that run on another host and connect to this router (an off-board computer): the "
        "supervisor does not start them, the router's access control gives them their rules"))

    @field_validator("remote")
    @classmethod
    def _names(cls, v: list[str]) -> list[str]:
        import re

        for n in v:
            if not re.match(r"^[A-Za-z0-9_\-]+$", n):
                raise ValueError(f"remote service {n!r}: letters, digits, '_' and '-' only")
        return v

    def resolved_dir(self) -> Path:
        from services.common.security import default_dir

        return Path(self.dir).expanduser() if self.dir else default_dir()


class ServiceSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    module: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_.]*$")
    args: list[str] = []
    env: dict[str, str] = {}
    config: dict[str, Any] = {}
    restart: Literal["never", "on-failure", "always"] = "on-failure"
    max_restarts: int = Field(5, ge=0)
    restart_window_s: float = Field(60.0, gt=0)
    backoff_initial_s: float = Field(0.5, ge=0)
    backoff_max_s: float = Field(10.0, ge=0)
    depends_on: list[str] = []
    start_timeout_s: float = Field(30.0, gt=0)
    stop_timeout_s: float = Field(3.0, gt=0)
    heartbeat_timeout_s: float | None = Field(10.0, gt=0, description=(
        "wall seconds without a heartbeat after which a running service counts as hung: it is killed and "
        "restarted per its policy (None: never). Wall time on purpose: it watches the process, not the robot"))
    enabled: bool = True


class Stack(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = "stack"
    namespace: str = "elle"
    zenoh: ZenohSection = ZenohSection()
    security: SecuritySection = SecuritySection()
    services: dict[str, ServiceSpec]
    path: str = ""

    @model_validator(mode="after")
    def _check_dependencies(self) -> "Stack":
        for name, spec in self.services.items():
            for dep in spec.depends_on:
                if dep not in self.services:
                    raise ValueError(f"service {name} depends on unknown service {dep}")
        self.start_order()  # raises on cycles
        return self

    def enabled(self) -> dict[str, ServiceSpec]:
        return {n: s for n, s in self.services.items() if s.enabled}

    def start_order(self) -> list[str]:
        """Services in an order where every dependency comes first (raises on a cycle)."""
        order: list[str] = []
        state: dict[str, int] = {}

        def visit(n: str, path: tuple[str, ...]) -> None:
            if state.get(n) == 2:
                return
            if state.get(n) == 1:
                raise ValueError(f"dependency cycle: {' -> '.join(path + (n,))}")
            state[n] = 1
            for d in self.services[n].depends_on:
                visit(d, path + (n,))
            state[n] = 2
            order.append(n)

        for n in self.services:
            visit(n, ())
        return order

    def check_listen(self) -> list[str]:
        """Raise `SecurityError` if the router may not listen where the stack says (beyond
        loopback without the secure stack or ``insecure_listen``; a secure stack on anything but
        ``tls/``); return the warnings to log loudly."""
        from services.common.security import check_listen

        return check_listen(self.zenoh.listen, secure=self.security.enabled, allow_insecure=self.zenoh.insecure_listen)

    @property
    def connect(self) -> list[str]:
        """Where clients connect: the router's endpoints with a wildcard host made loopback."""
        return [e.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]") for e in self.zenoh.listen]


def load_stack(path: str | Path | None = None, *, listen: list[str] | None = None) -> Stack:
    p = Path(path) if path else DEFAULT_STACK
    if not p.exists() and not p.is_absolute() and (COMPOSE_DIR / p).exists():
        p = COMPOSE_DIR / p
    if not p.exists() and (COMPOSE_DIR / f"{p.name}.toml").exists():
        p = COMPOSE_DIR / f"{p.name}.toml"
    data = _load_toml(p)
    data["path"] = str(p)
    stack = Stack.model_validate(data)
    if listen:
        stack.zenoh.listen = listen
    return stack


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _load_toml(p: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A stack file's table; ``extends = "sim.toml"`` (relative to the file) starts from another
    stack file's and merges this one's tables over it (compose/secure.toml is sim.toml, secured)."""
    if p.resolve() in seen:
        raise ValueError(f"stack files extend each other in a cycle: {' -> '.join(str(s) for s in seen + (p,))}")
    with open(p, "rb") as fh:
        data = tomllib.load(fh)
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise ValueError(f"{p}: extends must be a stack file name")
    return _merge(_load_toml(p.parent / parent, seen + (p.resolve(),)), data)
