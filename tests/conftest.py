"""Shared fixtures: a small non-cubic scenario (nx != ny != nz) so axis mistakes show."""

from __future__ import annotations

import copy

import pytest

# 8 x 6 x 4 cells of 0.5 m; a wall along y at x = 2.25 (cell column ix = 4), no door.
BASE = {
    "name": "box",
    "region": {
        "size": [4.0, 3.0, 2.0],
        "cell_size": 0.5,
        "walls": [{"start": [2.25, 0.0], "end": [2.25, 3.0], "thickness": 0.5}],
        "furniture": [],
    },
    "robot": {"camera_height": 0.75, "clearance": 0.0, "speed": 0.5, "viewpoint_spacing": 0.5},
    "camera": {
        "pans_deg": [0, 90, 180, 270],
        "tilts_deg": [0],
        "zooms_deg": [[60, 40], [20, 13]],
        "reference_zoom_deg": [60, 40],
        "pan_rate_deg": 90,
        "tilt_rate_deg": 45,
        "zoom_time": 0.5,
        "picture_time": 0.2,
        "update_time": 0.1,
    },
    "recognizers": [
        {
            "name": "r",
            "time": 1.0,
            "effective_fraction": 0.5,
            "detection": {
                "kind": "analytic",
                "peak": 0.8,
                "near": 0.4,
                "far": 2.4,
                "border_falloff": 0.0,
            },
        }
    ],
    "target": {"p_out": 0.1, "surface_weights": {"floor": 1.0}},
    "agents": {"count": 2, "priors": {"reliability": 1.0, "p_out": 0.2}, "starts": "random"},
    "budget": 10.0,
}


@pytest.fixture
def box_dict():
    return copy.deepcopy(BASE)


@pytest.fixture(autouse=True, scope="session")
def _table_cache(tmp_path_factory):
    """Look tables go to a cache of this test session (subprocesses inherit it), not the
    user's: every run starts cold, as CI does."""
    import os

    old = os.environ.get("COSEARCH_CACHE")
    os.environ["COSEARCH_CACHE"] = str(tmp_path_factory.mktemp("table_cache"))
    yield
    if old is None:
        os.environ.pop("COSEARCH_CACHE", None)
    else:
        os.environ["COSEARCH_CACHE"] = old
