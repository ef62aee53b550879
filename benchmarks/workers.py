"""Env copies in one process vs split over two (cosearch.agents.sb3_env.ProcessVecEnv).

Prints figures (not a timed test), both measured in the same run on ``office`` v1:
the SB3 adapter's env-steps/s with random valid actions (sampling outside the clock), and
the wall time of a short PPO run (``train.py`` defaults of the shipped config office_ppo).
Run: ``python benchmarks/workers.py [--steps N] [--train_steps N]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time

import numpy as np

from cosearch import SearchModel, _kernels, load_scenario
from cosearch.agents.ppo import TrainConfig, train
from cosearch.agents.sb3_env import DecisionVecEnv, ProcessVecEnv
from cosearch.envs import object_search_v1


def vec_rate(venv, steps: int) -> float:
    """Slot-steps per second of ``steps`` VecEnv steps (each steps every slot)."""
    rng = np.random.default_rng(0)
    venv.reset()
    clock = 0.0
    for _ in range(steps):
        actions = np.array([rng.choice(np.flatnonzero(m)) for m in venv.action_masks()])
        t = time.perf_counter()
        venv.step(actions)
        clock += time.perf_counter() - t
    return steps * venv.num_envs / clock


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="VecEnv steps per run")
    parser.add_argument("--copies", type=int, default=8)
    parser.add_argument("--train_steps", type=int, default=8192, help="PPO agent-steps")
    args = parser.parse_args()
    _kernels.use_numba()  # warm speed: the compiled kernels from the start
    model = SearchModel(load_scenario("office"))

    def make():  # as the shipped config office_ppo builds it
        return object_search_v1.parallel_env(model, map_view="2d", action_features=True)

    DecisionVecEnv(make, args.copies, seed=0).reset()  # warm the shared look tables
    rates = {}
    for workers in (1, 2):
        if workers == 1:
            venv = DecisionVecEnv(make, args.copies, seed=0)
        else:
            venv = ProcessVecEnv(DecisionVecEnv, make, args.copies, workers, seed=0)
        vec_rate(venv, 50)  # warm-up: tables of the viewpoints first visited
        rates[workers] = vec_rate(venv, args.steps)
        venv.close()
        print(f"adapter, {workers} process(es): {rates[workers]:8.0f} env-steps/s")
    print(f"adapter speed-up 2 vs 1: {rates[2] / rates[1]:.2f}x")

    base = TrainConfig.load("office_ppo")
    walls = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            config = dataclasses.replace(
                base,
                total_timesteps=args.train_steps,
                workers=workers,
                run_dir=tmp,
                run_name=f"w{workers}",
                checkpoint_every=10**9,
            )
            t = time.perf_counter()
            train(config, log=lambda *_: None)
            walls[workers] = time.perf_counter() - t
            rate = args.train_steps / walls[workers]
            print(f"PPO, {workers} process(es): {walls[workers]:6.1f} s, {rate:6.0f} agent-steps/s")
    print(f"PPO speed-up 2 vs 1: {walls[1] / walls[2]:.2f}x")


if __name__ == "__main__":
    main()
