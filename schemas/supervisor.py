"""The supervisor's own messages: the state of a stack's services, and control requests."""

from __future__ import annotations

from typing import Literal

from schemas.codec import Message
from schemas.common import Header, Struct

ProcessState = Literal["pending", "starting", "running", "hung", "backoff", "failed", "exited", "stopping", "stopped"]


class ServiceStatus(Struct):
    name: str
    state: ProcessState
    pid: int | None = None
    uptime_s: float = 0.0
    restarts: int = 0
    exit_code: int | None = None
    last_heartbeat_age_s: float | None = None
    loop_lag_ms: float | None = None
    dropped: int = 0
    decode_errors: int = 0
    link_losses: int = 0  # links to the router closed under it (its heartbeat's): what was in flight is lost
    alive: bool = False
    reason: str = ""
    lifecycle: str = ""  # the service's own state from its heartbeat: starting, running, degraded, stopping
    lifecycle_reasons: list[str] = []  # why it says it is degraded
    hangs: int = 0  # times it was killed for a stale heartbeat


class StackStatus(Message):
    header: Header = Header()
    stack: str
    run_dir: str
    services: list[ServiceStatus]


class ServiceRequest(Message):
    """Name a service (restart), or none for the whole stack (down)."""

    service: str = ""
