"""Random-action soak with invariant checks: NaN count, violations and memory.

Runs random valid actions (drawn from each observation's action mask) for a number of
agent-steps (decisions), resetting on episode end, and checks after every step: every
observation, reward and numeric info finite and inside its space; a non-empty mask; team
P[F] in [0, 1] and never decreasing within an episode; clocks within the budget K; the
belief map plus its c_out entry summing to 1; v1's rewards >= 0; at episode end, the area
under P[F](t) in [0, 1]. Prints the counts and the resident memory at the start (after a
warm-up) and the end. Run: ``python benchmarks/soak.py --steps 1000000`` (``make soak``).
"""

from __future__ import annotations

import argparse
import math
import time
from collections import Counter

import numpy as np

from cosearch import SearchModel, load_scenario
from cosearch.envs import native_env

TOL = 1e-5  # float32 observations


def rss_mib() -> float:
    """Resident set size of this process (Linux /proc), MiB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return math.nan


def _check_observation(obs: dict, space, bad: Counter) -> int:
    """Counts NaNs and out-of-space values of one observation; returns its NaN count."""
    nans = 0
    for key, value in obs.items():
        arr = np.asarray(value)
        if arr.dtype.kind == "f":
            n = int(np.count_nonzero(np.isnan(arr)))
            nans += n
            if n == 0:
                box = space[key]
                if arr.min() < box.low.min() - TOL or arr.max() > box.high.max() + TOL:
                    bad[f"observation[{key!r}] outside its space"] += 1
    if "action_mask" in obs and not np.any(obs["action_mask"]):
        bad["empty action mask"] += 1
    outside = float(obs["vector"][7])  # the agent's own p(c_out)
    if abs(float(obs["belief"].sum(dtype=np.float64)) + outside - 1.0) > 1e-3:
        bad["belief map + c_out does not sum to 1"] += 1
    return nans


def soak(scenario: str = "office", version: str = "v1", steps: int = 10_000, seed: int = 0) -> dict:
    """Runs ``steps`` agent-steps; returns the counts (``nan``, ``violations`` by kind,
    ``episodes``, ``agent_steps``) and the memory and time figures."""
    model = SearchModel(load_scenario(scenario))
    env = native_env(version)(model)
    space = env.observation_space(env.possible_agents[0])
    rng = np.random.default_rng(seed)
    budget = model.scenario.budget
    bad: Counter = Counter()
    nans = done_steps = episodes = 0
    rss_start = None
    t0 = time.perf_counter()
    while done_steps < steps:
        obs, _ = env.reset(seed=seed + episodes)
        episodes += 1
        last_p = 0.0
        while env.agents:
            acting = env.deciding if version == "v1" else list(env.agents)
            actions = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in acting}
            obs, rewards, _, _, infos = env.step(actions)
            done_steps += len(actions)
            for o in obs.values():
                nans += _check_observation(o, space, bad)
            for r in rewards.values():
                if not math.isfinite(r):
                    nans += 1
                elif r < 0.0 and version == "v1":  # v1's rewards are q (1 - t / K) >= 0
                    bad["negative reward"] += 1
            for info in infos.values():
                for key, value in info.items():
                    if isinstance(value, float) and math.isnan(value) and key != "found_time":
                        nans += 1
            p = env.search.team_detection_probability
            if not 0.0 <= p <= 1.0 + 1e-12:
                bad["P[F] outside [0, 1]"] += 1
            if p < last_p - 1e-12:
                bad["P[F] decreased"] += 1
            last_p = p
            if np.any(np.asarray(env.search.clocks) > budget + 1e-9):
                bad["a clock passed the budget"] += 1
            if rss_start is None and done_steps >= min(steps // 10, 20_000):
                rss_start = rss_mib()  # after the warm-up: look tables built, numba compiled
        # the normalised area under the team's P[F](t) (v1's expected return is not bounded
        # per episode: only its expectation, J, lies in [0, 1])
        if not 0.0 <= env.search.area <= 1.0 + 1e-9:
            bad["area under P[F] outside [0, 1]"] += 1
    elapsed = time.perf_counter() - t0
    return {
        "agent_steps": done_steps,
        "episodes": episodes,
        "nan": nans,
        "violations": dict(bad),
        "rss_start_mib": rss_start if rss_start is not None else rss_mib(),
        "rss_end_mib": rss_mib(),
        "seconds": elapsed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="agent-steps per version")
    parser.add_argument("--scenario", default="office")
    parser.add_argument("--env", default="v1", choices=["v1", "v0", "both"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for version in ("v1", "v0") if args.env == "both" else (args.env,):
        r = soak(args.scenario, version, args.steps, args.seed)
        total = sum(r["violations"].values())
        print(
            f"{args.scenario} {version}: {r['agent_steps']:,} agent-steps, {r['episodes']:,} "
            f"episodes in {r['seconds']:.0f} s; NaN {r['nan']}; violations {total} "
            f"{r['violations'] or ''}; RSS {r['rss_start_mib']:.0f} MiB after warm-up -> "
            f"{r['rss_end_mib']:.0f} MiB at the end"
        )


if __name__ == "__main__":
    main()
