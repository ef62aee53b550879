"""Training on a distribution of scenarios: SearchModel.variant, VariantSet and
ScenarioMixture (cosearch.envs.mixture), and the any-size network on padded teams."""

from __future__ import annotations

import numpy as np
import pytest

from cosearch import SearchModel, load_scenario
from cosearch.config import ConfigError
from cosearch.envs.adapter import VECTOR_FIELDS
from cosearch.envs.mixture import ABSENT, ScenarioMixture, VariantSet, randomize_axes
from cosearch.envs.object_search_v1 import ObjectSearchV1Env
from cosearch.layouts import LayoutSet

RANDOM_STARTS = {"agents": {"starts": "random"}}
SPEC = {"agents": {"count": [1, 2, 3]}, "budget": [10.0, 20.0]}


def test_a_model_variant_shares_the_tables_and_draws_what_a_fresh_model_draws():
    """``SearchModel.variant``: the region and look tables are the same objects; the costs,
    team and budget are the variant's, and a seeded episode, its look times and its
    travel times equal those of a model built from the variant's scenario alone. A variant
    with other tables is refused with the reason."""
    base = SearchModel(load_scenario("tiny", **RANDOM_STARTS))
    scenario = load_scenario(
        "tiny", agents={"count": 3, "starts": "random"}, budget=12.0, robot={"speed": 0.2}
    )
    variant = base.variant(scenario)
    fresh = SearchModel(scenario)
    assert variant.region is base.region and variant.detection is base.detection
    assert variant.m == 3 and variant.scenario.budget == 12.0 and base.m == 2
    assert variant.cost.speed == 0.2 and base.cost.speed != 0.2
    for model in (variant, fresh):
        assert len(model.costs) == 3
    a = variant.sample_episode(np.random.default_rng(5))
    b = fresh.sample_episode(np.random.default_rng(5))
    np.testing.assert_array_equal(a.priors, b.priors)
    np.testing.assert_array_equal(a.starts, b.starts)
    assert a.target == b.target
    assert variant.cost.travel_time(0, 3) == fresh.cost.travel_time(0, 3) > 0
    other = load_scenario("tiny", target={"p_out": 0.3}, **RANDOM_STARTS)
    with pytest.raises(ValueError, match="differs from 'tiny' in more than agents"):
        base.variant(other)


def test_a_layout_set_variant_shares_each_layouts_tables():
    base = LayoutSet(load_scenario("office_procgen", layouts={"count": 2}))
    four = base.variant(load_scenario("office_procgen", layouts={"count": 2}, budget=30.0))
    model = four.model(1)
    assert model.detection is base.model(1).detection
    assert model.scenario.budget == 30.0 and model.scenario.region == base.model(1).scenario.region
    with pytest.raises(ValueError, match="in more than agents"):
        base.variant(load_scenario("office_procgen", layouts={"count": 3}))


def test_randomize_leaves_are_lists_and_bad_specs_name_the_key():
    axes = randomize_axes({"agents": {"count": [2, 4]}, "budget": [10.0]})
    assert axes == [(("agents", "count"), [2, 4]), (("budget",), [10.0])]
    for bad, where in (
        ({"budget": 10.0}, "randomize.budget must be a non-empty list"),
        ({"agents": {"count": []}}, "randomize.agents.count must be a non-empty list"),
        ({"agents": {}}, "randomize.agents is an empty mapping"),
        ({}, "randomize must be a non-empty mapping"),
    ):
        with pytest.raises(ConfigError, match=where):
            randomize_axes(bad)
    # a value the scenario refuses names the variant and the key
    with pytest.raises(ConfigError, match=r"variant \(budget=-1.0\): .*budget"):
        VariantSet("tiny", {"budget": [10.0, -1.0]}, RANDOM_STARTS)


def test_the_mixture_draws_every_variant_and_pads_the_team():
    """Each reset draws a uniform variant (all 6 of 3 team sizes x 2 budgets seen, none
    more than twice as often as another over 300 resets); the spaces are the largest
    team's; a team of m lists m agents and its ``vector`` holds the variant env's own
    fields and teammates, then ABSENT slots, then ``due``, with the same values as the
    variant's env seeded alike."""
    env = ScenarioMixture("tiny", SPEC, RANDOM_STARTS, map_view="2d", action_features=True)
    assert env.possible_agents == ["searcher_0", "searcher_1", "searcher_2"]
    space = env.observation_space("searcher_0")
    assert space["vector"].shape == (len(VECTOR_FIELDS) + 2 * 2 + 1,)
    counts = np.zeros(len(env.variants), int)
    obs, infos = env.reset(seed=0)
    for _ in range(300):
        counts[env.variant] += 1
        m = env.variants.scenarios[env.variant].agents.count
        assert env.agents == env.possible_agents[:m]
        (a,) = env.deciding
        assert space.contains(obs[a]), "the padded observation lies in the space"
        vec = obs[a]["vector"]
        own = len(VECTOR_FIELDS) + 2 * (m - 1)
        assert np.all(vec[own:-1] == ABSENT) and np.all(vec[:own] >= -1.0)
        assert np.all(vec[len(VECTOR_FIELDS) : own] >= 0.0), "real teammates are not absent"
        assert infos[a]["budget"] == env.variants.scenarios[env.variant].budget
        assert infos[a]["variant"] == env.variant
        obs, infos = env.reset()
    assert counts.min() > 0 and counts.max() < 2 * counts.min(), counts
    # the same episode as the variant's own env under the seed the mixture gives it
    env.reset(seed=7)
    k = env.variant
    rng = np.random.default_rng(7)
    assert env.variants.draw(rng) == k
    sub_seed = int(rng.integers(2**63))  # the variant's env is seeded after the draw
    alone = ObjectSearchV1Env(env.variants.source(k), map_view="2d", action_features=True)
    mine, _ = env.reset(seed=7)
    theirs, _ = alone.reset(seed=sub_seed)
    for a, o in theirs.items():
        np.testing.assert_array_equal(mine[a]["belief"], o["belief"])
        np.testing.assert_array_equal(mine[a]["action_features"], o["action_features"])
        np.testing.assert_array_equal(mine[a]["vector"][: len(o["vector"]) - 1], o["vector"][:-1])
        assert mine[a]["vector"][-1] == o["vector"][-1]


def test_the_mixture_is_deterministic_under_a_seed_and_passes_pettingzoos_tests():
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    def make(max_envs=8):
        return ScenarioMixture(
            "tiny", SPEC, RANDOM_STARTS, max_envs=max_envs, map_view="2d", action_features=True
        )

    runs = []
    for max_envs in (None, 1, 8):  # every env kept, a new one each episode, some kept
        env = make(max_envs)
        env.reset(seed=11)
        trace = []
        for _ in range(12):
            obs, _ = env.reset()
            (a,) = env.deciding
            obs, *_ = env.step({a: int(np.flatnonzero(obs[a]["action_mask"])[-1])})
            o = next(iter(obs.values()))
            trace.append((env.variant, o["vector"].tobytes(), o["belief"].tobytes()))
        runs.append(trace)
        assert len(env._envs) <= (max_envs or len(env.variants))
    assert runs[0] == runs[1] == runs[2]
    assert len({v for v, *_ in runs[0]}) > 1
    with pytest.raises(ValueError, match="max_envs must be an integer >= 1 or None, got 0"):
        make(0)
    parallel_api_test(make(), num_cycles=200)
    parallel_seed_test(make)


def test_a_variant_of_other_spaces_is_refused_with_the_field():
    spec = {"camera": {"pans_deg": [4, 8]}}
    with pytest.raises(ValueError, match="observation field 'action_features' of shape"):
        env = ScenarioMixture("tiny", spec, RANDOM_STARTS, action_features=True)
        for seed in range(20):  # the second variant is built when first drawn
            env.reset(seed=seed)


def test_the_any_size_network_leaves_absent_teammates_out():
    """The features of a team of 2 padded to 4 slots (two ABSENT) equal those of the same
    observation at its own size, and differ when a teammate moves."""
    import torch

    from cosearch.agents.networks import MapFeatures
    from cosearch.envs import native_env

    torch.manual_seed(0)
    small = native_env("v1")("tiny", map_view="2d", **RANDOM_STARTS)
    big = native_env("v1")("tiny", map_view="2d", agents={"count": 4, "starts": "random"})
    net = MapFeatures(big.observation_space(big.possible_agents[0]), any_size=True)
    obs, _ = small.reset(seed=0)
    o = obs[small.deciding[0]]
    vec = o["vector"]
    own = len(VECTOR_FIELDS) + 2
    padded = np.concatenate([vec[:own], np.full(4, ABSENT, np.float32), vec[-1:]])

    def features(v):
        batch = {k: torch.as_tensor(o[k][None]) for k in ("belief", "examined", "occupancy")}
        batch["vector"] = torch.as_tensor(v[None])
        with torch.no_grad():
            return net(batch)

    torch.testing.assert_close(features(padded), features(vec))
    moved = padded.copy()
    moved[len(VECTOR_FIELDS)] = 1.0 - moved[len(VECTOR_FIELDS)]
    assert not torch.allclose(features(moved), features(padded))
