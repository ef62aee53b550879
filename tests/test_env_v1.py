"""object_search_v1: event order, messages, repeats, the expected reward, PettingZoo's tests."""

import inspect
import itertools
import math
import re
import warnings

import numpy as np
import pettingzoo
import pytest
from pettingzoo import test as pzt

from cosearch import ScenarioError, SearchModel, load_scenario
from cosearch.agents.evaluation import evaluate, paired_differences
from cosearch.agents.heuristics import POLICIES, GreedyPolicy
from cosearch.envs import ENV_IDS, object_search_v0, object_search_v1
from cosearch.events import EventSearch
from cosearch.scenario import CommunicationSpec

LOSSY = {"delay": 1.5, "range": 2.5, "loss": 0.3}


@pytest.fixture(scope="module")
def office_model():
    return SearchModel(load_scenario("office"))


def random_actions(env, obs, infos, rng):
    """A valid random action for every live agent (busy agents' are ignored by the env)."""
    out = {}
    for a in env.agents:
        mask = obs[a].get("action_mask", infos[a].get("action_mask"))
        space = env.action_space(a)
        space.seed(int(rng.integers(2**31)))
        out[a] = space.sample(mask=mask)
    return out


def run(env, seed, rng_seed=0):
    """Play one episode with seeded random actions; returns the list of step outputs."""
    rng = np.random.default_rng(rng_seed)
    obs, infos = env.reset(seed=seed)
    trace = [(obs, infos)]
    while env.agents:
        out = env.step(random_actions(env, obs, infos, rng))
        obs, infos = out[0], out[4]
        trace.append(out)
    return trace


# -- PettingZoo's own tests -----------------------------------------------------------------

TINY_GRID = [
    {"action_encoding": e, "map_view": v, "reward": r}
    for e, v, r in itertools.product(
        ("discrete", "multidiscrete"), ("3d", "2d"), ("expected", "sparse", "p_detect")
    )
]


def grid_cases():
    for opts in TINY_GRID:
        yield pytest.param("tiny", opts, id="tiny-" + "-".join(opts.values()))
    yield pytest.param("tiny", {"communication": LOSSY}, id="tiny-lossy")
    yield pytest.param("tiny", {"repeat_looks": "independent"}, id="tiny-independent")
    yield pytest.param("tiny", {"action_features": True, "map_view": "2d"}, id="tiny-features")
    yield pytest.param("office", {}, id="office-default")
    yield pytest.param(
        "office",
        {"action_encoding": "multidiscrete", "map_view": "2d", "communication": LOSSY},
        id="office-multidiscrete-lossy",
    )


@pytest.mark.parametrize(("name", "opts"), list(grid_cases()))
def test_pettingzoo_suite(office_model, name, opts):
    opts = dict(opts)
    if name == "office":
        overrides = {k: opts.pop(k) for k in ("communication",) if k in opts}
        scenario = SearchModel(load_scenario("office", **overrides)) if overrides else office_model
    else:
        scenario = name
    cycles = 100 if name == "office" else 300

    def par():
        return object_search_v1.parallel_env(scenario, **opts)

    def aec():
        return object_search_v1.env(scenario, **opts)

    with warnings.catch_warnings():
        # api_test recommends Box/Discrete spaces; Dict observations are deliberate here
        warnings.filterwarnings("ignore", message=".*probably should be.*")
        pzt.parallel_api_test(par(), num_cycles=cycles)
        pzt.parallel_seed_test(par, num_cycles=cycles)
        pzt.api_test(aec(), num_cycles=cycles)
        pzt.seed_test(aec, num_cycles=cycles)
        pzt.state_test(aec(), par(), num_cycles=10)


def test_multi_step_determinism_under_a_seed():
    """PettingZoo's parallel_seed_test compares one step only: compare whole episodes."""
    for opts in ({}, {"communication": LOSSY}):
        a = run(object_search_v1.parallel_env("tiny", **opts), seed=7)
        b = run(object_search_v1.parallel_env("tiny", **opts), seed=7)
        assert len(a) == len(b) > 5
        for x, y in zip(a, b, strict=True):
            assert _equal(x, y)
        c = run(object_search_v1.parallel_env("tiny", **opts), seed=8)
        assert not all(_equal(x, y) for x, y in zip(a, c, strict=False))


def _equal(x, y) -> bool:
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_equal(x[k], y[k]) for k in x)
    if isinstance(x, tuple | list):
        return len(x) == len(y) and all(_equal(u, v) for u, v in zip(x, y, strict=True))
    if isinstance(x, np.ndarray):
        return np.array_equal(x, y)
    return x == y


def test_registered_and_documented():
    env = pettingzoo.make("parallel", ENV_IDS["v1"], scenario="tiny")
    assert env.metadata["name"] == "object_search_v1"
    aec = pettingzoo.make("aec", ENV_IDS["v1"], scenario="tiny")
    aec.reset(seed=0)
    assert aec.agent_selection == "searcher_0"
    cls = object_search_v1.ObjectSearchV1Env
    section = cls.__doc__.split("## Arguments")[1].split("##")[0]
    documented = re.findall(r"^\s*- ``(\*\*)?(\w+)``", section, flags=re.M)
    documented = [("**" if stars else "") + name for stars, name in documented]
    params = inspect.signature(cls.__init__).parameters.values()
    accepted = [("**" if p.kind is p.VAR_KEYWORD else "") + p.name for p in params][1:]
    assert documented == accepted
    assert "v1:" in cls.__doc__.split("## Version history")[1]


# -- event order and knowledge --------------------------------------------------------------


def drive_search(search, rng, steps=10_000, policy=None):
    """Random valid decisions; after each, check the event-order invariants."""
    nb = search.model.region.neighbours
    L = search.model.detection.n_looks
    decisions = []
    for _ in range(steps):
        i = search.due
        if i is None:
            break
        t = float(search.clocks[i])
        idle = [j for j in range(search.model.m) if search.live[j] and not search.busy[j]]
        # the decider has the earliest clock of the idle live agents (ties: lowest index)
        assert i == min(idle, key=lambda j: (search.clocks[j], j))
        busy_ends = [search.clocks[j] for j in range(search.model.m) if search.busy[j]]
        assert all(t <= e for e in busy_ends)
        assert not decisions or t >= decisions[-1][1] - 1e-12
        moves = np.flatnonzero(nb[search.states[i].viewpoint] >= 0)
        move, look = (int(rng.choice(moves)), int(rng.integers(L))) if policy is None else policy()
        out = search.decide(move, look, rng)
        decisions.append((i, t, out))
    return decisions


@pytest.mark.parametrize("comm", [CommunicationSpec(), CommunicationSpec(**LOSSY)])
def test_no_future_information_and_nothing_counts_after_detection(office_model, comm):
    search = EventSearch(office_model, communication=comm)
    rng = np.random.default_rng(0)
    found = 0
    for _ in range(40):
        search.reset(rng)
        drive_search(search, rng)
        assert search.future_decisions == 0
        ends = [end for end, _, _ in search.log]
        assert ends == sorted(ends)
        if search.found_by is not None:
            found += 1
            assert max(ends) == search.found_time  # the detecting look is the last to count
            assert search.curve[-1][0] == search.found_time
        assert search.messages_sent == (
            search.messages_delivered + search.messages_dropped + search.messages_unsent
        )
    assert 5 < found < 40


def test_knowledge_is_exactly_the_delivered_messages(office_model):
    """With a delay, an agent deciding at t knows EV(f) of exactly the teammates' operations
    whose intention (or failure) message was sent by t - delay, and nothing else."""
    delay = 2.0
    search = EventSearch(office_model, communication=CommunicationSpec(delay=delay))
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(10):
        search.reset(rng)
        ops = []  # (agent, vp, look, start, end)
        nb = office_model.region.neighbours
        while search.due is not None:
            i, t = search.due, float(search.clocks[search.due])
            expected = np.zeros(office_model.n, dtype=np.int64)
            for j, vp, look, start, _ in ops:
                if j != i and start + delay <= t:
                    expected[office_model.detection.table(vp).effective_volume(look)] += 1
            np.testing.assert_array_equal(search.exam.others(i), expected)
            checked += 1
            moves = np.flatnonzero(nb[search.states[i].viewpoint] >= 0)
            out = search.decide(int(rng.choice(moves)), int(rng.integers(144)), rng)
            d = out.decision
            if d.executed:
                ops.append((i, d.viewpoint, d.look, d.start, d.end))
    assert checked > 200


def test_total_loss_delivers_nothing_and_shared_knowledge_agrees(office_model):
    rng = np.random.default_rng(2)
    search = EventSearch(office_model, communication=CommunicationSpec(loss=1.0))
    search.reset(rng)
    drive_search(search, rng)
    assert search.messages_delivered == 0 and search.messages_dropped == search.messages_sent > 0
    for i in range(office_model.m):
        assert not search.exam.others(i).any()
        np.testing.assert_array_equal(search.known_viewpoints(i), search.episode.starts)
    # the shared representation of a perfect channel gives the same episodes as per-receiver
    # copies: same decisions, same knowledge at each decision
    a = EventSearch(office_model)
    b = EventSearch(office_model, shared=False)
    for seed in range(5):
        ra, rb = np.random.default_rng(seed), np.random.default_rng(seed)
        a.reset(ra)
        b.reset(rb)
        while a.due is not None:
            assert a.due == b.due
            i = a.due
            np.testing.assert_array_equal(a.exam.others(i), b.exam.others(i))
            np.testing.assert_array_equal(a.allowed_actions(i), b.allowed_actions(i))
            mates = [j for j in range(office_model.m) if j != i]
            assert [a.known_viewpoints(i)[j] for j in mates] == [
                b.known_viewpoints(i)[j] for j in mates
            ]
            move, look = 0, int(ra.integers(144))
            rb.integers(144)
            oa, ob = a.decide(move, look, ra), b.decide(move, look, rb)
            assert oa.decision == ob.decision and oa.completions == ob.completions
        assert b.due is None and a.messages_delivered == b.messages_delivered


def test_range_limits_delivery(office_model):
    rng = np.random.default_rng(3)
    far = EventSearch(office_model, communication=CommunicationSpec(range=0.0))
    far.reset(rng)
    drive_search(far, rng)
    # only agents standing on the very same viewpoint hear each other
    assert far.messages_delivered < far.messages_sent


def test_communication_config_is_validated():
    scenario = load_scenario("tiny", communication={"delay": 0.5, "range": None, "loss": 0.25})
    assert scenario.communication == CommunicationSpec(0.5, None, 0.25)
    for bad, key in (
        ({"loss": 1.5}, "communication.loss"),
        ({"delay": -1}, "communication.delay"),
        ({"range": "far"}, "communication.range"),
        ({"lag": 1}, "communication.lag"),
    ):
        with pytest.raises(ScenarioError, match=re.escape(key)):
            load_scenario("tiny", communication=bad)
    with pytest.raises(ScenarioError, match="repeat_looks"):
        load_scenario("tiny", repeat_looks="sometimes")
    with pytest.raises(ValueError, match="need object_search_v1"):
        object_search_v0.parallel_env("tiny", communication={"loss": 0.5})


# -- repeats --------------------------------------------------------------------------------


def _until_done(search, agent, rng, out):
    """Let the others decide (look 1) until ``agent``'s running operation completes; returns
    its Completion, or None if a teammate ends the search first."""
    while True:
        mine = [c for c in out.completions if c.agent == agent]
        if mine:
            return mine[0]
        if search.due is None:
            return None
        out = search.decide(0, 1, rng)


def _repeat_trials(search, target, rng_seeds):
    """Agent 0 takes look 0 twice in a row (the second an exact repeat); yields the second
    completion and agent 0's belief before it, for every episode the first look missed."""
    for seed in rng_seeds:
        rng = np.random.default_rng(seed)
        search.reset(rng, target=target)
        first = _until_done(search, 0, rng, search.decide(0, 0, rng))
        if first is None or first.detected or search.due != 0:
            continue
        known = search.allowed_actions(0)[0, 0] == 0
        belief = search.beliefs[0].probabilities()
        second = _until_done(search, 0, rng, search.decide(0, 0, rng))
        if second is not None:
            yield second, known, belief, search.beliefs[0].probabilities()


def test_an_exact_repeat_carries_no_information():
    model = SearchModel(load_scenario("tiny"))
    search = EventSearch(model)
    search.reset(np.random.default_rng(0))
    idx, val = model.detection.table(search.states[0].viewpoint).row(0)
    target = int(idx[np.argmax(val)])  # the cell look 0 sees best (b = 0.8 here)
    trials = list(_repeat_trials(search, target, range(300)))
    assert len(trials) > 20
    for second, known, before, after in trials:
        assert known  # masked in the action mask: the agent knows its own look
        assert second.repeat and second.q == 0.0 and not second.detected
        np.testing.assert_array_equal(after, before)  # no Bayes update
    # as independent trials the same repeats find the target about b = 0.8 of the time
    independent = EventSearch(model, repeat_looks="independent")
    found = [t[0].detected for t in _repeat_trials(independent, target, range(300))]
    assert len(found) > 20 and np.mean(found) > 0.5


# -- rewards and the objective --------------------------------------------------------------


class OpenLoop:
    """A fixed plan per agent (no observation read): every episode follows the same plan
    until the detection, so the area under the plan's true P[F](t) on its failure path,
    (1 / K) int_0^K P[F](t) dt = sum_k dP_k (1 - t_k / K), is its exact J."""

    def __init__(self, env, seed=0):
        rng = np.random.default_rng(seed)
        self.plans = {a: rng.permutation(env.model.detection.n_looks) for a in env.possible_agents}
        self.turn = dict.fromkeys(env.possible_agents, 0)

    def act(self, agent):
        look = int(self.plans[agent][self.turn[agent] % len(self.plans[agent])])
        self.turn[agent] += 1
        return look  # move 0: stay, so the Discrete index is the look


def test_expected_reward_has_expectation_j():
    """Monte Carlo: the mean sampled objective 1 - min(T, K) / K of an open-loop plan and the
    mean return of the expected reward both match the plan's exact J."""
    env = object_search_v1.parallel_env("tiny", reward="expected")
    sparse = object_search_v1.parallel_env("tiny", reward="sparse")

    def episode(e, seed, options=None):
        policy = OpenLoop(e)
        e.reset(seed=seed, options=options)
        total = 0.0
        while e.agents:
            a = e.deciding[0]
            _, rew, _, _, _ = e.step({a: policy.act(a)})
            total += rew[a]
        return total

    # the failure path (target outside): tiny's starts are fixed, so it is every episode's
    full = episode(env, 0, {"target": env.model.n})
    assert env.search.expected_score() == pytest.approx(full, abs=1e-12)
    exact = env.search.true_detection()[1]
    episode(env, 1, {"target": env.model.n})
    assert env.search.true_detection()[1] == exact
    seeds = range(2000)
    scores = np.array([episode(sparse, s) for s in seeds])
    expected_returns = np.array([episode(env, s) for s in seeds])
    se = scores.std(ddof=1) / math.sqrt(scores.size)
    # stated tolerance: 3 standard errors of the Monte Carlo mean (se ~ 0.008 here)
    assert abs(scores.mean() - exact) < 3 * se, (scores.mean(), exact, se)
    # the expected reward's return has the same mean with a far smaller spread
    se_expected = expected_returns.std(ddof=1) / math.sqrt(expected_returns.size)
    assert abs(expected_returns.mean() - exact) < 3 * se_expected
    assert expected_returns.std() < 0.5 * scores.std()
    assert 0.05 < exact < 0.9  # a plan that finds the target sometimes, not always


def test_expected_reward_matches_the_score_for_a_closed_loop_policy():
    """For greedy (its plan depends on what it sees) J is not one number, but the expected
    return and the sampled score are both unbiased for it: paired, they agree."""
    env = object_search_v1.parallel_env("tiny")
    records, _ = evaluate(lambda **kw: env, {"greedy": POLICIES["greedy"]}, 600, seed=50)
    rows = records["greedy"]
    diff = np.array([r.expected - r.score for r in rows])
    se = diff.std(ddof=1) / math.sqrt(diff.size)
    assert abs(diff.mean()) < 3 * se + 1e-3, (diff.mean(), se)
    # and the env's per-step rewards add up to the episode's expected score
    obs, _ = env.reset(seed=1)
    policy = GreedyPolicy(env)
    total = 0.0
    start = True
    while env.agents:
        acts, _ = policy.predict({a: obs[a] for a in env.deciding}, episode_start=start)
        start = False
        obs, rew, _, _, _ = env.step(acts)
        total += next(iter(rew.values()))
    assert total == pytest.approx(env.search.expected_score(), abs=1e-12)
    assert total == pytest.approx(env.search.expected_return, abs=1e-12)


def test_aec_accumulates_rewards_between_turns_and_reports_elapsed():
    env = object_search_v1.env("tiny")
    env.reset(seed=3)
    raw = env.unwrapped
    seen = {a: 0.0 for a in raw.possible_agents}
    for agent in env.agent_iter(max_iter=400):
        obs, cum, term, trunc, info = env.last()
        if term or trunc:
            env.step(None)
            continue
        assert info["due"] and obs["vector"][-1] == 1.0
        assert raw.search.due == raw.possible_agents.index(agent)
        if seen[agent]:
            assert info["elapsed"] > 0.0
        seen[agent] += 1
        env.step(int(np.flatnonzero(obs["action_mask"])[0]))
    assert all(v > 0 for v in seen.values())


def test_busy_agents_are_marked_and_their_actions_ignored():
    env = object_search_v1.parallel_env("tiny")
    obs, infos = env.reset(seed=0)
    assert env.deciding == ["searcher_0"]
    assert obs["searcher_1"]["vector"][-1] == 0.0 and obs["searcher_0"]["vector"][-1] == 1.0
    assert obs["searcher_1"]["action_mask"].sum() == 1 and obs["searcher_1"]["action_mask"][0]
    # a busy agent's action, even an invalid one, is ignored; the due agent's is required
    a = int(np.flatnonzero(obs["searcher_0"]["action_mask"])[0])
    out = env.step({"searcher_0": a, "searcher_1": 10**9})
    assert out[4]["searcher_0"]["executed"]
    with pytest.raises(ValueError, match="missing action for searcher_1"):
        env.step({"searcher_0": 0})
    with pytest.raises(ValueError, match="must lie in"):
        env.step({"searcher_1": -1})


@pytest.mark.parametrize("kwargs", [{}, {"map_view": "2d", "action_features": True}])
def test_reset_observations_of_waiting_agents_are_their_own(kwargs):
    """At reset the waiting agents' observations are built from the due agent's maps (every
    agent holds the common prior): they must equal a fresh build of each agent's own."""
    env = object_search_v1.parallel_env("office", finished="leave", **kwargs)
    obs, _ = env.reset(seed=3)
    for i, agent in enumerate(env.possible_agents[1:], start=1):
        fresh = env._observe(i)
        assert set(obs[agent]) == set(fresh)
        for key in fresh:
            if key == "action_mask":
                assert obs[agent][key].sum() == 1 and obs[agent][key][0] == 1
                continue
            want = fresh[key].copy()
            if key == "vector":
                want[-1] = 0.0
            np.testing.assert_array_equal(obs[agent][key], want, err_msg=key)
        assert obs[agent]["belief"] is not obs["searcher_0"]["belief"]  # copies, not shared


def test_paper_without_messages_is_independent_within_ci():
    """With every message lost, the paper's team has no ES, E_s and only the start
    positions for D: it must do as well as agents that ignore their teammates."""
    make = lambda **kw: object_search_v1.parallel_env(  # noqa: E731
        "tiny", communication={"loss": 1.0}, **kw
    )
    policies = {name: POLICIES[name] for name in ("paper", "greedy", "independent")}
    records, _ = evaluate(make, policies, 300, seed=9)
    mean, lo, hi = paired_differences(records, "independent")["paper"]["expected"]
    assert lo <= 0.0 <= hi, (mean, lo, hi)
    # greedy hears nothing either: it plays exactly independent's episodes
    same = [(r.success, r.expected) for r in records["greedy"]]
    assert same == [(r.success, r.expected) for r in records["independent"]]


def test_channel_draws_do_not_shift_the_episode():
    """Losses draw from their own stream: a team that ignores messages plays exactly the
    same episodes whatever the loss, so comparisons across channels are paired."""
    rows = {}
    for loss in (0.0, 0.5):
        env = lambda loss=loss, **kw: object_search_v1.parallel_env(  # noqa: E731
            "office", communication={"loss": loss}, **kw
        )
        records, _ = evaluate(env, {"independent": POLICIES["independent"]}, 3, seed=0)
        rows[loss] = [(r.success, r.time_to_detection, r.expected) for r in records["independent"]]
    assert rows[0.0] == rows[0.5]


def test_exact_j_agrees_with_the_monte_carlo_score():
    """evaluate's J (exact): the failure path's area under the true P[F](t), per episode.
    Its mean must match the sampled 1 - min(T, K) / K of the same episodes (stated
    tolerance: 3 standard errors of the paired difference) with a much narrower CI."""
    env = object_search_v1.parallel_env("tiny")
    records, _ = evaluate(lambda **kw: env, {"greedy": POLICIES["greedy"]}, 600, seed=70)
    rows = records["greedy"]
    j = np.array([r.j for r in rows])
    score = np.array([r.score for r in rows])
    diff = j - score
    se = diff.std(ddof=1) / math.sqrt(diff.size)
    assert abs(diff.mean()) < 3 * se, (j.mean(), score.mean(), se)
    assert j.std() < 0.5 * score.std()
    # off tiny's fixed starts and true priors the plan varies: office's J differs by episode
    office = evaluate(
        lambda **kw: object_search_v1.parallel_env("office", **kw),
        {"greedy": POLICIES["greedy"]},
        3,
        seed=0,
    )[0]["greedy"]
    assert len({round(r.j, 9) for r in office}) == 3 and all(0 < r.j < 1 for r in office)


def _certain_detection_scenario(tmp_path):
    """tiny with b = 1 wherever the camera sees and no mass outside: looks that detect
    with certainty, and a budget long enough to run out of fresh operations."""
    from pathlib import Path

    import yaml

    tiny = (
        Path(__file__).resolve().parents[1]
        / "src"
        / "cosearch"
        / "configs"
        / "scenarios"
        / "tiny.yaml"
    )
    data = yaml.safe_load(tiny.read_text())
    axes = {
        "theta": np.linspace(-0.6, 0.6, 7),
        "delta": np.linspace(-0.4, 0.4, 5),
        "l": np.linspace(0.0, 4.0, 8),
    }
    np.savez(tmp_path / "ones.npz", **axes, b0=np.ones((7, 5, 8)))
    data["recognizers"][0]["detection"] = {"kind": "table", "file": "ones.npz"}
    data["target"]["p_out"] = 0.0
    data["agents"]["priors"]["p_out"] = 0.0
    data["budget"] = 300.0
    path = tmp_path / "ones.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_certain_detections_and_exhausted_operations_never_crash(tmp_path):
    """b0 = 1, p_out = 0: the detecting look would empty the team belief (it takes no
    Bayes update), and late in an episode every reachable operation is a known repeat (the
    mask then allows the valid moves' looks: the agent must still act)."""
    env = object_search_v1.parallel_env(_certain_detection_scenario(tmp_path))
    rng = np.random.default_rng(0)
    found = exhausted = 0
    for ep in range(200):
        obs, _ = env.reset(seed=ep)
        while env.agents:
            (agent,) = env.deciding
            i = env.possible_agents.index(agent)
            mask = obs[agent]["action_mask"]
            assert mask.any()
            exhausted += bool(env.search.known_repeats(i).sum() == mask.sum())
            obs, _, term, _, infos = env.step({agent: int(rng.choice(np.flatnonzero(mask)))})
            assert np.isfinite(infos[agent]["p_detect"])
        found += env.search.found_by is not None
        if env.search.found_by is not None:
            assert infos[agent]["p_detect"] <= 1.0
    assert found >= 180 and exhausted > 0, (found, exhausted)
    # (exact=False: with p_out = 0 the failure path behind exact J is itself impossible)
    records, _ = evaluate(lambda **kw: env, {"greedy": POLICIES["greedy"]}, 50, 1, exact=False)
    assert sum(r.success for r in records["greedy"]) >= 45


def test_v0_certain_detections_never_crash(tmp_path):
    """The same scenario on the lockstep v0: the detecting look is checked before the team
    belief takes it, so P[F] reaches exactly 1 and the area takes the look's whole mass."""
    env = object_search_v0.parallel_env(_certain_detection_scenario(tmp_path))
    rng = np.random.default_rng(0)
    found = certain = 0
    for ep in range(200):
        obs, _ = env.reset(seed=ep)
        ret = 0.0
        while env.agents:
            actions = {
                a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents
            }
            obs, rewards, _, _, infos = env.step(actions)
            ret += next(iter(rewards.values()))  # shared by the live agents
            for info in infos.values():
                assert np.isfinite(info["p_detect"]) and 0.0 <= info["p_detect"] <= 1.0
            assert np.isfinite(env.state()).all()
        found += env.search.found_by is not None
        certain += env.search.team_detection_probability == 1.0
        # the anytime return is the normalised area under the P[F] curve
        assert ret == pytest.approx(env.search.area, abs=1e-12)
        assert 0.0 <= env.search.area <= 1.0
    assert found >= 150 and certain > 0, (found, certain)


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_vector_layout_names_what_the_env_writes(version):
    from cosearch.envs import env_module

    env = env_module(version).parallel_env("tiny")
    obs, _ = env.reset(seed=3)
    layout = env.vector_layout
    assert max(s.stop for s in layout.values()) == env.vector_size
    assert ("due" in layout) == (version == "v1")
    s = env.search
    for i, agent in enumerate(env.possible_agents):
        vec = obs[agent]["vector"]
        state = s.states[i]
        xy = env.viewpoint_xy[state.viewpoint]
        np.testing.assert_array_equal(vec[layout["x"]], xy[:1])
        np.testing.assert_array_equal(vec[layout["y"]], xy[1:])
        cs = np.concatenate([vec[layout["cos_pan"]], vec[layout["sin_pan"]]])
        np.testing.assert_array_equal(cs, env.pan_codes[state.pan])
        assert vec[layout["tilt"]][0] == env.tilt_codes[state.tilt]
        assert vec[layout["zoom"]][0] == env.zoom_codes[state.zoom]
        assert vec[layout["budget_left"]][0] == pytest.approx(1.0)  # nothing spent at reset
        mates = [j for j in range(env.model.m) if j != i]
        expected = env.viewpoint_xy[[s.states[j].viewpoint for j in mates]].ravel()
        np.testing.assert_array_equal(vec[layout["mates"]], expected)


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_decode_observation_gives_back_what_the_agent_knows(version, office_model):
    """decode_observation inverts every field of every agent's observation on office: the
    pose, the belief (to float32 precision), the examined counts E exactly, the budget left,
    the teammates' broadcast viewpoints and the mask (v1: of the agent deciding; a busy
    agent's observation is that of its last decision)."""
    from cosearch.envs import env_module

    env = env_module(version).parallel_env(office_model)
    s, rng = env.search, np.random.default_rng(0)
    decoded, most, seed = 0, 0, 11
    while decoded < 400:
        if not env.agents:
            obs, infos = env.reset(seed=seed)
            seed += 1
        for a in env.deciding if version == "v1" else env.agents:
            i = env.possible_agents.index(a)
            d = env.decode_observation(obs[a])
            assert d.state == s.states[i]
            np.testing.assert_allclose(d.belief, s.beliefs[i].probabilities(), atol=1e-6)
            np.testing.assert_array_equal(d.examined, s.exam.others(i))
            np.testing.assert_array_equal(d.mates, s.mate_viewpoints(i))
            assert d.budget_left == pytest.approx(s.budget - s.clocks[i], abs=1e-4)
            mask = obs[a].get("action_mask", infos[a].get("action_mask"))
            np.testing.assert_array_equal(d.allowed.ravel(), mask.astype(bool))
            decoded += 1
            most = max(most, int(d.examined.max()))
        last = obs[a]
        obs, _, _, _, infos = env.step(random_actions(env, obs, infos, rng))
    assert most > 1  # counts above one were decoded, not just 0 / 1
    # issue 31 #13: what this env could not have written is named, not decoded
    vec, belief = last["vector"], last["belief"]
    for bad, match in (
        (dict(last, vector=np.full(env.vector_size, 2.0, np.float32)), r"'vector' must lie in"),
        (dict(last, vector=vec[:-1]), rf"'vector' must have shape \({env.vector_size},\)"),
        (dict(last, belief=np.full_like(belief, np.nan)), "'belief' holds non-finite values"),
        (dict(last, belief=belief[0]), "'belief' must have shape"),
        (dict(last, examined=-last["examined"] - 1), "'examined' must lie in"),
        ({k: v for k, v in last.items() if k != "belief"}, "has no 'belief'"),
        (dict(last, belief=np.zeros_like(belief), vector=np.where(
            np.arange(vec.size) == env.vector_layout["p_out"].start, 0.0, vec)),
         "holds no probability mass"),
        ([1, 2], "must be a dict of arrays, got list"),
    ):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            env.decode_observation(bad)
    off = vec.copy()
    off[env.vector_layout["x"]] = 0.123  # within the bounds, at no viewpoint
    with pytest.raises(ValueError, match="is not a viewpoint"):
        env.decode_observation(dict(last, vector=off))
    flat = env_module(version).parallel_env("tiny", map_view="2d")
    obs, _ = flat.reset(seed=0)
    with pytest.raises(ValueError, match="map_view='3d'"):
        flat.decode_observation(obs[flat.agents[0]])


def test_a_heterogeneous_team_moves_at_its_own_speeds():
    """With agents.speeds every operation of agent i takes agent i's t(f) (its travel at its
    speed), the env's action values use it, and greedy's times agree with the env's for
    every action of every agent."""
    speeds = [0.25, 2.0]
    env = object_search_v1.parallel_env("tiny", agents={"count": 2, "speeds": speeds})
    model, s = env.model, env.search
    assert [c.speed for c in model.costs] == speeds
    greedy = GreedyPolicy(env)
    obs, infos = env.reset(seed=3)
    rng = np.random.default_rng(0)
    moved = [0, 0]
    while env.agents:
        i = s.due
        name = env.possible_agents[i]
        state, clock = s.states[i], float(s.clocks[i])
        values = s.action_values(i)
        view = greedy.tools.view(obs[name], name)
        for move, dest in enumerate(model.region.neighbours[state.viewpoint]):
            if dest >= 0:
                times, _ = greedy.feasible(view, int(dest))
                np.testing.assert_allclose(times, values.time[move], rtol=1e-12)
        action = random_actions(env, obs, infos, rng)[name]
        move, look = env.parse_action(name, action)
        obs, _, _, _, infos = env.step({name: action})
        if s.found_by is None and s.states[i] is not state and s.clocks[i] > clock:
            dest = s.states[i].viewpoint
            moved[i] += dest != state.viewpoint
            t = model.costs[i].action_time(state, dest, look)
            assert s.clocks[i] - clock == pytest.approx(t)
            other = model.costs[1 - i].action_time(state, dest, look)
            assert (other != pytest.approx(t)) == (dest != state.viewpoint)
    assert min(moved) > 0  # both agents travelled at least once


def test_fusion_off_starts_each_agent_from_its_own_prior():
    """fusion_weights="own" (the control of the common prior): agent k's belief at reset is
    its own prior p(a_k, c), the team's stays the uniform fusion; every belief stays a
    distribution while the agents search; the compiled engine refuses it by name."""
    from cosearch.envs.vector import ObjectSearchVectorEnv

    env = object_search_v1.parallel_env("office_mixed", fusion_weights="own")
    env.reset(seed=3)
    s = env.search
    priors = s.episode.priors
    assert not np.allclose(priors[0], priors[3])  # reliabilities 1.0 and 0.0
    for k in range(s.model.m):
        np.testing.assert_allclose(s.beliefs[k].probabilities(), priors[k], atol=1e-12)
    np.testing.assert_allclose(s.p0, priors.mean(axis=0), atol=1e-12)
    policy = POLICIES["greedy"](env)
    obs, _ = env.reset(seed=3)
    for _ in range(40):
        if not env.agents:
            break
        actions, _ = policy.predict({a: obs[a] for a in env.agents})
        obs, *_ = env.step(actions)
    for b in env.search.beliefs:
        p = b.probabilities()
        assert np.all(p >= 0) and p.sum() == pytest.approx(1.0)
    assert not np.allclose(
        env.search.beliefs[0].probabilities(), env.search.beliefs[3].probabilities()
    )
    with pytest.raises(
        ValueError, match="fusion_weights must be m weights, None or 'own', got 'mine'"
    ):
        object_search_v1.parallel_env("office_mixed", fusion_weights="mine")
    with pytest.raises(ValueError, match="does not cover this configuration: fusion_weights 'own'"):
        ObjectSearchVectorEnv(2, "tiny", engine="compiled", fusion_weights="own")


@pytest.mark.parametrize("reward", ["expected", "sparse"])
def test_decision_credit_gives_each_completion_to_its_agent(reward):
    """reward_credit="decision": the rewards summed over agents equal the team reward of
    every step (so an episode's sum over agents is its team return, not m times it), and
    only agents whose operation completed in the step receive any."""
    team = object_search_v1.parallel_env("office", reward=reward, finished="leave")
    own = object_search_v1.parallel_env(
        "office", reward=reward, reward_credit="decision", finished="leave"
    )
    rng = np.random.default_rng(0)
    credited = 0
    for seed in range(4):
        obs_t, _ = team.reset(seed=seed)
        obs_o, _ = own.reset(seed=seed)
        total_t = total_o = 0.0
        while team.agents:
            a = team.deciding[0]
            act = {a: int(rng.choice(np.flatnonzero(obs_t[a]["action_mask"])))}
            obs_t, r_t, *_ = team.step(act)
            obs_o, r_o, *_ = own.step(act)
            assert set(r_o) <= set(r_t)
            step_team = next(iter(r_t.values()), 0.0)
            assert sum(r_o.values()) == pytest.approx(step_team, abs=1e-12)
            done_by = {own.possible_agents[c.agent] for c in own.search._completed}
            assert all(v == 0.0 for k, v in r_o.items() if k not in done_by)
            credited += sum(1 for k, v in r_o.items() if v > 0.0)
            total_t += step_team
            total_o += sum(r_o.values())
        assert total_o == pytest.approx(total_t, abs=1e-12)
        assert own.agents == []
    assert credited > 0
    with pytest.raises(ValueError, match="reward_credit must be one of"):
        object_search_v1.parallel_env("tiny", reward_credit="agent")
    with pytest.raises(ValueError, match="reward_credit 'decision' needs reward"):
        object_search_v1.parallel_env("tiny", reward="p_detect", reward_credit="decision")


def test_masked_actions_can_raise():
    env = object_search_v1.parallel_env("tiny", masked_actions="raise")
    obs, _ = env.reset(seed=0)
    a = env.deciding[0]
    excluded = int(np.flatnonzero(obs[a]["action_mask"] == 0)[0])
    with pytest.raises(ValueError, match=f"action {excluded} of {a} is excluded by its"):
        env.step({a: excluded})
    obs, *_ = env.step({a: int(np.flatnonzero(obs[a]["action_mask"])[0])})  # state unchanged
    lax = object_search_v1.parallel_env("tiny")
    obs, _ = lax.reset(seed=0)
    _, _, _, _, infos = lax.step({a: excluded})
    assert infos[a]["masked_action"]
    with pytest.raises(ValueError, match="masked_actions must be one of"):
        object_search_v1.parallel_env("tiny", masked_actions="warn")
