"""The executive's safety monitors (DESIGN sec 7; issue 12 item 4): small pure checks, run all
the time. Each returns the faults it sees now, as reasons a person can read; the service stops
motion and fails the running behaviour when any is present, and is ready again once none is.

- `check_services`: a service the robot needs whose liveliness token is gone, or whose heartbeat
  is older than the bound (a hung process keeps its token: only the heartbeat tells);
- `check_estop`: the estop latched (or its state unknown: fail closed);
- `check_gripper`: the gripper state the robot state comes from is stale.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ServiceSeen:
    """What the executive has seen of one service: its token, and when its last heartbeat came
    (wall seconds, the executive's own monotonic clock)."""

    alive: bool = False
    heartbeat_wall_s: float | None = None
    state: str = ""


@dataclass(frozen=True)
class Fault:
    kind: str        # service_gone | service_hung | estop | gripper_stale
    subject: str
    reason: str


def check_services(seen: dict[str, ServiceSeen], needed: list[str], now_wall_s: float,
                   heartbeat_timeout_s: float) -> list[Fault]:
    out: list[Fault] = []
    for name in needed:
        s = seen.get(name)
        if s is None or not s.alive:
            out.append(Fault("service_gone", name, f"the {name} service is not running"))
        elif s.heartbeat_wall_s is None:
            continue  # just appeared: its first heartbeat is on its way
        elif now_wall_s - s.heartbeat_wall_s > heartbeat_timeout_s:
            out.append(Fault("service_hung", name, f"the {name} service stopped responding "
                                                   f"(no heartbeat for {now_wall_s - s.heartbeat_wall_s:.1f} s)"))
    return out


def check_estop(engaged: bool | None, reason: str = "") -> list[Fault]:
    if engaged is None:
        return [Fault("estop", "hw", "the emergency stop's state is unknown (no estop state from the hardware)")]
    if engaged:
        return [Fault("estop", "hw", "the emergency stop is engaged" + (f" ({reason})" if reason else ""))]
    return []


def check_gripper(age_s: float | None, max_age_s: float) -> list[Fault]:
    if age_s is None:
        return [Fault("gripper_stale", "manipulation", "no gripper state from manipulation yet")]
    if age_s > max_age_s:
        return [Fault("gripper_stale", "manipulation", f"the gripper state is {age_s:.1f} s old")]
    return []
