"""The upper bounds on J side by side on every suite scenario: the per-cell bound (the target's
cell known, :func:`cosearch.limits.j_upper_bound`) and the coverage bound (one set of looks
for every cell, :func:`cosearch.limits.j_coverage_bound`), each without and with the
episode's starts, on the suite's first episodes (its seeds). The tightest valid bound of an
episode is the least of the four. Prints one table and, with --out DIR, writes DIR/bounds.json.

    python benchmarks/bounds.py --episodes 2 --seed 0 --out docs/results/bounds
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=2, help="episodes per scenario (seeds)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenarios", default=None, help="comma-separated suite entries (all)")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)

    from cosearch.envs import object_search_v1
    from cosearch.layouts import search_models
    from cosearch.limits import j_coverage_bound, j_upper_bound
    from cosearch.suite import load_suite

    entries = load_suite()
    names = args.scenarios.split(",") if args.scenarios else list(entries)
    unknown = [n for n in names if n not in entries]
    if unknown:
        print(f"error: unknown suite scenario {unknown[0]!r}; known: {list(entries)}")
        return 2
    started = time.perf_counter()
    rows: dict[str, dict[str, float]] = {}
    kinds = ("per_cell", "per_cell_starts", "coverage", "coverage_starts")
    print(f"{'scenario':<22}" + "".join(f"{k:>17}" for k in (*kinds, "tightest")))
    for name in names:
        env = object_search_v1.parallel_env(search_models(entries[name].load()))
        got: dict[str, list[float]] = {k: [] for k in (*kinds, "tightest")}
        for s in range(args.seed, args.seed + args.episodes):
            env.reset(seed=s)  # the episode's layout (env.model) and starts
            model, starts = env.model, env.search.episode.starts
            b = {
                "per_cell": j_upper_bound(model),
                "per_cell_starts": j_upper_bound(model, starts=starts),
                "coverage": j_coverage_bound(model)[0],
                "coverage_starts": j_coverage_bound(model, starts=starts)[0],
            }
            for k, v in b.items():
                got[k].append(v)
            got["tightest"].append(min(b.values()))
        rows[name] = {k: float(np.mean(v)) for k, v in got.items()}
        print(f"{name:<22}" + "".join(f"{rows[name][k]:17.4f}" for k in (*kinds, "tightest")))
    mean = {k: float(np.mean([r[k] for r in rows.values()])) for k in (*kinds, "tightest")}
    print(f"{'suite mean':<22}" + "".join(f"{mean[k]:17.4f}" for k in (*kinds, "tightest")))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        meta = vars(args) | {"seconds": time.perf_counter() - started}
        data = {"meta": meta, "scenarios": rows, "suite": mean}
        (out / "bounds.json").write_text(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
