"""The headroom tools: the simple feature rules, search copies, the rollout planner, the upper
bound on J and the exact optimum of the fixed-view instances."""

from __future__ import annotations

import copy
import heapq
import pickle

import numpy as np
import pytest

from cosearch import load_scenario
from cosearch.agents.evaluation import failure_path_j, play_episode
from cosearch.agents.heuristics import ENV_OPTIONS, POLICIES, make_policy
from cosearch.agents.rules import (
    FITS,
    RATE,
    FeatureRulePolicy,
    LinearParams,
    PlannerParams,
    RolloutPlanner,
    rule_action,
    rule_weights,
    single_feature_weights,
)
from cosearch.envs import object_search_v1
from cosearch.envs.features import ACTION_FEATURES, N_ACTION_FEATURES
from cosearch.events import COMPLETE, DELIVER, EventSearch
from cosearch.layouts import search_models
from cosearch.limits import j_upper_bound, knapsack_j, optimal_team_j
from cosearch.scenario import CommunicationSpec


@pytest.fixture(scope="module")
def office():
    return search_models(load_scenario("office"))


@pytest.fixture(scope="module")
def far_room():
    return search_models(load_scenario("far_room"))


def _env(model, policy: str, **kw):
    return object_search_v1.parallel_env(model, **ENV_OPTIONS.get(policy, {}), **kw)


# -- feature rules ---------------------------------------------------------------------------


def test_rule_action_takes_the_best_allowed_fitting_action():
    rows = np.zeros((4, N_ACTION_FEATURES), np.float32)
    rows[:, FITS] = [1, 1, 0, 1]
    rows[:, RATE] = [0.2, 0.9, 1.0, 0.9]
    w = rule_weights()
    assert rule_action(rows, np.array([1, 1, 1, 1]), w) == 1  # 2 does not fit; tie -> first
    assert rule_action(rows, np.array([1, 0, 1, 1]), w) == 3  # 1 masked out
    rows[:, FITS] = 0
    assert rule_action(rows, np.array([0, 0, 1, 1]), w) == 2  # nothing fits: first allowed


def test_rate_is_the_argmax_of_the_rate_feature(office):
    """The rate rule's action is, at every decision, the allowed action of largest rate."""
    env = _env(office, "rate")
    policy = make_policy("rate", env)
    obs, _ = env.reset(seed=5)
    checked = 0
    while env.agents and checked < 60:
        live = {a: obs[a] for a in env.deciding}
        actions, _ = policy.predict(live)
        for a, act in actions.items():
            rows, mask = obs[a]["action_features"], obs[a]["action_mask"]
            ok = (mask > 0) & (rows[:, FITS] > 0)
            assert ok[act] and rows[act, RATE] == rows[ok, RATE].max()
            checked += 1
        obs, *_ = env.step(actions)
    assert checked >= 20


@pytest.mark.parametrize("name", ["argmax_p_own", "argmax_p_new", "argmin_time"])
def test_a_single_feature_rule_is_the_argmax_of_its_column(office, name):
    """argmax_<f> takes, at every decision, an allowed fitting action of largest f
    (argmin_time: of least t(f))."""
    column = ACTION_FEATURES.index(name.split("_", 1)[1])
    sign = -1.0 if name == "argmin_time" else 1.0
    env = _env(office, name)
    policy = make_policy(name, env)
    checked = 0
    for seed in range(7, 12):  # episodes until 20 decisions are checked
        obs, _ = env.reset(seed=seed)
        while env.agents and checked < 20:
            actions, _ = policy.predict({a: obs[a] for a in env.deciding})
            for a, act in actions.items():
                rows, mask = obs[a]["action_features"], obs[a]["action_mask"]
                ok = (mask > 0) & (rows[:, FITS] > 0)
                assert ok[act] and sign * rows[act, column] == (sign * rows[ok, column]).max()
                checked += 1
            obs, *_ = env.step(actions)
    assert checked == 20
    with pytest.raises(ValueError, match="single-feature rules are"):
        single_feature_weights("rate")
    with pytest.raises(ValueError, match="weights must be 8 numbers"):
        FeatureRulePolicy(env, weights=np.ones(3))
    with pytest.raises(ValueError, match="params .* or weights, not both"):
        FeatureRulePolicy(env, LinearParams(), weights=rule_weights())


def test_linear_rule_with_zero_weights_is_rate(office):
    env = _env(office, "rate")
    a = failure_path_j(env, FeatureRulePolicy(env), 3)
    b = failure_path_j(env, FeatureRulePolicy(env, LinearParams()), 3)
    c = failure_path_j(env, FeatureRulePolicy(env, LinearParams(time=0.9, closer=0.5)), 3)
    assert a == b and a != c


def test_rules_name_what_they_need(office):
    with pytest.raises(ValueError, match="action_features=True"):
        env = object_search_v1.parallel_env(office)
        obs, _ = env.reset(seed=0)
        make_policy("rate", env).predict({a: obs[a] for a in env.deciding})
    with pytest.raises(ValueError, match="Discrete actions"):
        FeatureRulePolicy(_env(office, "rate", action_encoding="multidiscrete"))
    with pytest.raises(ValueError, match="width must be an integer"):
        PlannerParams(width=2.5)
    with pytest.raises(ValueError, match="score must be"):
        PlannerParams(score="oracle")
    with pytest.raises(ValueError, match="p_own"):
        LinearParams(p_own=99.0)


def test_rate_beats_the_paper_greedy_on_office(office):
    """The rate rule (P on unexamined cells / t) against greedy (max P on the own belief):
    over 12 paired failure paths it scores at least 0.05 J more (measured: about +0.14)."""
    js = {}
    for name in ("rate", "greedy"):
        env = _env(office, name)
        policy = make_policy(name, env)
        js[name] = np.array([failure_path_j(env, policy, 1000 + s) for s in range(12)])
    assert (js["rate"] - js["greedy"]).mean() > 0.05


# -- copies of the search ------------------------------------------------------------------


def _random_run(search: EventSearch, rng, steps: int, choose) -> list:
    out = []
    for _ in range(steps):
        if search.due is None:
            break
        move, look = choose(search)
        o = search.decide(move, look, rng)
        out.append((o.decision, o.completions, o.delta_p, o.expected, o.found_by))
    return out


@pytest.mark.parametrize(
    "channel", [{}, {"communication": {"loss": 0.5, "delay": 2.0, "range": 4.0}}]
)
@pytest.mark.parametrize("how", ["copy", "deepcopy", "pickle"])
def test_a_copied_search_continues_as_the_original(channel, how):
    """A copy made mid-episode (EventSearch.copy, copy.deepcopy or a pickle round trip)
    continues exactly as the original under the same decisions and generator states."""
    model = search_models(load_scenario("office", **channel))
    search = EventSearch(model)
    rng = np.random.default_rng(3)
    search.reset(rng)
    pick = np.random.default_rng(9)
    n_looks = model.detection.n_looks

    def choose(s):
        allowed = np.flatnonzero(s.allowed_actions(s.due).ravel())
        return divmod(int(pick.choice(allowed)), n_looks)

    _random_run(search, rng, 12, choose)
    if how == "copy":
        other = search.copy()
    elif how == "deepcopy":
        other = copy.deepcopy(search)
    else:
        other = pickle.loads(pickle.dumps(search))
    rng_other = copy.deepcopy(rng)
    state = pick.bit_generator.state
    a = _random_run(search, rng, 200, choose)
    pick.bit_generator.state = state
    b = _random_run(other, rng_other, 200, choose)
    assert len(a) >= 10 and repr(a) == repr(b)
    assert search.area == other.area and search.curve == other.curve
    for x, y in zip(search.beliefs, other.beliefs, strict=True):
        assert np.array_equal(x.probabilities(), y.probabilities())


def test_a_copy_shares_only_what_is_never_written(office):
    """Every member of a copy that the search writes is its own object."""
    search = EventSearch(office)
    search.reset(np.random.default_rng(0))
    for _ in range(10):
        search.decide(0, 3, np.random.default_rng(1))
    other = search.copy(target=office.n)
    mutable = (np.ndarray, list, dict, set)
    for name, value in vars(search).items():
        if (
            name in EventSearch._SHARED
            or not isinstance(value, mutable)
            and not hasattr(value, "__dict__")
        ):
            continue
        assert getattr(other, name) is not value, name
    assert other._fresh_rows[0].base is other._fresh


def test_a_copy_with_the_target_outside_never_detects():
    model = search_models(load_scenario("tiny"))
    search = EventSearch(model)
    search.reset(np.random.default_rng(0), target=0)
    other = search.copy(target=model.n)
    assert other.target == model.n and search.target == 0
    while other.due is not None:
        other.decide(0, 0, np.random.default_rng(0))
    assert other.found_by is None


# -- the planner ---------------------------------------------------------------------------


def test_planner_never_scores_below_its_base_rule(office):
    """Rollout's cost improvement: on the failure path, the plan's score on the team belief
    (what the planner maximises) is at least the base rule's, episode by episode."""
    for seed in (11, 12):
        scores = {}
        for name in ("rate", "planner"):
            env = _env(office, name)
            play_episode(env, make_policy(name, env), seed, {"target": office.n})
            scores[name] = env.search.area
        assert scores["planner"] >= scores["rate"] - 1e-12


def test_planner_of_width_one_is_its_base_rule(office):
    env = _env(office, "rate")
    rate = failure_path_j(env, make_policy("rate", env), 21)
    planner = RolloutPlanner(object_search_v1.parallel_env(office), PlannerParams(width=1))
    assert failure_path_j(planner.env, planner, 21) == rate


def _delayed_search(office, steps: int = 40) -> EventSearch:
    """office with a 3 s message delay and losses, ``steps`` greedy-ish decisions in."""
    search = EventSearch(office, communication=CommunicationSpec(delay=3.0, loss=0.3))
    rng = np.random.default_rng(4)
    search.reset(rng, target=office.n)
    for k in range(steps):
        allowed = search.allowed_actions(search.due).ravel()
        a = int(np.flatnonzero(allowed)[(7 * k) % np.count_nonzero(allowed)])
        search.decide(*divmod(a, office.detection.n_looks), rng)
    return search


def _view_state(view: EventSearch) -> tuple:
    return (
        view.team.probabilities().tobytes(),
        [b.probabilities().tobytes() for b in view.beliefs],
        sorted((e[0], e[1], e[2]) for e in view._events),
        [tuple(st) for st in view.states],
        view._fresh.tobytes(),
        view._delivered.counts.tobytes(),
    )


def test_a_view_holds_only_what_its_agent_knows(office):
    """EventSearch.view_of: on a delayed, lossy channel the view of the agent due has no
    message in flight, a teammate's pending operation only if the agent heard of it, every
    teammate knowing what the agent knows, the team belief as the prior updated with the
    failures the agent knows of; and it is the same whatever the agent has not heard (here:
    a message in flight to a teammate, dropped)."""
    search = _delayed_search(office)
    i = search.due
    view = search.view_of(i)
    known = {op for op, mask in search._heard.items() if mask >> i & 1}
    assert DELIVER not in {e[1] for e in view._events}
    for e in view._events:
        if e[1] == COMPLETE:
            assert e[2] == i or e[3] in known
    team = view.team.probabilities()
    for j in range(office.m):
        if j != i:
            np.testing.assert_array_equal(view._fresh[j], view._fresh[i])
            np.testing.assert_array_equal(view.beliefs[j].probabilities(), team)
    own = search.beliefs[i].probabilities()
    np.testing.assert_array_equal(view.beliefs[i].probabilities(), own)
    # the pooled belief has every failure the agent knows of: its own and the heard ones
    expected = search.beliefs[i].copy()
    for op, j, vp, look in search._failed:
        if j != i and op in known:
            expected._update(*office.detection.table(vp).update_args(look))
    np.testing.assert_allclose(team, expected.probabilities())
    in_flight = [e for e in search._events if e[1] == DELIVER and i not in e[4][0]]
    assert in_flight, "the scenario must have a message in flight to a teammate"
    t, _, sender, op = in_flight[0][:4]
    other = search.copy()
    other._events = [
        e for e in other._events if (e[0], e[1], e[2], e[3]) != (t, DELIVER, sender, op)
    ]
    heapq.heapify(other._events)
    assert _view_state(other.view_of(i)) == _view_state(view)
    # the view runs on, as a search does, and never detects
    while view.due is not None:
        allowed = view.allowed_actions(view.due).ravel()
        view.decide(*divmod(int(np.flatnonzero(allowed)[0]), office.detection.n_looks), None)
    assert view.found_by is None


def test_the_decentralised_planner_is_the_central_one_on_the_perfect_channel(office):
    """On the perfect channel every agent knows every selected operation at once, so its
    view is the search and planner_own plays planner's failure path exactly."""
    js = {}
    for name in ("planner", "planner_own"):
        env = _env(office, name)
        js[name] = failure_path_j(env, make_policy(name, env), 31)
    assert js["planner_own"] == js["planner"]
    with pytest.raises(ValueError, match="knowledge must be 'central' or 'own'"):
        PlannerParams(knowledge="shared")
    with pytest.raises(ValueError, match="scores on its team belief"):
        PlannerParams(knowledge="own", score="truth")


def test_planner_refuses_v0():
    from cosearch.envs import object_search_v0

    env = object_search_v0.parallel_env("tiny")
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="object_search_v1"):
        make_policy("planner", env).predict(obs)


# -- the upper bound and the exact optimum -------------------------------------------------


def test_knapsack_j_by_hand():
    """One look: J = b (K - tau) / K exactly. Two looks of one cell (b 0.5 in 1 s and 0.5
    in 2 s, K = 10): the relaxation gives 1 - (1 + 0.5 (1 - e^-ln2) / (ln2 / 2) + 7 / 4) / 10,
    above the best plan's 1 - (1 + 2 * 0.5 + 7 * 0.25) / 10 = 0.625."""
    j = knapsack_j(np.array([0]), np.array([0.5]), np.array([1.0]), 1, 1, 10.0)
    assert j[0] == pytest.approx(0.45)
    j = knapsack_j(np.array([0, 0]), np.array([0.5, 0.5]), np.array([1.0, 2.0]), 2, 1, 10.0)
    survive = 1 + 0.5 * 0.5 / (np.log(2) / 2) + 7 * 0.25
    assert j[0] == pytest.approx(1 - survive / 10) and j[0] >= 0.625
    assert j[1] == 0.0  # no look senses cell 1
    # two agents share the time: the same two looks as if each took half as long
    j2 = knapsack_j(np.array([0, 0]), np.array([0.5, 0.5]), np.array([1.0, 2.0]), 1, 2, 10.0)
    assert j2[0] > j[0]
    ind = knapsack_j(np.array([0, 0]), np.array([0.5, 0.5]), np.array([1.0, 2.0]), 1, 1, 10.0,
                     "independent")  # fmt: skip
    assert ind[0] >= j[0]


@pytest.mark.parametrize("name", ["tiny_dp", "tiny_dp_shared"])
def test_bound_above_the_v1_optimum_above_every_policy(name):
    """bound >= exact optimum of J (v1 repeat rule) >= every policy's J, per episode draw
    (fixed starts: the optimum is the same for every seed)."""
    model = search_models(load_scenario(name))
    starts = model.sample_episode(np.random.default_rng(0)).starts
    best = optimal_team_j(model, starts)
    bound = j_upper_bound(model)
    assert bound >= best
    assert j_upper_bound(model, starts=starts) >= best
    for policy in ("rate", "greedy", "planner", "random", "sweep"):
        env = _env(model, policy)
        p = make_policy(policy, env)
        for seed in range(3):
            assert failure_path_j(env, p, seed) <= best + 1e-6, (policy, seed)
    # rate reaches the optimum on both (measured: within 1e-7)
    env = _env(model, "rate")
    assert failure_path_j(env, make_policy("rate", env), 0) == pytest.approx(best, abs=1e-6)


def test_bound_above_every_policy_on_office(office):
    bound = j_upper_bound(office)
    assert j_upper_bound(office, "independent") >= bound
    for policy in ("rate", "planner", "central", "greedy_tuned", "sweep"):
        env = _env(office, policy)
        p = make_policy(policy, env)
        for seed in range(2):
            assert failure_path_j(env, p, 300 + seed) < bound


@pytest.mark.parametrize("name", sorted(set(POLICIES) - {"oracle"}))
def test_every_policy_runs_on_v1_with_its_env_options(name):
    model = search_models(load_scenario("tiny"))
    env = _env(model, name)
    j = failure_path_j(env, make_policy(name, env), 0)
    assert 0.0 <= j <= j_upper_bound(model)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize("name", ["tiny", "office"])
def test_a_copied_v1_env_continues_as_the_original(name, how):
    """An object_search_v1 env copied mid-episode (deepcopy, or a pickle as a spawn worker
    gets it) gives the same rewards as the original under the same actions (a pickle
    diverged within a few steps while the copy's mask rows were no views of its own)."""
    env = object_search_v1.parallel_env(name)
    obs, _ = env.reset(seed=1)
    pick = np.random.default_rng(0)

    def act(e, o, p):
        return {a: int(p.choice(np.flatnonzero(o[a]["action_mask"]))) for a in e.deciding}

    for _ in range(5):
        obs, *_ = env.step(act(env, obs, pick))
    other = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    picks = [copy.deepcopy(pick) for _ in range(2)]
    runs = []
    for e, p in zip((env, other), picks, strict=True):
        o, rewards = copy.deepcopy(obs), []
        while e.agents:
            o, r, *_ = e.step(act(e, o, p))
            rewards.append(r)
        runs.append(rewards)
    assert len(runs[0]) >= 5 and runs[0] == runs[1]


def test_bound_with_travel_holds_per_episode_and_is_tighter_far_away():
    """The bound that keeps the nearest agent's travel stays above each episode's J, and on
    far_room (the likely room far from the starts) it is well below the travel-free one."""
    model = search_models(load_scenario("far_room"))
    starts = model.sample_episode(np.random.default_rng(0)).starts
    travel = j_upper_bound(model, starts=starts)
    assert travel < j_upper_bound(model) - 0.1  # measured: 0.728 against 0.937
    for policy in ("rate", "linear_tuned", "central"):
        env = _env(model, policy)
        assert failure_path_j(env, make_policy(policy, env), 0) < travel
    with pytest.raises(ValueError, match="starts must be 4 viewpoints"):
        j_upper_bound(model, starts=[0, 1])
    # a negative index would wrap to another viewpoint: refused, as one past the last
    n_vp = len(model.region.viewpoints)
    for bad in ([-1, 0, 1, 2], [0, 1, 2, n_vp]):
        with pytest.raises(ValueError, match=f"starts must be 4 viewpoints in \\[0, {n_vp}\\)"):
            j_upper_bound(model, starts=bad)
    with pytest.raises(ValueError, match="grid must be"):
        j_upper_bound(model, starts=starts, grid=0)
    with pytest.raises(ValueError, match="repeat_looks 'none'"):
        j_upper_bound(model, "independent", starts=starts)


def test_the_approach_base_finds_the_distant_room(far_room):
    """far_room is built against P / t: the team starts in the empty room. The planner whose
    second base heads for the best viewpoint beats rate by more than rollout on rate alone
    does anywhere in the suite but far_room (measured on seeds 1000-1007: +0.058 [0.047,
    0.069] over rate; rate's own planner +0.044; elsewhere 0.01-0.02)."""
    j = {}
    for name in ("rate", "planner_approach"):
        env = _env(far_room, name)
        j[name] = failure_path_j(env, make_policy(name, env), 0)
    assert j["planner_approach"] > j["rate"] + 0.03, j


@pytest.mark.parametrize("name", ["tiny_dp", "tiny_dp_shared"])
def test_coverage_bound_above_the_v1_optimum(name):
    """The bound that does not know the target's cell: above the exact optimum, with and
    without the starts, and no looser than the per-cell bound on these instances (measured:
    tiny_dp 0.160 against 0.187, the optimum 0.137; tiny_dp_shared 0.167 against 0.174,
    the optimum 0.160)."""
    from cosearch.limits import j_coverage_bound

    model = search_models(load_scenario(name))
    starts = model.sample_episode(np.random.default_rng(0)).starts
    best = optimal_team_j(model, starts)
    bound, times, upper = j_coverage_bound(model)
    with_starts, _, _ = j_coverage_bound(model, starts=starts)
    assert best <= with_starts <= bound + 1e-12
    assert bound <= j_upper_bound(model) + 1e-9
    assert np.all(np.diff(upper) >= -1e-9) and upper[-1] <= model.truth[:-1].sum() + 1e-12
    assert times[-1] == model.scenario.budget


def test_coverage_bound_above_every_policy_on_office(office):
    """On office it is tighter than the per-cell bound (measured 0.877 against 0.937) and
    still above rate and the planner on the same episodes (their starts)."""
    from cosearch.limits import j_coverage_bound

    bound, _, _ = j_coverage_bound(office, grid=48, iterations=20)
    assert bound < j_upper_bound(office) - 0.03
    for policy in ("rate", "planner"):
        env = _env(office, policy)
        p = make_policy(policy, env)
        j = failure_path_j(env, p, 300)
        starts = env.search.episode.starts
        assert j < j_coverage_bound(office, starts=starts, grid=48, iterations=20)[0]
    with pytest.raises(ValueError, match="grid must be an integer >= 1, got 0"):
        j_coverage_bound(office, grid=0)
    with pytest.raises(ValueError, match="starts must be 4 viewpoints"):
        j_coverage_bound(office, starts=[0, 1])
    with pytest.raises(ValueError, match="needs repeat_looks 'none'"):
        j_coverage_bound(search_models(load_scenario("office", repeat_looks="independent")))
