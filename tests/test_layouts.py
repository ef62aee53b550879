"""Procedural layouts (office_procgen): disjoint train/test sets, seeded draws, the env
switching layouts between episodes, and their look tables built ahead into the disk cache."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from pettingzoo import test as pzt

from cosearch import ScenarioError, SearchModel, load_scenario
from cosearch.agents.evaluation import evaluate
from cosearch.agents.heuristics import POLICIES
from cosearch.envs import object_search_v0, object_search_v1
from cosearch.layouts import LayoutSet, layout_scenario
from cosearch.region import build_region


def _fingerprint(scenario, k: int) -> str:
    s = layout_scenario(scenario, k)
    return hashlib.sha256(build_region(s.region, s.robot).labels.tobytes()).hexdigest()


def test_train_and_test_layouts_are_disjoint_and_fixed_by_their_index():
    train = load_scenario("office_procgen")
    test = load_scenario("office_procgen", layouts={"split": "test"})
    a = {_fingerprint(train, k) for k in range(64)}
    b = {_fingerprint(test, k) for k in range(64)}
    assert len(a) == 64 and len(b) == 64  # no two layouts of a split alike
    assert not a & b  # no test layout is a train layout
    # a layout is named by its index for good: a larger set starts with the same layouts
    more = load_scenario("office_procgen", layouts={"count": 128})
    assert all(_fingerprint(more, k) == _fingerprint(train, k) for k in (0, 5, 63))
    other_seed = load_scenario("office_procgen", layouts={"seed": 1})
    assert _fingerprint(other_seed, 0) not in a
    with pytest.raises(ValueError, match="is a layout family: build it with"):
        SearchModel(train)  # not silently the empty template room


@pytest.mark.parametrize(
    ("layouts", "extra", "match"),
    [
        ({"split": "validation"}, {}, r"layouts\.split must be one of \['train', 'test'\]"),
        ({"count": 0}, {}, r"layouts\.count must be >= 1"),
        ({"count": 10**6}, {}, r"layouts\.count must be <= 1024"),
        ({"colour": 1}, {}, r"unknown key layouts\.colour"),
        ({}, {"agents": {"starts": [[1, 1]] * 4}}, r"agents\.starts must be 'random'"),
    ],
)
def test_bad_layout_settings_name_the_key(layouts, extra, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario("office_procgen", layouts=layouts, **extra)
    with pytest.raises(ScenarioError, match=r"region\.walls and region\.furniture"):
        load_scenario("office_procgen", region={"walls": [{"start": [1, 0], "end": [1, 7.5]}]})


def test_layouts_need_weights_for_the_furniture_they_place():
    import yaml

    from cosearch import Scenario
    from cosearch.scenario import _configs_dir

    data = yaml.safe_load((_configs_dir() / "office_procgen.yaml").read_text())
    data["target"]["surface_weights"] = {"floor": 1.0, "table": 2.0}
    with pytest.raises(ScenarioError, match=r"surface_weights needs a weight for 'shelf'"):
        Scenario.from_dict(data)


@pytest.fixture(scope="module")
def layouts():
    return LayoutSet(load_scenario("office_procgen", layouts={"count": 4}))


def test_the_env_draws_a_layout_per_episode_from_its_seed(layouts):
    env = object_search_v1.parallel_env(layouts)
    twin = object_search_v1.parallel_env(layouts)
    drawn = []
    for seed in range(12):
        obs, _ = env.reset(seed=seed)
        obs2, _ = twin.reset(seed=seed)
        assert env.layout == twin.layout
        for a in obs:
            for key in obs[a]:
                np.testing.assert_array_equal(obs[a][key], obs2[a][key])
        assert env.model is layouts.model(env.layout)
        np.testing.assert_array_equal(obs[a]["occupancy"], env.model.region.solid)
        drawn.append(env.layout)
    assert len(set(drawn)) == 4
    with pytest.raises(ValueError, match=r"layout index must lie in \[0, 4\), got -1"):
        layouts.model(-1)  # not silently the last layout
    env.reset(seed=0, options={"layout": 2})
    assert env.layout == 2
    with pytest.raises(ValueError, match=r"options\['layout'\] must lie in \[0, 4\)"):
        env.reset(seed=0, options={"layout": 4})
    with pytest.raises(ValueError, match=r"options\['layout'\] needs a scenario with layouts"):
        object_search_v1.parallel_env("tiny").reset(seed=0, options={"layout": 0})


@pytest.mark.parametrize("module", [object_search_v0, object_search_v1])
def test_pettingzoo_suite_across_layout_switches(layouts, module):
    env = module.parallel_env(layouts)
    pzt.parallel_api_test(env, num_cycles=300)
    pzt.parallel_seed_test(lambda: module.parallel_env(layouts), num_cycles=100)
    spaces = {k: env.observation_space(env.possible_agents[0]) for k in range(4)}
    for k in range(4):
        obs, _ = env.reset(seed=0, options={"layout": k})
        for o in obs.values():
            assert spaces[k].contains(o)


def test_heuristics_run_on_every_layout_and_beat_random(layouts):
    """The policies re-read the region of each episode's layout (routes, tours, patterns)."""
    make = lambda **kw: object_search_v1.parallel_env(layouts, **kw)  # noqa: E731
    names = ("random", "sweep", "greedy", "paper", "central")
    records, _ = evaluate(make, {k: POLICIES[k] for k in names}, 12, seed=100)
    j = {k: float(np.mean([r.j for r in records[k]])) for k in names}
    assert {r.episode for r in records["greedy"]} == set(range(12))
    assert j["greedy"] > j["random"] + 0.15 and j["paper"] > j["random"] + 0.15, j


def test_tables_built_ahead_are_read_from_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COSEARCH_CACHE", str(tmp_path))
    scenario = load_scenario("office_procgen", layouts={"count": 2, "seed": 7})
    LayoutSet(scenario).build_tables(workers=2)
    assert len(list(tmp_path.rglob("*.npz"))) > 50

    def no_build(self, viewpoint):
        raise AssertionError(f"table of viewpoint {viewpoint} built again")

    monkeypatch.setattr("cosearch.detection.DetectionModel._build", no_build)
    fresh = LayoutSet(scenario)
    for k in range(2):
        model = fresh.model(k)
        assert isinstance(model, SearchModel)
        assert model.detection.sensed_matrix.shape[0] == len(model.region.viewpoints)


@pytest.mark.parametrize("name", ["office_procgen_ppo", "office_procgen_imitation"])
def test_the_pretrained_model_loads_and_beats_random_on_test_layouts(name):
    pytest.importorskip("torch")
    from cosearch.agents.ppo import PPOPolicy, pretrained_names, resolve_model, run_env_kwargs

    assert name in pretrained_names()
    path = resolve_model(f"pretrained/{name}")
    assert path.is_file() and path.stat().st_size <= 2 * 2**20
    test = LayoutSet(load_scenario("office_procgen", layouts={"split": "test", "count": 3}))
    make = lambda **kw: object_search_v1.parallel_env(test, **kw)  # noqa: E731
    ppo = (lambda env: PPOPolicy(env, path), run_env_kwargs(path))  # its own env options
    specs = {"ppo": ppo, "random": POLICIES["random"]}
    records, _ = evaluate(make, specs, 8, seed=0)
    j = {k: float(np.mean([r.j for r in records[k]])) for k in specs}
    assert j["ppo"] > j["random"] + 0.2, j
    with pytest.raises(ValueError, match=r"no pretrained model 'nope'; shipped: \["):
        resolve_model("pretrained/nope")
