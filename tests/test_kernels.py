"""The numba and numpy paths of the hot loops agree bit for bit (cosearch._kernels)."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from cosearch import _kernels

pytestmark = pytest.mark.skipif(not _kernels.HAVE_NUMBA, reason="numba is not installed")


@pytest.fixture(autouse=True)
def numba_kernels():
    """The comparisons below need the compiled kernels, which a process loads only after
    SWITCH_AFTER calls."""
    assert _kernels.use_numba()


def test_update_kernels_agree():
    rng = np.random.default_rng(0)
    for _ in range(50):
        n = int(rng.integers(5, 300))
        w = rng.random(n + 1) * (rng.random(n + 1) < 0.8)
        w[rng.random(n + 1) < 0.05] = 1e-260  # below the flush threshold after an update
        idx = np.sort(rng.choice(n, size=int(rng.integers(1, n)), replace=False)).astype(np.intp)
        vals = rng.random(idx.size)
        a, b = w.copy(), w.copy()
        ra = _kernels.update_numpy(a, idx, vals, 1 - vals, float(w.sum()))
        rb = _kernels.update(b, idx, vals, 1 - vals, float(w.sum()))
        assert ra == rb  # bit for bit: both sum in index order
        np.testing.assert_array_equal(a, b)
    full = np.array([0.5, 0.5, 0.0])
    for fn in (_kernels.update_numpy, _kernels.update):  # a certain detection changes nothing
        w = full.copy()
        fn(w, np.array([0, 1]), np.array([1.0, 1.0]), np.array([0.0, 0.0]), 1.0)
        np.testing.assert_array_equal(w, full)


def test_update3_is_three_updates():
    """The fused kernel of the v1 completion equals three single updates, numba and numpy,
    including one weight vector whose update is certain (left as it is)."""
    rng = np.random.default_rng(2)
    n = 200
    idx = np.sort(rng.choice(n, size=40, replace=False)).astype(np.int32)
    ws = [rng.random(n + 1) for _ in range(3)]
    ws[2][:] = 0.0
    ws[2][idx] = 1.0 / idx.size  # all its mass on the look's cells: certain where vals = 1
    for fn in (_kernels.update3, _kernels.update3_numpy):
        for vals in (rng.random(idx.size), np.ones(idx.size)):
            single = [w.copy() for w in ws]
            fused = [w.copy() for w in ws]
            totals = [float(w.sum()) for w in ws]
            want = [
                _kernels.update(w, idx, vals, 1 - vals, t)
                for w, t in zip(single, totals, strict=True)
            ]
            got = fn(*fused, idx, vals, 1 - vals, *totals)
            np.testing.assert_allclose(got, want, rtol=1e-13)
            for a, b in zip(single, fused, strict=True):
                np.testing.assert_array_equal(a, b)


def test_broadcast_kernels_agree():
    rng = np.random.default_rng(1)
    for _ in range(50):
        n = 100
        row = rng.integers(0, 3, n).astype(np.int32)
        total = row + rng.integers(0, 3, n).astype(np.int32)
        ev = np.sort(rng.choice(n, size=30, replace=False)).astype(np.intp)
        r1, t1, r2, t2 = row.copy(), total.copy(), row.copy(), total.copy()
        assert _kernels.broadcast_numpy(r1, t1, ev) == _kernels.broadcast(r2, t2, ev)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(t1, t2)


ROLLOUT = """
import json, os, sys, numpy as np
from cosearch import _kernels
from cosearch.envs import object_search_v0
switch = int(os.environ.get("SWITCH_AFTER", "0"))
if switch:
    _kernels.SWITCH_AFTER = switch
elif not os.environ.get("COSEARCH_NUMPY_KERNELS"):
    _kernels.use_numba()
env = object_search_v0.parallel_env("office")
rng = np.random.default_rng(0)
out = []
for ep in range(3):
    obs, _ = env.reset(seed=ep)
    while env.agents:
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(acts)
    s = env.search
    top = float(s.beliefs[0].probabilities()[:-1].max())
    out.append([s.team_detection_probability, s.area, float(s.clocks.sum()),
                int(s.exam.total.sum()), s.found_by, top])
used = _kernels._state["numba"]
print(json.dumps({"numba": used, "calls": _kernels._state["calls"], "out": out,
                  "loaded": "numba" in sys.modules}))
"""


def _rollout(**env_vars: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "COSEARCH_NUMPY_KERNELS"}
    out = subprocess.run(
        [sys.executable, "-c", ROLLOUT],
        env={**env, **env_vars},
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def test_env_rollouts_are_the_same_bit_for_bit_with_numba_without_it_and_switching():
    """Three office episodes: numba kernels from the start, numpy throughout, and numpy
    until the 200th kernel call, numba after it (in the first episode) give the same numbers
    exactly; numba is not even imported by a process that never switches."""
    compiled = _rollout()
    numpy_only = _rollout(COSEARCH_NUMPY_KERNELS="1")
    switching = _rollout(SWITCH_AFTER="200")
    assert compiled["numba"] and not numpy_only["numba"] and switching["numba"]
    assert not numpy_only["loaded"]
    assert switching["calls"] == 200  # counted up to the switch, then numba's
    assert compiled["out"] == numpy_only["out"] == switching["out"]


def test_a_numba_that_does_not_import_leaves_the_numpy_kernels():
    code = (
        "from cosearch import _kernels; _kernels._compile = lambda: None; "
        "print(_kernels.use_numba(), _kernels.HAVE_NUMBA, "
        "_kernels.update3 is _kernels.update3_numpy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False", "True"]


def test_map_kernels_agree():
    """The observation maps' kernels: a support belief scattered into float32 cells (the rest
    cleared, or left as it was), and the examined fraction E / (1 + E) refreshed at changed
    cells (repeats included) or at all, and copied."""
    rng = np.random.default_rng(3)
    n = 500
    cells = np.sort(rng.choice(n, size=120, replace=False)).astype(np.intp)
    off = np.setdiff1d(np.arange(n), cells)
    w = rng.random(cells.size + 1)
    for clear in (True, False):
        outs = [np.full(n, 7.0, np.float32) for _ in range(2)]
        _kernels.scatter_scaled_numpy(outs[0], cells, w, 1.0 / 3.7, clear)
        _kernels.scatter_scaled(outs[1], cells, w, 1.0 / 3.7, clear)
        np.testing.assert_array_equal(outs[0], outs[1])
        np.testing.assert_array_equal(outs[0][off], 0.0 if clear else 7.0)
        np.testing.assert_array_equal(outs[0][cells], (w[:-1] / 3.7).astype(np.float32))
    changed = rng.integers(0, n, 80).astype(np.intp)  # with repeats
    minus = rng.integers(0, 3, n).astype(np.int32)
    plus = minus + rng.integers(0, 5, n).astype(np.int32)  # E = plus - minus >= 0
    frac = rng.random(n).astype(np.float32)
    fracs = [frac.copy(), frac.copy()]
    maps = [np.empty(n, np.float32) for _ in range(2)]
    _kernels.examined_fraction_numpy(fracs[0], changed, plus, minus, maps[0])
    _kernels.examined_fraction(fracs[1], changed, plus, minus, maps[1])
    np.testing.assert_array_equal(fracs[0], fracs[1])
    np.testing.assert_array_equal(maps[0], maps[1])
    e = (plus - minus)[changed].astype(np.float32)
    np.testing.assert_array_equal(maps[0][changed], e / (e + np.float32(1.0)))
    untouched = np.setdiff1d(np.arange(n), changed)
    np.testing.assert_array_equal(maps[0][untouched], frac[untouched])
    np.testing.assert_array_equal(maps[0], fracs[0])
    # every cell at once (a first read): the same values as the refresh at all n cells
    every = [(frac.copy(), np.empty(n, np.float32)) for _ in range(3)]
    _kernels.examined_fraction_all_numpy(every[0][0], plus, minus, every[0][1])
    _kernels.examined_fraction_all(every[1][0], plus, minus, every[1][1])
    _kernels.examined_fraction(every[2][0], np.arange(n), plus, minus, every[2][1])
    for f, out in every[1:]:
        np.testing.assert_array_equal(f, every[0][0])
        np.testing.assert_array_equal(out, every[0][1])


def test_look_sums_equal_scipys_product_bit_for_bit():
    """P(f) of every look by the compiled CSR kernel and by scipy's product: the same sums
    in the same order, on random matrices (empty rows included) and on an office table."""
    from scipy import sparse

    from cosearch import SearchModel, load_scenario

    rng = np.random.default_rng(5)
    office = SearchModel(load_scenario("office")).detection.table(3).b_support
    mats = [office]
    for _ in range(5):
        m = sparse.random(40, 90, density=0.2, format="csr", random_state=rng)
        keep = np.ones(40)
        keep[3] = 0.0  # an empty row
        m = (sparse.diags(keep) @ m).tocsr()
        m.eliminate_zeros()
        mats.append(m)
    assert office.nnz > 1000 and mats[1].indptr[3] == mats[1].indptr[4]
    for m in mats:
        weights = rng.random((m.shape[1], 2)) * (rng.random((m.shape[1], 1)) < 0.9)
        a, b = np.full((m.shape[0], 2), np.nan), np.full((m.shape[0], 2), np.nan)
        _kernels.look_sums_numpy(m, weights, a)
        _kernels.look_sums(m, weights, b)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, m @ weights)


def test_action_feature_rows_compiled_equal_numpy_bit_for_bit():
    """The action features' compiled pass against the numpy reference: random values with
    invalid moves, infeasible looks, no feasible look at all and no sensible mass left."""
    from cosearch.envs.features import action_feature_rows, action_feature_rows_numpy
    from cosearch.knowledge import ActionValues

    rng = np.random.default_rng(8)
    cases = 0
    for trial in range(40):
        moves, looks = 9, 24
        dests = rng.integers(-1, 30, moves)
        p_own = rng.random((moves, looks)) ** 3
        p_new = p_own * (rng.random((moves, looks)) < 0.7)
        time = 1.0 + rng.random((moves, looks)) * 20
        time[dests < 0] = np.inf
        fits = (dests >= 0)[:, None] & (rng.random((moves, looks)) < 0.8)
        if trial % 10 == 0:
            fits[:] = False  # nothing feasible
        sensible = rng.random(30) * (trial % 7 != 0)  # sometimes no sensible mass
        closer = rng.normal(0, 2.0, moves)
        values = ActionValues(p_own, p_new, time, fits, sensible, closer)
        got = action_feature_rows(values, dests, 1.5)
        want = action_feature_rows_numpy(values, dests, 1.5)
        assert got.dtype == want.dtype == np.float32 and got.shape == (moves * looks, 8)
        np.testing.assert_array_equal(got, want)
        cases += bool(fits.any()) and bool(sensible.max() > 0)
    assert cases > 20


def test_nearest_square_distance_kernels_agree():
    """The misleading priors' distances: each cell's squared distance to the nearest pick,
    compiled and numpy, on contiguous and strided coordinates (and no picks: inf)."""
    rng = np.random.default_rng(6)
    centres = rng.random((250, 3)) * [20.0, 15.0, 2.0]
    for xyz in (np.ascontiguousarray(centres.T), centres.T):
        for spots in (3, 1, 0):
            picks = rng.random((4, spots, 3)) * [20.0, 15.0, 2.0]
            a, b = np.empty((4, 250)), np.empty((4, 250))
            _kernels.nearest_square_distance_numpy(xyz, picks, a)
            _kernels.nearest_square_distance(xyz, picks, b)
            np.testing.assert_array_equal(a, b)
            if spots:
                d = ((xyz.T[None, :, None, :] - picks[:, None, :, :]) ** 2).sum(axis=-1)
                np.testing.assert_allclose(a, d.min(axis=2), rtol=1e-12)
            else:
                assert np.isinf(a).all()


# five steps of tiny with action features: the core's kernels (Bayes, broadcast, maps) and
# the action values and feature rows
TINY_STEPS = """
env = object_search_v1.parallel_env("tiny", action_features=True)
obs, _ = env.reset(seed=3)
for _ in range(5):
    acts = {a: int(np.flatnonzero(o["action_mask"])[0]) for a, o in obs.items()}
    obs, *_ = env.step(acts)
"""

FULL_DISK = (
    """
import errno, json, warnings
import numpy as np
import torch
from numba.core import caching

def full(self, key, data):
    raise OSError(errno.ENOSPC, "No space left on device")

caching.IndexDataCacheFile.save = full  # every cache file numba writes
warnings.simplefilter("always")
with warnings.catch_warnings(record=True) as caught:
    from cosearch import _kernels
    from cosearch.agents.fused_scoring import fused_scores
    from cosearch.envs import object_search_v1
    assert _kernels.use_numba()
"""
    + textwrap.indent(TINY_STEPS, "    ")
    + """    g = torch.Generator().manual_seed(0)
    rows = torch.rand(4, 30, 6, generator=g)
    p = [torch.randn(*s, generator=g, requires_grad=True) for s in ((8, 6), (8,), (4, 8))]
    fused_scores(rows, *p).sum().backward()
messages = [str(c.message) for c in caught if "could not write its cache" in str(c.message)]
print(json.dumps({"warned": len(messages), "grad": bool(torch.isfinite(p[0].grad).all())}))
"""
)


def test_a_numba_cache_that_cannot_be_written_costs_a_warning_not_a_crash(tmp_path):
    """A full disk (numba's cache writes raise ENOSPC): the core's, the env's and the
    training kernels all run, compiled in memory, and the process is warned once."""
    pytest.importorskip("torch")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}  # nothing cached: every kernel compiles
    out = subprocess.run([sys.executable, "-c", FULL_DISK], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout) == {"warned": 1, "grad": True}
    assert not any(tmp_path.rglob("*.nbi"))  # nothing was written


def _run_cached(code: str, cache: Path) -> str:
    """Run ``code`` in a fresh process with numba's cache in ``cache``; its stdout."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


CACHED_RUN = """
import json, warnings
import numpy as np
warnings.simplefilter("always")
with warnings.catch_warnings(record=True) as caught:
    from cosearch import _kernels
    assert _kernels.use_numba()
    w, idx, vals = np.ones(6), np.array([1, 2]), np.array([0.5, 0.25])
    removed = _kernels.update(w, idx, vals, 1.0 - vals, 6.0)
messages = [str(c.message) for c in caught if "numba could not" in str(c.message)]
print(json.dumps({"removed": removed, "w": w.tolist(), "messages": messages}))
"""


@pytest.mark.parametrize("part", ["index", "data"])
def test_a_corrupt_numba_cache_is_a_miss_that_the_next_compile_repairs(tmp_path, part):
    """A truncated index (.nbi) or garbage data (.nbc) in numba's cache: the process
    compiles instead (one warning naming the kernel), and the next one loads cleanly."""

    def run() -> dict:
        return json.loads(_run_cached(CACHED_RUN, tmp_path))

    first = run()
    assert first["messages"] == [] and first["removed"] == 0.75
    assert first["w"] == [1.0, 0.5, 0.75, 1.0, 1.0, 1.0]
    files = list(tmp_path.rglob("*.nbi" if part == "index" else "*.nbc"))
    assert files
    for f in files:
        f.write_bytes(f.read_bytes()[:20] if part == "index" else b"garbage\n")
    damaged = run()
    assert {k: damaged[k] for k in ("removed", "w")} == {k: first[k] for k in ("removed", "w")}
    assert len(damaged["messages"]) == 1 and "could not read its cache" in damaged["messages"][0]
    assert run() == first  # repaired: loaded without a warning


EVERY_KERNEL = (
    """
import numpy as np
from cosearch import _kernels
from cosearch.envs import object_search_v1
from cosearch.envs.vector import ObjectSearchVectorEnv
assert _kernels.use_numba()
"""
    + TINY_STEPS
    + """vec = ObjectSearchVectorEnv(2, "tiny")
assert vec.engine == "compiled"
vec.reset(seed=0)
for _ in range(5):
    vec.step(vec.action_masks().argmax(axis=1))
"""
)


def test_every_kernel_loads_from_numbas_cache_in_the_next_process(tmp_path):
    """A second process compiles nothing: numba writes no new cache file. (A kernel that
    calls another one defined in a closure misses its cache in every process, since
    numba keys it on the captured dispatcher, and adds one file each time.)"""

    def run() -> set[str]:
        _run_cached(EVERY_KERNEL, tmp_path)
        return {str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*.nb[ci]")}

    first = run()
    assert any("update3" in f for f in first) and any("_batched_kernels" in f for f in first)
    assert run() == first


def test_numba_kernels_hold_the_flush_threshold():
    pytest.importorskip("numba")
    from cosearch import _numba_kernels  # imported only: the process's kernels stay as they are

    assert _numba_kernels.FLUSH == _kernels.FLUSH
