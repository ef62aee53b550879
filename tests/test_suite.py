"""The out-of-distribution suite: its file, its summary's arithmetic and evaluate.py suite."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosearch.agents.suite import summarize_suite
from cosearch.scenario import ScenarioError
from cosearch.suite import load_suite, suite_path

ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return subprocess.run(
        [sys.executable, str(ROOT / "evaluate.py"), "suite", *args], capture_output=True, text=True
    )


@pytest.mark.parametrize("suite", [None, "ood", "traps"])
def test_every_suite_entry_loads_and_none_is_a_training_scenario(suite):
    entries = load_suite(suite)
    assert len(entries) >= (5 if suite == "traps" else 12)
    for e in entries.values():
        s = e.load()
        # the pretrained PPO trained on office_procgen's train layouts: never that here
        assert not (s.layouts is not None and s.layouts.split == "train"), e.name
        if suite == "traps":  # beyond the fixed-size models: a team of four on 40 x 30
            assert s.agents.count != 4 or s.region.size[:2] != (10.0, 7.5), e.name
    expected = {"two_wings", "solo_far_room"} if suite == "traps" else {"far_room", "test_layouts"}
    assert expected <= set(entries)


def test_a_suite_is_a_shipped_name_or_a_file():
    with pytest.raises(ScenarioError, match=r"unknown suite 'nope'; shipped: \['ood', 'traps'\]"):
        suite_path("nope")
    out = run("--suite", "traps", "--list")
    assert out.returncode == 0 and "two_wings" in out.stdout and "test_layouts" not in out.stdout
    bad = run("--suite", "nope", "--list")
    assert bad.returncode == 2 and "error: unknown suite 'nope'" in bad.stderr


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a: {scenario: office, bogus: 1}", "entry 'a' .* got \\['bogus'\\]"),
        ("a: {override: {}}", "needs a scenario name"),
        ("a: {scenario: office, override: [1]}", "override mapping"),
        ("[]", "non-empty mapping"),
        ("a: {scenario: office, override: {budget: -1}}", "suite entry 'a'.*budget"),
    ],
)
def test_a_malformed_suite_is_named(tmp_path, text, message):
    path = tmp_path / "suite.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message):
        for e in load_suite(path).values():
            e.load()


def test_summary_by_hand():
    """Two scenarios, three episodes: the best simple rule is chosen per scenario, the
    headroom is paired, the suite mean averages the scenario means and its CI adds the
    scenarios' variances."""
    runs = {
        "a": {"rate": [0.5, 0.6, 0.7], "paper": [0.4, 0.5, 0.9], "planner": [0.6, 0.7, 0.8],
              "bound": [0.9, 0.9, 0.9]},
        "b": {"rate": [0.2, 0.2, 0.2], "paper": [0.3, 0.3, 0.3], "planner": [0.3, 0.4, 0.5],
              "bound": [0.8, 0.8, 0.8]},
    }  # fmt: skip
    s = summarize_suite(runs, "rate")
    a, b = s["scenarios"]["a"], s["scenarios"]["b"]
    assert a["best_rule"] == "rate" and b["best_rule"] == "paper"  # means 0.6 vs 0.6: first
    assert a["planner_minus_best_rule"][0] == pytest.approx(0.1)
    assert b["planner_minus_best_rule"][0] == pytest.approx(0.1)
    assert b["bound_minus_planner"][0] == pytest.approx(0.4)
    suite = s["suite"]
    assert suite["planner"]["j"] == pytest.approx((0.7 + 0.4) / 2)
    assert suite["bound"]["j"] == pytest.approx(0.85)
    assert suite["planner_minus_best_rule"]["j"] == pytest.approx(0.1)
    d = suite["paper"]["minus_baseline"]
    se_a = np.std([-0.1, -0.1, 0.2], ddof=1) / np.sqrt(3)  # scenario b's differences: no spread
    assert d[0] == pytest.approx((0.0 + 0.1) / 2)
    assert d[2] - d[0] == pytest.approx(1.96 * se_a / 2)


def test_suite_list_and_errors():
    out = run("--list")
    assert out.returncode == 0 and "far_room" in out.stdout and "test_layouts" in out.stdout
    bad = run("--scenarios", "nowhere")
    assert bad.returncode == 2 and "error: unknown suite scenario ['nowhere']" in bad.stderr
    bad = run("--policies", "rate", "--baseline", "paper")
    assert bad.returncode == 2 and "error: --baseline 'paper' is not in" in bad.stderr


def test_suite_runs_and_writes(tmp_path):
    out = run(
        "--scenarios", "far_room", "--policies", "rate,greedy", "--episodes", "2",
        "--out", str(tmp_path),
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "suite mean" in out.stdout
    data = json.loads((tmp_path / "suite.json").read_text())
    far = data["summary"]["scenarios"]["far_room"]
    assert far["j"]["rate"][0] < far["j"]["bound"][0]
    assert (tmp_path / "suite.png").stat().st_size > 0
    assert (tmp_path / "suite.csv").read_text().startswith("scenario,policy,j")


def test_the_headroom_is_over_the_best_planner_present():
    runs = {
        "a": {"rate": [0.5, 0.6], "planner": [0.6, 0.7], "planner_approach": [0.8, 0.8],
              "bound": [0.9, 0.9]},
        "b": {"rate": [0.5, 0.6], "planner": [0.6, 0.7], "planner_approach": [0.5, 0.6],
              "bound": [0.9, 0.9]},
    }  # fmt: skip
    s = summarize_suite(runs, "rate")
    a, b = s["scenarios"]["a"], s["scenarios"]["b"]
    assert (a["best_planner"], b["best_planner"]) == ("planner_approach", "planner")
    assert a["planner_minus_best_rule"][0] == pytest.approx(0.25)
    assert b["planner_minus_best_rule"][0] == pytest.approx(0.1)
    assert a["bound_minus_planner"][0] == pytest.approx(0.1)
    assert s["suite"]["planner_minus_best_rule"]["j"] == pytest.approx(0.175)


def _tiny_runs(factory_b=None):
    from cosearch.agents.heuristics import ENV_OPTIONS, POLICIES
    from cosearch.envs import object_search_v1
    from cosearch.layouts import search_models
    from cosearch.scenario import load_scenario

    runs_in = []
    for name, budget in (("tiny", 10.0), ("tiny_short", 6.0)):
        model = search_models(load_scenario("tiny", budget=budget))
        specs = {
            p: (POLICIES[p], ENV_OPTIONS.get(p, {})) for p in ("rate", "planner_approach", "sweep")
        }
        if factory_b is not None and name == "tiny_short":
            specs["broken"] = (factory_b, {})

        def make_env(model=model, **kw):
            return object_search_v1.parallel_env(model, **kw)

        runs_in.append((name, (model, make_env, specs)))
    return runs_in


def test_scenarios_in_forked_workers_give_the_same_table():
    from cosearch.agents.suite import run_suite_table

    one, s1 = run_suite_table(_tiny_runs(), 3, 5, "rate")
    ticks = []
    tick = lambda d, t: ticks.append((d, t))  # noqa: E731
    two, s2 = run_suite_table(_tiny_runs(), 3, 5, "rate", progress=tick, workers=2)
    assert one == two and s1 == s2
    assert list(two) == ["tiny", "tiny_short"]  # the suite's order, whichever ends first
    assert sorted(ticks) == [(9, 18), (18, 18)]
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        run_suite_table(_tiny_runs(), 3, 5, "rate", workers=0)


def test_a_failing_worker_names_its_scenario():
    from cosearch.agents.suite import run_suite_table

    def broken(env):
        raise KeyError("no such policy part")

    with pytest.raises(RuntimeError, match="(?s)suite scenario tiny_short failed.*no such policy"):
        run_suite_table(_tiny_runs(broken), 2, 0, "rate", workers=2)


def test_a_worker_that_dies_is_named():
    import os

    from cosearch.agents.suite import run_suite_table

    with pytest.raises(RuntimeError, match="suite scenario tiny_short died \\(exit code 3\\)"):
        run_suite_table(_tiny_runs(lambda env: os._exit(3)), 2, 0, "rate", workers=2)


def test_the_suite_bound_is_each_episodes_tightest():
    """Each episode's bound is the least of the per-cell and the coverage bound with its
    starts, and above every policy's J on that episode."""
    from cosearch.agents.suite import run_suite_table
    from cosearch.limits import j_coverage_bound, j_upper_bound

    runs_in = _tiny_runs()
    runs, _ = run_suite_table(runs_in, 3, 5, "rate")
    tighter = 0
    for name, (model, make_env, specs) in runs_in:
        env = make_env()
        for i, seed in enumerate(range(5, 8)):
            env.reset(seed=seed)
            starts = env.unwrapped.search.episode.starts
            per_cell = j_upper_bound(model, starts=starts)
            coverage = j_coverage_bound(model, starts=starts)[0]
            assert runs[name]["bound"][i] == min(per_cell, coverage)
            assert runs[name]["bound"][i] >= max(runs[name][p][i] for p in specs)
            tighter += coverage < per_cell
    assert tighter >= 1  # the coverage bound is the tighter on some episode
