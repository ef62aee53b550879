"""Our PettingZoo -> SB3 path, checked on each point where SuperSuit 3.11.0 goes wrong."""

import numpy as np
import pytest

from cosearch import SearchModel, load_scenario
from cosearch.agents.sb3_env import DecisionVecEnv, SharedParameterVecEnv
from cosearch.envs import object_search_v0, object_search_v1


def make(name="tiny", **kw):
    return lambda: object_search_v0.parallel_env(name, **kw)


def test_copies_differ_after_seeding():
    venv = SharedParameterVecEnv(make("office"), n_copies=3, seed=5)
    obs = venv.reset()
    m = venv.m
    # first slots of copies 0, 1, 2: different draws (priors, starts), not one shared RNG
    for a, b in ((0, m), (m, 2 * m)):
        assert not np.array_equal(obs["belief"][a], obs["belief"][b])
    targets = [env.search.target for env in venv.envs]
    assert len(set(targets)) == 3
    again = SharedParameterVecEnv(make("office"), n_copies=3, seed=5).reset()
    np.testing.assert_array_equal(again["belief"], obs["belief"])  # and reproducible


def test_truncation_is_flagged_for_bootstrapping():
    venv = SharedParameterVecEnv(make(), n_copies=1, seed=0)
    venv.set_options({"target": venv.envs[0].model.n})  # outside: episodes end by budget
    venv.reset()
    for _ in range(200):
        _, _, dones, infos = venv.step(np.zeros(venv.num_envs, dtype=np.int64))
        real = [i for i, d in zip(infos, dones, strict=True) if d and "episode" in i]
        if real:
            assert all(i["TimeLimit.truncated"] for i in real)
            assert all("terminal_observation" in i for i in real)
            return
    pytest.fail("no episode ended")


def test_termination_is_not_flagged_truncated():
    venv = SharedParameterVecEnv(make(reward="sparse"), n_copies=1, seed=0)
    env = venv.envs[0]
    env.reset(seed=0)
    idx, val = env.model.detection.table(env.search.states[0].viewpoint).row(0)
    venv.set_options({"target": int(idx[np.argmax(val)])})
    venv.reset()
    for _ in range(200):
        _, rew, dones, infos = venv.step(np.zeros(venv.num_envs, dtype=np.int64))
        if dones.any():
            assert dones.all() and all(not i["TimeLimit.truncated"] for i in infos)
            assert all(i["is_success"] for i in infos) and np.all(rew == 1.0)
            return
    pytest.fail("target never detected")


def test_done_comes_at_the_agents_last_real_step():
    seed = 3
    venv = SharedParameterVecEnv(make(), n_copies=1, seed=seed)
    direct = object_search_v0.parallel_env("tiny")
    venv.set_options({"target": direct.model.n})
    venv.reset()
    direct.reset(seed=seed, options={"target": direct.model.n})
    rng = np.random.default_rng(0)
    for _ in range(200):
        actions = rng.integers(0, 4, size=venv.num_envs)  # stay, pans 0..3
        expected = {a: int(actions[j]) for j, a in enumerate(direct.possible_agents)}
        expected = {a: v for a, v in expected.items() if a in direct.agents}
        _, _, term, trunc, _ = direct.step(expected)
        _, _, dones, infos = venv.step(actions)
        for j, a in enumerate(direct.possible_agents):
            if a in term:
                assert dones[j] == (term[a] or trunc[a])
                assert ("episode" in infos[j]) == dones[j]
        if not direct.agents:
            break
    else:
        pytest.fail("episode did not end")


def test_waiting_slot_gets_zero_obs_then_goes_on_without_a_done():
    model = SearchModel(load_scenario("tiny"))
    venv = SharedParameterVecEnv(lambda: object_search_v0.parallel_env(model), n_copies=1, seed=0)
    venv.set_options({"target": model.n})
    venv.reset()
    # searcher_0 takes a slow look (zoom change, pan 180 deg), searcher_1 the quickest: 0
    # runs out of budget first and waits while 1 goes on
    slow = venv.envs[0].encode_action(0, 2, 1, 1, 0)
    actions = np.array([slow, 0])
    state, waited = "running", 0
    for _ in range(200):
        obs, rew, dones, infos = venv.step(actions)
        if state == "running" and dones[0] and not dones[1]:
            assert "episode" in infos[0]  # slot 0's real episode ends here
            state = "waiting"
        elif state == "waiting" and not dones[1]:
            assert not dones[0] and not obs["belief"][0].any() and rew[0] == 0.0
            assert infos[0] == {} and np.flatnonzero(venv.action_masks()[0]).tolist() == [0]
            waited += 1
        elif state == "waiting" and dones[1]:
            assert "episode" in infos[1]  # the copy's episode ended
            assert not dones[0] and infos[0] == {}  # no second done for slot 0
            assert obs["belief"][0].any()  # both slots start the next episode
            assert venv.action_masks()[0].sum() > 1
            assert waited > 0
            return
    pytest.fail(f"never saw a slot wait and go on (state {state})")


def test_vec_monitor_and_evaluate_policy_count_each_agent_episode_once():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor

    # a 12 s budget: agents often run out of it one at a time
    inner = SharedParameterVecEnv(make(budget=12.0), 1, seed=0)
    venv = VecMonitor(inner)
    env, m = inner.envs[0], inner.m
    resets = []
    reset = env.reset
    env.reset = lambda **kw: resets.append(1) or reset(**kw)
    rng = np.random.default_rng(0)

    class Random:  # valid random actions: agents finish at different times
        def predict(self, obs, state=None, episode_start=None, deterministic=False):
            return np.array([rng.choice(np.flatnonzero(k)) for k in inner.action_masks()]), None

    venv.reset()
    resets.clear()
    waiting_steps = 0
    while len(resets) < 10:  # ten team episodes, stopped right after the tenth
        venv.step(Random().predict(None)[0])
        waiting_steps += int(inner._waiting.any())
    assert waiting_steps >= 5  # agents did wait
    assert venv.episode_count == m * 10  # one episode per agent per team episode
    rewards, lengths = evaluate_policy(
        Random(), venv, n_eval_episodes=20, return_episode_rewards=True
    )
    # a waiting stretch counted as an episode would have return 0
    assert len(rewards) == 20 and min(rewards) > 0 and min(lengths) >= 1


def test_reset_infos_seed_env_method_and_masks():
    venv = SharedParameterVecEnv(make(), n_copies=2)
    assert venv.seed(11) == list(range(11, 11 + venv.num_envs))
    venv.reset()
    assert len(venv.reset_infos) == venv.num_envs
    assert all(isinstance(i, dict) and "p_detect" in i for i in venv.reset_infos)
    masks = np.stack(venv.env_method("action_masks"))
    assert masks.shape == (venv.num_envs, venv.action_space.n) and masks.dtype == bool
    assert venv.env_method("encode_action", 0, 1, 0, 0, 0, indices=[0]) == [4]
    assert venv.has_attr("action_masks")
    md = SharedParameterVecEnv(make(action_encoding="multidiscrete"), n_copies=1, seed=0)
    md.reset()
    assert md.action_masks().shape == (2, int(md.action_space.nvec.sum()))


def test_maskable_ppo_and_ppo_run_on_the_adapter():
    from sb3_contrib import MaskablePPO
    from stable_baselines3 import PPO

    from cosearch.agents.networks import MapFeatures

    kwargs = {"features_extractor_class": MapFeatures, "normalize_images": False}
    for Algo, enc in ((MaskablePPO, "discrete"), (PPO, "multidiscrete")):
        venv = SharedParameterVecEnv(make(action_encoding=enc), n_copies=2, seed=0)
        model = Algo("MultiInputPolicy", venv, n_steps=32, batch_size=32, n_epochs=1,
                     policy_kwargs=kwargs, seed=0)  # fmt: skip
        before = {k: v.clone() for k, v in model.policy.state_dict().items()}
        model.learn(128)
        # 2 copies x 2 agents x 32 steps: one rollout, then one update that moved the weights
        assert model.num_timesteps == 128
        after = model.policy.state_dict()
        assert any(not (before[k] == after[k]).all() for k in before)


# -- object_search_v1: one slot per copy ----------------------------------------------------


def make_v1(name="tiny", **kw):
    return lambda: object_search_v1.parallel_env(name, **kw)


def test_decision_slots_follow_the_due_agent_and_end_with_the_team():
    venv = DecisionVecEnv(make_v1(), n_copies=2, seed=4)
    direct = object_search_v1.parallel_env("tiny")
    obs = venv.reset()
    d_obs, _ = direct.reset(seed=4)
    assert venv.num_envs == 2
    rng = np.random.default_rng(0)
    returns, episodes = 0.0, 0
    for _ in range(400):
        agent = direct.deciding[0]
        np.testing.assert_array_equal(obs["vector"][0], d_obs[agent]["vector"])
        assert obs["vector"][0][-1] == 1.0  # always the due agent's observation
        mask = venv.action_masks()[0]
        np.testing.assert_array_equal(mask, d_obs[agent]["action_mask"].astype(bool))
        a = int(rng.choice(np.flatnonzero(mask)))
        actions = np.array([a, int(np.flatnonzero(venv.action_masks()[1])[0])])
        d_obs, rew, _, _, _ = direct.step({agent: a})
        obs, rewards, dones, infos = venv.step(actions)
        assert rewards[0] == pytest.approx(rew[agent])
        returns += rew[agent]
        if dones[0]:
            assert not direct.agents
            assert infos[0]["episode"]["r"] == pytest.approx(returns)
            assert infos[0]["is_success"] == (direct.search.found_by is not None)
            assert not infos[0]["TimeLimit.truncated"] and "terminal_observation" in infos[0]
            episodes += 1
            returns = 0.0
            break
        assert "episode" not in infos[0]
    assert episodes == 1


def test_decision_vec_env_refuses_v0_and_runs_maskable_ppo():
    from sb3_contrib import MaskablePPO

    from cosearch.agents.networks import MapFeatures

    with pytest.raises(ValueError, match="object_search_v1"):
        DecisionVecEnv(make(), n_copies=1)
    venv = DecisionVecEnv(make_v1(), n_copies=2, seed=0)
    kwargs = {
        "features_extractor_class": MapFeatures,
        "features_extractor_kwargs": {"teammates": 1},
        "normalize_images": False,
    }
    model = MaskablePPO("MultiInputPolicy", venv, n_steps=32, batch_size=32, n_epochs=1,
                        policy_kwargs=kwargs, seed=0)  # fmt: skip
    model.learn(128)
    assert model.num_timesteps == 128  # 2 slots x 64 decisions: one per step and slot
    model = SearchModel(load_scenario("office"))
    office = lambda: object_search_v1.parallel_env(model)  # noqa: E731
    first = DecisionVecEnv(office, n_copies=2, seed=0).reset()
    again = DecisionVecEnv(office, n_copies=2, seed=0).reset()
    np.testing.assert_array_equal(again["belief"], first["belief"])
    assert not np.array_equal(first["belief"][0], first["belief"][1])  # seeds 0 and 1


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_process_vec_env_equals_one_process(version):
    from cosearch.agents.sb3_env import ProcessVecEnv

    if version == "v0":
        adapter, make_env = SharedParameterVecEnv, make(budget=20.0)
    else:
        adapter, make_env = DecisionVecEnv, lambda: object_search_v1.parallel_env("tiny")
    one = adapter(make_env, 3, seed=7)
    two = ProcessVecEnv(adapter, make_env, 3, n_workers=2, seed=7)
    try:
        assert two.num_envs == one.num_envs and two.observation_space == one.observation_space
        for a, b in ((one.reset(), two.reset()),):
            for k in a:
                np.testing.assert_array_equal(a[k], b[k])
        assert two.reset_infos == one.reset_infos
        rng = np.random.default_rng(0)
        dones = 0
        for _ in range(150):
            np.testing.assert_array_equal(one.action_masks(), two.action_masks())
            actions = np.array([rng.choice(np.flatnonzero(m)) for m in one.action_masks()])
            o1, r1, d1, i1 = one.step(actions)
            o2, r2, d2, i2 = two.step(actions)
            for k in o1:
                np.testing.assert_array_equal(o1[k], o2[k])
            np.testing.assert_array_equal(r1, r2)
            np.testing.assert_array_equal(d1, d2)
            assert [sorted(i) for i in i1] == [sorted(i) for i in i2]
            dones += int(d1.sum())
        assert dones >= 5
        assert two.get_attr("layout") == one.get_attr("layout")
        assert two.env_method("encode_action", 0, 1, 0, 0, 0, indices=[2]) == [4]
        with pytest.raises(ValueError, match=r"n_workers must lie in \[1, n_copies=3\], got 4"):
            ProcessVecEnv(adapter, make_env, 3, n_workers=4)
    finally:
        two.close()
        one.close()
