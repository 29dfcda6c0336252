"""Key expressions, built by functions under a configurable namespace (default ``elle``).

Services never type key strings: they call these, so two robots can share one Zenoh network
with different namespaces.

    >>> k = Keys("elle")
    >>> k.base_cmd_vel
    'elle/hw/base/cmd_vel'
    >>> k.camera_image("omni")
    'elle/hw/cam/omni/image'
"""

from __future__ import annotations

import re

DEFAULT_NAMESPACE = "elle"
_SEGMENT = re.compile(r"^[A-Za-z0-9_\-]+$")


def _seg(name: str, what: str = "segment") -> str:
    if not _SEGMENT.match(name):
        raise ValueError(f"invalid key {what} {name!r}: letters, digits, '_' and '-' only")
    return name


class Keys:
    """Every key of the system under one namespace."""

    def __init__(self, namespace: str = DEFAULT_NAMESPACE):
        for part in namespace.split("/"):
            _seg(part, "namespace part")
        self.ns = namespace

    def _k(self, *parts: str) -> str:
        return "/".join((self.ns, *parts))

    # -- the hardware interface (DESIGN.md section 5) -------------------------------------------
    def hw(self, *parts: str) -> str:
        return self._k("hw", *parts)

    @property
    def hw_all(self) -> str:
        return self.hw("**")

    base_cmd_vel = property(lambda self: self.hw("base", "cmd_vel"))
    base_odom = property(lambda self: self.hw("base", "odom"))
    zenither_cmd = property(lambda self: self.hw("zenither", "cmd"))
    zenither_state = property(lambda self: self.hw("zenither", "state"))
    tilt_cmd = property(lambda self: self.hw("tilt", "cmd"))
    tilt_state = property(lambda self: self.hw("tilt", "state"))
    laser_scan = property(lambda self: self.hw("laser", "scan"))
    arm_cmd = property(lambda self: self.hw("arm", "cmd"))
    arm_state = property(lambda self: self.hw("arm", "state"))
    gripper_cmd = property(lambda self: self.hw("gripper", "cmd"))
    gripper_state = property(lambda self: self.hw("gripper", "state"))
    fingers_wrench = property(lambda self: self.hw("fingers", "wrench"))
    forceplate_wrench = property(lambda self: self.hw("forceplate", "wrench"))
    palm_ir = property(lambda self: self.hw("palm_ir"))
    pantilt_cmd = property(lambda self: self.hw("pantilt", "cmd"))
    pantilt_state = property(lambda self: self.hw("pantilt", "state"))
    estop = property(lambda self: self.hw("estop"))
    estop_state = property(lambda self: self.hw("estop", "state"))
    estop_release = property(lambda self: self.hw("estop", "release"))

    def camera_image(self, camera: str) -> str:
        return self.hw("cam", _seg(camera, "camera"), "image")

    # -- sim only ---------------------------------------------------------------------------------
    def sim(self, *parts: str) -> str:
        return self._k("sim", *parts)

    sim_clock = property(lambda self: self.sim("clock"))
    sim_reset = property(lambda self: self.sim("reset"))
    sim_laser_pointer = property(lambda self: self.sim("laser_pointer"))
    sim_snapshot = property(lambda self: self.sim("snapshot"))

    def sim_truth(self, part: str = "**") -> str:
        return self.sim("truth", part)

    # -- clicks -----------------------------------------------------------------------------------
    click_in = property(lambda self: self._k("interface", "click", "in"))
    click = property(lambda self: self._k("interface", "click"))
    click_status = property(lambda self: self._k("interface", "click", "status"))
    click_request = property(lambda self: self._k("interface", "click", "request"))
    pixel_click = property(lambda self: self._k("interface", "pixel_click"))
    interface_listen = property(lambda self: self._k("interface", "listen"))
    interface_state = property(lambda self: self._k("interface", "state"))
    interface_spot = property(lambda self: self._k("interface", "spot"))
    interface_faces = property(lambda self: self._k("interface", "faces"))

    # -- the base-command gate (navigation owns the base) -------------------------------------------
    def base_gate_cmd(self, source: str = "*") -> str:
        """Where a named source sends its base velocities (`BaseCmdVel`)."""
        return self._k("navigation", "cmd_vel", source if source == "*" else _seg(source, "source"))

    def base_gate_stop(self, monitor: str = "*") -> str:
        """Where a named monitor engages / clears its stop on the base (`BaseStop`)."""
        return self._k("navigation", "stop", monitor if monitor == "*" else _seg(monitor, "monitor"))

    base_gate_status = property(lambda self: self._k("navigation", "gate"))

    # -- services, liveliness, heartbeats, actions, queries ---------------------------------------
    def service(self, service: str, *parts: str) -> str:
        return self._k(_seg(service, "service"), *parts)

    def live(self, service: str = "*") -> str:
        return self._k("live", service if service == "*" else _seg(service, "service"))

    def heartbeat(self, service: str = "*") -> str:
        return self._k(service if service == "*" else _seg(service, "service"), "heartbeat")

    def lease_alive(self, service: str = "*") -> str:
        """A lease holder's "alive" beat (`schemas.hw.LeaseAlive`), like its heartbeat its own key."""
        return self._k(service if service == "*" else _seg(service, "service"), "lease_alive")

    def query(self, service: str, name: str) -> str:
        return self.service(service, "query", _seg(name, "query"))

    def action(self, service: str, name: str, *parts: str) -> str:
        return self.service(service, "action", _seg(name, "action"), *parts)

    def supervisor(self, *parts: str) -> str:
        return self._k("supervisor", *parts)

    @property
    def everything(self) -> str:
        return self._k("**")
