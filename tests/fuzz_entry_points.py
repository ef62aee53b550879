"""Property-based fuzz of the public numeric entry points, run as its own process by
tests/test_hostile_input.py so that a signal (a segfault, a heap abort) is a test failure.

Every call gets arbitrary arguments (hypothesis) and must either work or raise one of the
errors bad input is allowed to raise (ValueError, TypeError, RuntimeError and their
subclasses: ScenarioError, ConfigError, CertainDetection); anything else, or a crash, is a
defect. After each call the target must still work on valid input (the call was all or
nothing). Entry points: the single envs (v0, v1: reset, step, decode_observation), the
vector env (reset, step, reset_copies, on both engines), the compiled engine's own calls
(step, observe, reset, bind_rng) and the scenario loader (keyword overrides).

    python tests/fuzz_entry_points.py --examples 200
"""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

ALLOWED = (ValueError, TypeError, RuntimeError)

DTYPES = st.sampled_from(
    [np.int8, np.int32, np.int64, np.uint64, np.float32, np.float64, np.bool_, np.complex64]
)


def numbers() -> st.SearchStrategy:
    return st.one_of(
        st.integers(-(2**70), 2**70),
        st.floats(allow_nan=True, allow_infinity=True),
        st.booleans(),
        st.none(),
        st.text(max_size=4),
        st.just(np.float32(0.5)),
        st.just(np.int64(3)),
        st.lists(st.integers(-5, 200), max_size=4),
    )


def arrays(max_side: int = 6) -> st.SearchStrategy:
    return hnp.arrays(
        DTYPES,
        hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=max_side),
        elements=None,
        fill=None,
    )


def fuzz_settings(examples: int):
    """The same examples on every run (derandomized, no database), no deadline."""
    return settings(
        max_examples=examples,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )


def _call(f, *args, **kwargs) -> None:
    try:
        f(*args, **kwargs)
    except ALLOWED:
        pass


def _still_works(env) -> None:
    """A valid step after the fuzzed call: the env was left consistent."""
    if not env.agents:
        env.reset(seed=0)
    acts = {}
    for a in env.agents:
        obs = env.observe(a) if hasattr(env, "observe") else None
        mask = None if obs is None else obs.get("action_mask")
        acts[a] = int(np.flatnonzero(mask)[0]) if mask is not None else 0
    env.step(acts)


def fuzz_single_envs(examples: int) -> None:
    from cosearch.envs import object_search_v0, object_search_v1

    envs = [object_search_v1.parallel_env("tiny"), object_search_v0.parallel_env("tiny")]
    for env in envs:
        env.reset(seed=0)

    @fuzz_settings(examples)
    @given(
        which=st.integers(0, 1),
        action=st.one_of(numbers(), arrays()),
        agent=st.sampled_from(["searcher_0", "searcher_1", "searcher_9", 0, None]),
        seed=numbers(),
        target=numbers(),
        obs_key=st.sampled_from(["belief", "examined", "vector", "action_mask", "occupancy"]),
        obs_value=st.one_of(arrays(8), numbers()),
    )
    def run(which, action, agent, seed, target, obs_key, obs_value):
        env = envs[which]
        if not env.agents:
            env.reset(seed=1)
        _call(env.step, {agent: action})
        _call(env.step, dict.fromkeys(env.agents, action))
        _call(env.reset, seed=seed)
        _call(env.reset, seed=0, options={"target": target})
        if env.agents:
            obs = env.observe(env.agents[0]) if hasattr(env, "observe") else None
            if obs is None:
                obs, _ = env.reset(seed=0)
                obs = obs[env.agents[0]]
            _call(env.decode_observation, dict(obs, **{obs_key: obs_value}))
        _still_works(env)

    run()


def fuzz_vector_env(examples: int) -> None:
    from cosearch.envs.vector import ObjectSearchVectorEnv

    vecs = [
        ObjectSearchVectorEnv(3, "tiny", engine="compiled"),
        ObjectSearchVectorEnv(3, "tiny", engine="compiled", copy=False,
                              communication={"loss": 0.5, "delay": 1.0}),
        ObjectSearchVectorEnv(2, "tiny", engine="python"),
    ]  # fmt: skip
    for v in vecs:
        v.reset(seed=0)

    @fuzz_settings(examples)
    @given(
        which=st.integers(0, 2),
        actions=st.one_of(arrays(), numbers()),
        indices=st.one_of(arrays(), numbers()),
        seed=st.one_of(numbers(), st.lists(numbers(), max_size=4)),
        replace_key=st.sampled_from(["belief", "vector", "action_mask", "examined"]),
        replacement=st.one_of(arrays(), st.none()),
    )
    def run(which, actions, indices, seed, replace_key, replacement):
        v = vecs[which]
        _call(v.step, actions)
        _call(v.reset_copies, indices)
        obs = v.observations()
        obs[replace_key] = replacement  # the caller's dict: never the engine's buffer
        _call(v.reset, seed=seed)
        v.step(v.action_masks().argmax(axis=1))

    run()


def fuzz_engine(examples: int) -> None:
    from cosearch.envs.vector import ObjectSearchVectorEnv

    vec = ObjectSearchVectorEnv(3, "tiny", engine="compiled", copy=False)
    vec.reset(seed=0)
    eng = vec._engine
    out = {k: a.copy() for k, a in vec.observations().items()}
    shapes = {k: a.shape for k, a in out.items()}

    @fuzz_settings(examples)
    @given(
        actions=st.one_of(arrays(), numbers()),
        ks=st.one_of(arrays(), numbers()),
        key=st.sampled_from(["belief", "vector", "action_mask", "examined"]),
        bad=st.one_of(arrays(), st.none(), numbers()),
        clean=st.one_of(arrays(), numbers()),
        k=numbers(),
        rng=st.sampled_from(
            [
                np.random.default_rng(1),
                np.random.Generator(np.random.Philox(1)),
                np.random.RandomState(1),
                None,
                3,
            ]
        ),  # fmt: skip
    )
    def run(actions, ks, key, bad, clean, k, rng):
        good_clean = np.zeros(3, bool)
        _call(eng.step, actions, out, good_clean)
        _call(eng.step, np.zeros(3, np.int64), {**out, key: bad}, good_clean)
        _call(eng.step, np.zeros(3, np.int64), out, clean)
        _call(eng.observe, ks, out, good_clean)
        _call(eng.observe, np.array([0]), {**out, key: bad}, clean)
        _call(eng.reset, k, rng)
        _call(eng.bind_rng, k, rng)
        _call(eng.knowledge, k, ks)
        _call(eng.known_repeats, ks, k)
        _call(type(eng), vec.env.search, 1, vec.env.pose_encoding, bad)
        for c in range(3):  # the copies a fuzzed call ended, or that detected the target
            if eng.due[c] < 0:
                eng.reset(c, np.random.default_rng(c))
        mask = out["action_mask"].reshape(shapes["action_mask"])
        eng.observe(np.arange(3), out, good_clean)
        eng.step(mask.argmax(axis=1).astype(np.int64), out, good_clean)

    run()


def fuzz_scenario_overrides(examples: int) -> None:
    from cosearch.envs import object_search_v1

    keys = st.sampled_from(
        ["budget", "robot", "camera", "communication", "agents", "target", "repeat_looks",
         "region", "recognizers", "layouts", "bugdet"]
    )  # fmt: skip
    leaf = st.one_of(numbers(), st.text(max_size=3))
    values = st.recursive(
        leaf, lambda inner: st.dictionaries(st.text(max_size=8), inner, max_size=3), max_leaves=6
    )

    @fuzz_settings(examples)
    @given(overrides=st.dictionaries(keys, values, max_size=3))
    def run(overrides):
        _call(object_search_v1.parallel_env, "tiny", **overrides)

    run()


TARGETS = {
    "single_envs": fuzz_single_envs,
    "vector_env": fuzz_vector_env,
    "engine": fuzz_engine,
    "scenario_overrides": fuzz_scenario_overrides,
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--examples", type=int, default=100)
    p.add_argument("--only", default=",".join(TARGETS))
    args = p.parse_args(argv)
    # a discarded imaginary part or a NaN born in arithmetic is a defect too
    warnings.filterwarnings("error", category=np.exceptions.ComplexWarning)
    warnings.filterwarnings("error", category=RuntimeWarning)
    for name in args.only.split(","):
        TARGETS[name](args.examples)
        print(f"{name}: {args.examples} examples, no defect", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
