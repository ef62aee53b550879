"""Policies, reference limits and evaluation."""

import json

import numpy as np
import pytest

from cosearch.agents.evaluation import evaluate, paired_differences, summarize
from cosearch.agents.heuristics import ENV_OPTIONS, POLICIES, PaperPolicy, make_policy
from cosearch.envs import object_search_v0
from cosearch.limits import (
    fixed_view_instance,
    greedy_index_allocation,
    optimal_allocation,
    relaxation_bound,
)


def play(env, policy, seed, target=None):
    options = None if target is None else {"target": target}
    obs, infos = env.reset(seed=seed, options=options)
    policy.seed(seed)
    start = True
    while env.agents:
        actions, _ = policy.predict({a: obs[a] for a in env.agents}, episode_start=start)
        start = False
        obs, _, _, _, infos = env.step(actions)
    policy.episode_end(obs, infos)
    return env.search


@pytest.mark.parametrize("encoding", ["discrete", "multidiscrete"])
@pytest.mark.parametrize("name", sorted(POLICIES))
def test_every_policy_plays_valid_episodes(name, encoding):
    """Every policy acts only within the masks: never an invalid move (the env would take
    one without complaint, staying put), always an action of the space, to the end."""
    rule = name in ENV_OPTIONS or name.startswith("planner")  # the feature rules, the planner
    if rule and encoding != "discrete":
        pytest.skip("the feature rules and the planner take Discrete actions (tested)")
    if name.startswith("planner"):
        pytest.skip("the planner runs on object_search_v1 (tests/test_headroom.py)")
    env = object_search_v0.parallel_env(
        "tiny", action_encoding=encoding, **ENV_OPTIONS.get(name, {})
    )
    policy = make_policy(name, env)
    for seed in range(3):
        obs, infos = env.reset(seed=seed)
        policy.seed(seed)
        start, steps = True, 0
        while env.agents:
            actions, _ = policy.predict({a: obs[a] for a in env.agents}, episode_start=start)
            start = False
            assert set(actions) == set(env.agents)
            assert all(env.action_space(a).contains(np.asarray(v)) for a, v in actions.items())
            obs, _, _, _, infos = env.step(actions)
            assert not any(i["invalid_move"] for i in infos.values()), (name, seed, steps)
            steps += 1
        policy.episode_end(obs, infos)


def test_unknown_policy_is_named():
    with pytest.raises(ValueError, match="unknown policy 'bogus'"):
        make_policy("bogus", object_search_v0.parallel_env("tiny"))


def test_heuristics_refuse_2d_maps():
    with pytest.raises(ValueError, match="map_view='2d'"):
        make_policy("greedy", object_search_v0.parallel_env("tiny", map_view="2d"))


def test_greedy_beats_random_by_margin_on_tiny():
    make_env = lambda: object_search_v0.parallel_env("tiny")  # noqa: E731
    records, _ = evaluate(make_env, {n: POLICIES[n] for n in ("random", "greedy")}, 60, seed=0)
    diff = paired_differences(records, "random")["greedy"]
    # stated margin: greedy's normalised AUC exceeds random's by >= 0.10 with the CI above 0
    mean, lo, _ = diff["auc"]
    assert mean >= 0.10 and lo > 0, diff["auc"]


def test_evaluation_is_paired_and_reproducible():
    make_env = lambda: object_search_v0.parallel_env("tiny")  # noqa: E731
    a, _ = evaluate(make_env, {"greedy": POLICIES["greedy"]}, 5, seed=3)
    b, _ = evaluate(make_env, {"greedy": POLICIES["greedy"]}, 5, seed=3)
    assert [r.auc for r in a["greedy"]] == [r.auc for r in b["greedy"]]
    s = summarize(a)["greedy"]
    assert s["success"][1] <= s["success"][0] <= s["success"][2]
    with pytest.raises(ValueError, match="episodes must be > 0"):
        evaluate(make_env, {"greedy": POLICIES["greedy"]}, 0)


def test_paper_distance_weights_follow_the_rule(tmp_path):
    env = object_search_v0.parallel_env("office")
    paper = make_policy("paper", env)
    before = {a: w.copy() for a, w in paper.weights.items()}
    obs, _ = env.reset(seed=0)
    infos = {a: {"found_by": "searcher_1"} for a in env.agents}
    paper.episode_end(obs, infos)
    view = paper.tools.view(obs["searcher_0"], "searcher_0")
    dist = np.linalg.norm(paper.tools.xy[view.mates] - paper.tools.xy[view.state.viewpoint], axis=1)
    delta = paper.paper.delta
    expected = delta * before["searcher_0"] + (1 - delta) * dist / dist.sum()
    np.testing.assert_allclose(paper.weights["searcher_0"], expected)
    paper.episode_end(obs, {a: {"found_by": None} for a in env.agents})  # no success: no change
    np.testing.assert_allclose(paper.weights["searcher_0"], expected)
    path = tmp_path / "weights.json"
    paper.save(path)
    other = make_policy("paper", env)
    other.load(path)
    np.testing.assert_allclose(other.weights["searcher_0"], expected)
    data = json.loads(path.read_text())
    data["weights"]["searcher_0"] = [0.9, 0.9, 0.9]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="summing to 1"):
        other.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="malformed"):
        other.load(path)
    with pytest.raises(ValueError, match="does not exist"):
        other.load(tmp_path / "missing.json")
    assert isinstance(paper, PaperPolicy) and paper.stateful


def disjoint_instance(rng, boxes=5, cells_per_box=4):
    n = boxes * cells_per_box
    p0 = rng.dirichlet(np.ones(n + 1))
    B = np.zeros((boxes, n))
    for f in range(boxes):
        B[f, f * cells_per_box : (f + 1) * cells_per_box] = rng.uniform(0.2, 0.9, cells_per_box)
    return p0, B


@pytest.mark.parametrize("seed", range(5))
def test_blackwell_index_rule_matches_dp_on_disjoint_footprints(seed):
    rng = np.random.default_rng(seed)
    p0, B = disjoint_instance(rng)
    t = np.full(len(B), 1.0)  # no travel, equal look times
    dp, _ = optimal_allocation(p0, [B], [t], budget=6.0)
    greedy, counts = greedy_index_allocation(p0, B, t, budget=6.0)
    assert greedy == pytest.approx(dp, abs=1e-12)
    assert counts.sum() == 6


@pytest.mark.parametrize("seed", range(5))
def test_relaxation_bounds_dp_and_dp_bounds_any_allocation(seed):
    rng = np.random.default_rng(seed)
    p0, B = disjoint_instance(rng, boxes=4)
    B = np.clip(B + rng.uniform(0, 0.3, B.shape) * (rng.random(B.shape) < 0.3), 0, 0.95)
    t = rng.uniform(0.5, 1.5, len(B))
    t2 = rng.uniform(0.5, 1.5, len(B))
    for Bs, ts in (([B], [t]), ([B, B[::-1]], [t, t2])):
        dp, counts = optimal_allocation(p0, Bs, ts, budget=3.0)
        bound = relaxation_bound(p0, Bs, ts, budget=3.0)
        assert bound >= dp - 1e-7
        for c, tt in zip(counts, ts, strict=True):
            assert c @ tt <= 3.0 + 1e-9
        # any random feasible allocation does no better
        for _ in range(20):
            k = [np.zeros(len(tt), int) for tt in ts]
            for i, tt in enumerate(ts):
                left = 3.0
                while True:
                    ok = np.flatnonzero(tt <= left)
                    if not ok.size:
                        break
                    f = rng.choice(ok)
                    k[i][f] += 1
                    left -= tt[f]
            miss = np.prod(
                [np.prod((1 - b) ** ki[:, None], axis=0) for b, ki in zip(Bs, k, strict=True)], 0
            )
            assert p0[:-1] @ (1 - miss) <= dp + 1e-12


def _dp_ratios(scenario: str) -> dict[str, float]:
    """Each policy's worst P[F] at K over 3 failure-path episodes / the DP optimum."""
    env = object_search_v0.parallel_env(scenario)
    env.reset(seed=0)
    s = env.search
    Bs, ts = fixed_view_instance(env.model, s.episode.starts)
    dp, _ = optimal_allocation(s.p0, Bs, ts, s.budget)
    ratios = {}
    for name in ("random", "sweep", "greedy", "independent", "paper", "central"):
        policy = make_policy(name, env)
        values = [
            play(env, policy, seed, target=env.model.n).team_detection_probability
            for seed in range(3)
        ]
        assert max(values) <= dp + 1e-9, name
        ratios[name] = min(values) / dp
    return ratios


def test_a_shared_room_makes_the_optimum_need_coordination():
    """tiny_dp_shared: both agents at one viewpoint. Deciding on the same belief in the same
    lockstep step, greedy and paper repeat each other's looks (0.915 of the optimum); the
    central planner, which conditions each agent's look on the ones chosen before it,
    reaches the DP optimum."""
    ratios = _dp_ratios("tiny_dp_shared")
    assert ratios["central"] >= 0.999, ratios
    assert ratios["greedy"] <= 0.95 and ratios["paper"] <= 0.95, ratios
    assert ratios["random"] < 0.5, ratios


def test_dp_optimum_bounds_every_heuristic_on_tiny_dp():
    env = object_search_v0.parallel_env("tiny_dp")
    env.reset(seed=0)
    s = env.search
    Bs, ts = fixed_view_instance(env.model, s.episode.starts)
    dp, _ = optimal_allocation(s.p0, Bs, ts, s.budget)
    assert relaxation_bound(s.p0, Bs, ts, s.budget) >= dp - 1e-7
    ratios = _dp_ratios("tiny_dp")  # separate rooms: no coordination needed
    assert ratios["paper"] >= 0.9, ratios
    assert ratios["greedy"] >= 0.9, ratios


def test_fixed_view_instance_refuses_moving_scenarios():
    env = object_search_v0.parallel_env("tiny")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="allows moves"):
        fixed_view_instance(env.model, env.search.episode.starts)


def test_normalised_es_is_the_examined_fraction_of_the_cells():
    """ES(f) of the paper counts examinations (it grows with m and K); the normalised form
    is the fraction of Omega(f) that a teammate examined, in [0, 1]."""
    from scipy import sparse

    from cosearch.terms import examined_sums

    pattern = sparse.csr_matrix(np.array([[1.0, 1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]))
    examined = np.array([3.0, 0.0, 5.0, 1.0])
    literal = examined_sums(pattern, examined)
    normalised = examined_sums(pattern, examined, normalised=True)
    np.testing.assert_allclose(literal, [4.0, 0.0])  # 3 + 1 over the row's cells
    np.testing.assert_allclose(normalised, [2 / 3, 0.0])  # 2 of its 3 cells examined


def test_heuristics_and_action_features_agree_on_every_action():
    """On office (v1) the heuristics' P(f), unexamined P(f), t(f) and budget fit (decoded
    from the observation) equal the env's action values (from its own state) for every
    action at every decision of an episode, and the action_features rows built from the
    policy's knowledge equal the env's, up to the float32 observation."""
    from cosearch.agents.heuristics import GreedyPolicy
    from cosearch.envs import object_search_v1
    from cosearch.envs.features import action_feature_rows

    env = object_search_v1.parallel_env("office", action_features=True, finished="leave")
    greedy, paper = GreedyPolicy(env), PaperPolicy(env)
    obs, infos = env.reset(seed=4)
    s, model = env.search, env.model
    rng = np.random.default_rng(1)
    checked = 0
    while checked < 60:  # over more than one episode
        if not env.agents:
            obs, infos = env.reset()
        i = s.due
        name = env.possible_agents[i]
        view = greedy.tools.view(obs[name], name)
        values = s.action_values(i)
        dests = model.region.neighbours[view.state.viewpoint]
        mine = view.knowledge.action_values(s.known_repeats(i))
        for move, d in enumerate(dests):
            if d < 0:
                continue
            tol = {"rtol": 2e-5, "atol": 1e-10}  # the belief passed through float32
            np.testing.assert_allclose(greedy.look_value(view, int(d)), values.p_own[move], **tol)
            np.testing.assert_allclose(mine.p_new[move], values.p_new[move], **tol)
            times, fits = greedy.feasible(view, int(d))
            np.testing.assert_allclose(times, values.time[move], rtol=1e-12)
            clear = np.abs(times - view.budget_left) > 1e-3  # the clock passed float32 too
            np.testing.assert_array_equal((fits & ~s.known_repeats(i)[move])[clear],
                                          values.fits[move][clear])  # fmt: skip
            # paper's look value: the same P(f) less w2 ES(f) over the delivered E
            es = view.knowledge.external_stimulus(int(d))
            expected = paper.paper.w1 * values.p_own[move] - paper.paper.w2 * es
            np.testing.assert_allclose(paper.look_value(view, int(d)), expected, **tol)
        rows = action_feature_rows(mine, dests, env._max_step)
        np.testing.assert_allclose(rows, obs[name]["action_features"], atol=1e-4)
        checked += 1
        mask = obs[name]["action_mask"]
        action = int(rng.choice(np.flatnonzero(mask)))
        obs, _, _, _, infos = env.step({name: action})
    assert checked == 60
