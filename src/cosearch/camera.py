"""An agent's camera state s_a."""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["CameraState"]


class CameraState(NamedTuple):
    """An agent's state s_a as indices: viewpoint (x, y; z is fixed), pan, tilt, zoom (w, h)."""

    viewpoint: int
    pan: int
    tilt: int
    zoom: int
