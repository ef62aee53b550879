"""Cold build of a layout family's look tables into an empty disk cache, then the warm read.

Prints the wall time of ``LayoutSet.build_tables`` for the scenario's train split (with 1
or more worker processes), the time per layout, the cache size on disk, and the time to
read every table of every layout back from the cache in this process. Run:
``python benchmarks/layout_build.py [--scenario office_procgen] [--count 64] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from cosearch import load_scenario
from cosearch.layouts import LayoutSet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="office_procgen")
    parser.add_argument("--count", type=int, default=64)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["COSEARCH_CACHE"] = cache  # empty: every table is built
        scenario = load_scenario(args.scenario, layouts={"count": args.count})
        cold = LayoutSet(scenario).build_tables(workers=args.workers)
        files = [p for p in Path(cache).rglob("*") if p.is_file()]
        size = sum(p.stat().st_size for p in files)
        t0 = time.perf_counter()
        warm = LayoutSet(scenario)
        viewpoints = sum(len(warm.model(k).region.viewpoints) for k in range(args.count))
        for k in range(args.count):
            warm.model(k).detection.sensed_matrix  # noqa: B018 - reads every table
        read = time.perf_counter() - t0
    print(
        f"{args.scenario}: {args.count} layouts ({viewpoints} viewpoints) built cold in "
        f"{cold:.1f} s with {args.workers} worker(s) ({cold / args.count:.2f} s per layout of "
        f"wall time); cache {size / 2**20:.0f} MiB in {len(files)} files "
        f"({size / 2**20 / args.count:.1f} MiB per layout); read back in {read:.1f} s"
    )


if __name__ == "__main__":
    main()
