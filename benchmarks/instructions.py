"""Instructions per decision of office v1 and v0, counted by valgrind: a figure that machine
noise hardly moves.

Wall-clock rates on this shared machine move by 10-30 % between runs, which hides a
difference of a few per cent; the instructions a decision executes move by ~1 % (five runs
on 2026-12-14: v1 / v0 0.975-0.991). They do not show cache misses: they tell how much
work a decision is, not how long it takes. Each env is
driven as bench_env.py drives it (:func:`bench_env.drive`: resets included, the same light
sampler) for a short and a long run in two valgrind (cachegrind) processes; the difference
of their instruction counts over the difference of their decisions is the cost of one
decision, start-up and compilation cancelled. Sampling counts too, alike for both envs.
Needs valgrind (``apt install valgrind``); prints a note and exits 0 without it.
Run: ``python benchmarks/instructions.py [--decisions N]`` (about two minutes).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent

CHILD = """
import sys
sys.path.insert(0, {here!r})
from bench_env import drive
from cosearch import SearchModel, _kernels, load_scenario
from cosearch.envs import object_search_v0, object_search_v1
_kernels.use_numba()
model = SearchModel(load_scenario("office"))
for v in range(len(model.region.viewpoints)):
    model.detection.table(v)
env = {{"v0": object_search_v0, "v1": object_search_v1}}[{version!r}].parallel_env(model)
counts = []
drive(env, {steps}, counts=counts)
print("decisions", counts[0])
"""


def count(version: str, steps: int) -> tuple[int, int]:
    """(instructions, decisions) of one process that drives ``version`` for ``steps`` steps."""
    code = CHILD.format(here=str(HERE), version=version, steps=steps)
    proc = subprocess.run(
        ["valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null"]
        + [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONHASHSEED": "0"},  # set and dict orders, so counts repeat
    )
    refs = re.search(r"I\s+refs:\s+([\d,]+)", proc.stderr)
    decisions = re.search(r"decisions (\d+)", proc.stdout)
    if refs is None or decisions is None:
        raise RuntimeError(f"unexpected valgrind output:\n{proc.stderr[-2000:]}")
    return int(refs.group(1).replace(",", "")), int(decisions.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=4000, help="decisions told apart")
    args = parser.parse_args()
    if shutil.which("valgrind") is None:
        print("valgrind not found (apt install valgrind): nothing counted")
        return
    # v1 takes one decision per step, v0 one per live agent (4 on office)
    runs = {"v1": (200, 200 + args.decisions), "v0": (50, 50 + args.decisions // 4)}
    jobs = [(v, s) for v, pair in runs.items() for s in pair]
    with ThreadPoolExecutor(max_workers=2) as pool:
        done = dict(zip(jobs, pool.map(lambda job: count(*job), jobs), strict=True))
    per = {}
    for version, (short, long) in runs.items():
        (i0, d0), (i1, d1) = done[(version, short)], done[(version, long)]
        per[version] = (i1 - i0) / (d1 - d0)
        print(f"  {version}: {per[version]:9.0f} instructions per decision ({d1 - d0} decisions)")
    print(f"  v1 / v0 instructions per decision: {per['v1'] / per['v0']:.3f}")


if __name__ == "__main__":
    main()
