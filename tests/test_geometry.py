"""Region, occlusion, field of view and effective range on an 8 x 6 x 4 grid (nx != ny != nz)."""

import math

import numpy as np
import pytest

from cosearch import (
    Scenario,
    SearchModel,
    build_region,
    random_office_layout,
    visible_cells,
)
from cosearch.scenario import RobotSpec

CS = 0.5


def model(d):
    return SearchModel(Scenario.from_dict(d))


def flat(region, ix, iy, iz):
    nz, ny, nx = region.shape
    return (iz * ny + iy) * nx + ix


def vp(region, ix, iy):
    hits = np.flatnonzero((region.viewpoints == [iy, ix]).all(axis=1))
    assert hits.size == 1, f"no viewpoint at cell ({ix}, {iy})"
    return int(hits[0])


def test_grid_axes_and_cell_order(box_dict):
    m = model(box_dict)
    r = m.region
    assert r.shape == (4, 6, 8)  # (nz, ny, nx)
    c = r.cell_centres()
    np.testing.assert_allclose(c[flat(r, 5, 2, 3)], [2.75, 1.25, 1.75])
    assert r.labels[:, :, 4].all()  # the wall fills column ix = 4 at every y and z
    assert not r.labels[:, :, 3].any()
    assert not r.navigable[:, 4].any() and r.navigable[:, 3].all()


def test_wall_occludes_and_cells_in_front_are_seen(box_dict):
    m = model(box_dict)
    r, det = m.region, m.detection
    v = vp(r, 1, 2)  # camera at (0.75, 1.25, 0.75), pan 0 looks along +x
    b = det.dense(v, det.look_index(0, 0, 0, 0))
    # on the axis, l = 1.0: b = 0.8 sin(pi (1.0 - 0.4) / 2.0)
    assert b[flat(r, 3, 2, 1)] == pytest.approx(0.8 * math.sin(0.3 * math.pi))
    assert b[flat(r, 5, 2, 1)] == 0.0  # behind the wall, l = 2.0 is in range
    del box_dict["region"]["walls"][0]
    m_open = model(box_dict)
    b_open = m_open.detection.dense(vp(m_open.region, 1, 2), det.look_index(0, 0, 0, 0))
    assert b_open[flat(r, 5, 2, 1)] == pytest.approx(0.8 * math.sin(0.8 * math.pi))


def test_field_of_view_limits(box_dict):
    m = model(box_dict)
    r, det = m.region, m.detection
    b = det.dense(vp(r, 1, 2), det.look_index(0, 0, 0, 0))
    assert b[flat(r, 3, 3, 1)] > 0  # tan = 0.5 < tan(30 deg) horizontally
    assert b[flat(r, 3, 4, 1)] == 0  # tan = 1.0 > tan(30 deg)
    assert b[flat(r, 3, 2, 2)] == 0  # tan = 0.5 > tan(20 deg) vertically
    assert b[flat(r, 0, 2, 1)] == 0  # behind the camera
    # pan 90 deg looks along +y: the cell ahead in x leaves the image, one ahead in y enters
    b90 = det.dense(vp(r, 1, 2), det.look_index(1, 0, 0, 0))
    assert b90[flat(r, 3, 2, 1)] == 0 and b90[flat(r, 1, 4, 1)] > 0


def test_effective_range_and_zoom(box_dict):
    del box_dict["region"]["walls"][0]
    m = model(box_dict)
    r, det = m.region, m.detection
    v = vp(r, 1, 2)
    wide = det.dense(v, det.look_index(0, 0, 0, 0))
    narrow = det.dense(v, det.look_index(0, 0, 1, 0))
    far_cell, near_cell = flat(r, 7, 2, 1), flat(r, 3, 2, 1)
    assert wide[far_cell] == 0  # l = 3.0 > far = 2.4 at the reference zoom
    scale = math.sqrt(
        math.tan(math.radians(10))
        * math.tan(math.radians(6.5))
        / (math.tan(math.radians(30)) * math.tan(math.radians(20)))
    )
    assert narrow[far_cell] == pytest.approx(0.8 * math.sin(math.pi * (3.0 * scale - 0.4) / 2.0))
    assert narrow[near_cell] == 0  # l0 = 1.0 * scale < near = 0.4: too near when zoomed in
    assert wide[flat(r, 2, 2, 1)] > 0


def test_ev_is_cells_above_fraction_of_peak(box_dict):
    m = model(box_dict)
    det = m.detection
    tab = det.table(0)
    for look in range(det.n_looks):
        idx, val = tab.row(look)
        np.testing.assert_array_equal(tab.effective_volume(look), idx[val >= 0.5 * 0.8])
        assert np.all(val > 0)
    with pytest.warns(DeprecationWarning, match="effective_volume"):  # the README's old name
        np.testing.assert_array_equal(tab.ev_cells(0), tab.effective_volume(0))


def test_voxel_traversal_hand_cases():
    solid = np.zeros((1, 3, 5), dtype=bool)  # (nz, ny, nx)
    solid[0, 1, 2] = True
    origin = np.array([0.5, 1.5, 0.5])  # centre of cell (0, 1, 0)
    cells = np.array([[1, 1, 0], [3, 1, 0], [4, 1, 0], [4, 0, 0], [2, 0, 0], [2, 1, 0]])
    vis = visible_cells(solid, 1.0, origin, cells)
    # in front; behind; behind; a shallow diagonal that enters the blocker at x = 2..2.5;
    # a steeper one that drops into row y = 0 at x = 1.5 and passes under it; the blocker
    # itself (a target cell is reached, never blocked by itself)
    np.testing.assert_array_equal(vis, [True, False, False, False, True, True])


def test_doorway_connects_rooms_and_walls_block_moves(box_dict):
    m = model(box_dict)
    r = m.region
    left, right = vp(r, 3, 2), vp(r, 5, 2)
    assert math.isinf(r.path_length[left, right])
    assert right not in r.neighbours[left]
    box_dict["region"]["walls"][0]["doors"] = [[1.0, 2.0]]
    r2 = model(box_dict).region
    assert np.isfinite(r2.path_length).all()
    # through the door (cells y in [1, 2]): straight 1.0 m from (1.75, 1.25) to (2.75, 1.25)
    assert r2.path_length[vp(r2, 3, 2), vp(r2, 5, 2)] == pytest.approx(1.0)


def test_random_office_is_seeded_and_builds():
    a = random_office_layout(np.random.default_rng(3), rooms=3)
    b = random_office_layout(np.random.default_rng(3), rooms=3)
    c = random_office_layout(np.random.default_rng(4), rooms=3)
    assert a == b and a != c
    assert len(a.walls) == 2 and all(len(w.doors) == 1 for w in a.walls)
    robot = RobotSpec(camera_height=1.4, clearance=0.25, speed=0.5, viewpoint_spacing=1.0)
    region = build_region(a, robot)
    assert len(region.viewpoints) > 10
    kinds = set(region.furniture_kinds)
    assert kinds <= {"table", "shelf"} and "table" in kinds
