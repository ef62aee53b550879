"""object_search_v1 and v0 decisions/s and env-steps/s beside PettingZoo references, measured
in the same run.

Prints figures (not a timed test). Every env is driven the same way: actions are sampled
outside the clock (with the action mask where the env gives one) and only ``reset`` and
``step`` are timed. References: MPE simple_spread_v4 (v3 before mpe2 1.2; 3 agents) and
SISL pursuit (v6; v5 before pettingzoo 1.28); simple_spread missing is an error (``pip
install mpe2 "pettingzoo[sisl]"``, as ``make bench`` does).
Run: ``python benchmarks/bench_env.py [--steps N]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from gymnasium import spaces

from cosearch import SearchModel, _kernels, load_scenario
from cosearch.agents.evaluation import acting
from cosearch.envs import object_search_v0, object_search_v1


def sample(space, mask, u: float):
    """A uniform random valid action: for a Discrete space the entry of the uniform draw
    ``u`` in [0, 1) among those ``mask`` allows (all, without a mask), else the space's own
    ``sample`` (seeded by the caller)."""
    if isinstance(space, spaces.Discrete):
        if mask is None:
            return int(space.start + int(u * space.n))
        valid = np.flatnonzero(mask)
        return int(space.start + valid[int(u * valid.size)])
    return space.sample(mask=mask) if mask is not None else space.sample()


def drive(env, steps: int, seed: int = 0, counts: list | None = None) -> float:
    """Env-steps per second over ``steps`` steps, resets included, sampling excluded.

    Only agents that act get an action: ``env.deciding`` where the env has it (v1, the
    others are busy), else every live agent. Actions come from :func:`sample` with uniform
    draws made before the clock starts. Sampling stays light because whatever runs between
    two steps evicts part of the step's working set from the CPU caches: with gymnasium's
    masked ``Discrete.sample`` and a space re-seeded per action (this script until
    2026-12-14), office v1 measured 0.88-0.91 of v0's decisions/s although it executes
    1-2.5 % fewer instructions per decision (benchmarks/instructions.py), because v1 pays
    that eviction once per decision and v0 once per four. ``counts`` (a list) receives the
    number of decisions taken."""
    uniform = np.random.default_rng(seed).random(steps * len(env.possible_agents)).tolist()
    seeded: set[int] = set()  # spaces without a Discrete fast path, seeded once each
    k = decisions = 0
    t = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    clock = time.perf_counter() - t
    for _ in range(steps):
        if not env.agents:
            t = time.perf_counter()
            obs, infos = env.reset()
            clock += time.perf_counter() - t
        actions = {}
        for a in acting(env):
            space = env.action_space(a)
            if not isinstance(space, spaces.Discrete) and id(space) not in seeded:
                space.seed(seed + len(seeded))
                seeded.add(id(space))
            o, info = obs[a], infos[a]
            mask = o.get("action_mask") if isinstance(o, dict) else None
            mask = info.get("action_mask", mask)
            actions[a] = sample(space, mask, uniform[k])
            k += 1
        decisions += len(actions)
        t = time.perf_counter()
        obs, _, _, _, infos = env.step(actions)
        clock += time.perf_counter() - t
    if counts is not None:
        counts.append(decisions)
    return steps / clock


def versions(model, steps: int, refs: dict[str, float], pairs: int = 7) -> None:
    """v1 beside v0 on one scenario: decisions/s (v0: env-steps/s x agents deciding per
    step) over ``pairs`` interleaved pairs of runs, so machine noise hits both alike: the
    best of each, and the median and range of the pairs' ratios."""
    # both plain envs (v1's default wraps it so that finished agents wait)
    v0 = object_search_v0.parallel_env(model)
    v1 = object_search_v1.parallel_env(model, finished="leave")
    drive(v0, steps // 4)
    drive(v1, steps // 4)
    best = {"v0": (0.0, 0.0), "v1": (0.0, 0.0)}
    ratios = []
    for _ in range(pairs):
        rates = {}
        for name, env, n in (("v0", v0, steps), ("v1", v1, steps * model.m)):
            counts: list[int] = []
            rate = drive(env, n, counts=counts)
            per_step = counts[0] / n
            rates[name] = rate * per_step
            if rate * per_step > best[name][0] * best[name][1]:
                best[name] = (rate, per_step)
        ratios.append(rates["v1"] / rates["v0"])
    for name, (rate, per_step) in best.items():
        against = "  ".join(f"{rate / r:5.2f}x {k}" for k, r in refs.items())
        print(
            f"  {name}: {rate:8.0f} env-steps/s x {per_step:.2f} decisions/step = "
            f"{rate * per_step:8.0f} decisions/s   (env-steps/s {against})"
        )
    d0, d1 = (best[k][0] * best[k][1] for k in ("v0", "v1"))
    print(f"  v1 / v0 decisions/s: {d1 / d0:.2f} best against best (goal >= 0.9)")
    print(
        f"  v1 / v0 decisions/s over {pairs} interleaved pairs: median "
        f"{float(np.median(ratios)):.2f}, range {min(ratios):.2f}-{max(ratios):.2f}"
    )


class Split:
    """Accumulates the time of simulation (TeamSearch.step) and observation building."""

    def __init__(self, env) -> None:
        self.sim = self.obs = 0.0
        search_step, observe = env.search.step, env._observe

        def timed_step(*args, **kwargs):
            t = time.perf_counter()
            out = search_step(*args, **kwargs)
            self.sim += time.perf_counter() - t
            return out

        def timed_observe(*args, **kwargs):
            t = time.perf_counter()
            out = observe(*args, **kwargs)
            self.obs += time.perf_counter() - t
            return out

        env.search.step, env._observe = timed_step, timed_observe


def simulation_only(model, steps: int, seed: int = 0, fresh_bytes: int = 0) -> float:
    """Microseconds per TeamSearch.step driven directly with random valid operations (no
    env, no observations); with ``fresh_bytes``, a new buffer of that size is written
    between steps, as an env's observations are."""
    from cosearch.search import TeamSearch

    rng, env_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1)
    search = TeamSearch(model)
    search.reset(env_rng)
    nb, n_looks = model.region.neighbours, model.detection.n_looks
    clock, junk = 0.0, None
    for _ in range(steps):
        if not search.live.any():
            search.reset(env_rng)
        ops = {}
        for i in np.flatnonzero(search.live):
            moves = np.flatnonzero(nb[search.states[i].viewpoint] >= 0)
            ops[int(i)] = (int(rng.choice(moves)), int(rng.integers(n_looks)))
        if fresh_bytes:
            junk = np.ones(fresh_bytes // 8)
        t = time.perf_counter()
        search.step(ops, env_rng)
        clock += time.perf_counter() - t
    del junk
    return clock / steps * 1e6


def replay_breakdown(env, steps: int, seed: int = 1) -> dict[str, float]:
    """Per-operation cost of each part of the simulation, replayed on the operations of a
    random rollout: sensing (cached b(., f), EV(f), target test), the agent's Bayes update,
    the broadcast into the examination maps, and the team-consistent belief (both the
    belief of all operations and the time-ordered one behind the anytime area)."""
    rng = np.random.default_rng(seed)
    det = env.model.detection
    ops = []
    obs, _ = env.reset(seed=seed)
    while len(ops) < steps:
        if not env.agents:
            obs, _ = env.reset()
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, _, _, _, infos = env.step(acts)
        for a, act in acts.items():
            i = env.possible_agents.index(a)
            if infos.get(a, {}).get("executed"):
                ops.append((i, env.search.states[i].viewpoint, act % det.n_looks))
    s = env.search
    target = env.model.n // 2
    out = {}
    t = time.perf_counter()
    for _, v, look in ops:  # as TeamSearch.step: full row for the target, support rows
        table = det.table(v)
        cells, b = table.row(look)
        k = int(cells.searchsorted(target))
        _ = k < cells.size and cells[k] == target
        table.update_args(look)
        table.effective_volume(look)
    out["sensing"] = time.perf_counter() - t
    args = [det.table(v).update_args(look) for _, v, look in ops]
    evs = [det.table(v).effective_volume(look) for _, v, look in ops]
    beliefs = [b.copy() for b in s.beliefs]
    t = time.perf_counter()
    for (i, _, _), a in zip(ops, args, strict=True):
        beliefs[i]._update(*a)  # the simulation's path: table rows, checked at build
    out["bayes"] = time.perf_counter() - t
    t = time.perf_counter()
    for (i, _, _), ev in zip(ops, evs, strict=True):
        s.exam._receive(i, ev)  # also counts the redundant cells
    out["broadcast"] = time.perf_counter() - t
    team, area = s.team.copy(), s.team.copy()
    t = time.perf_counter()
    for a in args:
        team._update(*a)
        area._update(*a)
    out["team belief"] = time.perf_counter() - t
    return {k: v / len(ops) for k, v in out.items()}


def simple_spread():
    """(name, module) of MPE's simple_spread: v4 from mpe2 1.2 on, v3 before. A missing
    reference is an error: the figures are ratios against it."""
    try:
        import mpe2
    except ImportError:
        raise SystemExit(
            "the reference env needs mpe2: pip install mpe2 (make bench does)"
        ) from None
    import importlib

    for name in ("simple_spread_v4", "simple_spread_v3"):
        try:
            return name, importlib.import_module(f"mpe2.{name}")
        except ImportError:
            continue
    raise SystemExit(f"mpe2 {getattr(mpe2, '__version__', '?')} has no simple_spread_v4 or v3")


def references(steps: int) -> dict[str, float]:
    out = {}
    name, spread = simple_spread()
    out[name] = drive(spread.parallel_env(), steps)
    try:  # pettingzoo >= 1.28 renames it pursuit_v6 (v5 raises DeprecatedEnv, an ImportError)
        from pettingzoo import sisl

        name = "pursuit_v6" if hasattr(sisl, "pursuit_v6") else "pursuit_v5"
        pursuit = getattr(sisl, name)
        out[name] = drive(pursuit.parallel_env(), max(200, steps // 10))
    except ImportError:
        print('  (pursuit needs pip install "pettingzoo[sisl]")')
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    _kernels.use_numba()  # warm speed: the compiled kernels from the start
    print("references (same run):")
    refs = references(args.steps)
    for k, v in refs.items():
        print(f"  {k:<18} {v:8.0f} env-steps/s")
    office = SearchModel(load_scenario("office"))
    for v in range(len(office.region.viewpoints)):
        office.detection.table(v)
    print("\noffice, random valid actions, v1 (asynchronous) beside v0 (lockstep):")
    versions(office, args.steps, refs)
    cases = [
        ("tiny", {}),
        ("office", {}),
        ("warehouse", {"agents": {"count": 4}}),
        ("warehouse", {}),
    ]
    print("\nobject_search_v0 (detection tables of every viewpoint built before timing):")
    header = "  scenario          agents     n   steps/s  " + "  ".join(f"x{k:<16}" for k in refs)
    print(header + "  sim us/step  obs us/step")
    sims = {}
    for name, overrides in cases:
        model = SearchModel(load_scenario(name, **overrides))
        t = time.perf_counter()
        for v in range(len(model.region.viewpoints)):
            model.detection.table(v)
        build = time.perf_counter() - t
        env = object_search_v0.parallel_env(model)
        rate = drive(env, args.steps)
        env = object_search_v0.parallel_env(model)
        split = Split(env)
        drive(env, args.steps)
        sim, obs = split.sim / args.steps * 1e6, split.obs / args.steps * 1e6
        sims[(name, model.m)] = sim
        ratios = "  ".join(f"{rate / r:<17.2f}" for r in refs.values())
        label = f"{name} (m={model.m})"
        print(
            f"  {label:<17} {model.m:>6} {model.n:>7} {rate:8.0f}  {ratios}  {sim:11.1f}"
            f"  {obs:11.1f}   (tables: {build:.1f} s)"
        )
        if name in ("office", "warehouse") and model.m == 4:
            parts = replay_breakdown(object_search_v0.parallel_env(model), 2000)
            text = ", ".join(f"{k} {v * 1e6:.1f}" for k, v in parts.items())
            print(f"      per operation (us): {text}")
            nbytes = 3 * model.n * 4
            buf = np.zeros(nbytes // 8)
            reps = 200
            t = time.perf_counter()
            for _ in range(reps):
                buf.copy()
            copy = (time.perf_counter() - t) / reps * 1e6
            print(
                f"      obs per agent {obs / model.m:.1f} us for 3 maps of {model.n} cells; "
                f"a plain copy of those {nbytes / 1e3:.0f} kB takes {copy:.1f} us"
            )
    ratio = sims[("warehouse", 4)] / sims[("office", 4)]
    print(f"\nsimulation per step, warehouse / office at 4 agents, inside the env: {ratio:.2f}")
    print("TeamSearch.step alone (no observations), median of 3 runs, us/step:")
    models = [
        SearchModel(load_scenario("office")),
        SearchModel(load_scenario("warehouse", agents={"count": 4})),
    ]
    for model in models:
        for v in range(len(model.region.viewpoints)):
            model.detection.table(v)
    obs_bytes = 2 * models[1].n * 4 * 4  # warehouse: belief + examined maps of 4 agents
    for label, fresh in (("alone", 0), (f"+{obs_bytes / 1e6:.1f} MB written per step", obs_bytes)):
        office, warehouse = (
            float(np.median([simulation_only(m, args.steps, r, fresh) for r in range(3)]))
            for m in models
        )
        print(
            f"  {label:<28} office {office:6.1f}  warehouse {warehouse:6.1f}  "
            f"ratio {warehouse / office:.2f} (goal <= 1.5)"
        )


if __name__ == "__main__":
    main()
