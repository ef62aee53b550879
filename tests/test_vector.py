"""The batched engine: copy k of ObjectSearchVectorEnv is a single object_search_v1 env
seeded the same way, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from cosearch import _kernels
from cosearch.envs import object_search_v1
from cosearch.envs.vector import ObjectSearchVectorEnv


def _singles(scenario, b: int, seed: int, **kwargs):
    envs = [object_search_v1.parallel_env(scenario, **kwargs) for _ in range(b)]
    firsts = [env.reset(seed=seed + k)[0] for k, env in enumerate(envs)]
    return envs, [obs[env.deciding[0]] for env, obs in zip(envs, firsts, strict=True)]


@pytest.mark.parametrize(
    ("scenario", "kwargs", "copy"),
    [
        ("tiny", {}, True),
        # the compiled engine on office: each reward, both repeat rules, a mixed team
        ("office", {}, True),
        ("office", {"reward": "p_detect", "repeat_looks": "independent"}, False),
        ("office_hetero", {"reward": "sparse", "fusion_weights": [0.7, 0.1, 0.1, 0.1]}, True),
        # the compiled engine with each receiver's own knowledge, messages queued
        ("office", {"communication": {"loss": 0.5, "delay": 2.0, "range": 4.0}}, False),
        ("tiny", {"communication": {"loss": 0.5, "delay": 1.0}, "reward": "sparse"}, True),
        ("office_procgen", {"map_view": "2d", "action_features": True, "budget": 20.0}, True),
        # the compiled engine with the shipped training config's observation: the 2-D view
        # and the action features, under each channel and repeat rule
        ("office", {"map_view": "2d", "action_features": True}, True),
        ("office", {"map_view": "2d", "action_features": True, "budget": 30.0}, False),
        ("tiny", {"action_features": True, "repeat_looks": "independent"}, True),
        (
            "office",
            {"action_features": True, "map_view": "2d", "communication": {"loss": 0.3, "delay": 2}},
            False,
        ),
        # the engine's own buffers: a belief row keeps its support's zeros within an
        # episode and is cleared at a reset (procgen: the support changes with the layout)
        ("tiny", {"communication": {"loss": 0.5, "delay": 1.0}}, False),
        ("office_procgen", {"budget": 20.0}, False),
        # messages that never arrive: the queue is sized by the budget, not the delay
        ("tiny", {"communication": {"delay": 1e300}}, True),
    ],
)
def test_copy_k_is_a_single_env_seeded_the_same_bit_for_bit(scenario, kwargs, copy):
    # with action features each new procgen layout builds every viewpoint's tables (~2 s)
    b, seed, steps = 3, 11, 40 if kwargs.get("action_features") else 150
    vec = ObjectSearchVectorEnv(b, scenario, copy=copy, **kwargs)
    assert vec.engine == ("compiled" if _kernels.HAVE_NUMBA else "python")
    envs, shown = _singles(scenario, b, seed, **kwargs)
    obs, infos = vec.reset(seed=seed)
    rng = np.random.default_rng(0)
    episodes = 0
    returns, lengths = [0.0] * b, [0] * b
    for _ in range(steps):
        for k in range(b):
            assert infos["due"][k] == envs[k].possible_agents.index(envs[k].deciding[0])
            for key, value in shown[k].items():
                assert np.array_equal(obs[key][k], value), (key, k)
                assert obs[key][k].dtype == value.dtype
        actions = np.array([rng.choice(np.flatnonzero(o["action_mask"])) for o in shown])
        obs, rewards, terms, truncs, infos = vec.step(actions)
        assert not truncs.any()
        for k, env in enumerate(envs):
            agent = env.deciding[0]
            single, rew, _, _, inf = env.step({agent: int(actions[k])})
            assert rewards[k] == rew[agent]
            assert infos["executed"][k] == inf[agent]["executed"]
            assert terms[k] == (not env.agents)
            if terms[k]:
                episodes += 1
                final = infos["final_observation"][k]
                for key, value in single[agent].items():
                    assert np.array_equal(final[key], value), key
                assert infos["found_by"][k] == inf[agent]["found_by"]
                assert infos["episode_return"][k] == pytest.approx(returns[k] + rew[agent])
                assert infos["episode_length"][k] == lengths[k] + 1
                returns[k] = lengths[k] = 0
                first, _ = env.reset()
                shown[k] = first[env.deciding[0]]
            else:
                returns[k] += rew[agent]
                lengths[k] += 1
                shown[k] = single[env.deciding[0]]
                assert infos["elapsed"][k] == inf[env.deciding[0]]["elapsed"]
    assert episodes >= 2  # the auto-reset was exercised


def test_the_buffers_are_shared_only_when_asked():
    vec = ObjectSearchVectorEnv(2, "tiny", copy=False)
    obs, _ = vec.reset(seed=0)
    again, *_ = vec.step(vec.action_masks().argmax(axis=1))
    assert again["belief"] is obs["belief"]
    vec = ObjectSearchVectorEnv(2, "tiny")
    obs, _ = vec.reset(seed=0)
    before = obs["vector"].copy()
    vec.step(vec.action_masks().argmax(axis=1))
    assert np.array_equal(obs["vector"], before)  # a returned array is not overwritten


def test_bad_vector_input_is_named():
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1, got 0"):
        ObjectSearchVectorEnv(0, "tiny")
    with pytest.raises(ValueError, match="action_encoding must be 'discrete'"):
        ObjectSearchVectorEnv(2, "tiny", action_encoding="multidiscrete")
    with pytest.raises(ValueError, match="unknown key"):
        ObjectSearchVectorEnv(2, "tiny", budgett=3.0)
    vec = ObjectSearchVectorEnv(2, "tiny")
    with pytest.raises(RuntimeError, match="reset"):
        vec.step([0, 0])
    with pytest.raises(RuntimeError, match="reset"):
        vec.reset_copies([0])
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"copy index 2 is not in \[0, 2\)"):
        vec.reset_copies([2])
    with pytest.raises(ValueError, match="2 integers"):
        vec.step([0])
    with pytest.raises(ValueError, match="2 integers"):
        vec.step([0.5, 1.0])
    with pytest.raises(ValueError, match=r"must lie in \[0, "):
        vec.step([0, 10**6])
    with pytest.raises(ValueError, match="one per copy"):
        vec.reset(seed=[1, 2, 3])
    # found by the entry-point fuzz: a bad seed left the env unstarted, a float index was
    # truncated (or overflowed)
    with pytest.raises(ValueError, match="seed of copy 0 must be None or an integer >= 0"):
        vec.reset(seed=-1)
    vec.step([0, 0])  # still started
    for bad in ([0.0, 1.0], [9.3e18], True):
        with pytest.raises(ValueError, match="copy indices must be integers"):
            vec.reset_copies(bad)


@pytest.mark.parametrize(
    ("kwargs", "engine"),
    [
        ({"action_features": True, "map_view": "2d"}, "compiled"),
        ({}, "compiled"),
        ({"action_features": True, "map_view": "2d", "fusion_weights": "own"}, "python"),
    ],
)
def test_the_batched_sb3_adapter_steps_as_decision_vec_env(kwargs, engine):
    from cosearch.agents.sb3_env import BatchedDecisionVecEnv, DecisionVecEnv

    single = DecisionVecEnv(lambda: object_search_v1.parallel_env("tiny", **kwargs), 3, seed=5)
    batched = BatchedDecisionVecEnv(lambda b: ObjectSearchVectorEnv(b, "tiny", **kwargs), 3, 5)
    assert batched.vec.engine == (engine if _kernels.HAVE_NUMBA else "python")
    assert batched.observation_space == single.observation_space
    assert batched.action_space == single.action_space
    rng = np.random.default_rng(1)
    a, b = single.reset(), batched.reset()
    dones = 0
    for _ in range(200):
        assert a.keys() == b.keys()
        for key in a:
            assert np.array_equal(a[key], b[key]) and a[key].dtype == b[key].dtype, key
        masks = single.action_masks()
        assert np.array_equal(masks, batched.action_masks())
        actions = (rng.random(masks.shape) * masks).argmax(axis=1)
        a, ra, da, ia = single.step(actions)
        b, rb, db, ib = batched.step(actions)
        assert np.array_equal(ra, rb) and ra.dtype == rb.dtype and np.array_equal(da, db)
        for k in np.flatnonzero(da):
            dones += 1
            for key in ("episode", "is_success", "TimeLimit.truncated", "found_by"):
                assert ia[k][key] == ib[k][key], key
            for key, value in ia[k]["terminal_observation"].items():
                assert np.array_equal(value, ib[k]["terminal_observation"][key]), key
    assert dones >= 3


def test_ppo_trained_on_the_batched_adapter_equals_ppo_on_decision_vec_env():
    """The same run config, seed and rollouts give the same weights on either adapter."""
    pytest.importorskip("sb3_contrib")
    import torch

    from cosearch.agents.ppo import TrainConfig, build_model, env_kwargs
    from cosearch.agents.sb3_env import BatchedDecisionVecEnv, DecisionVecEnv

    config = TrainConfig(scenario="tiny", n_copies=2, n_steps=32, batch_size=32, n_epochs=1)
    kwargs = env_kwargs(config)
    weights = []
    for venv in (
        DecisionVecEnv(lambda: object_search_v1.parallel_env("tiny", **kwargs), 2, 0),
        BatchedDecisionVecEnv(lambda b: ObjectSearchVectorEnv(b, "tiny", **kwargs), 2, 0),
    ):
        model = build_model(config, venv, teammates=len(venv.agent_names) - 1)
        model.learn(128)
        weights.append([p.detach().clone() for p in model.policy.parameters()])
    assert all(torch.equal(x, y) for x, y in zip(*weights, strict=True))


needs_numba = pytest.mark.skipif(not _kernels.HAVE_NUMBA, reason="the compiled engine needs numba")


@needs_numba
def test_compiled_pairwise_sum_is_numpys():
    from cosearch.batched import _compiled

    pairwise = _compiled().pairwise_sum
    rng = np.random.default_rng(0)
    for n in [*range(40), 127, 128, 129, 255, 256, 1000, 1177, 4099]:
        x = rng.random(n) * 10.0 ** rng.integers(-12, 3, n)
        assert pairwise(x, 0, n) == x.sum(), n  # bit for bit, not approximately


@needs_numba
def test_compiled_kernels_hold_beliefs_constants():
    from cosearch import _batched_kernels
    from cosearch.belief import Belief

    assert _batched_kernels.flush == _kernels.FLUSH
    assert _batched_kernels.rescale_below == Belief._RESCALE


@needs_numba
def test_compiled_rescale_is_beliefs():
    """Weights scaled below Belief._RESCALE: the first update rescales them (NumPy sums,
    log scale); the maps and the p_detect rewards (which read the mass) stay equal."""
    kwargs = {"reward": "p_detect", "copy": False}
    vecs = [ObjectSearchVectorEnv(2, "office", engine=e, **kwargs) for e in ("compiled", "python")]
    for vec in vecs:
        vec.reset(seed=5)
    for env in vecs[1].envs:
        s = env.search
        for belief in (s.truth, s.team, *s.beliefs):
            belief._w *= 1e-4
            belief._total *= 1e-4
    eng = vecs[0]._engine
    eng.w *= 1e-4
    eng.tot *= 1e-4
    rescaled = _lockstep(vecs, 30, lambda: int((eng.logs != 0).sum()))
    assert max(rescaled) >= 6  # truth, team and the deciders' beliefs of both copies took one


def _lockstep(vecs, steps: int, probe=lambda: None) -> list:
    """Step two vector envs with the same random allowed actions, asserting equal
    observations, rewards, terminations and infos; ``probe()`` after each step."""
    rng = np.random.default_rng(1)
    seen = []
    for _ in range(steps):
        masks = vecs[1].action_masks()
        actions = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        (oc, rc, dc, _, ic), (op, rp, dp, _, ip) = (vec.step(actions) for vec in vecs)
        assert np.array_equal(rc, rp) and np.array_equal(dc, dp)
        for key in op:
            assert np.array_equal(oc[key], op[key]), key
        for key in ("due", "elapsed", "executed", "found_by", "found_time", "episode_length"):
            assert np.array_equal(ic[key], ip[key]), key
        seen.append(probe())
    return seen


@needs_numba
def test_compiled_reset_options_are_the_single_envs():
    """A fixed target (outside the region: never found) through reset's options, for every
    copy and for some of them (reset_copies), on both engines."""
    vecs = [ObjectSearchVectorEnv(3, "office", engine=e) for e in ("compiled", "python")]
    n = vecs[0].env.model.n
    for vec in vecs:
        vec.reset(seed=2, options={"target": n})
    assert (vecs[0]._engine.target == n).all()
    _lockstep(vecs, 20)
    for vec in vecs:
        vec.reset_copies([0, 2], options={"target": 17})
    assert vecs[0]._engine.target[[0, 2]].tolist() == [17, 17]
    _lockstep(vecs, 60)


@needs_numba
def test_compiled_engine_names_what_it_does_not_cover():
    with pytest.raises(ValueError, match="engine must be 'auto', 'compiled' or 'python'"):
        ObjectSearchVectorEnv(2, "tiny", engine="numba")
    with pytest.raises(ValueError, match="does not cover this configuration: fusion_weights"):
        ObjectSearchVectorEnv(2, "tiny", engine="compiled", fusion_weights="own")
    vec = ObjectSearchVectorEnv(2, "tiny", engine="compiled")
    vec.reset(seed=0)
    philox = np.random.Generator(np.random.Philox(0))
    with pytest.raises(ValueError, match="one bit generator type; copy 1 has Philox"):
        vec._engine.bind_rng(1, philox)


@needs_numba
def test_compiled_step_names_bad_input():
    vec = ObjectSearchVectorEnv(2, "tiny", engine="compiled", copy=False)
    obs, _ = vec.reset(seed=0)
    eng, clean = vec._engine, vec._clean
    with pytest.raises(ValueError, match="actions must be 2 integers"):
        eng.step(np.zeros(3, np.int64), obs, clean)
    with pytest.raises(ValueError, match=r"actions must lie in \[0, "):
        eng.step(np.array([0, -1]), obs, clean)
    strided = {**obs, "vector": np.zeros((2, 2 * obs["vector"].shape[1]), np.float32)[:, ::2]}
    with pytest.raises(ValueError, match=r"out\['vector'\] must be a writeable C-contiguous"):
        eng.step(np.zeros(2, np.int64), strided, clean)
    eng.due[1] = -1  # as after a detection, before the vector env resets the copy
    with pytest.raises(ValueError, match="copy 1's search is over: reset it first"):
        eng.step(np.zeros(2, np.int64), obs, clean)


@needs_numba
def test_the_compiled_engines_public_calls_check_what_they_write():
    """Issue 31, 1-4: each of these corrupted memory (SIGSEGV, heap aborts, a freed
    generator's state read) before its check."""
    vec = ObjectSearchVectorEnv(2, "tiny", engine="compiled")
    obs, _ = vec.reset(seed=0)
    # 1: replacing an entry of a returned dict does not reach the engine's buffers
    obs["belief"] = obs["belief"][:, 0]
    obs, *_ = vec.step(vec.action_masks().argmax(axis=1))
    assert obs["belief"].shape == (2, *vec.single_observation_space["belief"].shape)
    obs2 = vec.reset_copies([0])
    obs2["vector"] = np.zeros(1, np.float32)
    vec.observations()["action_mask"] = None
    vec.step(vec.action_masks().argmax(axis=1))
    # 2: observe's copy indices
    eng, clean = vec._engine, np.zeros(2, bool)
    out = {k: a.copy() for k, a in vec.observations().items()}
    for ks, match in (
        ([2], r"copy index 2 is not in \[0, 2\)"),
        ([-(10**9)], r"copy index -1000000000 is not in \[0, 2\)"),
        ([[0]], "1-D array of copy indices"),
        ([0.5], "1-D array of copy indices"),
    ):
        with pytest.raises(ValueError, match=match):
            eng.observe(np.array(ks), out, clean)
    # 3: every output array checked whole, and clean
    acts = vec.action_masks().argmax(axis=1)
    for key, bad in (
        ("belief", np.zeros((2, 5), np.float32)),
        ("vector", np.zeros((2, 3), np.float32)),
        ("action_mask", np.zeros((2, out["action_mask"].shape[1]), np.int64)),
        ("examined", np.zeros((2, 72), np.float32)[:, :71]),
    ):
        with pytest.raises(ValueError, match=rf"out\['{key}'\] must be a writeable"):
            eng.step(acts, {**out, key: bad}, clean)
    with pytest.raises(ValueError, match=r"out\['vector'\] must be .* got nothing"):
        eng.step(acts, {k: a for k, a in out.items() if k != "vector"}, clean)
    for bad_clean in (np.zeros(1, bool), np.zeros(2, np.int8), [False, False]):
        with pytest.raises(
            ValueError, match=r"clean must be a writeable bool array of shape \(2,\)"
        ):
            eng.step(acts, out, bad_clean)
    # 4: a generator of another bit-generator type is refused before the old one is released
    held = eng._rngs[1]
    philox = np.random.Generator(np.random.Philox(0))
    with pytest.raises(ValueError, match="one bit generator type; copy 1 has Philox"):
        eng.reset(1, philox)
    with pytest.raises(ValueError, match="must be a numpy Generator"):
        eng.reset(1, np.random.RandomState(0))
    with pytest.raises(ValueError, match=r"copy index must be an integer in \[0, 2\)"):
        eng.reset(5, np.random.default_rng(0))
    assert eng._rngs[1] is held
    eng.step(acts, out, clean)  # still the same generators: the step runs


@needs_numba
@pytest.mark.parametrize("comm", [{}, {"loss": 0.5, "delay": 1.0}])
def test_a_compiled_vector_env_copies_and_continues_as_the_original(comm):
    """Issue 31 #17: pickled or deep-copied mid-episode, the compiled vector env (ctypes
    pointers and generator addresses inside) continues bit for bit as the original."""
    import copy
    import pickle

    vec = ObjectSearchVectorEnv(3, "tiny", engine="compiled", communication=comm)
    vec.reset(seed=0)
    for _ in range(15):
        vec.step(vec.action_masks().argmax(axis=1))
    copies = [pickle.loads(pickle.dumps(vec)), copy.deepcopy(vec)]
    assert all(c.engine == "compiled" for c in copies)
    rng = np.random.default_rng(5)
    for _ in range(150):
        masks = vec.action_masks()
        acts = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        want = vec.step(acts)
        for c in copies:
            got = c.step(acts)
            for key in want[0]:
                np.testing.assert_array_equal(got[0][key], want[0][key])
            for a, b in zip(got[1:4], want[1:4], strict=True):
                np.testing.assert_array_equal(a, b)


def test_the_vector_env_is_a_gymnasium_vector_env():
    """Issue 32: gymnasium's vector wrappers accept it (RecordEpisodeStatistics refused it),
    and the returns it records are the episodes' team returns."""
    import gymnasium
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    vec = ObjectSearchVectorEnv(3, "tiny")
    assert isinstance(vec, gymnasium.vector.VectorEnv)
    assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    assert vec.action_space.shape == (3,) and vec.observation_space["belief"].shape[0] == 3
    wrapped = RecordEpisodeStatistics(vec)
    wrapped.reset(seed=0)
    returns = []
    for _ in range(300):
        *_, infos = wrapped.step(vec.action_masks().argmax(axis=1))
        if "episode" in infos:
            done = infos["_episode"]
            np.testing.assert_allclose(infos["episode"]["r"][done], infos["episode_return"][done])
            returns += infos["episode"]["r"][done].tolist()
    assert len(returns) >= 5
    wrapped.close()
    assert vec.closed


def test_the_engines_error_codes_have_names():
    """The kernels write a copy's error by name (cosearch.batched's codes), never a bare
    number, and every code but NO_ERROR has its message."""
    import inspect
    import re

    from cosearch import _batched_kernels, batched

    source = inspect.getsource(_batched_kernels)
    assert not re.findall(r"error\[[^\]]*\]\s*(?:=|==|!=)\s*\d", source)
    codes = {batched.NO_ERROR, batched.CERTAIN_DETECTION, batched.TOO_MANY_OPERATIONS,
             batched.TOO_MANY_EVENTS}  # fmt: skip
    assert len(codes) == 4 and set(batched._ERRORS) == codes - {batched.NO_ERROR}


def test_the_kernels_read_the_engines_state_by_name():
    """The kernels' state, tables, scalars, sums and outputs are NamedTuples read by field
    name: no positional read (``state[16]``, ``params[4]``) is left, booleans are booleans,
    and every per-copy array the engine holds is a field of its state."""
    import inspect
    import re

    from cosearch import _batched_kernels, batched

    source = inspect.getsource(_batched_kernels)
    named = r"\b(?:state|tables|params|acc|outputs)\["
    assert not re.findall(named, source), re.findall(named + r"[^\]]*\]", source)
    vec = ObjectSearchVectorEnv(2, "tiny", engine="compiled", communication={"loss": 0.2})
    vec.reset(seed=0)
    eng = vec._engine
    state = eng._state()
    assert isinstance(state, batched.EngineState) and isinstance(eng._tables, batched.EngineTables)
    assert all(getattr(eng, f) is getattr(state, f) for f in batched.EngineState._fields)
    # (the generators' addresses, ``_states`` and ``_chan``, are the kernels' own arguments)
    arrays = {
        k
        for k, v in vars(eng).items()
        if isinstance(v, np.ndarray) and v.shape[:1] == (2,) and not k.startswith("_")
    }
    assert arrays <= set(batched.EngineState._fields), arrays - set(batched.EngineState._fields)
    params = eng._params
    assert params.channel is True and params.no_repeats is True and params.loss == 0.2


@needs_numba
def test_the_compiled_vector_env_holds_one_env_and_a_generator_per_copy(monkeypatch):
    """The compiled engine keeps the copies' state: one single env serves the spaces,
    encoders and model, and each copy has only its generator; the Python engine steps one
    env per copy. Copies seeded alike still draw different episodes."""
    from cosearch.envs import vector

    built = []
    real = vector.ObjectSearchV1Env

    def counted(*args, **kwargs):
        built.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(vector, "ObjectSearchV1Env", counted)
    vec = ObjectSearchVectorEnv(6, "office", engine="compiled")
    assert vec.engine == "compiled" and vec.envs is None and len(built) == 1
    obs, _ = vec.reset(seed=3)
    assert len({obs["vector"][k].tobytes() for k in range(6)}) == 6
    built.clear()
    vec = ObjectSearchVectorEnv(6, "office", engine="python")
    assert len(built) == 6 and vec.envs[0] is vec.env


@needs_numba
def test_a_layout_family_builds_each_layouts_tables_once():
    """On a scenario that draws its layout per episode each copy runs on an engine of its
    episode's layout; a layout's tables are built once and shared by the copies on it."""
    vec = ObjectSearchVectorEnv(4, "office_procgen", engine="compiled", budget=8.0)
    copies = vec._copies
    assert not copies.engines and not copies.tables  # nothing built before a layout is drawn
    vec.reset(seed=0)
    drawn = set(copies.layout)
    rng = np.random.default_rng(0)
    for _ in range(40):
        masks = vec.action_masks()
        vec.step((rng.random(masks.shape) * masks).argmax(axis=1))
        drawn |= set(copies.layout)
    assert len(drawn) >= 4  # copies moved between layouts
    assert set(copies.tables) == drawn  # the layouts drawn, each once
    for k, eng in enumerate(copies.engines):
        assert eng.model is vec.env.layouts.model(copies.layout[k])
        assert eng.tables is copies.tables[copies.layout[k]]


@needs_numba
def test_an_engine_refuses_another_models_tables():
    from cosearch import batched

    tiny, office = (ObjectSearchVectorEnv(1, s, engine="compiled") for s in ("tiny", "office"))
    with pytest.raises(ValueError, match="tables must be engine_tables"):
        batched.BatchedEventSearch(
            tiny.env.search, 1, tiny.env.pose_encoding, office._engine.tables
        )
    shared = batched.BatchedEventSearch(
        office.env.search, 2, office.env.pose_encoding, office._engine.tables
    )
    assert shared.tables is office._engine.tables
