"""Core speed figures: Bayes update vs n, b(., f) cold and cached, batch scoring.

Prints figures (not a timed test). Run: ``python benchmarks/bench_core.py``.
"""

from __future__ import annotations

import os
import time

import numpy as np
from scipy import sparse

from cosearch import Belief, SearchModel, _kernels, load_scenario


def per_call(fn, repeats: int = 5, number: int = 2000) -> float:
    """Best-of-``repeats`` mean seconds per call of ``fn`` over ``number`` calls."""
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t) / number)
    return best


def bench_bayes(
    rng: np.random.Generator, k: int = 500, label: str = "", index: type = np.intp
) -> None:
    """The update the simulation runs (``Belief._update``: a look table's rows, checked when
    the table was built; rows in ``index``, the dtype the tables use on that path), and the
    public ``update``, which checks its inputs at O(k)."""
    print(f"Bayes update (lazy normaliser), |Omega(f)| = {k}, {label}:")
    times = {}
    for n in (5_000, 100_000, 1_000_000):
        belief = Belief(np.full(n + 1, 1.0 / (n + 1)))
        rows = [np.sort(rng.choice(n, size=k, replace=False)) for _ in range(64)]
        rows = [r.astype(index) for r in rows]
        vals = [rng.uniform(0.0, 0.3, size=k) for _ in range(64)]
        miss = [1.0 - v for v in vals]
        i = iter(range(10**9))

        def step(belief=belief, rows=rows, vals=vals, miss=miss, i=i):
            j = next(i) % 64
            belief._update(rows[j], vals[j], miss[j])

        def checked(belief=belief, rows=rows, vals=vals, i=i):
            j = next(i) % 64
            belief.update(rows[j], vals[j])

        times[n] = per_call(step)
        public = per_call(checked, number=500)
        print(f"  n = {n:>9,}: {times[n] * 1e6:7.2f} us/update  (public update, checked: "
              f"{public * 1e6:.2f} us)")  # fmt: skip
    print(f"  ratio n=1e6 / n=5e3: {times[1_000_000] / times[5_000]:.2f} (goal < 1.5)")


def bench_detection() -> None:
    # the build itself, not a read of the disk cache (benchmarks/cold_start.py times that)
    os.environ["COSEARCH_CACHE"] = "off"
    scenario = load_scenario("office")
    model = SearchModel(scenario)
    det = model.detection
    t = time.perf_counter()
    det.visible_from(0)
    vis = time.perf_counter() - t
    t = time.perf_counter()
    det.detection(0, 0)
    cold = time.perf_counter() - t
    cached = per_call(lambda: det.detection(0, 0), number=20000)
    print("b(., f) on office (4 agents, 144 looks per viewpoint), disk cache off:")
    print(f"  visibility of one viewpoint (voxel traversal): {vis * 1e3:.1f} ms")
    print(
        f"  cold b(., f) incl. visibility and all {det.n_looks} looks of its viewpoint: "
        f"{cold * 1e3:.1f} ms ({cold / det.n_looks * 1e3:.2f} ms per look)"
    )
    print(f"  cached b(., f): {cached * 1e6:.2f} us")
    t = time.perf_counter()
    for v in range(len(model.region.viewpoints)):
        det.table(v)
    print(
        f"  all {len(model.region.viewpoints)} viewpoints: {time.perf_counter() - t:.2f} s, "
        f"{det.cached_bytes / 2**20:.1f} MiB cached"
    )
    tables = [det.table(v).b for v in range(14)]
    B = sparse.vstack(tables, format="csr")[:2000]
    belief = Belief(np.full(model.n + 1, 1.0 / (model.n + 1)))
    score = per_call(lambda: belief.score(B), number=200)
    print(
        f"  score {B.shape[0]} candidate actions ({B.nnz / B.shape[0]:.0f} nnz avg) as one "
        f"sparse product: {score * 1e3:.3f} ms"
    )


def main() -> None:
    _kernels.use_numba()  # the compiled kernels now, not after SWITCH_AFTER calls
    compiled = _kernels.update
    _kernels.update = _kernels.update_numpy  # Belief.update looks the kernel up per call
    bench_bayes(np.random.default_rng(0), label="numpy path (the core without extras)")
    _kernels.update = compiled
    if _kernels.HAVE_NUMBA:
        bench_bayes(np.random.default_rng(0), label="numba path (cosearch[fast])", index=np.int32)
    bench_detection()


if __name__ == "__main__":
    main()
