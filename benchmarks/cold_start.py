"""Cold start: a fresh process imports cosearch.envs, builds office and takes 1,000 random
valid v1 decisions; wall time with the look tables in the disk cache and without it, beside
a plain 4-agent PettingZoo env (MPE simple_spread_v4, v3 before mpe2 1.2; N = 4, 1,000
random steps) run the same way in the same run, and the import of ``cosearch.envs`` alone.
Prints figures (not a timed test). Run: ``python benchmarks/cold_start.py``
(the reference needs ``pip install mpe2``; it is skipped with a note without it)."""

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


REFERENCE = """
try:
    from mpe2 import simple_spread_v4 as spread
except ImportError:  # mpe2 before 1.2
    from mpe2 import simple_spread_v3 as spread
env = spread.parallel_env(N=4)
obs, infos = env.reset(seed=0)
for _ in range(1000):
    if not env.agents:
        obs, infos = env.reset()
    obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
"""


def wall(env: dict, code: str = CODE) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], env=env, check=True)
    return time.perf_counter() - t


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, COSEARCH_CACHE=cache)
        cold = wall(env)  # builds the tables and writes them
        warm = min(wall(env) for _ in range(2))
    off = wall(dict(os.environ, COSEARCH_CACHE="off"))
    imports = min(wall(dict(os.environ), "import cosearch.envs") for _ in range(3))
    python = min(wall(dict(os.environ), "pass") for _ in range(3))
    print(f"import + office + 1,000 v1 decisions in a fresh process: cache empty {cold:.2f} s,")
    print(f"  cache warm {warm:.2f} s, cache off {off:.2f} s (goal <= 1.5 s warm)")
    print(f"  import cosearch.envs alone {imports:.2f} s (python itself {python:.2f} s)")
    try:
        import mpe2  # noqa: F401
    except ImportError:  # the figure is a ratio against it: no reference, no figure
        raise SystemExit(
            "the reference env needs mpe2: pip install mpe2 (make bench does)"
        ) from None
    ref = min(wall(dict(os.environ), REFERENCE) for _ in range(2))
    print(
        f"  simple_spread (N = 4), import + 1,000 random steps: {ref:.2f} s; "
        f"office warm / reference {warm / ref:.2f}"
    )


if __name__ == "__main__":
    main()
