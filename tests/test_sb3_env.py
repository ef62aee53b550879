"""Our PettingZoo -> SB3 path, checked on each point where SuperSuit 3.11.0 goes wrong."""

import numpy as np
import pytest

from cosearch import SearchModel, load_scenario
from cosearch.agents.sb3_env import SharedParameterVecEnv
from cosearch.envs import object_search_v0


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


def test_waiting_slot_gets_zero_obs_then_closes_without_episode_info():
    model = SearchModel(load_scenario("tiny"))
    venv = SharedParameterVecEnv(lambda: object_search_v0.parallel_env(model), n_copies=1, seed=0)
    venv.set_options({"target": model.n})
    venv.reset()
    # searcher_0 takes a slow look (zoom change, pan 180 deg), searcher_1 the quickest: 0
    # runs out of budget first and waits while 1 goes on
    slow = venv.envs[0].encode_action(0, 2, 1, 1, 0)
    actions = np.array([slow, 0])
    state = "running"
    for _ in range(200):
        obs, rew, dones, infos = venv.step(actions)
        if state == "running" and dones[0] and not dones[1]:
            assert "episode" in infos[0]  # slot 0's real episode ends here
            state = "waiting"
        elif state == "waiting" and not dones[0]:
            assert not obs["belief"][0].any() and rew[0] == 0.0 and infos[0] == {}
        elif state == "waiting" and dones[0]:
            assert dones[1] and "episode" in infos[1]  # the copy's episode ended
            assert "episode" not in infos[0] and not infos[0]["TimeLimit.truncated"]
            assert obs["belief"][0].any()  # both slots start the next episode
            return
    pytest.fail(f"never saw a slot wait and close (state {state})")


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
        model.learn(128)
        assert model.num_timesteps >= 128
