"""Clicks: a person designates a 3D point (laser pointer or any client), or a camera pixel.

Anything may publish a `Click` on ``<ns>/interface/click/in``; the interface validates it and
republishes accepted clicks on ``<ns>/interface/click`` and answers every click with a
`ClickStatus` (accepted or the reason it was not) on ``<ns>/interface/click/status``.
"""

from __future__ import annotations

import uuid
from typing import Literal

from pydantic import Field

from schemas.codec import Message
from schemas.common import Finite, Header, Printable

ID_MAX = 64
"""Ids (clicks, requests) are short printable strings: they end up in log lines."""
REASON_MAX = 500

ClickSource = Literal["laser", "cli", "python", "web", "pixel", "test"]


def new_id() -> str:
    return uuid.uuid4().hex[:12]


class Click(Message):
    """A designated 3D point ``point_m`` in ``header.frame`` (normally ``base``).

    ``uncertainty_m`` is a 1-sigma radius (the laser interface estimates it from the stereo ray
    gap and the depth); 0 when the client gives an exact point.
    """

    header: Header = Header(frame="base")
    id: Printable = Field(default_factory=new_id, max_length=ID_MAX)
    point_m: tuple[Finite, Finite, Finite]
    source: ClickSource = "python"
    uncertainty_m: Finite = Field(0.0, ge=0.0)
    request_id: Printable = Field("", max_length=ID_MAX, description="the ClickRequest this click answers, if any")
    second_click_needed: bool = Field(
        False, description="set by the interface: farther than the two-step approach distance (002 sec 4.2)")


class PixelClick(Message):
    """A click on a camera image (touch screen, web UI): turned into 3D by the nearest range
    return along the pixel's ray."""

    header: Header = Header()
    id: Printable = Field(default_factory=new_id, max_length=ID_MAX)
    camera: Printable = Field(max_length=64)
    u: Finite
    v: Finite
    source: ClickSource = "web"


class ClickStatus(Message):
    """The interface's answer to a click: accepted, or rejected with a reason for a person. A
    `ClickRequest` that ends without a click is answered the same way under the *request's* id
    (not accepted; timed out, superseded, the interface stopping, or lost in an interface restart)."""

    header: Header = Header()
    id: Printable = Field(max_length=ID_MAX)
    accepted: bool
    reason: str = ""


class ClickRequest(Message):
    """The robot (or any client) asks for a click: the interface watches for the laser spot
    until one comes or ``timeout_s`` passes; a UI shows ``reason`` to the user. The papers'
    two-step approach asks this way for the second click on a far point (002 sec 4.2)."""

    header: Header = Header()
    id: Printable = Field(default_factory=new_id, max_length=ID_MAX)
    reason: Printable = Field(max_length=REASON_MAX)
    previous_click_id: Printable = Field("", max_length=ID_MAX)
    timeout_s: Finite = Field(60.0, gt=0.0, le=86400.0)
