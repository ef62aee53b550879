"""The cost t(f) of an operation: travel, slew, zoom change, picture, update, recognizer."""

from __future__ import annotations

import math

import numpy as np

from cosearch._checks import as_index
from cosearch.camera import CameraState
from cosearch.detection import DetectionModel
from cosearch.scenario import CameraSpec

__all__ = ["CostModel"]


class CostModel:
    """t(f) = path / speed + |dpan| / pan_rate + |dtilt| / tilt_rate + |dzoom| * zoom_time
    + picture_time + update_time + recognizer time.

    The terms are added (the paper lists them as steps done in sequence); the pan difference
    is taken the short way round, the zoom difference counts zoom levels.
    """

    def __init__(self, detection: DetectionModel, camera: CameraSpec, speed: float) -> None:
        self.detection = detection
        self.camera = camera
        self.speed = speed
        pans = np.asarray(detection.pans)
        dp = np.abs(pans[:, None] - pans[None, :]) % (2 * math.pi)
        self._pan_time = np.minimum(dp, 2 * math.pi - dp) / camera.pan_rate
        tilts = np.asarray(detection.tilts)
        self._tilt_time = np.abs(tilts[:, None] - tilts[None, :]) / camera.tilt_rate
        z = np.arange(len(detection.zooms))
        self._zoom_time = np.abs(z[:, None] - z[None, :]) * camera.zoom_time
        self._rec_time = np.array([r.time for r in detection.recognizers])
        self._fixed = camera.picture_time + camera.update_time
        self._look_times: dict[tuple[int, int, int], np.ndarray] = {}  # per camera pose
        # nested lists: scalar lookups in action_time are several times faster than numpy's
        self._lists = tuple(
            x.tolist() for x in (self._pan_time, self._tilt_time, self._zoom_time, self._rec_time)
        )
        self._path_time = detection.region.path_length / speed
        self._path = self._path_time.tolist()

    def travel_time(self, start: int, end: int) -> float:
        """Seconds along the shortest free path between two viewpoints (inf: unreachable)."""
        n = len(self._path)
        return self._path[as_index(start, n, "start")][as_index(end, n, "end")]

    def travel_times(self, start: int, ends: np.ndarray) -> np.ndarray:
        """:meth:`travel_time` from ``start`` to each of ``ends`` (viewpoints, unchecked;
        inf where an end is negative: an invalid move)."""
        row = self._path[start]
        return np.array([row[e] if e >= 0 else math.inf for e in ends.tolist()])

    def time_tables(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """The terms of :meth:`action_time` as arrays, in the order it adds them: travel
        (from, to viewpoint), pan, tilt and zoom changes (from, to index), recognizer
        time, then picture + update (read-only; for a compiled t(f))."""
        return (
            self._path_time,
            self._pan_time,
            self._tilt_time,
            self._zoom_time,
            self._rec_time,
            self._fixed,
        )

    def look_times(self, state: CameraState) -> np.ndarray:
        """Time of every look (flat look index) from ``state``, travel excluded (read-only:
        one array per camera pose, computed on first use)."""
        pose = (state.pan, state.tilt, state.zoom)
        t = self._look_times.get(pose)
        if t is None:
            t = (
                self._pan_time[state.pan][:, None, None, None]
                + self._tilt_time[state.tilt][None, :, None, None]
                + self._zoom_time[state.zoom][None, None, :, None]
                + self._rec_time[None, None, None, :]
                + self._fixed
            ).ravel()
            t.flags.writeable = False
            self._look_times[pose] = t
        return t

    def action_time(self, state: CameraState, viewpoint: int, look: int) -> float:
        """t(f) of moving to ``viewpoint`` and taking ``look`` from ``state``."""
        pan, tilt, zoom, rec = self.detection.look_components(look)
        pan_t, tilt_t, zoom_t, rec_t = self._lists
        return (
            self._path[state.viewpoint][as_index(viewpoint, len(self._path), "viewpoint")]
            + pan_t[state.pan][pan]
            + tilt_t[state.tilt][tilt]
            + zoom_t[state.zoom][zoom]
            + rec_t[rec]
            + self._fixed
        )
