"""Perception messages: point clouds and the 3D-scan action's goal/feedback/result."""

from __future__ import annotations

from typing import Annotated

import numpy as np

from schemas.codec import Message, NDArray
from schemas.common import Header

Points3 = Annotated[np.ndarray, NDArray("float32", (None, 3))]


class PointCloud(Message):
    """Points (m) in ``header.frame`` (normally ``base``), float32 N x 3."""

    header: Header = Header(frame="base")
    points_m: Points3
    intensities: Annotated[np.ndarray, NDArray("float32", (None,))] | None = None
