"""The batched engine (ObjectSearchVectorEnv) beside the single object_search_v1 env, in the
same run: decisions per second (one decision is one agent-step of v1) and memory per copy.

Prints figures (not a timed test). Both are driven with uniform random valid actions drawn
outside the clock; the single env as benchmarks/bench_env.py drives it, the vector env with
one action per copy per step, on its compiled engine (cosearch.batched, the default where
it applies) and on its Python engine (each copy's EventSearch in turn) at each B; the
largest B also in the other copy mode (``--copy``), and the compiled step split into its
compiled call and the Python around it (detections' last terms, final observations,
resets).
Memory per copy: traced allocations (tracemalloc) of building and resetting B copies,
divided by B, beside one single env's.
The env train.py steps (the 2-D view and action features, 8 copies) is measured beside
them on each engine, with the split of its decision between the core's action values and
the feature rows, and the
maps written alone (no step between) give the floor of their cost at each B; at the largest
B the step is timed again with the maps, then the whole observation, skipped.
Run: ``python benchmarks/bench_vector.py [--scenario office] [--copies 1 8 64] [--decisions N]``.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np
from bench_env import drive

from cosearch import SearchModel, _kernels, load_scenario
from cosearch.envs import object_search_v1
from cosearch.envs.vector import ObjectSearchVectorEnv


def random_actions(masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniform random allowed action per row of ``masks``."""
    scores = rng.random(masks.shape) * masks
    return scores.argmax(axis=1)


def drive_vector(vec: ObjectSearchVectorEnv, decisions: int, seed: int = 0) -> float:
    """Decisions per second over about ``decisions`` decisions (resets included)."""
    rng = np.random.default_rng(seed)
    steps = max(1, decisions // vec.num_envs)
    t = time.perf_counter()
    vec.reset(seed=seed)
    clock = time.perf_counter() - t
    for _ in range(steps):
        actions = random_actions(vec.action_masks(), rng)
        t = time.perf_counter()
        vec.step(actions)
        clock += time.perf_counter() - t
    return steps * vec.num_envs / clock


def timed_parts(vec: ObjectSearchVectorEnv, decisions: int, parts: list) -> dict[str, float]:
    """Microseconds per decision spent in each of ``parts`` ((owner, attribute, label):
    functions or methods wrapped by timers, which add a little to each) while
    :func:`drive_vector` drives ``vec``; the originals are put back after."""
    acc: dict[str, float] = {}
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in parts]

    def timed(label, f):
        def g(*args, **kwargs):
            t = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                acc[label] = acc.get(label, 0.0) + time.perf_counter() - t

        return g

    for (owner, name, label), (_, _, f) in zip(parts, saved, strict=True):
        setattr(owner, name, timed(label, f))
    try:
        n = max(1, decisions // vec.num_envs) * vec.num_envs
        drive_vector(vec, n)
    finally:
        for owner, name, f in saved:
            setattr(owner, name, f)
    return {k: v / n * 1e6 for k, v in acc.items()}


def breakdown(vec: ObjectSearchVectorEnv, decisions: int) -> dict[str, float]:
    """Microseconds per decision in each part of a vector step: the core's decision, the
    maps written into the batch row, the vector and mask, the auto-resets, the whole step."""
    from cosearch.events import EventSearch

    env = type(vec.env)
    parts = [(EventSearch, "decide"), (env, "_maps"), (env, "_vector"), (env, "_action_mask")]
    parts += [(type(vec), "_reset_copy"), (type(vec), "step")]
    return timed_parts(vec, decisions, [(owner, name, name) for owner, name in parts])


def compiled_split(vec: ObjectSearchVectorEnv, decisions: int) -> dict[str, float]:
    """Microseconds per decision of the compiled engine's step: its one compiled call for
    all copies, the auto-resets (the engine's reset: the episode drawn and written; the
    vector env's: the checks and seeding around it), and the whole step."""
    from cosearch.batched import BatchedEventSearch

    parts = [(BatchedEventSearch, "step", "compiled call"), (BatchedEventSearch, "reset", "reset")]
    parts += [(type(vec), "_reset_copy", "_reset_copy"), (type(vec), "step", "step")]
    return timed_parts(vec, decisions, parts)


def feature_split(vec: ObjectSearchVectorEnv, decisions: int) -> dict[str, float]:
    """Microseconds per decision of the action features' parts: the core's action values
    (P(f) of every look of every move, t(f), S_prob), the env's rows built from them, and
    the whole step."""
    from cosearch.envs import adapter, vector
    from cosearch.knowledge import Knowledge

    parts = [(Knowledge, "action_values", "action values")]
    parts += [(adapter, "action_feature_rows", "feature rows")]  # the single env's call
    parts += [(vector, "action_feature_rows", "feature rows")]  # the compiled engine's
    parts += [(type(vec), "step", "step")]
    return timed_parts(vec, decisions, parts)


def maps_alone(vec: ObjectSearchVectorEnv, rounds: int = 20) -> float:
    """Microseconds per map write when only the maps are written, copy after copy, with no
    step between (each copy's agent due, into its batch rows): the memory-bound floor of
    the maps, to read beside their cost inside the step loop."""
    buf = vec.observations()
    t = time.perf_counter()
    for _ in range(rounds):
        for k, env in enumerate(vec.envs):
            env._maps(int(vec._due[k]), buf["belief"][k], buf["examined"][k])
    return (time.perf_counter() - t) / (rounds * vec.num_envs) * 1e6


def without_observations(vec: ObjectSearchVectorEnv, decisions: int) -> dict[str, float]:
    """Decisions per second (best of 3) with the observation's parts skipped: the maps (the
    batch rows keep what was written last), then the maps, vector and mask (every copy gets
    copy 0's first vector and mask, so some random actions are moves invalid where they
    land, which the core takes as staying). What remains is the floor of the rest of the
    step at this B: the core's decision, the loop, resets."""
    env = type(vec.env)
    saved = {name: getattr(env, name) for name in ("_maps", "_vector", "_action_mask")}
    first = vec.env
    vector, mask = first._vector(0), first._action_mask(0)
    stubs = {
        "no maps": {"_maps": lambda self, i, belief=None, examined=None, clean=False: None},
        "no maps, vector or mask": {
            "_maps": lambda self, i, belief=None, examined=None, clean=False: None,
            "_vector": lambda self, i: vector,
            "_action_mask": lambda self, i: mask,
        },
    }
    rates = {}
    try:
        for label, parts in stubs.items():
            for name, f in parts.items():
                setattr(env, name, f)
            rates[label] = max(drive_vector(vec, decisions) for _ in range(3))
            for name, f in saved.items():
                setattr(env, name, f)
    finally:
        for name, f in saved.items():
            setattr(env, name, f)
    return rates


def traced_bytes(build) -> int:
    """Bytes still allocated after ``build()`` (its result kept alive), by tracemalloc."""
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    kept = build()
    after = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    del kept
    return after - before


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="office")
    parser.add_argument("--copies", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--decisions", type=int, default=20000)
    parser.add_argument("--copy", choices=("true", "false"), default="true")
    args = parser.parse_args()
    _kernels.use_numba()  # warm speed: the compiled kernels from the start
    model = SearchModel(load_scenario(args.scenario))
    single = object_search_v1.parallel_env(model, finished="leave")  # the plain env
    copy = args.copy == "true"
    fast = {b: ObjectSearchVectorEnv(b, model, copy=copy) for b in args.copies}
    vecs = {b: ObjectSearchVectorEnv(b, model, copy=copy, engine="python") for b in args.copies}
    # the largest B in the other copy mode too: copy=False writes into the engine's own
    # buffers, where a belief row keeps its zeros off the support within an episode
    other = ObjectSearchVectorEnv(max(args.copies), model, copy=not copy)
    drive(single, 2000)  # warm: look tables loaded, kernels compiled
    for vec in [*fast.values(), *vecs.values(), other]:
        drive_vector(vec, 2000)
    best = dict.fromkeys(["single", *vecs, *(f"c{b}" for b in fast), "other"], 0.0)
    for _ in range(3):  # interleaved, best of 3: machine noise hits all alike
        best["single"] = max(best["single"], drive(single, args.decisions))
        for b in args.copies:
            best[f"c{b}"] = max(best[f"c{b}"], drive_vector(fast[b], args.decisions))
            best[b] = max(best[b], drive_vector(vecs[b], args.decisions))
        best["other"] = max(best["other"], drive_vector(other, args.decisions))
    # the largest B on a lossy, delayed channel: each receiver's own knowledge
    lossy = {"communication": {"loss": 0.5, "delay": 2.0}}
    b = max(args.copies)
    channel = {
        e: ObjectSearchVectorEnv(b, args.scenario, engine=e, **lossy) for e in ("auto", "python")
    }
    for vec in channel.values():
        drive_vector(vec, 2000)
    on_channel = {
        e: max(drive_vector(v, args.decisions) for _ in range(3)) for e, v in channel.items()
    }
    # the env train.py steps: the 2-D view and action features, its 8 copies
    # (TrainConfig's defaults), on each engine
    trained = {"action_features": True, "map_view": "2d"}
    featured = {e: ObjectSearchVectorEnv(8, model, engine=e, **trained) for e in ("auto", "python")}
    for vec in featured.values():
        drive_vector(vec, 800)
    with_features = dict.fromkeys(featured, 0.0)
    for _ in range(3):
        for e, vec in featured.items():
            with_features[e] = max(with_features[e], drive_vector(vec, args.decisions // 4))
    print(
        f"{args.scenario}, object_search_v1, random valid actions, best of 3 interleaved runs "
        f"(vector env copy={copy})"
    )
    print(f"  single env (parallel_env): {best['single']:9.0f} decisions/s")
    for b in args.copies:
        c = best[f"c{b}"]
        print(
            f"  vector env, B = {b:3d}, {fast[b].engine} engine: {c:9.0f} decisions/s "
            f"({c / best['single']:.2f}x the single env)"
        )
    for b in vecs:
        print(
            f"  vector env, B = {b:3d}, python engine:   {best[b]:9.0f} decisions/s "
            f"({best[b] / best['single']:.2f}x the single env)"
        )
    print(
        f"  vector env, B = {other.num_envs:3d}, {other.engine} engine, copy={not copy}: "
        f"{best['other']:9.0f} decisions/s ({best['other'] / best['single']:.2f}x the single env)"
    )
    for e, vec in channel.items():
        rate = on_channel[e]
        print(
            f"  vector env, B = {b:3d}, {vec.engine} engine, loss 0.5, delay 2 s: {rate:9.0f} "
            f"decisions/s ({rate / best['single']:.2f}x the single env on the perfect channel)"
        )
    if fast[b].engine == "compiled":
        split = compiled_split(fast[b], args.decisions)
        parts = ", ".join(f"{k} {v:.1f}" for k, v in split.items())
        print(f"    B = {b}, compiled engine (us per decision, wrapped timers): {parts}")

    for e, vec in featured.items():
        rate = with_features[e]
        print(
            f"  vector env, B =   8, 2-D view and action_features (train.py's env), "
            f"{vec.engine} engine: {rate:6.0f} decisions/s ({rate / best['single']:.2f}x the "
            "single env without them)"
        )
        split = feature_split(vec, args.decisions // 4)
        parts = ", ".join(f"{k} {v:.1f}" for k, v in split.items())
        print(f"    its decision (us, wrapped timers): {parts}")

    def build_single():
        env = object_search_v1.parallel_env(model, finished="leave")
        env.reset(seed=0)
        return env

    def build_vector(b: int, engine: str):
        def build():
            vec = ObjectSearchVectorEnv(b, model, engine=engine)
            vec.reset(seed=0)
            return vec

        return build

    print("  python engine, where a decision's time goes (us per decision, wrapped timers):")
    for b in vecs:
        parts = breakdown(vecs[b], args.decisions)
        print(f"    B = {b:3d}: " + ", ".join(f"{k} {v:.1f}" for k, v in parts.items()))
    alone = {b: min(maps_alone(vec) for _ in range(3)) for b, vec in vecs.items()}
    print(
        "  maps alone, no step between (us per decision, best of 3): "
        + ", ".join(f"B = {b}: {v:.1f}" for b, v in alone.items())
    )
    b = max(args.copies)
    # what the 20k goal at B = 64 is up against: the step with parts of the observation
    # skipped (measured with the step whole, in the same run)
    whole = max(drive_vector(vecs[b], args.decisions) for _ in range(3))
    skipped = without_observations(vecs[b], args.decisions)
    print(
        f"  B = {b}, python engine, parts of the observation skipped: whole step {whole:.0f} "
        "decisions/s"
    )
    for label, rate in skipped.items():
        print(
            f"    {label}: {rate:9.0f} decisions/s "
            f"(the skipped parts cost {1e6 / whole - 1e6 / rate:.1f} us per decision)"
        )
    one = traced_bytes(build_single)
    for engine in ("auto", "python"):
        vec = fast[b] if engine == "auto" else vecs[b]
        per_copy = traced_bytes(build_vector(b, engine)) / b
        print(
            f"  memory per copy (B = {b}, {vec.engine} engine, shared model and look tables): "
            f"{per_copy / 2**20:.2f} MiB (a single env: {one / 2**20:.2f} MiB)"
        )


if __name__ == "__main__":
    main()
