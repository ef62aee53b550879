"""Observation layouts and the finished-agents-wait mode (cosearch.envs.wrappers)."""

import itertools
import types
import warnings

import numpy as np
import pytest
from pettingzoo import test as pzt

from cosearch.envs import object_search_v0, object_search_v1
from cosearch.envs.wrappers import LayoutWrapper, ObservationCodec

MODULES = {"v0": object_search_v0, "v1": object_search_v1}
LAYOUTS = ("observation", "observations", "flat")


def layout_cases():
    for version, layout, finished in itertools.product(MODULES, LAYOUTS, ("leave", "wait")):
        yield pytest.param(version, layout, finished, id=f"{version}-{layout}-{finished}")
    for version in MODULES:  # the mask stays in the infos
        yield pytest.param(version, "flat", "wait", id=f"{version}-flat-wait-multidiscrete")


@pytest.mark.parametrize(("version", "layout", "finished"), list(layout_cases()))
def test_pettingzoo_suite_on_every_layout(request, version, layout, finished):
    mod = MODULES[version]
    encoding = "multidiscrete" if "multidiscrete" in request.node.name else "discrete"
    kw = {"observation_layout": layout, "finished": finished, "action_encoding": encoding}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*probably should be.*")
        warnings.filterwarnings("ignore", message="reset option")
        warnings.filterwarnings("ignore", message="Observation is not a NumPy array")
        warnings.filterwarnings("ignore", message="Observation numpy array is all zeros")
        pzt.parallel_api_test(mod.parallel_env("tiny", **kw), num_cycles=100)
        pzt.parallel_seed_test(lambda: mod.parallel_env("tiny", **kw), num_cycles=100)
        pzt.api_test(mod.env("tiny", **kw), num_cycles=100)
        pzt.seed_test(lambda: mod.env("tiny", **kw), num_cycles=100)


@pytest.mark.parametrize("version", list(MODULES))
def test_flat_layouts_encode_the_dict_observation(version):
    mod = MODULES[version]
    plain = mod.parallel_env("tiny", action_features=True)
    codec = ObservationCodec(plain.observation_space("searcher_0"))
    # in the order of the Dict space (gymnasium sorts its keys)
    assert codec.keys == ["action_features", "belief", "examined", "occupancy", "vector"]
    for layout in LAYOUTS:
        env = mod.parallel_env("tiny", action_features=True, observation_layout=layout)
        obs, infos = env.reset(seed=4)
        ref, _ = plain.reset(seed=4)
        for a in obs:
            flat = obs[a] if layout == "flat" else obs[a][layout]
            assert env.observation_space(a).contains(obs[a])
            decoded = env.codec.decode(flat)
            for key in codec.keys:
                np.testing.assert_array_equal(decoded[key], ref[a][key])
            mask = infos[a]["action_mask"] if layout == "flat" else obs[a]["action_mask"]
            np.testing.assert_array_equal(mask, ref[a]["action_mask"])
    with pytest.raises(ValueError, match=r"must end in \(\d+,\), got \(3,\)"):
        codec.decode(np.zeros(3))


def test_bad_layout_arguments_are_named():
    with pytest.raises(ValueError, match="observation_layout must be one of .* got 'box'"):
        object_search_v1.parallel_env("tiny", observation_layout="box")
    with pytest.raises(ValueError, match="finished must be one of .* got 'stay'"):
        object_search_v1.env("tiny", finished="stay")
    with pytest.raises(ValueError, match="needs action_encoding='discrete'"):
        object_search_v0.parallel_env(
            "tiny", observation_layout="observation", action_encoding="multidiscrete"
        )


def _mask(obs, info):
    return obs["action_mask"] if isinstance(obs, dict) else info["action_mask"]


def _play(env, seed, rng_seed):
    """One episode with random allowed actions (the same draws for the same seeds), every
    agent sent an action in every step, finished or not."""
    obs, infos = env.reset(seed=seed, options={"target": env.unwrapped.model.n})
    rng = np.random.default_rng(rng_seed)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    log = []
    while env.agents:
        actions = {}
        for a in env.possible_agents:
            # a finished agent gets an out-of-range action: it must be ignored
            mask = _mask(obs[a], infos[a]) if a in obs else None
            actions[a] = 10**9 if mask is None else int(rng.choice(np.flatnonzero(mask)))
        obs, rew, term, trunc, infos = env.step(actions)
        for a, r in rew.items():
            returns[a] += r
        log.append((dict(obs), term, trunc, infos))
    return returns, log


@pytest.mark.parametrize(("version", "layout"), list(itertools.product(MODULES, ("dict", "flat"))))
def test_finished_agents_wait_for_the_team(version, layout):
    mod = MODULES[version]
    # budget 12 s with the target outside: agents run out of budget one by one
    leave = mod.parallel_env("tiny", budget=12.0, observation_layout=layout, finished="leave")
    wait = mod.parallel_env("tiny", budget=12.0, observation_layout=layout, finished="wait")
    n = len(wait.possible_agents)
    early = 0
    for seed in range(5):
        r_leave, log_leave = _play(leave, seed, seed)
        r_wait, log_wait = _play(wait, seed, seed)
        assert r_wait == pytest.approx(r_leave)  # a waiting agent earns nothing
        assert len(log_wait) == len(log_leave)
        *running, (_, last_term, last_trunc, _) = log_wait
        for obs, term, trunc, _ in running:  # nobody is done before the team
            assert len(obs) == n and not any(term.values()) and not any(trunc.values())
        assert all(last_trunc.values()) and len(last_trunc) == n
        done_at = {}
        for t, (_, term, trunc, _) in enumerate(log_leave):
            for a in term:
                if term[a] or trunc[a]:
                    done_at[a] = t
        for a, t in done_at.items():
            if t < len(log_leave) - 1:  # finished early: zeros, action 0 only, from then on
                early += 1
                for obs, _, _, infos in log_wait[t:-1]:
                    flat = obs[a] if layout == "flat" else obs[a]["vector"]
                    assert not np.any(flat)
                    assert np.flatnonzero(_mask(obs[a], infos[a])).tolist() == [0]
                    assert not infos[a]["executed"] and infos[a]["ev_cells"] == 0
    assert early >= 2  # the property was exercised


def test_wrapper_forwards_the_env_attributes():
    env = object_search_v1.parallel_env("tiny", observation_layout="flat")
    assert isinstance(env, LayoutWrapper) and env.metadata["name"] == "object_search_v1"
    env.reset(seed=0)
    assert env.deciding == ["searcher_0"] and env.model.m == 2
    assert env.unwrapped is env.env and env.state().shape == env.state_space.shape
    native = object_search_v1.parallel_env("tiny", finished="leave")
    assert native.__class__.__name__ == "ObjectSearchV1Env"
    default = object_search_v1.parallel_env("tiny")  # v1's default: finished agents wait
    assert isinstance(default, LayoutWrapper) and default.finished == "wait"
    assert default.observation_layout == "dict"
    assert object_search_v0.parallel_env("tiny").__class__.__name__ == "ObjectSearchEnv"


def test_the_single_agent_gymnasium_view_passes_gymnasiums_checker():
    """Issue 32: a decision-level gymnasium.Env (shared parameters) that gymnasium's own
    env checker accepts, whose return is the team's return in the parallel env."""
    import numpy as np
    from gymnasium.utils.env_checker import check_env

    from cosearch.envs import object_search_v1
    from cosearch.envs.single import DecisionEnv

    env = DecisionEnv("tiny")
    check_env(env, skip_render_check=True)
    par = object_search_v1.parallel_env("tiny")
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        pobs, _ = par.reset(seed=seed)
        total = ptotal = 0.0
        done = False
        while not done:
            a = int(np.flatnonzero(env.action_masks())[-1])
            assert info["agent"] == par.deciding[0]
            np.testing.assert_array_equal(obs["belief"], pobs[par.deciding[0]]["belief"])
            obs, r, done, truncated, info = env.step(a)
            assert not truncated
            pobs, pr, *_ = par.step({par.deciding[0]: a})
            total += r
            ptotal += next(iter(pr.values()))
        assert not par.agents and total == ptotal
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(0)


def _seeded_module(mod, seed: int):
    """``mod`` for PettingZoo's max_cycles_test, which resets without a seed and samples
    unseeded actions: every env it builds starts from ``seed`` (a detection within the
    first cycles would end the episode early and cut its counts)."""
    from pettingzoo.utils import BaseParallelWrapper, BaseWrapper

    class Parallel(BaseParallelWrapper):
        def reset(self, seed_=None, options=None):
            for a in self.possible_agents:
                self.action_space(a).seed(seed)
            return self.env.reset(seed=seed, options=options)

    class AEC(BaseWrapper):
        def reset(self, seed_=None, options=None):
            for a in self.possible_agents:
                self.action_space(a).seed(seed)
            self.env.reset(seed=seed, options=options)

    return types.SimpleNamespace(
        parallel_env=lambda **kw: Parallel(mod.parallel_env(**kw)),
        env=lambda **kw: AEC(mod.env(**kw)),
    )


def test_max_cycles_in_pettingzoos_convention():
    """PettingZoo's max_cycles_test passes on v0 (lockstep) and on v1. A cycle is one
    parallel step in the parallel API and one turn of every agent in the AEC API; in v1's
    clock order these differ, so ``parallel_env(max_cycles=k)`` ends after k steps (k team
    decisions) and ``env(max_cycles=k)`` after k decisions of each agent
    (``max_decisions=k``)."""
    from pettingzoo.test import max_cycles_test

    max_cycles_test(_seeded_module(object_search_v0, 1))  # seed 0 detects in cycle 3
    max_cycles_test(_seeded_module(object_search_v1, 1))
    for finished in ("wait", "leave"):
        aec = object_search_v1.env("office", max_cycles=4, finished=finished)
        aec.reset(seed=0)
        turns = dict.fromkeys(aec.possible_agents, 0)
        for agent in aec.agent_iter():
            turns[agent] += 1
            done = aec.terminations[agent] or aec.truncations[agent]
            mask = aec.observe(agent)["action_mask"]
            aec.step(None if done else int(np.flatnonzero(mask)[0]))
        assert set(turns.values()) == {5}, turns
    m = 4  # office's team
    for limit, steps_expected in (("max_decisions", 4 * m), ("max_cycles", 4)):
        for finished in ("wait", "leave"):
            par = object_search_v1.parallel_env("office", finished=finished, **{limit: 4})
            obs, _ = par.reset(seed=0)
            steps, truncated = 0, set()
            while par.agents:
                a = par.deciding[0] if par.deciding else par.agents[0]
                obs, _, terms, truncs, _ = par.step(
                    {a: int(np.flatnonzero(obs[a]["action_mask"])[0])}
                )
                assert not any(terms.values())
                truncated |= {x for x, t in truncs.items() if t}
                steps += 1
            assert len(par.possible_agents) == m
            assert steps == steps_expected, (limit, finished, steps)
            assert truncated == set(par.possible_agents)
            decisions = par.unwrapped.search.decisions
            assert decisions == ([4] * m if limit == "max_decisions" else [1] * m), decisions
    with pytest.raises(ValueError, match="max_cycles or max_decisions, not both"):
        object_search_v1.env("tiny", max_cycles=2, max_decisions=2)
    with pytest.raises(ValueError, match="max_cycles must be an integer >= 1 or None, got 0"):
        object_search_v1.parallel_env("tiny", max_cycles=0)
    with pytest.raises(ValueError, match="max_decisions must be an integer >= 1 or None, got 0"):
        object_search_v1.parallel_env("tiny", max_decisions=0)
    with pytest.raises(ValueError, match="max_cycles must be an integer >= 1 or None, got True"):
        object_search_v0.parallel_env("tiny", max_cycles=True)


def test_pettingzoos_conversions_the_clock_ordered_env_supports():
    """v1 is natively both parallel and AEC. ``parallel_to_aec(parallel_env())`` passes
    PettingZoo's AEC api_test; ``aec_to_parallel(env())`` does not apply: PettingZoo's
    wrapper needs agents that step in a cycle, and v1's AEC order is the clock's."""
    from pettingzoo.utils.conversions import aec_to_parallel, parallel_to_aec

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pzt.api_test(parallel_to_aec(object_search_v1.parallel_env("tiny")), num_cycles=50)
        with pytest.raises(AssertionError, match="expects agents to step in a cycle"):
            pzt.parallel_api_test(aec_to_parallel(object_search_v1.env("tiny")), num_cycles=300)
        # v0 is lockstep: its AEC env (PettingZoo's own conversion) converts back
        pzt.parallel_api_test(aec_to_parallel(object_search_v0.env("tiny")), num_cycles=50)
