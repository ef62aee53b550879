"""Cold start: a fresh process imports cosearch.envs, builds office and takes 1,000 random
valid v1 decisions; wall time with the look tables in the disk cache and without it.
Prints figures (not a timed test). Run: ``python benchmarks/cold_start.py``."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

CODE = """
import numpy as np
from cosearch.envs import object_search_v1
env = object_search_v1.parallel_env('office')
obs, infos = env.reset(seed=0)
rng = np.random.default_rng(0)
for _ in range(1000):
    if not env.agents:
        obs, infos = env.reset()
    a = env.deciding[0]
    obs, *_ = env.step({a: int(rng.choice(np.flatnonzero(obs[a]['action_mask'])))})
"""


def wall(env: dict) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", CODE], env=env, check=True)
    return time.perf_counter() - t


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, COSEARCH_CACHE=cache)
        cold = wall(env)  # builds the tables and writes them
        warm = min(wall(env) for _ in range(2))
    off = wall(dict(os.environ, COSEARCH_CACHE="off"))
    print(f"import + office + 1,000 v1 decisions in a fresh process: cache empty {cold:.2f} s,")
    print(f"  cache warm {warm:.2f} s, cache off {off:.2f} s")


if __name__ == "__main__":
    main()
