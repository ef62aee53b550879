"""The disk cache of look tables: same tables, rebuilt when corrupt or stale, keyed by all
they depend on."""

import io
import subprocess
import sys
import zipfile
from types import SimpleNamespace

import numpy as np
import pytest

from cosearch import SearchModel, load_scenario, table_cache
from cosearch import region as region_module


def tables_equal(a, b) -> bool:
    return (
        all(
            np.array_equal(getattr(x, k), getattr(y, k))
            for x, y in ((a.b, b.b), (a.ev, b.ev))
            for k in ("data", "indices", "indptr")
        )
        and np.array_equal(a.sensed, b.sensed)
        and np.array_equal(a.upd_cells, b.upd_cells)
    )


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COSEARCH_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_cached_tables_equal_built_ones_and_bad_files_are_rebuilt(cache):
    det = SearchModel(load_scenario("tiny")).detection
    built = det._build(0)
    first = det.table(0)  # built, then written
    files = list(cache.rglob("viewpoint_0.npz"))
    assert len(files) == 1 and tables_equal(first, built)
    fresh = SearchModel(load_scenario("tiny")).detection
    assert fresh.cache_key == det.cache_key
    assert tables_equal(fresh.table(0), built)  # read back
    path = files[0]
    good = path.read_bytes()
    for bad in (b"", good[: len(good) // 2], b"PK\x03\x04 garbage", good[:-30] + b"\0" * 30):
        path.write_bytes(bad)
        again = SearchModel(load_scenario("tiny")).detection
        assert table_cache.load_table(again.cache_key, 0, again.n_looks, again.region.n) is None
        assert tables_equal(again.table(0), built)  # rebuilt ...
        assert table_cache.load_table(
            again.cache_key, 0, again.n_looks, again.region.n
        )  # ... and rewritten
    # a file of another model (stale key) in its place is not trusted
    other = SearchModel(load_scenario("tiny", camera={"pans_deg": 3})).detection
    assert other.cache_key != det.cache_key
    table_cache.save_table(other.cache_key, 0, built.b, built.ev, built.sensed)
    stale = cache / other.cache_key[:32] / "viewpoint_0.npz"
    path.write_bytes(stale.read_bytes())
    assert table_cache.load_table(det.cache_key, 0, det.n_looks, det.region.n) is None


def test_the_key_covers_what_the_tables_depend_on(cache):
    base = SearchModel(load_scenario("tiny")).detection.cache_key
    for override in (
        {"camera": {"tilts_deg": [-30, 10]}},
        {"camera": {"zooms_deg": [[60, 45], [30, 20]]}},
        {
            "recognizers": [
                {"name": "fast", "time": 0.5, "detection": {"peak": 0.7, "near": 0.2, "far": 2.5}}
            ]
        },
        {"robot": {"camera_height": 0.8}},
        {"region": {"furniture": []}},
        {"target": {"surface_weights": {"floor": 1.0, "table": 0.0}}},  # the support
    ):
        assert SearchModel(load_scenario("tiny", **override)).detection.cache_key != base, override
    # what tables do not depend on leaves the key alone
    assert SearchModel(load_scenario("tiny", budget=5.0)).detection.cache_key == base


def test_off_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("COSEARCH_CACHE", "off")
    assert table_cache.cache_dir() is None
    monkeypatch.chdir(tmp_path)
    SearchModel(load_scenario("tiny")).detection.table(0)
    assert not list(tmp_path.rglob("*.npz"))


def test_threads_sharing_a_model_keep_the_cache_consistent(tmp_path, monkeypatch):
    """Six threads miss the same viewpoints at once (cold disk cache): before the lock, every
    duplicate build was counted and the byte count drifted (9.7 MB counted, 0.6 MB held)."""
    import threading

    monkeypatch.setenv("COSEARCH_CACHE", str(tmp_path))
    model = SearchModel(load_scenario("office"), cache_bytes=3 * 2**20)
    det = model.detection
    barrier = threading.Barrier(6)
    errors = []

    def work():
        barrier.wait()
        try:
            for v in (0, 1, 2, 0, 3, 4, 5, 6, 7, 1):
                det.table(v)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert det.cached_bytes == sum(t.nbytes for t in det._tables.values())
    assert det.cached_bytes <= 3 * 2**20 or len(det._tables) == 1


def test_the_cache_removes_what_it_counted_even_if_a_table_changes(tmp_path, monkeypatch):
    """Issue 31 #19: the byte count once drifted from the tables held. A table's size was a
    property read again at eviction; scipy can swap a matrix's index arrays (sort, format
    checks), which changed it. The count added is now the count removed, so the byte count
    is exact whatever a table does while it is cached (here: under threads, with every
    cached table's index arrays swapped as scipy would)."""
    import threading

    monkeypatch.setenv("COSEARCH_CACHE", str(tmp_path))
    det = SearchModel(load_scenario("office"), cache_bytes=2 * 2**20).detection
    barrier = threading.Barrier(4)

    def work(k):
        barrier.wait()
        for v in [(k + i) % 12 for i in range(30)]:
            tab = det.table(v)
            tab.b.indices = tab.b.indices.copy()  # no longer the array ``cells`` is
            tab.omega  # noqa: B018 - a lazily derived matrix, as ES reads it

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert det.cached_bytes == sum(det._sizes.values())
    assert set(det._sizes) == set(det._tables)
    for v in range(12, 40):  # evict everything held during the threads
        det.table(v)
    assert det.cached_bytes == sum(det._sizes[v] for v in det._tables)
    assert det.cached_bytes == sum(t.nbytes for t in det._tables.values())


def _floor(region) -> dict:
    return {name: getattr(region, name) for name in ("labels", *region_module._FLOOR)}


def test_a_cached_region_equals_a_built_one_and_a_bad_entry_is_rebuilt(cache):
    scenario = load_scenario("office")
    built = region_module.build_region(scenario.region, scenario.robot)  # built, then written
    files = list((cache / "regions").glob("*.npz"))
    assert len(files) == 1
    read = region_module.build_region(scenario.region, scenario.robot)
    for name, value in _floor(built).items():
        assert (
            np.array_equal(getattr(read, name), value) and getattr(read, name).dtype == value.dtype
        )
    good = files[0].read_bytes()
    robot = scenario.robot
    parts = [scenario.region, robot.camera_height, robot.clearance + 0.1, robot.viewpoint_spacing]
    other = table_cache.model_key(parts, "regions", region_module.REGION_FORMAT)
    assert other != read_key(scenario)
    assert table_cache.load_arrays("regions", other, region_module._FLOOR, 1 << 30) is None
    # truncated, garbage, or arrays that do not fit the grid: rebuilt, then rewritten
    arrays = {name: getattr(built, name) for name in region_module._FLOOR}
    wrong = dict(arrays, viewpoints=arrays["viewpoints"][:, ::-1].copy())  # (ix, iy) swapped
    for bad in (b"", good[: len(good) // 2], b"PK\x03\x04 garbage", None):
        if bad is None:
            files[0].unlink()
            table_cache.save_arrays("regions", read_key(scenario), wrong)
        else:
            files[0].write_bytes(bad)
        again = region_module.build_region(scenario.region, scenario.robot)
        for name, value in _floor(built).items():
            assert np.array_equal(getattr(again, name), value), name
        assert files[0].read_bytes() == good
    # a cached region skips the heavy imports (a fresh process reads it)
    code = (
        "import sys; from cosearch import load_scenario, build_region; "
        "s = load_scenario('office'); build_region(s.region, s.robot); "
        "print('scipy.ndimage' in sys.modules, 'scipy.sparse.csgraph' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def read_key(scenario) -> str:
    """The cache key of office's region (as build_region computes it)."""
    robot = scenario.robot
    parts = [scenario.region, robot.camera_height, robot.clearance, robot.viewpoint_spacing]
    return table_cache.model_key(parts, "regions", region_module.REGION_FORMAT)


def _npz_claiming(key: str, member: str, header_shape: tuple[int, ...], payload: bytes) -> bytes:
    """An .npz whose ``member`` has a .npy header claiming ``header_shape`` float64."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        with z.open("key.npy", "w") as f:
            np.lib.format.write_array(f, np.array(key))
        with z.open("viewpoint.npy", "w") as f:
            np.lib.format.write_array(f, np.array(0))
        head = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            head, {"descr": "<f8", "fortran_order": False, "shape": header_shape}
        )
        z.writestr(member + ".npy", head.getvalue() + payload)
    return buf.getvalue()


def test_a_cache_file_that_claims_or_inflates_to_huge_arrays_is_rebuilt(cache):
    """Issue 31 #6: a 300-byte file whose header claims a huge array, or a deflated member
    that expands to far more than the table can hold, raised an uncaught MemoryError (and
    every later run failed until the file was deleted)."""
    det = SearchModel(load_scenario("tiny")).detection
    built = det._build(0)
    det.table(0)
    (path,) = cache.rglob("viewpoint_0.npz")
    key = det.cache_key
    claims = _npz_claiming(key, "b_data", (1 << 50,), b"")
    inflates = _npz_claiming(key, "b_data", (1 << 25,), bytes(8 << 25))  # 256 MiB of zeros
    assert len(claims) < 1000 and len(inflates) < (1 << 20)
    for bad in (claims, inflates):
        path.write_bytes(bad)
        assert table_cache.load_table(key, 0, det.n_looks, det.region.n) is None
        again = SearchModel(load_scenario("tiny")).detection
        assert tables_equal(again.table(0), built)  # rebuilt and rewritten
        assert table_cache.load_table(key, 0, det.n_looks, det.region.n) is not None
    # the region cache: the same bound
    scenario = load_scenario("tiny")
    region_module.build_region(scenario.region, scenario.robot)
    (regions,) = (cache / "regions").glob("*.npz")
    good = regions.read_bytes()
    rkey = str(np.load(regions)["key"])
    regions.write_bytes(_npz_claiming(rkey, "path_length", (1 << 50,), b""))
    region_module.build_region(scenario.region, scenario.robot)
    assert regions.read_bytes() == good


def test_cached_rows_must_be_integer_and_sorted(cache):
    """Issue 31 #14: rows with unsorted cells or a float indptr were trusted (and the
    compiled bisection assumes sorted rows)."""
    det = SearchModel(load_scenario("tiny")).detection
    built = det._build(0)
    key, looks, n = det.cache_key, det.n_looks, det.region.n
    b = built.b
    row = int(np.flatnonzero(np.diff(b.indptr) > 1)[0])
    a, z = b.indptr[row], b.indptr[row + 1]
    swapped = b.indices.copy()
    swapped[[a, a + 1]] = swapped[[a + 1, a]]  # two cells of one row out of order
    for indices, indptr in ((swapped, b.indptr), (b.indices, b.indptr.astype(np.float64))):
        # the arrays as a corrupt file holds them (scipy would sort or cast them)
        bad = SimpleNamespace(data=b.data, indices=indices, indptr=indptr)
        table_cache.save_table(key, 0, bad, built.ev, built.sensed)
        assert table_cache.load_table(key, 0, looks, n) is None
        again = SearchModel(load_scenario("tiny")).detection
        assert tables_equal(again.table(0), built)  # rebuilt
    assert z > a
    table_cache.save_table(key, 0, b, built.ev, built.sensed)
    assert table_cache.load_table(key, 0, looks, n) is not None
