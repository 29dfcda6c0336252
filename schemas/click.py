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
from schemas.common import Finite, Header

ClickSource = Literal["laser", "cli", "python", "web", "pixel", "test"]


def new_id() -> str:
    return uuid.uuid4().hex[:12]


class Click(Message):
    """A designated 3D point ``point_m`` in ``header.frame`` (normally ``base``).

    ``uncertainty_m`` is a 1-sigma radius (the laser interface estimates it from the stereo ray
    gap and the depth); 0 when the client gives an exact point.
    """

    header: Header = Header(frame="base")
    id: str = Field(default_factory=new_id)
    point_m: tuple[float, float, float]
    source: ClickSource = "python"
    uncertainty_m: float = 0.0


class PixelClick(Message):
    """A click on a camera image (touch screen, web UI): turned into 3D by the nearest range
    return along the pixel's ray."""

    header: Header = Header()
    id: str = Field(default_factory=new_id)
    camera: str
    u: Finite
    v: Finite
    source: ClickSource = "web"


class ClickStatus(Message):
    """The interface's answer to a click: accepted, or rejected with a reason for a person."""

    header: Header = Header()
    id: str
    accepted: bool
    reason: str = ""


class ClickRequest(Message):
    """The robot asks for a (second) click: the papers' two-step approach for far points."""

    header: Header = Header()
    id: str = Field(default_factory=new_id)
    reason: str
    previous_click_id: str = ""
