import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosearch import (
    Belief,
    CameraState,
    Scenario,
    SearchModel,
    detection_probability,
    load_scenario,
)


@pytest.fixture(scope="module")
def tiny():
    return SearchModel(load_scenario("tiny"))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), viewpoint=st.integers(0, 5), look=st.integers(0, 15))
def test_sparse_p_f_equals_dense(tiny, seed, viewpoint, look):
    rng = np.random.default_rng(seed)
    p = rng.dirichlet(np.ones(tiny.n + 1))
    idx, val = tiny.detection.detection(viewpoint, look)
    dense = tiny.detection.dense(viewpoint, look)
    sparse_pf = Belief(p).detection_probability(idx, val)
    assert sparse_pf == pytest.approx(detection_probability(p, dense), abs=1e-12)
    batch = Belief(p).score(tiny.detection.table(viewpoint).b)
    assert batch[look] == pytest.approx(sparse_pf, abs=1e-12)


def test_solid_cells_are_never_seen(tiny):
    solid = tiny.region.solid.ravel()
    for v in range(len(tiny.region.viewpoints)):
        assert not solid[tiny.detection.table(v).b.indices].any()


def test_cache_is_bounded():
    m = SearchModel(load_scenario("office"), cache_bytes=1)
    for v in range(3):
        m.detection.table(v)
    assert len(m.detection._tables) == 1  # only the newest is kept under a 1-byte budget
    big = SearchModel(load_scenario("office"), cache_bytes=2**30)
    sizes = [big.detection.table(v).nbytes for v in range(3)]
    assert big.detection.cached_bytes == sum(sizes)
    budget = sizes[0] + sizes[1] + 1
    small = SearchModel(load_scenario("office"), cache_bytes=budget)
    for v in range(3):
        small.detection.table(v)
        assert small.detection.cached_bytes <= budget
    assert list(small.detection._tables) == [2]


def test_action_time_hand_computed(box_dict):
    box_dict["region"]["walls"] = []
    m = SearchModel(Scenario.from_dict(box_dict))
    det, cost = m.detection, m.cost
    a = int(np.flatnonzero((m.region.viewpoints == [2, 1]).all(axis=1))[0])
    b = int(np.flatnonzero((m.region.viewpoints == [2, 3]).all(axis=1))[0])
    state = CameraState(viewpoint=a, pan=0, tilt=0, zoom=0)
    look = det.look_index(pan=3, tilt=0, zoom=1, rec=0)  # pan 270 deg: 90 deg the short way
    # travel 1.0 m / 0.5 m/s + 90 deg / 90 deg/s + 1 zoom level * 0.5 + 0.2 + 0.1 + 1.0
    assert cost.action_time(state, b, look) == pytest.approx(2.0 + 1.0 + 0.5 + 0.2 + 0.1 + 1.0)
    times = cost.look_times(state)
    assert times[look] + cost.travel_time(a, b) == pytest.approx(cost.action_time(state, b, look))
    assert times[det.look_index(0, 0, 0, 0)] == pytest.approx(1.3)
    # every pose's look times equal action_time's, kept once per pose and read-only
    for pan, tilt, zoom in [(0, 0, 0), (3, 0, 1), (1, 0, 1)]:
        pose = CameraState(viewpoint=b, pan=pan, tilt=tilt, zoom=zoom)
        got = cost.look_times(pose)
        assert cost.look_times(CameraState(a, pan, tilt, zoom)) is got and not got.flags.writeable
        want = [cost.action_time(pose, b, f) for f in range(det.n_looks)]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(
        cost.travel_times(a, np.array([b, -1, a])), [cost.travel_time(a, b), np.inf, 0.0]
    )
    # the terms as tables, added in action_time's order, give its value bit for bit
    path, pan_t, tilt_t, zoom_t, rec_t, fixed = cost.time_tables()
    pan, tilt, zoom, rec = det.look_components(look)
    total = path[a, b] + pan_t[0, pan] + tilt_t[0, tilt] + zoom_t[0, zoom] + rec_t[rec] + fixed
    assert total == cost.action_time(state, b, look)


def test_look_index_roundtrip(tiny):
    det = tiny.detection
    for look in range(det.n_looks):
        assert det.look_index(*det.look_components(look)) == look
    with pytest.raises(ValueError, match="look must lie in"):
        det.detection(0, det.n_looks)
    with pytest.raises(ValueError, match="viewpoint must lie in"):
        det.detection(99, 0)


def test_episode_sampling_is_seeded(tiny):
    a = tiny.sample_episode(np.random.default_rng(1))
    b = tiny.sample_episode(np.random.default_rng(1))
    np.testing.assert_array_equal(a.priors, b.priors)
    assert a.target == b.target
    assert a.priors.shape == (2, tiny.n + 1)
    np.testing.assert_allclose(a.priors.sum(axis=1), 1.0)
    # reliability 1.0 in tiny: each prior is the truth, rescaled to its own p_out
    inside = tiny.truth[:-1] / tiny.truth[:-1].sum()
    np.testing.assert_allclose(a.priors[0, :-1], inside * 0.8)
    assert math.isclose(a.priors[0, -1], 0.2)


def test_update_rows_are_the_rows_on_the_support(tiny):
    det, support = tiny.detection, tiny.support
    assert support.sum() < support.size  # mid-air cells are off the support
    for v in range(len(tiny.region.viewpoints)):
        table = det.table(v)
        for look in range(det.n_looks):
            cells, b = table.row(look)
            u_cells, u_b, u_miss = table.update_args(look)
            keep = support[cells]
            # positions in the sorted support, which the beliefs are kept over
            np.testing.assert_array_equal(det.support_cells[u_cells], cells[keep])
            np.testing.assert_array_equal(u_b, b[keep])
            np.testing.assert_array_equal(u_miss, 1.0 - b[keep])
    # every distribution the model draws has no mass off the support
    ep = tiny.sample_episode(np.random.default_rng(0))
    assert not ep.priors[:, :-1][:, ~support].any() and not tiny.truth[:-1][~support].any()


def test_heterogeneous_speeds_scale_travel_only(box_dict):
    """agents.speeds gives each agent its own t(f): travel 1.0 m at 0.25, 0.5 and 2 m/s
    (hand-computed), the look time the same for all; equal speeds share one cost model."""
    box_dict["region"]["walls"] = []
    box_dict["agents"]["count"] = 3
    box_dict["agents"]["speeds"] = [0.25, 0.5, 2.0]
    m = SearchModel(Scenario.from_dict(box_dict))
    a = int(np.flatnonzero((m.region.viewpoints == [2, 1]).all(axis=1))[0])
    b = int(np.flatnonzero((m.region.viewpoints == [2, 3]).all(axis=1))[0])
    state = CameraState(viewpoint=a, pan=0, tilt=0, zoom=0)
    look = m.detection.look_index(0, 0, 0, 0)
    times = [cost.action_time(state, b, look) for cost in m.costs]
    assert times == pytest.approx([4.0 + 1.3, 2.0 + 1.3, 0.5 + 1.3])
    assert m.costs[1] is m.cost  # robot.speed 0.5: the scenario's own cost model
    box_dict["agents"]["speeds"] = None
    same = SearchModel(Scenario.from_dict(box_dict))
    assert len(same.costs) == 3 and all(c is same.cost for c in same.costs)


@pytest.mark.parametrize(
    ("speeds", "message"),
    [
        ([0.5, 0.5], "agents.speeds must be null (robot.speed for all) or 3 speeds in m/s"),
        ([0.5, 0.0, 1.0], "agents.speeds[1] must be > 0.0, got 0.0"),
        ([0.5, "fast", 1.0], "agents.speeds[1] must be a number"),
        (0.5, "agents.speeds must be null"),
    ],
)
def test_bad_speeds_are_named(box_dict, speeds, message):
    from cosearch.scenario import ScenarioError

    box_dict["agents"].update(count=3, speeds=speeds)
    with pytest.raises(ScenarioError, match=re.escape(message)):
        Scenario.from_dict(box_dict)
