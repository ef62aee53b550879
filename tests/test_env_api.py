"""PettingZoo's own tests over a grid of scenarios and options."""

import itertools
import os
import warnings

import pytest
from pettingzoo import test as pzt

from cosearch import SearchModel, load_scenario
from cosearch.envs import object_search_v0

ENCODINGS = ("discrete", "multidiscrete")
VIEWS = ("3d", "2d")
REWARDS = ("anytime", "p_detect", "sparse")
TINY_GRID = [
    {"action_encoding": e, "map_view": v, "reward": r}
    for e, v, r in itertools.product(ENCODINGS, VIEWS, REWARDS)
]
OFFICE_GRID = [
    {"action_encoding": "discrete", "map_view": "3d", "reward": "anytime"},
    {"action_encoding": "multidiscrete", "map_view": "2d", "reward": "sparse"},
]


@pytest.fixture(scope="module")
def office_model():
    return SearchModel(load_scenario("office"))


def grid_cases():
    for opts in TINY_GRID:
        yield pytest.param("tiny", opts, id="tiny-" + "-".join(opts.values()))
    feats = {"action_encoding": "discrete", "map_view": "2d", "reward": "anytime"}
    yield pytest.param("tiny", feats | {"action_features": True}, id="tiny-action-features")
    for opts in OFFICE_GRID:
        yield pytest.param("office", opts, id="office-" + "-".join(opts.values()))


@pytest.fixture
def make(request, office_model):
    def build(name, opts, aec=False, **extra):
        scenario = office_model if name == "office" else name
        fn = object_search_v0.env if aec else object_search_v0.parallel_env
        return fn(scenario, **opts, **extra)

    return build


@pytest.mark.parametrize(("name", "opts"), list(grid_cases()))
def test_pettingzoo_suite(make, name, opts):
    cycles = 60 if name == "office" else 200
    with warnings.catch_warnings():
        # api_test recommends Box/Discrete spaces; Dict observations are deliberate here
        warnings.filterwarnings("ignore", message=".*probably should be.*")
        pzt.parallel_api_test(make(name, opts), num_cycles=cycles)
        pzt.parallel_seed_test(lambda: make(name, opts), num_cycles=cycles)
        pzt.api_test(make(name, opts, aec=True), num_cycles=cycles)
        pzt.seed_test(lambda: make(name, opts, aec=True), num_cycles=cycles)
        pzt.state_test(make(name, opts, aec=True), make(name, opts), num_cycles=10)


def test_render_test(monkeypatch):
    monkeypatch.setitem(os.environ, "SDL_VIDEODRIVER", "dummy")
    pzt.render_test(lambda render_mode=None: object_search_v0.env("tiny", render_mode=render_mode))


def test_rgb_array_frame_shows_agents():
    e = object_search_v0.parallel_env("office", render_mode="rgb_array")
    e.reset(seed=1)
    frame = e.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype.name == "uint8"
    for colour in ([230, 25, 75], [60, 180, 75]):  # searcher_0 and searcher_1
        assert (frame == colour).all(axis=-1).any()


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_call_order_and_argument_mistakes_raise_clear_errors(version):
    import numpy as np

    from cosearch.envs import env_module

    make = env_module(version).parallel_env
    for kwargs, match in (
        (
            {"scenario": 123},
            r"scenario must be a shipped scenario name, a YAML path, a SearchModel or a",
        ),
        ({"render_agent": "0"}, r"render_agent must be an integer, got '0'"),
        ({"render_agent": 2}, r"render_agent must lie in \[0, 2\)"),
        ({"fusion_weights": [float("nan"), 1.0]}, r"fusion_weights must be finite"),
    ):
        with pytest.raises(ValueError, match=match):
            make(**({"scenario": "tiny"} | kwargs))
    env = make("tiny", render_mode="rgb_array")
    for call in ("step", "state", "render"):
        with pytest.raises(RuntimeError, match=rf"call reset\(\) before {call}\(\)"):
            getattr(env, call)(*([{}] if call == "step" else []))
    n = env.model.n
    for seed, options, match in (
        (-1, None, r"seed must be >= 0, got -1"),
        (1.5, None, r"seed must be None or an integer, got 1\.5"),
        (0, [1], r"options must be a dict or None"),
        (0, {"target": 1.7}, r"options\['target'\] must be an integer, got 1\.7"),  # was cell 1
        (0, {"target": True}, r"options\['target'\] must be an integer"),
        (0, {"target": n + 1}, rf"options\['target'\] must lie in \[0, {n + 1}\)"),
    ):
        with pytest.raises(ValueError, match=match):
            env.reset(seed=seed, options=options)
    # an unknown option is ignored with a warning (PettingZoo's API test passes one)
    with pytest.warns(UserWarning, match="reset option 'tagret' ignored"):
        env.reset(seed=0, options={"tagret": 3})
    env.reset(seed=np.int64(0), options={"target": np.int64(n)})
    assert env.search.episode.target == n
    assert env.state().shape == env.state_space.shape


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_the_space_dicts_match_the_space_methods(version):
    """skrl's PettingZoo wrapper reads ``observation_spaces`` / ``action_spaces`` dicts from
    ``env.unwrapped`` (an AttributeError before)."""
    from cosearch.envs import env_module

    mod = env_module(version)
    for env in (mod.parallel_env("tiny"), mod.env("tiny")):
        u = env.unwrapped
        assert set(u.observation_spaces) == set(u.action_spaces) == set(env.possible_agents)
        for a in env.possible_agents:
            assert u.observation_spaces[a] == env.observation_space(a)
            assert u.action_spaces[a] == env.action_space(a)
