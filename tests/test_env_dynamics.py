"""Dynamics, invariants, rewards and bad input of object_search_v0."""

import inspect
import re

import numpy as np
import pettingzoo
import pytest

from cosearch import allocation_detection_probability
from cosearch.envs import ENV_IDS, object_search_v0
from cosearch.envs.object_search_v0 import ObjectSearchEnv


def random_rollout(env, seed, steps):
    """(observations, rewards, terminations, truncations, infos) over ``steps`` steps,
    resetting when the episode ends; actions from a generator seeded with ``seed``."""
    rng = np.random.default_rng(seed)
    trace = []
    obs, infos = env.reset(seed=seed)
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
        actions = {}
        for a in env.agents:
            space = env.action_space(a)
            space.seed(int(rng.integers(2**31)))
            mask = obs[a]["action_mask"] if "action_mask" in obs[a] else infos[a]["action_mask"]
            actions[a] = space.sample(mask=mask)
        obs, rew, term, trunc, infos = env.step(actions)
        trace.append((obs, rew, term, trunc, infos))
    return trace


def same(x, y):
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(same(x[k], y[k]) for k in x)
    if isinstance(x, tuple | list):
        return len(x) == len(y) and all(same(a, b) for a, b in zip(x, y, strict=True))
    if isinstance(x, np.ndarray):
        return x.dtype == y.dtype and np.array_equal(x, y)
    return x == y and type(x) is type(y)


@pytest.mark.parametrize("encoding", ["discrete", "multidiscrete"])
def test_same_seed_bit_identical_different_seed_differs(encoding):
    a = random_rollout(object_search_v0.parallel_env("tiny", action_encoding=encoding), 7, 200)
    b = random_rollout(object_search_v0.parallel_env("tiny", action_encoding=encoding), 7, 200)
    c = random_rollout(object_search_v0.parallel_env("tiny", action_encoding=encoding), 8, 200)
    assert same(a, b)
    assert not same(a, c)


@pytest.mark.parametrize("scenario", ["tiny", "office"])
def test_invariants_during_random_rollouts(scenario):
    env = object_search_v0.parallel_env(scenario)
    rng = np.random.default_rng(0)
    model = env.model
    for episode in range(3 if scenario == "office" else 10):
        obs, _ = env.reset(seed=episode)
        s = env.search
        expected = np.zeros((model.m, model.n), dtype=np.int64)
        last_p = 0.0
        while env.agents:
            actions = {}
            for a in env.agents:
                mask = obs[a]["action_mask"]
                actions[a] = int(rng.choice(np.flatnonzero(mask)))
            obs, rew, term, trunc, infos = env.step(actions)
            for i, a in enumerate(env.possible_agents):
                # every executed operation broadcasts EV(f), except the one that found it
                if a in infos and infos[a]["executed"] and infos[a]["found_by"] != a:
                    look = model.detection.look_index(*env.decode_action(actions[a])[1:])
                    ev = model.detection.table(s.states[i].viewpoint).effective_volume(look)
                    expected[i, ev] += 1
            for i in range(model.m):
                p = s.beliefs[i].probabilities()
                assert np.all(p >= 0) and abs(p.sum() - 1) < 1e-9
                mates = [j for j in range(model.m) if j != i]
                for j in mates:
                    np.testing.assert_array_equal(s.exam.of(i, j), expected[j])
                np.testing.assert_array_equal(s.exam.others(i), expected[mates].sum(axis=0))
            p_f = s.team_detection_probability
            assert p_f >= last_p - 1e-12
            last_p = p_f
            assert np.all(s.clocks <= s.budget + 1e-9)


def fixed_sequence_returns(reward, steps=40):
    """Run a fixed action sequence on tiny with the target outside the region."""
    env = object_search_v0.parallel_env("tiny", reward=reward)
    obs, _ = env.reset(seed=3, options={"target": env.model.n})
    rng = np.random.default_rng(11)
    total, ops = 0.0, []
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        before = env.search.clocks.copy()
        obs, rew, term, trunc, infos = env.step(actions)
        total += sum(rew.values()) / len(rew)
        for i, a in enumerate(env.possible_agents):
            if a in infos and infos[a]["executed"]:
                st = env.search.states[i]
                look = env.decode_action(actions[a])
                lk = env.model.detection.look_index(*look[1:])
                assert env.search.clocks[i] > before[i]
                b = env.model.detection.dense(st.viewpoint, lk)
                ops.append((float(env.search.clocks[i]), b))
    return env, total, ops


def test_anytime_return_is_closed_form_area():
    env, total, ops = fixed_sequence_returns("anytime", steps=200)
    assert not env.agents  # ran to the end of the budget
    K = env.search.budget
    p0 = env.search.p0
    times = sorted({t for t, _ in ops})
    area, prev = 0.0, 0.0
    for t in times:
        B = np.array([b for tf, b in ops if tf <= t])
        p = allocation_detection_probability(p0, B)
        area += (p - prev) * (1 - t / K)
        prev = p
    assert total == pytest.approx(area, abs=1e-12)
    assert 0 < total < 1


def test_p_detect_return_is_final_p_f():
    env, total, ops = fixed_sequence_returns("p_detect", steps=200)
    B = np.array([b for _, b in ops])
    assert total == pytest.approx(allocation_detection_probability(env.search.p0, B), abs=1e-12)


def test_detection_ends_episode_for_all():
    env = object_search_v0.parallel_env("tiny", reward="sparse")
    obs, _ = env.reset(seed=0)
    # put the target in the best cell of searcher_0's first look
    v = env.search.states[0].viewpoint
    idx, val = env.model.detection.table(v).row(0)
    target = int(idx[np.argmax(val)])
    obs, _ = env.reset(seed=0, options={"target": target})
    found, steps = None, 0
    while env.agents:
        actions = dict.fromkeys(env.agents, 0)
        obs, rew, term, trunc, infos = env.step(actions)
        steps += 1
        if any(term.values()):
            found = infos
            assert all(term.values()) and set(term) == set(env.possible_agents)
            assert not any(trunc.values())
            assert all(r == 1.0 for r in rew.values())
    assert found is not None, "target never detected"
    assert found["searcher_1"]["found_by"] in env.possible_agents
    assert isinstance(found["searcher_1"]["found_time"], float)
    assert env.agents == []
    assert env.step({}) == ({}, {}, {}, {}, {})


def test_budget_truncates_each_agent():
    env = object_search_v0.parallel_env("tiny", budget=3.0)
    obs, _ = env.reset(seed=0, options={"target": env.model.n})
    steps = 0
    while env.agents:
        obs, rew, term, trunc, infos = env.step(dict.fromkeys(env.agents, 0))
        steps += 1
    assert not any(term.values()) and all(trunc.values())
    assert np.all(env.search.clocks <= 3.0)


def test_invalid_move_stays_and_is_flagged():
    env = object_search_v0.parallel_env("tiny")
    obs, _ = env.reset(seed=0)
    mask = obs["searcher_0"]["action_mask"].reshape(9, -1)[:, 0]
    bad_move = int(np.flatnonzero(mask == 0)[0])
    v = env.search.states[0].viewpoint
    actions = {a: 0 for a in env.agents}
    actions["searcher_0"] = env.encode_action(bad_move, 1, 0, 0, 0)
    _, _, _, _, infos = env.step(actions)
    assert infos["searcher_0"]["invalid_move"] and infos["searcher_0"]["executed"]
    assert env.search.states[0].viewpoint == v and env.search.states[0].pan == 1


def test_multidiscrete_masks_in_infos():
    env = object_search_v0.parallel_env("tiny", action_encoding="multidiscrete")
    obs, infos = env.reset(seed=0)
    assert "action_mask" not in obs["searcher_0"]
    mask = infos["searcher_0"]["action_mask"]
    assert isinstance(mask, tuple) and len(mask) == 5
    assert all(m.dtype == np.int8 for m in mask)
    env.action_space("searcher_0").sample(mask=mask)


def test_encode_decode_roundtrip():
    env = object_search_v0.parallel_env("tiny")
    for a in range(env.action_space("searcher_0").n):
        assert env.encode_action(*env.decode_action(a)) == a
    assert env.decode_action(env.encode_action(2, 1, 1, 0, 0)) == (2, 1, 1, 0, 0)


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (10**6, r"action for searcher_0 must lie in \[0, 144\), got 1000000"),
        (-1, r"action for searcher_0 must lie in"),
        (1.5, r"action for searcher_0 must be an integer index, got 1\.5"),
        (True, r"action for searcher_0 must be an integer index, got True"),
        ("3", r"action for searcher_0 must be an integer index, got '3'"),
    ],
)
def test_bad_discrete_actions(action, match):
    env = object_search_v0.parallel_env("tiny")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step({"searcher_0": action, "searcher_1": 0})


def test_bad_multidiscrete_actions():
    env = object_search_v0.parallel_env("tiny", action_encoding="multidiscrete")
    env.reset(seed=0)
    ok = np.zeros(5, dtype=np.int64)
    with pytest.raises(ValueError, match=r"searcher_1 must be 5 integers"):
        env.step({"searcher_0": ok, "searcher_1": np.zeros(4, dtype=np.int64)})
    with pytest.raises(ValueError, match=r"searcher_1 must be 5 integers"):
        env.step({"searcher_0": ok, "searcher_1": np.zeros(5)})
    with pytest.raises(ValueError, match=r"searcher_1 must lie below \[9, 4, 2, 2, 1\]"):
        env.step({"searcher_0": ok, "searcher_1": np.array([0, 4, 0, 0, 0])})


def test_bad_agent_dicts():
    env = object_search_v0.parallel_env("tiny")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing action for live agent searcher_1"):
        env.step({"searcher_0": 0})
    with pytest.raises(ValueError, match="unknown agent 'searcher_9'"):
        env.step({"searcher_0": 0, "searcher_1": 0, "searcher_9": 0})
    with pytest.raises(ValueError, match="unknown agent 'nobody'"):
        env.action_space("nobody")


def test_bad_options_and_overrides():
    with pytest.raises(ValueError, match="action_encoding must be one of"):
        object_search_v0.parallel_env("tiny", action_encoding="flat")
    with pytest.raises(ValueError, match="reward must be one of"):
        object_search_v0.parallel_env("tiny", reward="dense")
    with pytest.raises(ValueError, match="unknown key bugdet"):
        object_search_v0.parallel_env("tiny", bugdet=3.0)
    with pytest.raises(ValueError, match="fusion_weights must be non-negative and sum to 1"):
        object_search_v0.parallel_env("tiny", fusion_weights=[0.7, 0.7])
    env = object_search_v0.parallel_env("tiny")
    with pytest.raises(ValueError, match=r"options\['target'\] must lie in \[0, 73\)"):
        env.reset(seed=0, options={"target": 10**6})


def test_fusion_weights_set_common_prior():
    env = object_search_v0.parallel_env("tiny", fusion_weights=[1.0, 0.0])
    env.reset(seed=0)
    np.testing.assert_allclose(env.search.p0, env.search.episode.priors[0])
    np.testing.assert_allclose(env.search.beliefs[1].probabilities(), env.search.p0)


def test_two_d_view_collapses_maps():
    e3 = object_search_v0.parallel_env("tiny")
    e2 = object_search_v0.parallel_env("tiny", map_view="2d")
    o3, _ = e3.reset(seed=0)
    o2, _ = e2.reset(seed=0)
    a3, a2 = o3["searcher_0"], o2["searcher_0"]
    np.testing.assert_allclose(a2["belief"], a3["belief"].sum(axis=0), rtol=1e-6)
    np.testing.assert_array_equal(a2["occupancy"], a3["occupancy"].max(axis=0))
    assert a2["belief"].shape == e2.model.region.shape[1:]


def test_registered_with_pettingzoo():
    env = pettingzoo.make("parallel", ENV_IDS["v0"], scenario="tiny")
    assert isinstance(env, ObjectSearchEnv)
    aec = pettingzoo.make("aec", ENV_IDS["v0"], scenario="tiny")
    aec.reset(seed=0)
    assert aec.agent_selection == "searcher_0"


def test_docstring_arguments_match_constructor():
    doc = ObjectSearchEnv.__doc__
    section = doc.split("## Arguments")[1].split("##")[0]
    documented = re.findall(r"^\s*- ``(\*\*)?(\w+)``", section, flags=re.M)
    documented = [("**" if stars else "") + name for stars, name in documented]
    params = inspect.signature(ObjectSearchEnv.__init__).parameters.values()
    accepted = [("**" if p.kind is p.VAR_KEYWORD else "") + p.name for p in params][1:]
    assert documented == accepted
    assert object_search_v0.ObjectSearchEnv.metadata["name"] == "object_search_v0"


def test_spaces_are_identical_objects_across_agents():
    env = object_search_v0.parallel_env("office")
    spaces_ = {id(env.observation_space(a)) for a in env.possible_agents}
    assert len(spaces_) == 1
    assert env.action_space("searcher_0") is env.action_space("searcher_3")


def test_true_detection_uses_the_scenario_truth():
    env, _, ops = fixed_sequence_returns("anytime", steps=200)
    truth = env.model.truth
    p_true, area_true = env.search.true_detection()
    B = np.array([b for _, b in ops])
    assert p_true == pytest.approx(allocation_detection_probability(truth, B), abs=1e-12)
    assert not np.allclose(truth, env.search.p0)  # the team's prior is not the truth
    assert 0 < area_true < p_true


def test_action_values_match_dense_computation():
    env = object_search_v0.parallel_env("tiny")
    random_rollout(env, 3, 4)  # teammates have broadcast, beliefs have moved
    s, det, cost = env.search, env.model.detection, env.model.cost
    for i in range(env.model.m):
        val = s.action_values(i)
        p = s.beliefs[i].probabilities()[:-1]
        keep = s.exam.others(i) == 0
        state = s.states[i]
        nb = env.model.region.neighbours[state.viewpoint]
        for m, d in enumerate(nb):
            for look in range(det.n_looks):
                if d < 0:
                    assert val.p_own[m, look] == 0 and not val.fits[m, look]
                    continue
                b = det.dense(int(d), look)
                assert val.p_own[m, look] == pytest.approx(p @ b, abs=1e-12)
                assert val.p_new[m, look] == pytest.approx((p * keep) @ b, abs=1e-12)
                t = cost.action_time(state, int(d), look)
                assert val.time[m, look] == pytest.approx(t)
                assert val.fits[m, look] == (s.clocks[i] + t <= s.budget)
        sensed = det.sensed_matrix.toarray()
        assert np.allclose(val.sensible, sensed @ (p * keep))
        goal = int(np.argmax(val.sensible))
        dist = env.model.region.path_length[:, goal]
        for m, d in enumerate(nb):
            want = dist[state.viewpoint] - dist[d] if d >= 0 else 0.0
            assert val.closer[m] == pytest.approx(want)


def test_action_features_observation():
    env = object_search_v0.parallel_env("tiny", action_features=True)
    space = env.observation_space("searcher_0")["action_features"]
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        for a in env.agents:
            f = obs[a]["action_features"]
            assert space.contains(f)
            mask = obs[a]["action_mask"].astype(bool)
            # fits: only valid moves, and every invalid action's row is all zero
            assert np.all(f[~mask] == 0) and np.all(f[:, 4] <= mask)
            best = int(np.argmax(f[:, 1]))
            val = env.search.action_values(env._index[a])
            assert f[best, 1] == 1.0 and val.p_new.ravel()[best] == val.p_new[val.fits].max()
        obs, *_ = env.step({a: int(np.argmax(obs[a]["action_features"][:, 5])) for a in env.agents})
    with pytest.raises(ValueError, match="action_features must be True or False"):
        object_search_v0.parallel_env("tiny", action_features="yes")
    assert (
        "action_features"
        not in object_search_v0.parallel_env("tiny").reset(seed=0)[0]["searcher_0"]
    )


@pytest.mark.parametrize("kind", ["lockstep", "events"])
def test_a_search_has_all_its_state_before_the_first_reset(kind):
    """Every attribute reset() sets exists after __init__ (state created there), and a
    search not yet reset is over: nobody searches, nobody is due, P[F] is 0."""
    from cosearch import SearchModel, load_scenario
    from cosearch.events import EventSearch
    from cosearch.search import TeamSearch

    model = SearchModel(load_scenario("tiny"))
    search = (TeamSearch if kind == "lockstep" else EventSearch)(model)
    before = set(vars(search))
    assert not search.live.any() and search.team_detection_probability == 0.0
    assert getattr(search, "due", None) is None and search.episode is None
    search.reset(np.random.default_rng(0))
    assert set(vars(search)) == before
    with pytest.warns(DeprecationWarning, match="team_detection_probability"):
        assert search.detection_probability == search.team_detection_probability
    assert search.live.all() and search.episode is not None
