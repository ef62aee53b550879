"""The result tables of docs/results.md, generated from the data of the commands that
produce them.

``python benchmarks/results.py run`` (``make results``) runs every experiment below with
evaluate.py, writing its data to ``docs/results/<name>/`` (``results.json`` / ``results.csv``
/ ``detection_curves.png``, or ``sweep.csv`` / ``sweep.png``, and ``command.json`` with the
command, its wall time and the package versions it ran with), then renders the tables
into docs/results.md. ``render`` only rewrites the page from the data; ``check``
(tests/test_results.py) fails when a table is not the rendering of its data. Each table sits between
``<!-- results NAME -->`` and ``<!-- /results -->``, below the command that produced it.

The PPO tables train their models first (``train.py``, into ``runs/``, two at a time; the
models are not committed, the evaluation data is); ``run --reuse`` evaluates the models
already in ``runs/`` instead; ``run --only NAME,...`` runs some tables or runs. Not
covered: the v0 legacy tables and the 500k-decision PPO run, whose commands stay
documented beside them.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "results"
PAGE = ROOT / "docs" / "results.md"
TEST_LAYOUTS = ["--scenario", "office_procgen", "--override", "{layouts: {split: test}}"]
PPO = "ppo:pretrained/office_procgen_ppo"


@dataclass(frozen=True)
class Run:
    """One evaluate.py command; ``argv`` without ``--out`` (the runner adds it)."""

    name: str
    argv: list[str]

    @property
    def sweep(self) -> bool:
        return self.argv[0] == "sweep"


@dataclass(frozen=True)
class TrainRun:
    """One train.py command (or another trainer's, ``script``); its model is
    ``runs/<name>/model.zip``."""

    name: str
    argv: list[str]
    script: str = "train.py"

    @property
    def model(self) -> str:
        return f"ppo:runs/{self.name}/model.zip"

    def command(self) -> str:
        return f"python {self.script} " + _quoted([*self.argv, "--run_name", self.name])


@dataclass(frozen=True)
class ScriptRun:
    """One script (of benchmarks/, or ``where`` else) that writes ``<name>.json`` into its
    ``--out`` directory."""

    name: str
    script: str
    argv: list[str]
    where: str = "benchmarks/"
    stem: str = ""  # the JSON's name if not ``name`` (evaluate.py suite writes suite.json)

    @property
    def path(self) -> str:
        return f"{self.where}{self.script}"

    @property
    def data(self) -> str:
        """The JSON file the script writes into its ``--out`` directory."""
        return f"{self.stem or self.name}.json"

    def command(self) -> str:
        return f"python {self.path} {_quoted(self.argv)} --out docs/results/{self.name}"


@dataclass(frozen=True)
class Column:
    """A table column: ``metric`` of the summary (mean [CI]) or, with ``baseline``, the
    paired difference policy − baseline; ``ci=False`` prints the mean alone."""

    header: str
    metric: str
    baseline: str | None = None
    ci: bool = True
    digits: int = 3


@dataclass(frozen=True)
class Table:
    """``rows`` are (run name, policy, leading cells); a sweep table has one column per
    (run name, value) in ``sweep_columns`` and reads ``metric``."""

    name: str
    runs: list[Run]
    columns: list[Column] = field(default_factory=list)
    rows: list[tuple[str, str, list[str]]] = field(default_factory=list)
    lead: list[str] = field(default_factory=lambda: ["policy"])
    sweep_columns: list[tuple[str, str, str]] = field(default_factory=list)  # run, value, head
    metric: str = "j"
    labels: dict[str, str] = field(default_factory=dict)
    trains: list[TrainRun] = field(default_factory=list)
    seeds: list[str] = field(default_factory=list)  # policies that are one method's seeds
    # several methods' seeds: (label, policies), a mean row after each group's last seed
    seed_groups: list[tuple[str, list[str]]] = field(default_factory=list)
    # a script's table: its rows rendered from its JSON by ``script_rows``
    script: ScriptRun | None = None
    script_rows: Callable[[Any], tuple[list[str], list[list[str]]]] | None = None
    # a grid: one row per run (its label), one column per (policy, header, baseline) of
    # ``metric``, or with a baseline the paired difference policy - baseline
    grid_rows: list[tuple[str, str]] = field(default_factory=list)
    # (a tuple of policies: training seeds, their mean with a t-interval over the seeds)
    grid_columns: list[tuple[str | tuple[str, ...], str, str | None]] = field(default_factory=list)


def _policies(argv: list[str]) -> list[str]:
    return argv[argv.index("--policies") + 1].split(",")


def _suite_run(name: str, policies: list[str], bound: bool = False, suite: str = "") -> ScriptRun:
    """evaluate.py suite (``suite``: a shipped suite other than the default) of ``policies``
    against rate, 20 paired episodes per scenario (seeds 0-19), with or without the bound,
    two scenarios at a time."""
    return ScriptRun(
        name,
        "evaluate.py",
        ["suite", *(["--suite", suite] if suite else [])]
        + ["--policies", ",".join(policies), "--episodes", "20", "--seed", "0"]
        + ["--baseline", "rate", *([] if bound else ["--no-bound"]), "--workers", "2"],
        where="",
        stem="suite",
    )


HEURISTICS = "random,sweep,greedy,independent,paper,central"
TUNED = "greedy,greedy_tuned,paper,paper_tuned,independent,greedy_rate,rate,linear_tuned,central"
_test = Run(
    "procgen_test",
    [*TEST_LAYOUTS, "--policies", HEURISTICS, "--episodes", "200", "--seed", "0"]
    + ["--baseline", "paper"],
)
_tuned = Run(
    "procgen_tuned",
    [*TEST_LAYOUTS, "--policies", TUNED, "--episodes", "200", "--seed", "0"]
    + ["--baseline", "paper_tuned,greedy_tuned,rate"],
)
_sweep_common = [*TEST_LAYOUTS, "--episodes", "100", "--seed", "0"]
_agents = Run(
    "sweep_agents_procgen",
    ["sweep", "--param", "agents", "--values", "1,2,4,8", *_sweep_common]
    + ["--policies", "paper,paper_tuned,paper_norm_tuned,greedy_tuned"],
)
_with_ppo = f"greedy_tuned,paper_tuned,independent,central,rate,{PPO}"
_budget = Run(
    "sweep_budget_procgen",
    ["sweep", "--param", "budget", "--values", "30,60,120", *_sweep_common]
    + ["--policies", _with_ppo],
)
_loss = Run(
    "sweep_loss_procgen",
    ["sweep", "--param", "loss", "--values", "0,0.25,0.5,0.75,1", *_sweep_common]
    + ["--policies", _with_ppo],
)
# central reads the env's team state, which a delayed channel does not deliver at once
_delay = Run(
    "sweep_delay_procgen",
    ["sweep", "--param", "delay", "--values", "0,2,5", *_sweep_common]
    + ["--policies", f"greedy_tuned,paper_tuned,independent,rate,{PPO}"],
)
_office_loss = [
    Run(
        f"office_v1_loss{loss}",
        ["--scenario", "office", "--policies", "greedy,paper,independent", "--episodes", "200"]
        + ["--seed", "0", "--override", f"{{communication: {{loss: {loss}}}}}"]
        + ["--baseline", "independent"],
    )
    for loss in ("0", "0.5", "1.0")
]


_procgen_config = ["--config", "office_procgen_ppo"]
_seed_runs = [TrainRun(f"procgen_s{k}", [*_procgen_config, "--seed", str(k)]) for k in range(3)]
_office_run = TrainRun("v1_100k", ["--config", "office_ppo", "--total_timesteps", "100000"])
_ppo_policies = [
    "greedy_tuned",
    "paper_tuned",
    "rate",
    *(t.model for t in [*_seed_runs, _office_run]),
]
_ppo = Run(
    "procgen_ppo",
    [*TEST_LAYOUTS, "--policies", ",".join(_ppo_policies), "--episodes", "200", "--seed", "0"]
    + ["--baseline", "paper_tuned,greedy_tuned,rate"],
)


_team_trains = [
    TrainRun(
        f"procgen_m{m}",
        [
            *_procgen_config,
            "--seed",
            "0",
            "--override",
            f"{{agents: {{count: {m}, starts: random}}}}",
        ],
    )
    for m in (1, 2, 8)
]
_team_models = {
    1: _team_trains[0].model,
    2: _team_trains[1].model,
    4: _seed_runs[0].model,
    8: _team_trains[2].model,
}
_team_runs = [
    Run(
        f"team_m{m}",
        ["--scenario", "office_procgen", "--override"]
        + [f"{{layouts: {{split: test}}, agents: {{count: {m}, starts: random}}}}"]
        + ["--policies", f"greedy_tuned,paper_tuned,independent,central,rate,{model}"]
        + ["--episodes", "100", "--seed", "0", "--baseline", "greedy_tuned,rate"],
    )
    for m, model in _team_models.items()
]

# one any-size model (trained once, on the 4-agent train layouts) on every team size and
# beside each size's own fixed model, then on a larger region of another shape
_any_train = TrainRun("anysize_s0", [*_procgen_config, "--seed", "0", "--any_size", "true"])

_any_runs = [
    Run(
        f"any_m{m}",
        ["--scenario", "office_procgen", "--override"]
        + [f"{{layouts: {{split: test}}, agents: {{count: {m}, starts: random}}}}"]
        + ["--policies", f"rate,{_team_models[m]},{_any_train.model}"]
        + ["--episodes", "100", "--seed", "0", "--baseline", f"{_team_models[m]},rate"],
    )
    for m in (1, 2, 4, 8)
]
# ablations of the shipped recipe, 3 training seeds each (``all`` is _seed_runs): what the
# network adds over each single input feature's argmax
_ablations = {
    "no_rate": ["--inputs", "no_rate"],
    "features_only": ["--inputs", "features_only"],
    "maps_only": ["--action_features", "false"],
}
_ablation_trains = {
    name: [
        TrainRun(f"abl_{name}_s{k}", [*_procgen_config, "--seed", str(k), *flags]) for k in range(3)
    ]
    for name, flags in _ablations.items()
}
_ablation_groups = {"all": _seed_runs, **_ablation_trains}
_single_rules = [
    "argmax_p_own",
    "argmax_p_new",
    "argmax_sensible",
    "argmax_closer",
    "argmin_time",
]
_ablation_models = [t.model for group in _ablation_groups.values() for t in group]
_ablation_run = Run(
    "ppo_ablations",
    [*TEST_LAYOUTS, "--policies", ",".join(["rate", *_single_rules, *_ablation_models])]
    + ["--episodes", "100", "--seed", "0", "--baseline", "rate,argmax_p_new,argmax_p_own"],
)
_any_m16 = Run(
    "any_m16",
    ["--scenario", "office_procgen", "--override"]
    + ["{layouts: {split: test}, agents: {count: 16, starts: random}}"]
    + ["--policies", f"greedy_tuned,rate,{_any_train.model}"]
    + ["--episodes", "50", "--seed", "0", "--baseline", "rate"],
)
_ablation_suite = _suite_run("suite_ablations", ["rate", *_ablation_models])
# one any-size model per seed trained on a distribution (team sizes 2-8, budgets, speeds,
# recognizers: configs/train/office_procgen_randomized_ppo.yaml), then run on teams,
# regions and scenarios outside it
_randomized_trains = [
    TrainRun(f"randomized_s{k}", ["--config", "office_procgen_randomized_ppo", "--seed", str(k)])
    for k in range(3)
]
_randomized_models = [t.model for t in _randomized_trains]
_randomized_policies = ",".join(["rate", _any_train.model, *_randomized_models])
_randomized_runs = [
    Run(
        f"rand_m{m}",
        ["--scenario", "office_procgen", "--override"]
        + [f"{{layouts: {{split: test}}, agents: {{count: {m}, starts: random}}}}"]
        + ["--policies", _randomized_policies, "--episodes", str(episodes), "--seed", "0"]
        + ["--baseline", "rate"],
    )
    for m, episodes in ((2, 100), (4, 100), (8, 100), (16, 50))
] + [
    Run(
        "rand_warehouse",
        ["--scenario", "warehouse", "--policies", _randomized_policies, "--episodes", "50"]
        + ["--seed", "0", "--baseline", "rate"],
    )
]
_randomized_suite = _suite_run("suite_randomized", _randomized_policies.split(","))


def _against_rate(name: str, models: list[str]) -> Run:
    """``rate`` and ``models`` on the test layouts, 100 paired episodes (seeds 0-99)."""
    return Run(
        name,
        [*TEST_LAYOUTS, "--policies", ",".join(["rate", *models])]
        + ["--episodes", "100", "--seed", "0", "--baseline", "rate"],
    )


def _seed_group_table(name: str, run: Run, groups: dict[str, list[TrainRun]], trains) -> Table:
    """J and J − rate of ``run``'s policies, seed by seed, with each group's mean over its
    training seeds (``trains``: the runs this table trains)."""
    models = [t.model for group in groups.values() for t in group]
    return Table(
        name,
        [run],
        [_ci("j", "J (exact)"), Column("− rate (the best simple rule)", "j", "rate")],
        [(run.name, p, []) for p in ["rate", *models]],
        lead=["policy (test layouts, 100 paired episodes)"],
        labels={
            t.model: f"{label} seed {k}"
            for label, group in groups.items()
            for k, t in enumerate(group)
        },
        trains=trains,
        seed_groups=[(label, [t.model for t in group]) for label, group in groups.items()],
    )


# PPO as a residual on rate (rate_prior 10: the logits start as 10 log(rate)), 5 seeds of
# the shipped recipe otherwise, beside the recipe's own 3 seeds
_residual_trains = [
    TrainRun(f"residual_s{k}", [*_procgen_config, "--seed", str(k), "--rate_prior", "10"])
    for k in range(5)
]
_residual_groups = {"ppo": _seed_runs, "ppo residual on rate": _residual_trains}
_residual_models = [t.model for group in _residual_groups.values() for t in group]
_residual_run = _against_rate("procgen_residual", _residual_models)
_residual_suite = _suite_run("suite_residual", ["rate", *(t.model for t in _residual_trains)])
# behaviour cloning of the centralised planner (width 4) by the residual network: one
# dataset of 20,000 + 1,000 planner decisions on the train layouts, fitted from 5 seeds
_imitation_trains = [
    TrainRun(
        f"bc_planner_s{k}",
        ["--decisions", "20000", "--held_out", "1000", "--data", "runs/bc_planner_20k.npz"]
        + ["--seed", str(k)],
        script="benchmarks/imitation.py",
    )
    for k in range(5)
]
_imitation_run = _against_rate("procgen_imitation", [t.model for t in _imitation_trains])
_imitation_suite = _suite_run("suite_imitation", ["rate", *(t.model for t in _imitation_trains)])
_any_warehouse = Run(
    "any_warehouse",
    ["--scenario", "warehouse", "--policies", f"greedy_tuned,rate,{_any_train.model}"]
    + ["--episodes", "50", "--seed", "0", "--baseline", "rate"],
)


_distance_weights = ScriptRun(
    "distance_weights", "distance_weights.py", ["--learn", "500", "--episodes", "1000"]
)


def _distance_weight_rows(data: list[dict]) -> tuple[list[str], list[list[str]]]:
    head = ["scenario (speeds, m/s)", "weights", "learning successes", "learned w_ij range"]
    head += ["J uniform w_ij", "learned − uniform", "one-hot w_ij − uniform"]
    head += ["w3 = 0 − uniform", "w2 = 0 (ES off) − uniform"]
    rows = []
    for r in data:
        weights = [w for ws in r["learned_weights"].values() for w in ws]
        speeds = ", ".join(f"{s:g}" for s in r["speeds"])
        learned = r["learning_seeds"][1] - r["learning_seeds"][0] + 1
        rows.append(
            [
                f"{r['scenario']} ({speeds})",
                f"{r['params']} (w2 = {r['w2']:.3g}, w3 = {r['w3']:.4g})",
                f"{r['learning_successes']} of {learned}",
                f"{min(weights):.2f} – {max(weights):.2f}",
                _cell(r["j_uniform"], 4, True),
            ]
            + [
                _cell(r[f"j_{arm}_minus_uniform"], 4, True, signed=True)
                for arm in ("learned", "one_hot", "w3_0", "es_off")
            ]
        )
    return head, rows


_fusion = ScriptRun("fusion", "fusion.py", ["--sets", "100", "--episodes", "1000"])
FUSION_ARMS = ("uniform", "own", "learned (time)", "learned (j)")


def _fusion_rows(data: list[dict]) -> tuple[list[str], list[list[str]]]:
    head = ["policy (office_mixed)", "J uniform w_k"]
    head += ["own priors (fusion off) − uniform", "learned by time − uniform"]
    head += ["learned by exact J − uniform", "w_k by time", "w_k by exact J"]
    rows = []
    for r in data:
        rows.append(
            [r["policy"], _cell(r["j"]["uniform"], 4, True)]
            + [_cell(r["minus_uniform"][a], 4, True, signed=True) for a in FUSION_ARMS[1:]]
            + [", ".join(f"{w:.2f}" for w in r["weights"][k]) for k in FUSION_ARMS[2:]]
        )
    return head, rows


def _ci(metric: str, header: str) -> Column:
    return Column(header, metric, digits=1 if metric in ("time_to_detection",) else 3)


# the headline: every policy on the out-of-distribution suite (evaluate.py suite)
IMITATION = "ppo:pretrained/office_procgen_imitation"
HEADLINE = ["random", "sweep", "greedy_tuned", "paper_tuned", "rate", "linear_tuned", "central"]
HEADLINE += ["planner", "planner_approach", PPO, IMITATION]
_suite = _suite_run("suite", HEADLINE, bound=True)

_suite_any = _suite_run("suite_any", ["rate", PPO, _any_train.model])
# the traps suite: the headline's policies but the fixed-size models, which cannot run there
_suite_traps = _suite_run("suite_traps", HEADLINE[:-2], bound=True, suite="traps")


def _signed(v: list[float]) -> str:
    return _cell(v, 3, True, signed=True)


# what each method of the headline table cost to design: configurations tried x episodes
# (or decisions) each, as src/cosearch/configs/heuristics.yaml and the PPO tables record it
DESIGN_BUDGETS = {
    "random": "none",
    "sweep": "none",
    "greedy_tuned": "20 optuna trials × 60 episodes",
    "paper_tuned": "60 optuna trials × 60 episodes",
    "rate": "none (no parameter)",
    "linear_tuned": "60 optuna trials × 60 episodes",
    "central": "none",
    "planner": "none (compute: 4 rollouts per decision)",
    "planner_approach": "4 configurations of its second base × 6–8 episodes (seeds 1000+; "
    "compute: up to 8 candidates per decision, each completed by 2 bases)",
    PPO: "1 configuration (office's, untuned here) × 3 seeds × 100,000 decisions; the best "
    "seed by J on the train layouts (100 episodes)",
    IMITATION: "3 configurations × 21,071 planner decisions (chosen by held-out agreement) "
    "× 5 fitting seeds; the best seed by J on the train layouts (100 episodes)",
}


def _above_below(scenarios: dict, policies: list[str]) -> tuple[int, int]:
    """How many (scenario, policy) pairs lie above and below the baseline: the paired
    interval's lower bound > 0, its upper bound < 0."""
    pairs = [r["minus_baseline"][p] for r in scenarios.values() for p in policies]
    return sum(d[1] > 0 for d in pairs), sum(d[2] < 0 for d in pairs)


def _suite_rows(data: dict) -> tuple[list[str], list[list[str]]]:
    """Suite mean of each policy's J, its paired difference to rate, its design budget, and
    the bound."""
    suite, scen = data["summary"]["suite"], data["summary"]["scenarios"]
    head = ["policy", "suite-mean J", "− rate (suite, 95 % CI)", "scenarios above rate"]
    head.append("design budget")
    rows = []
    for p in data["meta"]["policies"].split(","):
        above, below = _above_below(scen, [p])
        d = "—" if p == "rate" else _signed(suite[p]["minus_baseline"])
        rows.append([p, f"{suite[p]['j']:.3f}", d, f"{above} (below: {below})", DESIGN_BUDGETS[p]])
    bound = ["**upper bound** (not achievable)", f"{suite['bound']['j']:.3f}", "", ""]
    rows.append([*bound, "none (a relaxation)"])
    return head, rows


def _suite_any_rows(data: dict) -> tuple[list[str], list[list[str]]]:
    """Per scenario, J of each policy and its paired difference to rate, then the mean."""
    scen, suite = data["summary"]["scenarios"], data["summary"]["suite"]
    policies = [p for p in data["meta"]["policies"].split(",") if p != "rate"]
    labels = {PPO: "ppo:pretrained", _any_train.model: "any-size ppo"}
    head = ["scenario", "rate"]
    for p in policies:
        head += [labels.get(p, p), f"{labels.get(p, p)} − rate"]
    rows = []
    for name, r in scen.items():
        cells = [f"{r['j']['rate'][0]:.3f}"]
        for p in policies:
            cells += [f"{r['j'][p][0]:.3f}", _signed(r["minus_baseline"][p])]
        rows.append([name, *cells])
    mean = [f"{suite['rate']['j']:.3f}"]
    for p in policies:
        mean += [f"{suite[p]['j']:.3f}", _signed(suite[p]["minus_baseline"])]
    rows.append(["**suite mean**", *mean])
    return head, rows


def _suite_group_rows(
    groups: dict[str, list[TrainRun]],
) -> Callable[[dict], tuple[list[str], list[list[str]]]]:
    """The rows of a suite run over groups of training seeds: per group, the suite-mean J
    of each seed, the mean of (ppo − rate) with a 95 % t-interval over the seeds (one
    seed: its paired CI), and the seed-scenario pairs above and below rate."""

    def rows_of(data: dict) -> tuple[list[str], list[list[str]]]:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from across_seeds import t_interval

        suite, scen = data["summary"]["suite"], data["summary"]["scenarios"]
        head = ["recipe", "suite-mean J per seed", "mean − rate (95 % t over seeds)"]
        head.append("seed-scenarios above / below rate")
        rows = [["rate", f"{suite['rate']['j']:.3f}", "—", ""]]
        for name, group in groups.items():
            models = [t.model for t in group]
            js = ", ".join(f"{suite[p]['j']:.3f}" for p in models)
            if len(models) == 1:  # one seed: its paired CI over the scenarios
                diff = suite[models[0]]["minus_baseline"]
            else:
                diff = t_interval([suite[p]["minus_baseline"][0] for p in models])
            above, below = _above_below(scen, models)
            rows.append([name, js, _signed(list(diff)), f"{above} / {below}"])
        return head, rows

    return rows_of


_ablation_suite_rows = _suite_group_rows(
    {f"ppo {name}": group for name, group in _ablation_groups.items()}
)
_residual_suite_rows = _suite_group_rows({"ppo residual on rate": _residual_trains})
_imitation_suite_rows = _suite_group_rows({"imitation of the planner": _imitation_trains})
_randomized_suite_rows = _suite_group_rows(
    {"any-size, 4 agents only (1 seed: paired CI)": [_any_train], "randomized": _randomized_trains}
)


def _suite_traps_rows(data: dict) -> tuple[list[str], list[list[str]]]:
    """:func:`_suite_scenario_rows`, then the suite mean of each policy, the bound and the
    headroom."""
    head, rows = _suite_scenario_rows(data)
    suite = data["summary"]["suite"]
    policies = data["meta"]["policies"].split(",")
    mean = [f"**{suite[p]['j']:.3f}**" for p in [*policies, "bound"]]
    head_room = f"**{suite['planner_minus_best_rule']['j']:+.3f}**"
    rows.append(["**suite mean**", *mean, "", "", head_room, ""])
    return head, rows


def _suite_scenario_rows(data: dict) -> tuple[list[str], list[list[str]]]:
    """J per scenario of each policy, the best simple rule and the headroom."""
    scen = data["summary"]["scenarios"]
    policies = data["meta"]["policies"].split(",")
    # a pretrained model by its last word: ppo, imitation
    labels = [p if not p.startswith("ppo:") else p.rsplit("_", 1)[-1] for p in policies]
    head = ["scenario", *labels, "bound", "best rule", "best planner", "planner − best rule"]
    head.append("bound − planner")
    rows = []
    for name, r in scen.items():
        cells = [f"{r['j'][p][0]:.3f}" for p in [*policies, "bound"]]
        rows.append(
            [name, *cells, r["best_rule"], r["best_planner"], _signed(r["planner_minus_best_rule"]),
             _signed(r["bound_minus_planner"])]
        )  # fmt: skip
    return head, rows


_headroom_args = ["--episodes", "20", "--seed", "0", "--widths", "2,4,8", "--truth_widths", "8"]
_headroom = {
    "headroom_office": ScriptRun(
        "headroom_office", "headroom.py", ["--scenario", "office", *_headroom_args]
    ),
    "headroom_procgen": ScriptRun(
        "headroom_procgen", "headroom.py", [*TEST_LAYOUTS, *_headroom_args]
    ),
    # a delayed, lossy channel: the decentralised planner beside the central one
    "headroom_channel": ScriptRun(
        "headroom_channel",
        "headroom.py",
        [
            "--scenario",
            "office",
            "--override",
            "{communication: {delay: 5.0, loss: 0.3}}",
            "--episodes",
            "20",
            "--seed",
            "0",
            "--widths",
            "2,4,8",
            "--own_widths",
            "2,4,8",
            "--truth_widths",
            "none",
        ],
    ),  # fmt: skip
}


def _headroom_rows(data: dict) -> tuple[list[str], list[list[str]]]:
    """J against the planner's compute, beside the simple rules and the bounds."""
    head = ["policy", "J (exact)", "− rate", "ms / decision", "simulated decisions / decision"]
    rows = []
    for name, r in data["summary"].items():
        ms, sims = r["ms"], r["sims"]
        cost = ("—", "—") if ms != ms else (f"{ms:.0f}", f"{sims:.0f}")  # NaN: no planning
        diff = "—" if name == "rate" else _signed(r["minus_rate"])
        rows.append([name, _cell(r["j"], 4, True), diff, *cost])
    return head, rows


# the bounds side by side on every suite scenario (benchmarks/bounds.py)
_bounds = ScriptRun("bounds", "bounds.py", ["--episodes", "2", "--seed", "0"])


def _bounds_rows(data: dict) -> tuple[list[str], list[list[str]]]:
    """Per scenario the four bounds (mean over the episodes) and the least of them."""
    kinds = ["per_cell", "per_cell_starts", "coverage", "coverage_starts", "tightest"]
    head = ["scenario", "per cell", "per cell, starts", "coverage", "coverage, starts"]
    head.append("tightest")
    rows = [[name, *(f"{r[k]:.3f}" for k in kinds)] for name, r in data["scenarios"].items()]
    rows.append(["**suite mean**", *(f"{data['suite'][k]:.3f}" for k in kinds)])
    return head, rows


TABLES = [
    Table("suite", [], script=_suite, script_rows=_suite_rows),
    Table("bounds", [], script=_bounds, script_rows=_bounds_rows),
    Table("suite_scenarios", [], script=_suite, script_rows=_suite_scenario_rows),
    Table("suite_traps", [], script=_suite_traps, script_rows=_suite_traps_rows),
    *(Table(k, [], script=v, script_rows=_headroom_rows) for k, v in _headroom.items()),
    Table(
        "distance_weights",
        [],
        script=_distance_weights,
        script_rows=_distance_weight_rows,
    ),
    Table("fusion", [], script=_fusion, script_rows=_fusion_rows),
    Table(
        "procgen_test",
        [_test],
        [
            _ci("j", "J (exact)"),
            _ci("success", "success"),
            _ci("time_to_detection", "time (s)"),
            Column("J (exact) − paper", "j", "paper"),
        ],
        [("procgen_test", p, []) for p in HEURISTICS.split(",")],
    ),
    Table(
        "procgen_tuned",
        [_tuned],
        [
            _ci("j", "J (exact)"),
            Column("success", "success", ci=False),
            Column("− paper_tuned", "j", "paper_tuned"),
            Column("− greedy_tuned", "j", "greedy_tuned"),
            Column("− rate", "j", "rate"),
        ],
        [("procgen_tuned", p, []) for p in TUNED.split(",")],
    ),
    Table(
        "sweep_agents_procgen",
        [_agents],
        rows=[("sweep_agents_procgen", v, []) for v in ("1", "2", "4", "8")],
        lead=["m"],
        sweep_columns=[("sweep_agents_procgen", p, p) for p in _policies(_agents.argv)],
    ),
    Table(
        "sweep_agents_procgen_success",
        [_agents],
        rows=[("sweep_agents_procgen", v, []) for v in ("1", "2", "4", "8")],
        lead=["m"],
        sweep_columns=[("sweep_agents_procgen", p, p) for p in _policies(_agents.argv)],
        metric="success",
    ),
    Table(
        "budget_loss_procgen",
        [_budget, _loss],
        rows=[
            ("", p, [])
            for p in (PPO, "rate", "greedy_tuned", "paper_tuned", "central", "independent")
        ],
        lead=[""],
        sweep_columns=[("sweep_budget_procgen", v, f"K = {v}") for v in ("30", "60", "120")]
        + [("sweep_loss_procgen", v, f"loss {v}") for v in ("0.25", "0.5", "0.75", "1")],
        labels={PPO: "ppo:pretrained"},
    ),
    Table(
        "delay_procgen",
        [_delay],
        rows=[("", p, []) for p in (PPO, "rate", "greedy_tuned", "paper_tuned", "independent")],
        lead=[""],
        sweep_columns=[("sweep_delay_procgen", v, f"delay {v} s") for v in ("0", "2", "5")],
        labels={PPO: "ppo:pretrained"},
    ),
    Table(
        "procgen_ppo",
        [_ppo],
        [
            _ci("j", "J (exact)"),
            Column("success", "success", ci=False),
            Column("− paper_tuned", "j", "paper_tuned"),
            Column("− greedy_tuned", "j", "greedy_tuned"),
            Column("− rate (the best simple rule)", "j", "rate"),
        ],
        [("procgen_ppo", p, []) for p in [*(t.model for t in _seed_runs), _office_run.model]]
        + [("procgen_ppo", p, []) for p in ("greedy_tuned", "paper_tuned", "rate")],
        lead=["policy (test layouts, 200 paired episodes)"],
        labels={
            **{t.model: f"ppo seed {k}" for k, t in enumerate(_seed_runs)},
            _office_run.model: "ppo trained on office only (`v1_100k`, 1 seed)",
        },
        trains=[*_seed_runs, _office_run],
        seeds=[t.model for t in _seed_runs],
    ),
    Table(
        "ppo_team_size",
        _team_runs,
        lead=["m"],
        trains=_team_trains,
        grid_rows=[(r.name, r.name.removeprefix("team_m")) for r in _team_runs],
        grid_columns=[("ppo", "ppo (1 seed per m)", None)]
        + [(p, p, None) for p in ("rate", "greedy_tuned", "paper_tuned", "central", "independent")]
        + [("ppo", "ppo − greedy_tuned (paired)", "greedy_tuned")]
        + [("ppo", "ppo − rate (paired)", "rate")],
    ),
    Table(
        "ppo_any_size",
        _any_runs,
        lead=["m"],
        trains=[_any_train],
        grid_rows=[(r.name, r.name.removeprefix("any_m")) for r in _any_runs],
        grid_columns=[
            (_any_train.model, "any-size ppo (1 model)", None),
            ("ppo", "ppo trained for this m", None),
            ("rate", "rate", None),
            (_any_train.model, "any-size − rate (paired)", "rate"),
            (_any_train.model, "any-size − ppo for this m (paired)", "ppo"),
        ],
    ),
    Table(
        "ppo_ablations",
        [_ablation_run],
        [
            _ci("j", "J (exact)"),
            Column("− rate (the best simple rule)", "j", "rate"),
            Column("− argmax_p_new", "j", "argmax_p_new"),
            Column("− argmax_p_own", "j", "argmax_p_own"),
        ],
        [("ppo_ablations", p, []) for p in ["rate", *_single_rules, *_ablation_models]],
        lead=["policy (test layouts, 100 paired episodes)"],
        labels={
            t.model: f"ppo {name} seed {k}"
            for name, group in _ablation_groups.items()
            for k, t in enumerate(group)
        },
        trains=[t for group in _ablation_trains.values() for t in group],
        seed_groups=[
            (f"ppo {name}", [t.model for t in group]) for name, group in _ablation_groups.items()
        ],
    ),
    Table("ppo_any_size_suite", [], script=_suite_any, script_rows=_suite_any_rows),
    Table(
        "ppo_randomized",
        _randomized_runs,
        lead=["scenario"],
        trains=_randomized_trains,
        grid_rows=[
            ("rand_m2", "test layouts, m = 2"),
            ("rand_m4", "test layouts, m = 4"),
            ("rand_m8", "test layouts, m = 8"),
            ("rand_m16", "test layouts, m = 16 (50 episodes)"),
            ("rand_warehouse", "warehouse (50 episodes)"),
        ],
        grid_columns=[
            ("rate", "rate", None),
            (_any_train.model, "any-size, 4 agents only (1 seed)", None),
            (tuple(_randomized_models), "randomized (3 seeds, 95 % t)", None),
            (_any_train.model, "any-size − rate (paired)", "rate"),
            (tuple(_randomized_models), "randomized − rate (95 % t over seeds)", "rate"),
        ],
    ),
    _seed_group_table("ppo_residual", _residual_run, _residual_groups, _residual_trains),
    Table("ppo_residual_suite", [], script=_residual_suite, script_rows=_residual_suite_rows),
    _seed_group_table(
        "ppo_imitation",
        _imitation_run,
        {"imitation of the planner": _imitation_trains},
        _imitation_trains,
    ),
    Table("ppo_imitation_suite", [], script=_imitation_suite, script_rows=_imitation_suite_rows),
    Table(
        "ppo_randomized_suite",
        [],
        script=_randomized_suite,
        script_rows=_randomized_suite_rows,
    ),
    Table("ppo_ablations_suite", [], script=_ablation_suite, script_rows=_ablation_suite_rows),
    Table(
        "ppo_any_size_warehouse",
        [_any_warehouse, _any_m16],
        [
            _ci("j", "J (exact)"),
            Column("success", "success", ci=False),
            Column("− rate", "j", "rate"),
        ],
        [
            (run, p, [where])
            for run, where in (("any_warehouse", "warehouse"), ("any_m16", "test layouts, m = 16"))
            for p in (_any_train.model, "rate", "greedy_tuned")
        ],
        lead=["scenario (50 paired episodes)", "policy"],
        labels={_any_train.model: "any-size ppo (trained on office_procgen)"},
        trains=[_any_train],
    ),
    Table(
        "office_v1_loss",
        _office_loss,
        [
            _ci("j", "J (exact)"),
            _ci("success", "success"),
            _ci("time_to_detection", "time (s)"),
            _ci("expected", "J (sampled)"),
            _ci("redundant", "redundant"),
            Column("messages", "messages", ci=False, digits=1),
            Column("J (exact) − independent", "j", "independent"),
        ],
        [
            (r.name, p, [r.name.removeprefix("office_v1_loss")])
            for r in _office_loss
            for p in ("greedy", "paper", "independent")
        ],
        lead=["loss", "policy"],
    ),
]


# -- formatting --------------------------------------------------------------------------


def _num(x: float, digits: int, signed: bool = False) -> str:
    text = f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"
    if text.lstrip("+-").strip("0.") == "":  # no "−0.000"
        text = f"{abs(x):+.{digits}f}" if signed else f"{abs(x):.{digits}f}"
    return text.replace("-", "−")


def _cell(stats: list[float], digits: int, ci: bool, signed: bool = False) -> str:
    mean = _num(stats[0], digits, signed)
    if not ci:
        return mean
    return f"{mean} [{_num(stats[1], digits)}, {_num(stats[2], digits)}]"


def _load(name: str) -> dict:
    """results.json of a run, or its sweep.csv as {value: {policy: {metric: [m, lo, hi]}}}."""
    path = DATA / name
    if (path / "results.json").exists():
        return json.loads((path / "results.json").read_text())
    out: dict = {}
    with open(path / "sweep.csv", newline="") as f:
        for row in csv.DictReader(f):
            value = row[next(iter(row))]
            stats = [float(row[k]) for k in ("mean", "ci_low", "ci_high")]
            out.setdefault(value, {}).setdefault(row["policy"], {})[row["metric"]] = stats
    return out


def _value_key(data: dict, value: str) -> str:
    """The sweep's own spelling of ``value`` (1 vs 1.0)."""
    for key in data:
        if float(key) == float(value):
            return key
    raise KeyError(f"value {value} not in the sweep ({sorted(data)})")


def _quoted(argv: list[str]) -> str:
    return " ".join(f'"{a}"' if " " in a else a for a in argv)


def command_text(run: Run) -> str:
    return f"python evaluate.py {_quoted(run.argv)} --out docs/results/{run.name}"


def render(table: Table) -> str:
    """The markdown of ``table`` from its data: the commands, then the table."""
    lines = []
    for train in table.trains:
        meta = json.loads((DATA / table.name / f"train_{train.name}.json").read_text())
        lines.append(f"`{train.command()}` ({meta['seconds'] / 60:.1f} min)")
    for run in table.runs:
        meta = json.loads((DATA / run.name / "command.json").read_text())
        lines.append(f"`{command_text(run)}` ({meta['seconds'] / 60:.1f} min)")
    if table.script is not None:
        meta = json.loads((DATA / table.script.name / "command.json").read_text())
        lines.append(f"`{table.script.command()}` ({meta['seconds'] / 60:.1f} min)")
    lines.append("")
    if table.script is not None and table.script_rows is not None:
        data = json.loads((DATA / table.script.name / table.script.data).read_text())
        head, rows = table.script_rows(data)
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + " --- |" * len(head))
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    if table.grid_rows:
        heads = [h for _, h, _ in table.grid_columns]
        lines.append("| " + " | ".join([*table.lead, *heads]) + " |")
        lines.append("|" + " --- |" * (len(table.lead) + len(heads)))
        for run_name, label in table.grid_rows:
            data = _load(run_name)
            summary = data["summary"]
            cells = []
            for key, _, baseline in table.grid_columns:
                if isinstance(key, tuple):  # training seeds: the mean, t over the seeds
                    cells.append(_seed_cell(run_name, list(key), baseline, table.metric))
                    continue
                policy = next(p for p in summary if p == key or p.startswith(f"{key}:"))
                if baseline is None:
                    cells.append(_cell(summary[policy][table.metric], 3, True))
                else:  # a baseline by the same key rule ("ppo": the run's first model)
                    pairs = data["paired_differences"]
                    base = next(p for p in pairs if p == baseline or p.startswith(f"{baseline}:"))
                    stats = pairs[base][policy][table.metric]
                    cells.append(_cell(stats, 3, True, signed=True))
            lines.append("| " + " | ".join([label, *cells]) + " |")
        return "\n".join(lines)
    if table.sweep_columns:
        heads = [h for _, _, h in table.sweep_columns]
        lines.append("| " + " | ".join([*table.lead, *heads]) + " |")
        lines.append("|" + " --- |" * (len(table.lead) + len(heads)))
        for run_name, key, lead in table.rows:
            cells = []
            for col_run, col_key, _ in table.sweep_columns:
                data = _load(run_name or col_run)
                # rows are values (columns policies) or policies (columns values)
                value, policy = (key, col_key) if run_name else (col_key, key)
                cells.append(_cell(data[_value_key(data, value)][policy][table.metric], 3, True))
            label = table.labels.get(key, key)
            lines.append("| " + " | ".join([*lead, label, *cells]) + " |")
        return "\n".join(lines)
    lines.append("| " + " | ".join([*table.lead, *(c.header for c in table.columns)]) + " |")
    lines.append("|" + " --- |" * (len(table.lead) + len(table.columns)))
    for run_name, policy, lead in table.rows:
        data = _load(run_name)
        cells = []
        for c in table.columns:
            if c.baseline is None:
                cells.append(_cell(data["summary"][policy][c.metric], c.digits, c.ci))
            elif policy == c.baseline:
                cells.append("—")
            else:
                stats = data["paired_differences"][c.baseline][policy][c.metric]
                cells.append(_cell(stats, c.digits, c.ci, signed=True))
        lines.append("| " + " | ".join([*lead, table.labels.get(policy, policy), *cells]) + " |")
        if table.seeds and policy == table.seeds[-1]:
            lines.append(_across_seeds(table, run_name, table.seeds, "ppo"))
        for label, group in table.seed_groups:
            if policy == group[-1]:
                lines.append(_across_seeds(table, run_name, group, label))
    return "\n".join(lines)


def _seed_cell(run_name: str, seeds: list[str], baseline: str | None, metric: str) -> str:
    """The mean over training seeds of a metric (or of the paired difference to
    ``baseline``) with a 95 % t-interval over the seeds."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from across_seeds import read_episodes, seed_means, t_interval

    by = read_episodes(DATA / run_name / "results.csv", metric)
    return _cell(list(t_interval(seed_means(by, seeds, baseline))), 3, True, baseline is not None)


def _across_seeds(table: Table, run_name: str, seeds: list[str], label: str) -> str:
    """The row of the mean over the training seeds, with a 95 % t-interval over the seeds
    (the seeds are the unit of replication) for J and each paired difference."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from across_seeds import read_episodes, seed_means, t_interval

    by = read_episodes(DATA / run_name / "results.csv", table.metric)
    cells = []
    for c in table.columns:
        if not c.ci:
            cells.append("")
            continue
        stats = t_interval(seed_means(by, seeds, c.baseline))
        cells.append(f"**{_cell(list(stats), c.digits, True, signed=c.baseline is not None)}**")
    head = f"**{label}, mean of {len(seeds)} seeds** (95 % t over seeds)"
    return "| " + " | ".join([head, *cells]) + " |"


BLOCK = re.compile(r"(<!-- results (\S+) -->\n)(.*?)(<!-- /results -->)", re.S)


def rendered_page(text: str) -> str:
    """``text`` with every results block replaced by its rendering."""
    tables = {t.name: t for t in TABLES}

    def replace(m: re.Match) -> str:
        if m.group(2) not in tables:
            raise KeyError(f"results block {m.group(2)!r} has no table in benchmarks/results.py")
        return m.group(1) + render(tables[m.group(2)]) + "\n" + m.group(4)

    return BLOCK.sub(replace, text)


def train_all(trains: list[TrainRun], data: Path) -> None:
    """Run the training commands two at a time (this machine has two cores)."""
    import subprocess

    data.mkdir(parents=True, exist_ok=True)
    for k in range(0, len(trains), 2):
        started = time.perf_counter()
        procs = [
            (
                t,
                subprocess.Popen(
                    [sys.executable, t.script, *t.argv, "--run_name", t.name],
                    cwd=ROOT,
                    stdout=subprocess.DEVNULL,
                ),
            )
            for t in trains[k : k + 2]
        ]
        for train, proc in procs:
            if proc.wait() != 0:
                raise SystemExit(f"{train.name}: {train.script} exited with {proc.returncode}")
            meta = {"command": train.command(), "seconds": round(time.perf_counter() - started, 1)}
            meta["packages"] = environment()
            (data / f"train_{train.name}.json").write_text(json.dumps(meta, indent=1) + "\n")
            print(f"{train.name}: trained in {meta['seconds']:.0f} s")


# what a table's numbers depend on beside the code: only torch is pinned, so a venv built
# later can resolve other versions (and another rounding) of the rest
PACKAGES = (
    "numpy", "scipy", "numba", "torch", "stable-baselines3", "sb3-contrib", "gymnasium",
    "pettingzoo",
)  # fmt: skip


def environment() -> dict[str, str]:
    """The Python and package versions a table's data was made with (command.json)."""
    import platform
    from importlib import metadata

    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def run_script(script: ScriptRun) -> None:
    import subprocess

    out = DATA / script.name
    started = time.perf_counter()
    argv = [sys.executable, script.path, *script.argv, "--out", str(out)]
    if subprocess.call(argv, cwd=ROOT) != 0:
        raise SystemExit(f"{script.name}: {script.script} failed")
    meta = {"command": script.command(), "seconds": round(time.perf_counter() - started, 1)}
    meta["packages"] = environment()
    (out / "command.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"{script.name}: {meta['seconds']:.0f} s")


def run_all(only: set[str] | None = None, reuse: bool = False) -> None:
    sys.path.insert(0, str(ROOT))
    import evaluate

    for table in TABLES:
        if table.trains and not reuse and (not only or table.name in only):
            train_all(table.trains, DATA / table.name)
    scripts = {}  # tables may share one script's data
    for table in TABLES:
        if table.script is not None and (not only or {table.name, table.script.name} & only):
            scripts[table.script.name] = table.script
    for script in scripts.values():
        run_script(script)
    # --only takes run names or table names
    runs = {r.name: r for t in TABLES for r in t.runs if not only or {r.name, t.name} & only}
    for name, run in runs.items():
        out = DATA / name
        t = time.perf_counter()
        code = evaluate.main([*run.argv, "--out", str(out)])
        if code != 0:
            raise SystemExit(f"{name}: evaluate.py exited with {code}")
        meta = {"command": command_text(run), "seconds": round(time.perf_counter() - t, 1)}
        meta["packages"] = environment()
        (out / "command.json").write_text(json.dumps(meta, indent=1) + "\n")
        print(f"{name}: {meta['seconds']:.0f} s")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("run", "render", "check"))
    parser.add_argument("--only", default="", help="comma-separated run names (run only)")
    parser.add_argument("--reuse", action="store_true", help="evaluate the models in runs/")
    args = parser.parse_args(argv)
    if args.action == "run":
        run_all({n for n in args.only.split(",") if n} or None, args.reuse)
    text = PAGE.read_text()
    new = rendered_page(text)
    if args.action == "check":
        if new != text:
            print("docs/results.md's tables differ from their data: run its render action")
            return 1
        return 0
    PAGE.write_text(new)
    print(f"rendered {len(BLOCK.findall(new))} tables into {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
