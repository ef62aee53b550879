"""Hostile scenarios, YAML and tables: a clear error naming the key or file, before any big
allocation (``Limits``), and a mutation fuzz over the shipped scenarios."""

from __future__ import annotations

import copy
import dataclasses
import io
import os
import tracemalloc
import zipfile
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from cosearch import Scenario, ScenarioError, SearchModel, load_scenario
from cosearch.envs import object_search_v1
from cosearch.scenario import LIMITS, Limits
from cosearch.sensing import TableDetection

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "cosearch" / "configs" / "scenarios"
# peak Python/numpy allocation allowed while refusing a hostile input
REFUSAL_BYTES = 20 * 2**20


def _refused(fn, match: str):
    """fn() raises ScenarioError matching ``match`` and allocates little on the way."""
    tracemalloc.start()
    try:
        with pytest.raises(ScenarioError, match=match):
            fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < REFUSAL_BYTES, peak


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        # 6.6 GiB before: the viewpoint x floor shortest-path table of a 0.1 m grid
        ({"region": {"size": [100, 75, 2.5], "cell_size": 0.1}}, r"region\.size .* cells"),
        ({"region": {"size": [4e6, 4e6, 2.5]}}, r"region\.size .*at most 2,000,000"),
        # found by make fuzz: huge finite floats overflowed an int conversion
        ({"region": {"size": [4.5e307, 7.5, 2.5]}}, r"region\.size .*4\.5e\+307"),
        ({"agents": {"count": 1, "starts": [[9e307, 0.75]]}}, r"agents\.starts\[0\] .*outside"),
        ({"region": {"size": [50, 50, 2.5], "cell_size": 0.25}}, r"Limits\.viewpoint"),
        ({"camera": {"pans_deg": 10**9}}, r"camera\.pans_deg must lie in \[1, 4096\]"),
        ({"camera": {"pans_deg": 512, "tilts_deg": list(range(-80, 80, 10))}}, r"Limits\.looks"),
        ({"region": {"cell_size": 0.125}, "camera": {"pans_deg": 100}}, r"Limits\.look_cells"),
        ({"camera": {"tilts_deg": [1.0] * 200_000}}, r"camera\.tilts_deg"),
        ({"agents": {"count": 10**9}}, r"agents\.count must be <= 64"),
        ({"budget": 10**9}, r"budget .*Limits\.operations"),
        ({"budget": 10**5000}, r"budget must be finite"),
        (
            {
                "camera": {"picture_time": 0, "update_time": 0},
                "recognizers": [
                    {"name": "r", "time": 0, "detection": {"peak": 0.5, "near": 0, "far": 3}}
                ],
            },
            r"camera\.picture_time",
        ),
        ({"region": {"walls": [{"start": [0, 1], "end": [1, 1]}] * 20_000}}, r"region\.walls"),
        ({"region": {"colour": "x" * 10**6}}, r"unknown key region\.colour"),
        ({"region": {1: 2}}, r"unknown key region\.1"),
        (
            {"target": {"surface_weights": {"floor": 0, "desk": 0, "shelf": 0, "table": 0}}},
            r"surface_weights",
        ),
    ],
)
def test_resource_limits_refuse_before_allocating(overrides, match):
    _refused(lambda: SearchModel(load_scenario("office", **overrides)), match)


def test_error_messages_show_a_bounded_preview():
    big = {"a": [list(range(1000))] * 1000}
    with pytest.raises(ScenarioError) as err:
        load_scenario("tiny", region={"walls": [big]})
    assert "walls[0]" in str(err.value) and len(str(err.value)) < 400


def test_larger_limits_admit_what_the_defaults_refuse():
    big = {"region": {"size": [60, 40, 2.5]}}
    with pytest.raises(ScenarioError, match="Limits.viewpoint"):
        load_scenario("office", **big)
    roomy = dataclasses.replace(LIMITS, viewpoints=10**5, viewpoint_floor=10**9, look_cells=10**9)
    assert load_scenario("office", limits=roomy, **big).region.size[0] == 60
    small = Limits(cells=1_000)
    with pytest.raises(ScenarioError, match="at most 1,000"):
        load_scenario("office", limits=small)


def _alias_bomb(levels: int = 9) -> str:
    text = "a0: &a0 [" + ", ".join(['"xxxxxxxxxx"'] * 9) + "]\n"
    for k in range(1, levels):
        text += f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]\n"
    return text + f"name: *a{levels - 1}\n"


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (
            _alias_bomb().encode(),
            r"scenario: a5\[0\].*more than 100,000 values",
        ),  # 1 KB, 9^9 strings
        (b"a: &a [*a]\n", r"aliases expanded|deeper than"),  # a list that holds itself
        (("a: " + "[" * 5000 + "]" * 5000 + "\n").encode(), r"nests deeper than 32"),
        (b"name: \xff\xfe\n", r"not UTF-8 text \(byte 6"),
        (b"budget: 1" + b"0" * 5000 + b"\n", r"bad\.yaml: line 1: an integer of 5,001 digits"),
        (b"# " + b"x" * (LIMITS.yaml_bytes + 1), r"larger than 1,048,576 bytes"),
        (b"region: [1, 2\n", r"YAML error in .*bad\.yaml"),
        (b"!!python/object/apply:os.system ['true']\n", r"YAML error"),
        (b"- 1\n- 2\n", r"must hold a mapping"),
    ],
)
def test_hostile_yaml_files(tmp_path, content, match):
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    _refused(lambda: load_scenario(path), match)


def _npz_with_header(path: Path, shape: tuple, descr: str = "<f8", data: bytes = b"") -> None:
    """An .npz whose b0 declares ``shape`` (and holds only ``data``)."""
    with zipfile.ZipFile(path, "w") as z:
        for k, n in (("theta", 5), ("delta", 5), ("l", 5)):
            buf = io.BytesIO()
            np.save(buf, np.linspace(0.1, 1.0, n))
            z.writestr(f"{k}.npy", buf.getvalue())
        buf = io.BytesIO()
        header = {"descr": descr, "fortran_order": False, "shape": shape}
        np.lib.format.write_array_header_1_0(buf, header)
        z.writestr("b0.npy", buf.getvalue() + data)


def _good_table(path: Path, compressed: bool = False) -> bytes:
    axes = {k: np.linspace(0.1, 1.0, 5) for k in ("theta", "delta", "l")}
    (np.savez_compressed if compressed else np.savez)(path, **axes, b0=np.full((5, 5, 5), 0.5))
    return path.read_bytes()


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda p: _npz_with_header(p, (1000, 1000, 400), data=b"\0" * 2**21), r"400,000,000"),
        (lambda p: _npz_with_header(p, (5, 5, 5), data=b"\0" * 10), r"does not hold the 125"),
        (lambda p: _npz_with_header(p, (5, 5, 5), "<c16", b"\0" * 2000), r"real numbers"),
        (lambda p: _npz_with_header(p, (5, 5, 5), "|O"), r"real numbers|pickle|Object"),
        (lambda p: p.write_bytes(b""), r"not a readable \.npz"),
        (lambda p: p.write_bytes(_good_table(p)[:300]), r"not a readable \.npz"),
        (lambda p: np.save(p, np.zeros(3)) or os.replace(f"{p}.npy", p), r"not a readable"),
        (lambda p: _corrupt(p, compressed=False), r"Bad CRC"),
        (lambda p: _corrupt(p, compressed=True), r"not a readable \.npz"),
        (lambda p: np.savez(p, theta=np.zeros(3)), r"lacks array 'delta'"),
    ],
)
def test_damaged_tables_give_one_error_naming_the_file(tmp_path, make, match):
    path = tmp_path / "t.npz"
    make(path)
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=match) as err:
            TableDetection.load(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert str(path) in str(err.value) and "\n" not in str(err.value)
    assert peak < REFUSAL_BYTES, peak


def _corrupt(path: Path, compressed: bool) -> None:
    raw = bytearray(_good_table(path, compressed))
    raw[len(raw) // 2] ^= 0xFF  # inside b0's data
    path.write_bytes(bytes(raw))


def test_a_scenario_with_a_damaged_table_names_the_recognizer(tmp_path):
    data = yaml.safe_load((CONFIGS / "tiny.yaml").read_text())
    data["recognizers"][0]["detection"] = {"kind": "table", "file": "t.npz"}
    (tmp_path / "t.npz").write_bytes(b"junk")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError, match=r"recognizers '.*': detection table .*t\.npz"):
        SearchModel(load_scenario(tmp_path / "s.yaml"))


# -- the mutation fuzz -----------------------------------------------------------------------

# small bounds: every mutated scenario that validates is also built, quickly
FUZZ_LIMITS = Limits(cells=40_000, agent_cells=400_000, looks=512, look_cells=4_000_000)
FUZZ_EXAMPLES = int(os.environ.get("COSEARCH_FUZZ_EXAMPLES", "300"))
_BASES = {
    name: yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())
    for name in ("tiny", "tiny_dp", "office")
}


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, (*prefix, i))


HOSTILE = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.sampled_from([0, 1, -1, 2, 10**5000, 10**9]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1e-12, 1e12, -0.0, 0.5, 1.0, 179.9, 360.0]),
    st.text(max_size=12),
    st.lists(st.floats(-10, 10) | st.integers(-3, 3), max_size=5),
    st.dictionaries(st.text(max_size=6), st.integers(-2, 2), max_size=3),
    st.builds(lambda n: [[0.5, 0.5]] * n, st.integers(0, 5000)),
)


@st.composite
def mutated(draw):
    """A shipped scenario with 1-3 mutations; also the key names along each mutated path
    (the error must name one of them)."""
    name = draw(st.sampled_from(sorted(_BASES)))
    data = copy.deepcopy(_BASES[name])
    paths = [p for p in _paths(data) if p]
    touched: set[str] = set()
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(paths))
        parent = data
        try:
            for k in path[:-1]:
                parent = parent[k]
            op = draw(st.sampled_from(["replace", "replace", "delete", "add", "grow"]))
            last = path[-1]
            if op == "replace":
                parent[last] = draw(HOSTILE)
            elif op == "delete" and isinstance(parent, dict):
                del parent[last]
            elif op == "add" and isinstance(parent, dict):
                key = draw(st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=6))
                parent[key] = draw(HOSTILE)
                touched.add(key)
            elif op == "grow" and isinstance(parent[last], list):
                parent[last] = parent[last] * draw(st.integers(2, 300))
            else:
                continue
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed the path
        touched.update(str(k) for k in path if isinstance(k, str))
    return name, data, touched


@settings(
    max_examples=FUZZ_EXAMPLES,
    # a generous bound against hangs (a 4e6 m grid used to hang), not a speed test
    deadline=timedelta(seconds=20),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(mutated())
def test_fuzzed_scenarios_are_valid_or_name_a_key(case):
    """Only two outcomes: a model that builds, or one ScenarioError that names a key the
    mutations touched (every other exception is a bug); a refusal allocates little."""
    name, data, touched = case
    tracemalloc.start()
    try:
        scenario = Scenario.from_dict(data, base_dir=CONFIGS, limits=FUZZ_LIMITS)
        model = SearchModel(scenario)
    except ScenarioError as exc:
        _, peak = tracemalloc.get_traced_memory()
        message = str(exc)
        assert "\n" not in message and len(message) < 600, message
        assert any(k in message for k in touched), (sorted(touched), message)
        assert peak < REFUSAL_BYTES, (peak, message)
        event("refused")
        return
    finally:
        tracemalloc.stop()
    event("valid")
    assert model.n <= FUZZ_LIMITS.cells
    assert np.isclose(model.truth.sum(), 1.0)
    # a valid model also runs: a few decisions of v1 on it
    env = object_search_v1.parallel_env(model)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        if not env.agents:
            break
        (agent,) = env.deciding
        action = int(rng.choice(np.flatnonzero(obs[agent]["action_mask"])))
        obs, _, _, _, infos = env.step({agent: action})
        assert np.isfinite(infos[agent]["p_detect"])


# -- checked public hot paths ----------------------------------------------------------------


def _small_belief():
    from cosearch.belief import Belief

    return Belief(np.array([0.2, 0.3, 0.1, 0.4]))  # 3 cells and c_out


@pytest.mark.parametrize(
    ("idx", "vals", "miss", "match"),
    [
        ([3], [0.5], None, r"idx must lie in \[0, 3\), got values in \[3, 3\]"),  # c_out's slot
        ([10**6], [0.5], None, r"idx must lie in \[0, 3\)"),  # numba wrote out of bounds
        ([-1], [0.5], None, r"idx must lie in \[0, 3\)"),  # numpy wrapped to c_out
        ([0.0], [0.5], None, r"idx must be a 1-D integer array"),
        ([[0]], [[0.5]], None, r"idx must be a 1-D integer array"),
        ([1, 1], [0.5, 0.5], None, r"idx must hold distinct"),
        ([0], [np.nan], None, r"vals must be finite"),
        ([0], [1.5], None, r"vals must lie in \[0, 1\]"),
        ([0], [-0.1], None, r"vals must lie in \[0, 1\]"),
        ([0, 1], [0.5], None, r"vals must have the shape of idx"),
        ([0], [0.5], [0.4], r"miss must equal 1 - vals"),
        ([0], [0.5 + 0j], None, r"vals must hold real numbers"),
    ],
)
def test_belief_update_checks_its_arguments(idx, vals, miss, match):
    belief = _small_belief()
    before = belief.probabilities()
    with pytest.raises(ValueError, match=match):
        belief.update(np.array(idx), np.array(vals), None if miss is None else np.array(miss))
    np.testing.assert_array_equal(belief.probabilities(), before)  # nothing was written
    if miss is None:  # P(f) reads the same arguments
        with pytest.raises(ValueError, match=match):
            belief.detection_probability(np.array(idx), np.array(vals))


def test_belief_update_still_updates_after_the_checks():
    belief = _small_belief()
    assert belief.update(np.array([2, 0]), np.array([0.5, 0.25])) == pytest.approx(0.1)
    np.testing.assert_allclose(belief.probabilities(), [0.15, 0.3, 0.05, 0.4] / np.float64(0.9))


def test_examination_maps_check_indices():
    from cosearch.team import DeliveredExamination, ExaminationMaps

    exam = ExaminationMaps(3, 5)
    for args, match in (
        ((0, np.array([5])), r"ev_cells must lie in \[0, 5\)"),
        ((0, np.array([-1])), r"ev_cells must lie in \[0, 5\)"),
        ((0, np.array([1, 1])), r"ev_cells must hold distinct"),
        ((3, np.array([1])), r"sender must lie in \[0, 3\)"),
        ((-1, np.array([1])), r"sender must lie in \[0, 3\)"),
        ((True, np.array([1])), r"sender must be an integer"),
    ):
        with pytest.raises(ValueError, match=match):
            exam.receive(*args)
    assert not exam.counts.any() and not exam.total.any()
    assert exam.receive(1, np.array([0, 4])) == 0
    with pytest.raises(ValueError, match=r"cells must lie in \[0, 5\)"):
        exam.others_at(0, np.array([-1]))
    with pytest.raises(ValueError, match=r"agent must lie in \[0, 3\)"):
        exam.others(-1)
    with pytest.raises(ValueError, match=r"other must lie"):
        exam.of(0, 3)
    np.testing.assert_array_equal(exam.others_at(0, np.array([4, 1])), [1, 0])
    delivered = DeliveredExamination(3, 5)
    with pytest.raises(ValueError, match=r"receivers must lie in \[0, 3\)"):
        delivered.deliver([0, 3], np.array([1]))
    with pytest.raises(ValueError, match=r"ev_cells must lie"):
        delivered.deliver([0], np.array([7]))
    assert not delivered.counts.any()


def test_search_steps_refuse_out_of_range_operations():
    from cosearch.events import EventSearch
    from cosearch.search import TeamSearch

    model = SearchModel(load_scenario("tiny"))
    team = TeamSearch(model)
    team.reset(np.random.default_rng(0))
    L = model.detection.n_looks
    for ops, match in (
        ({0: (-1, -1)}, r"move of agent 0 must lie in \[0, 9\)"),  # wrapped to (8, L - 1)
        ({0: (0, L)}, rf"look of agent 0 must lie in \[0, {L}\)"),
        ({0: (1.5, 0)}, r"move of agent 0 must be an integer"),
        ({5: (0, 0)}, r"agent must lie in \[0, 2\)"),
        ({-1: (0, 0)}, r"agent must lie in \[0, 2\)"),
    ):
        with pytest.raises(ValueError, match=match):
            team.step(ops, np.random.default_rng(0))
    assert not team.log and (team.clocks == 0).all()
    event = EventSearch(model)
    event.reset(np.random.default_rng(0))
    for move, look in ((-1, 0), (0, -1), (0, 1.5), (9, 0)):
        with pytest.raises(ValueError, match=r"\(move, look\) must be integers"):
            event.decide(move, look, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"start must lie"):
        model.cost.travel_time(-1, 0)
    with pytest.raises(ValueError, match=r"look must lie"):
        model.detection.look_components(-1)


def test_audit_round_3_low_cases():
    """Issue 31 #11, #12, #15, #16: each passed its checks (or was refused) wrongly."""
    from cosearch.distributions import uniform_prior

    # 11: a spacing beyond the region once reached build_region's IndexError
    with pytest.raises(ScenarioError, match="viewpoint_spacing 6e\\+18 m must be at most the"):
        object_search_v1.parallel_env("tiny", robot={"viewpoint_spacing": 6e18})
    # 12: p_out outside [0, 1] or NaN gave negative or NaN probabilities
    region = SearchModel(load_scenario("tiny")).region
    for bad in (1.5, -0.1, float("nan")):
        with pytest.raises(ValueError, match="p_out must be a probability in \\[0, 1\\]"):
            uniform_prior(region, p_out=bad)
    p = uniform_prior(region, p_out=0.25)
    assert np.all(p >= 0) and p.sum() == pytest.approx(1.0) and p[-1] == 0.25
    # 15: walls and furniture that no cell of the region holds were dropped silently
    base = yaml.safe_load((CONFIGS / "tiny.yaml").read_text())
    size = base["region"]["size"]
    for key, item, match in (
        ("walls", {"start": [size[0] + 1, 0.0], "end": [size[0] + 1, 1.0]}, "walls\\[0\\]"),
        ("walls", {"start": [0.0, -2.0], "end": [1.0, -2.0]}, "walls\\[0\\]"),
        ("furniture", {"kind": "table", "min": [0, size[1] + 1, 0], "max": [1, size[1] + 2, 1]},
         "furniture\\[0\\]"),
    ):  # fmt: skip
        data = copy.deepcopy(base)
        data["region"][key] = [item]
        with pytest.raises(ScenarioError, match=f"{match} lies wholly outside the region"):
            Scenario.from_dict(data, base_dir=CONFIGS)
    # 16: NumPy scalars are numbers in every section
    env = object_search_v1.parallel_env(
        "tiny",
        communication={"loss": np.float32(0.25), "delay": np.float64(1.0)},
        budget=np.int64(20),
    )
    assert env.search.communication.loss == pytest.approx(0.25) and env.model.scenario.budget == 20


def test_the_public_numeric_entry_points_survive_a_fuzz():
    """Issue 31: every public numeric entry point (single envs, vector env, the compiled
    engine's calls, decode_observation, the scenario overrides) under arbitrary arguments
    works or raises a ValueError / TypeError / RuntimeError, in its own process, so that a
    segfault or a heap abort fails this test instead of killing the suite
    (tests/fuzz_entry_points.py; ``make fuzz`` runs it with more examples)."""
    import subprocess
    import sys

    examples = os.environ.get("COSEARCH_FUZZ_EXAMPLES", "200")
    script = Path(__file__).with_name("fuzz_entry_points.py")
    out = subprocess.run(
        [sys.executable, str(script), "--examples", examples],
        capture_output=True,
        text=True,
        timeout=3600,
    )
    assert out.returncode == 0, (out.returncode, out.stdout[-2000:], out.stderr[-4000:])
    assert out.stdout.count("no defect") == 4, out.stdout
