"""train.py: the config, PPO on tiny, resuming, model files, and the fusion weights."""

import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from cosearch import ScenarioError
from cosearch.agents.evaluation import evaluate, paired_differences
from cosearch.agents.fusion import load_fusion_weights, train_fusion_weights
from cosearch.agents.heuristics import POLICIES
from cosearch.agents.ppo import (
    PPOPolicy,
    TrainConfig,
    field_docs,
    load_model,
    run_env_kwargs,
    train,
)
from cosearch.config import ConfigError
from cosearch.envs import object_search_v0

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "src" / "cosearch" / "configs"
sys.path.insert(0, str(ROOT))
import train as train_cli  # noqa: E402

# the small, quick network these tests were written for (TrainConfig's defaults are the
# shipped office run's)
SMALL = {
    "n_copies": 4, "learning_rate": 3e-4, "gamma": 0.99, "features_dim": 128,
    "cnn_channels": (16, 32), "action_features": False,
}  # fmt: skip


def small(**fields) -> TrainConfig:
    """A TrainConfig of the small network with ``fields`` set."""
    return TrainConfig(**{**SMALL, **fields})


def test_config_validates_and_documents_every_field(tmp_path):
    docs = field_docs()
    assert set(docs) == set(TrainConfig.__dataclass_fields__)
    with pytest.raises(ConfigError, match="unknown key 'learning_rat'"):
        TrainConfig.from_mapping({"learning_rat": 0.1})
    with pytest.raises(ConfigError, match="bad training config value gamma=1.5"):
        TrainConfig(gamma=1.5)
    with pytest.raises(ConfigError, match="algo"):
        TrainConfig(algo="dqn")
    with pytest.raises(ConfigError, match="n_steps in x must be an integer, got 'many'"):
        TrainConfig.from_mapping({"n_steps": "many"}, "x")
    path = tmp_path / "c.yaml"
    path.write_text("scenario: tiny\ncnn_channels: [8]\n")
    cfg = train_cli.parse_train(["--config", str(path), "--total_timesteps", "64"])
    assert cfg.scenario == "tiny" and cfg.cnn_channels == (8,) and cfg.total_timesteps == 64
    shipped = TrainConfig.load(CONFIGS / "train" / "office_ppo.yaml")
    assert shipped.scenario == "office"
    # the recipe of docs/results.md's six 100k seeds (train.py --threads 2 --total_timesteps
    # 100000), so its figures describe this file
    short = TrainConfig.load(CONFIGS / "train" / "office_ppo_short.yaml")
    assert short == TrainConfig(threads=2, total_timesteps=100_000)
    # a shipped config by name (make run's --config office_ppo), and a name that is not one
    assert TrainConfig.load("office_ppo_short") == short
    cfg = train_cli.parse_train(["--config", "office_procgen_ppo"])
    assert cfg == TrainConfig.load(CONFIGS / "train" / "office_procgen_ppo.yaml")
    with pytest.raises(ConfigError, match="'office' is neither a file nor a shipped config"):
        TrainConfig.load("office")


def test_the_defaults_are_written_once():
    """TrainConfig, GreedyParams, PaperParams and LinearParams hold the defaults: the
    shipped office run is TrainConfig(), and no shipped config file sets a field to its
    default value."""
    from dataclasses import fields

    from cosearch.agents.heuristics import GreedyParams, LinearParams, PaperParams

    assert TrainConfig.load(CONFIGS / "train" / "office_ppo.yaml") == TrainConfig()
    restated = []
    for path in sorted((CONFIGS / "train").glob("*.yaml")):
        data = yaml.safe_load(path.read_text()) or {}
        built = TrainConfig.from_mapping(data, str(path))
        restated += [f"{path.name}: {k}" for k in data if getattr(built, k) == getattr(
            TrainConfig(), k)]  # fmt: skip
    heuristics = yaml.safe_load((CONFIGS / "heuristics.yaml").read_text())
    for section, raw in heuristics.items():
        cls = {"greedy": GreedyParams, "linear": LinearParams}.get(
            section.split("_")[0], PaperParams
        )
        default = {f.name: f.default for f in fields(cls)}
        restated += [f"heuristics.yaml: {section}.{k}" for k, v in raw.items() if v == default[k]]
    assert restated == []
    assert {"greedy", "paper", "greedy_tuned", "paper_tuned"} <= set(heuristics)


def test_an_old_run_config_loads_as_it_was_trained(tmp_path):
    """A run config.yaml written before env_version and action_features existed keeps its
    meaning (v0, no action rows) although the defaults are now v1 with the rows."""
    from cosearch.agents.ppo_policy import run_config

    (tmp_path / "config.yaml").write_text("scenario: tiny\nreward: anytime\n")
    config = run_config(tmp_path / "model.zip")
    assert (config.env_version, config.action_features) == ("v0", False)
    assert (TrainConfig().env_version, TrainConfig().action_features) == ("v1", True)


def test_train_prints_where_its_time_went(tmp_path):
    """The closing line splits the wall time into env steps, the rest of the rollouts and
    the updates; the env share is what the wrapped step_async/step_wait took."""
    from cosearch.agents.ppo import TimeSplit

    split = TimeSplit()
    split.env, split.rollouts = 2.0, 5.0
    assert split.parts(10.0) == {"env": 2.0, "policy forward and buffer": 3.0, "updates": 5.0}
    lines = []
    config = small(
        scenario="tiny", total_timesteps=256, n_steps=32, batch_size=64, n_copies=2,
        run_dir=str(tmp_path),
    )  # fmt: skip
    train(config, log=lines.append)
    last = lines[-1]
    m = re.search(
        r"in (\d+) s: .* time split: env ([\d.]+) s \((\d+) %\), policy forward and "
        r"buffer ([\d.]+) s \((\d+) %\), updates ([\d.]+) s \((\d+) %\)",
        last,
    )
    assert m, last
    shares = [int(m.group(k)) for k in (3, 5, 7)]
    assert 97 <= sum(shares) <= 103 and shares[0] > 0 and shares[2] > 0, last


def test_model_file_errors_are_one_line(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_model(tmp_path / "none.zip")
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="not an SB3 .zip"):
        load_model(bad)
    out = subprocess.run(
        [sys.executable, str(ROOT / "evaluate.py"), "--scenario", "tiny", "--policies",
         f"random,ppo:{bad}", "--episodes", "2"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "not an SB3 .zip" in out.stderr


class _Payload:
    """Unpickling this creates a file: the code a crafted model zip would run."""

    def __init__(self, target: Path) -> None:
        self.target = str(target)

    def __reduce__(self):
        return (Path.touch, (Path(self.target),))


def _saved_tiny_model(run: Path):
    """An untrained tiny model saved by SB3 in a run directory with its config.yaml."""
    from dataclasses import asdict

    from cosearch.agents.ppo import _config_vec_env, build_model

    config = small(scenario="tiny", n_steps=8, batch_size=8, run_dir=str(run.parent))
    run.mkdir()
    plain = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
    (run / "config.yaml").write_text(yaml.safe_dump(plain))
    model = build_model(config, _config_vec_env(config), 1)
    model.save(run / "model.zip")
    return model


def _rewrite_data(src: Path, dst: Path, change) -> None:
    import json
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            body = zin.read(item.filename)
            if item.filename == "data":
                body = json.dumps(change(json.loads(body))).encode()
            zout.writestr(item, body)


def test_loading_a_crafted_model_runs_nothing(tmp_path):
    """SB3's load unpickles every ":serialized:" entry of a model zip; load_model rebuilds
    the model from the run's config and reads only weights and numbers."""
    import base64
    import json
    import zipfile

    import cloudpickle
    import torch
    from stable_baselines3.common.save_util import load_from_zip_file

    run = tmp_path / "run"
    model = _saved_tiny_model(run)
    marker = tmp_path / "pwned"
    evil = {":serialized:": base64.b64encode(cloudpickle.dumps(_Payload(marker))).decode()}
    crafted = run / "crafted.zip"
    _rewrite_data(run / "model.zip", crafted, lambda d: d | {"policy_class": evil, "x": evil})
    # the payload is live: SB3's own reader runs it
    load_from_zip_file(crafted, device="cpu")
    assert marker.exists()
    marker.unlink()
    loaded = load_model(crafted)
    assert not marker.exists()
    a, b = model.policy.state_dict(), loaded.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    # a zip of nothing but the payload: a one-line error naming the file, nothing run
    bare = run / "bare.zip"
    with zipfile.ZipFile(bare, "w") as z:
        z.writestr("data", json.dumps({"policy_class": evil}))
    with pytest.raises(ValueError, match=r"bare\.zip .*no policy\.pth"):
        load_model(bare)
    assert not marker.exists()
    # without its run's config a model is refused, not unpickled
    alone = tmp_path / "alone.zip"
    alone.write_bytes(crafted.read_bytes())
    with pytest.raises(ValueError, match="no run config.yaml"):
        load_model(alone)
    assert not marker.exists()


def test_model_weights_that_do_not_fit_the_config_are_refused(tmp_path):
    run = tmp_path / "run"
    _saved_tiny_model(run)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    (run / "config.yaml").write_text(yaml.safe_dump(cfg | {"features_dim": 64}))
    with pytest.raises(ValueError, match=r"model\.zip cannot be loaded: RuntimeError"):
        load_model(run / "model.zip")


@pytest.mark.slow
def test_ppo_learns_on_tiny_and_beats_random(tmp_path):
    config = small(
        scenario="tiny", total_timesteps=16_000, n_steps=128, batch_size=256,
        map_view="3d", checkpoint_every=8_000, run_dir=str(tmp_path), env_version="v0",
        reward="anytime",
    )  # fmt: skip
    run = train(config, log=lambda *_: None)
    for name in ("config.yaml", "model.zip"):
        assert (run / name).is_file()
    assert list((run / "checkpoints").glob("model_*_steps.zip"))
    assert any((run / "tb").rglob("events.out.tfevents.*"))
    assert yaml.safe_load((run / "config.yaml").read_text())["total_timesteps"] == 16_000
    path = run / "model.zip"
    records, _ = evaluate(
        lambda **kw: object_search_v0.parallel_env("tiny", **kw),
        {
            "random": POLICIES["random"],
            "ppo": ((lambda env: PPOPolicy(env, path)), {"map_view": "3d"}),
        },
        40,
        seed=100,
    )
    mean, lo, _ = paired_differences(records, "random")["ppo"]["auc"]
    # stated margin: PPO's normalised AUC beats random's by >= 0.08, CI above 0
    assert mean >= 0.08 and lo > 0, (mean, lo)
    # resume from the checkpoint continues the same run
    ckpt = sorted((run / "checkpoints").glob("model_*_steps.zip"))[0]
    resumed = train(
        TrainConfig(**{**config.__dict__, "total_timesteps": 1_024, "resume": str(ckpt)}),
        log=lambda *_: None,
    )
    assert resumed == run
    assert load_model(run / "model.zip").num_timesteps > 8_000


@pytest.mark.slow
def test_action_scoring_ppo_learns_fast_on_tiny(tmp_path):
    config = small(
        scenario="tiny", total_timesteps=8_000, n_steps=128, batch_size=256, map_view="2d",
        action_features=True, run_dir=str(tmp_path), env_version="v0", reward="anytime",
    )  # fmt: skip
    run = train(config, log=lambda *_: None)
    path = run / "model.zip"
    with pytest.raises(ValueError, match="expects observation 'action_features'"):
        PPOPolicy(object_search_v0.parallel_env("tiny", map_view="2d"), path)
    records, _ = evaluate(
        lambda **kw: object_search_v0.parallel_env("tiny", **kw),
        {
            "random": POLICIES["random"],
            "ppo": ((lambda env: PPOPolicy(env, path)), run_env_kwargs(path)),
        },
        40,
        seed=100,
    )
    mean, lo, _ = paired_differences(records, "random")["ppo"]["auc"]
    # stated margin: 8k agent-steps gain >= 0.25 AUC over random (greedy gains 0.36 here;
    # the map-only network gains >= 0.08 after 40k)
    assert mean >= 0.25 and lo > 0, (mean, lo)
    with pytest.raises(ConfigError, match="action_features"):
        TrainConfig(action_features=True, action_encoding="multidiscrete")
    with pytest.raises(ConfigError, match="action_features in x must be true or false"):
        TrainConfig.from_mapping({"action_features": "yes"}, "x")
    with pytest.raises(ValueError, match="--action_features expects true or false"):
        train_cli.parse_train(["--action_features", "maybe"])


def test_policy_refuses_a_model_of_other_spaces(tmp_path):
    config = small(
        scenario="tiny", total_timesteps=256, n_steps=32, batch_size=64, map_view="2d",
        run_dir=str(tmp_path), env_version="v0", reward="anytime",
    )  # fmt: skip
    run = train(config, log=lambda *_: None)
    with pytest.raises(ValueError, match="expects observation 'belief'"):
        PPOPolicy(object_search_v0.parallel_env("tiny", map_view="3d"), run / "model.zip")
    policy = PPOPolicy(object_search_v0.parallel_env("tiny", map_view="2d"), run / "model.zip")
    env = policy.env
    obs, _ = env.reset(seed=0)
    actions, _ = policy.predict(obs)
    assert set(actions) == set(env.agents)
    assert all(obs[a]["action_mask"][actions[a]] for a in actions)  # masks respected


def test_fusion_weights_rank_reliable_above_unreliable(tmp_path):
    data = yaml.safe_load((CONFIGS / "scenarios" / "office.yaml").read_text())
    data["agents"] = {
        "count": 2,
        "priors": [{"reliability": 1.0, "p_out": 0.1}, {"reliability": 0.0, "p_out": 0.1}],
        "starts": "random",
    }
    path = tmp_path / "office2.yaml"
    path.write_text(yaml.safe_dump(data))
    result = train_fusion_weights(str(path), sets=20, policy="greedy", seed=0)
    w = np.array(result["weights"])
    assert np.all(w >= 0) and w.sum() == pytest.approx(1.0)
    assert w[0] > w[1], w
    out = tmp_path / "w.json"
    out.write_text(__import__("json").dumps(result))
    assert load_fusion_weights(out) == pytest.approx(list(w))
    out.write_text('{"weights": [0.9, 0.9]}')
    with pytest.raises(ValueError, match="sum to 1"):
        load_fusion_weights(out)
    with pytest.raises(ValueError, match="does not exist"):
        load_fusion_weights(tmp_path / "missing.json")
    # judged by exact J: every set has a winner, the case with the higher failure-path J
    from cosearch.agents.evaluation import failure_path_j
    from cosearch.envs import object_search_v1

    by_j = train_fusion_weights(str(path), sets=6, policy="greedy", seed=0, score="j")
    assert by_j["score"] == "j" and by_j["draws"] == 6
    wins = np.zeros(2)
    for d in range(6):
        envs = [object_search_v1.parallel_env(str(path), fusion_weights=w) for w in np.eye(2)]
        j = [failure_path_j(e, POLICIES["greedy"](e), d) for e in envs]
        winners = np.flatnonzero(np.array(j) == max(j))
        wins[winners] += 1.0 / len(winners)
    assert by_j["wins"] == wins.tolist()
    assert by_j["weights"][0] > by_j["weights"][1]
    with pytest.raises(ValueError, match="score must be 'time' or 'j', got 'auc'"):
        train_fusion_weights(str(path), sets=1, policy="greedy", score="auc")


@pytest.mark.slow
def test_action_scoring_ppo_learns_on_v1(tmp_path):
    """The default env version: one SB3 slot per copy (DecisionVecEnv), reward "expected"."""
    from cosearch.envs import object_search_v1

    config = small(
        scenario="tiny", total_timesteps=8_000, n_steps=128, batch_size=256, map_view="2d",
        action_features=True, run_dir=str(tmp_path),
    )  # fmt: skip
    assert config.env_version == "v1" and config.reward == "expected"
    run = train(config, log=lambda *_: None)
    path = run / "model.zip"
    with pytest.raises(ValueError, match="trained on object_search_v1"):
        PPOPolicy(object_search_v0.parallel_env("tiny", map_view="2d"), path)
    records, _ = evaluate(
        lambda **kw: object_search_v1.parallel_env("tiny", **kw),
        {
            "random": POLICIES["random"],
            "ppo": ((lambda env: PPOPolicy(env, path)), run_env_kwargs(path)),
        },
        100,
        seed=100,
    )
    mean, lo, _ = paired_differences(records, "random")["ppo"]["expected"]
    # stated margin: 8k decisions gain >= 0.3 J over random (measured +0.55; greedy +0.52)
    assert mean >= 0.3 and lo > 0, (mean, lo)
    with pytest.raises(ConfigError, match="reward"):
        TrainConfig(reward="anytime")  # a v0 reward on v1


def test_a_scenario_override_trains_and_loads_with_its_run(tmp_path):
    """``override`` changes the team size; the run's config keeps it, so loading the model
    rebuilds the same spaces (a loader that ignored it would refuse the weights)."""
    config = small(
        scenario="tiny", override="{agents: {count: 3, starts: random}}", total_timesteps=64,
        n_steps=32, batch_size=32, map_view="2d", run_dir=str(tmp_path), n_copies=1,
    )  # fmt: skip
    run = train(config, log=lambda *_: None)
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["override"] == "{agents: {count: 3, starts: random}}"
    model = load_model(run / "model.zip")
    assert model.observation_space["vector"].shape == (8 + 2 * 2 + 1,)  # 3 agents, v1's due
    with pytest.raises(ScenarioError, match="override must be a YAML mapping"):
        TrainConfig(override="[1, 2]")
    with pytest.raises(ScenarioError, match="override: line 1: nests deeper than 32 levels"):
        TrainConfig(override="{a: " * 5000 + "1" + "}" * 5000)


def test_the_scoring_network_computes_what_its_formula_says():
    """The head's shortcuts (action rows detached, max(dim).values, channels-last maps)
    leave the outputs and every parameter's gradient as the plain formula gives them (the
    reference bench_train.py times the shipped network against)."""
    import torch

    from cosearch.agents.networks import ActionScoringFeatures, ActionScoringHead
    from cosearch.agents.sb3_env import _slot_space
    from cosearch.envs import object_search_v1

    env = object_search_v1.parallel_env("office", map_view="2d", action_features=True)
    space = _slot_space(env.observation_space(env.possible_agents[0]))
    space.seed(0)
    torch.manual_seed(0)
    extractor = ActionScoringFeatures(space, features_dim=16, channels=(4, 8), teammates=3)
    head = ActionScoringHead(16, extractor.action_shape)
    obs = {k: torch.as_tensor(np.stack([space[k].sample() for _ in range(6)])) for k in space}
    params = [*extractor.parameters(), *head.parameters()]

    def grads(logits, values):
        loss = (logits.softmax(1) * torch.arange(logits.shape[1])).sum() + values.sum()
        return torch.autograd.grad(loss, params)

    features = extractor(obs)
    logits, values = head(features)
    fast = grads(logits, values)

    # the formula without shortcuts (rows through autograd, amax, maps in default layout),
    # as benchmarks/bench_train.py times it
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_train import plain_network

    plain_network(SimpleNamespace(features_extractor=extractor, mlp_extractor=head))
    plain_logits, plain_values = head(extractor(obs))
    plain = grads(plain_logits, plain_values)

    torch.testing.assert_close(logits, plain_logits, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(values, plain_values, rtol=1e-5, atol=1e-6)
    assert all(g.abs().sum() > 0 for g in plain)  # every parameter is trained
    for g_fast, g_plain in zip(fast, plain, strict=True):
        # float32 sums in another order: within 1e-5 of each gradient's largest entry
        scale = float(g_plain.abs().max())
        torch.testing.assert_close(g_fast, g_plain, rtol=1e-4, atol=1e-5 * scale)


@pytest.mark.skipif(
    sys.platform != "linux" or __import__("platform").libc_ver()[0] != "glibc",
    reason="mallopt is glibc's",
)
def test_training_keeps_freed_memory_on_glibc():
    from cosearch.agents.ppo import keep_freed_memory

    assert keep_freed_memory() is True


@pytest.mark.parametrize("anneal", [False, True])
def test_anneal_lr_decays_the_step_size_to_zero_over_the_run(tmp_path, anneal):
    from cosearch.agents.ppo import _config_vec_env, build_model

    config = small(scenario="tiny", n_steps=8, batch_size=8, anneal_lr=anneal)
    model = build_model(config, _config_vec_env(config), 1)
    model.learn(2 * 8)  # two rollouts of one slot: updates at 1/2 and 0 of the run left
    lr = model.policy.optimizer.param_groups[0]["lr"]
    assert lr == (0.0 if anneal else config.learning_rate)
    assert model.lr_schedule(0.25) == (0.25 if anneal else 1.0) * config.learning_rate


def test_a_run_directory_holds_one_training_at_a_time(tmp_path):
    """Issue 31 #7: a second run into a run directory in use is refused, by name."""
    from cosearch.agents.ppo import lock_run

    config = small(scenario="tiny", total_timesteps=64, n_steps=32, batch_size=32,
                   run_dir=str(tmp_path), run_name="shared")  # fmt: skip
    run = tmp_path / "shared"
    run.mkdir()
    held = lock_run(run)  # as another training process holds it
    with pytest.raises(ValueError, match=r"run directory .*shared is in use by another"):
        train(config, log=lambda *_: None)
    assert not (run / "config.yaml").exists()  # nothing of the second run was written
    held.close()
    assert train(config, log=lambda *_: None) == run
    assert (run / "model.zip").is_file()
    lock_run(run).close()  # released when the run ended


def test_an_any_size_model_runs_on_other_regions_teams_and_cameras(tmp_path):
    """``any_size``: a model trained on tiny (2 agents, 4 x 6 cells, 144 actions) runs on
    office (4 agents, 30 x 40 cells, 1296 actions, other pans and zooms) and on teams of 1
    and 8, choosing only allowed actions; on its own env its scores give SB3's actions. A
    fixed-size model of the same config is refused there."""
    from cosearch.envs import object_search_v1

    config = small(
        scenario="tiny", total_timesteps=1_024, n_steps=64, batch_size=128, map_view="2d",
        action_features=True, any_size=True, run_dir=str(tmp_path), run_name="any",
    )  # fmt: skip
    path = train(config, log=lambda *_: None) / "model.zip"
    kwargs = run_env_kwargs(path)
    policy = PPOPolicy(object_search_v1.parallel_env("tiny", **kwargs), path)
    env = policy.env
    obs, _ = env.reset(seed=3)
    for _ in range(6):  # its own env: the head's masked argmax is SB3's predict
        a = env.deciding[0]
        mine, _ = policy.predict({a: obs[a]})
        batch = {k: obs[a][k][None] for k in policy.model.observation_space.spaces}
        masks = obs[a]["action_mask"][None].astype(bool)
        theirs, _ = policy.model.predict(batch, deterministic=True, action_masks=masks)
        assert mine[a] == int(theirs[0])
        obs, *_ = env.step(mine)
    for scenario, overrides in (
        ("office", {}),
        ("office", {"agents": {"count": 8, "starts": "random"}}),
        ("tiny", {"agents": {"count": 1, "starts": "random"}}),
    ):
        env = object_search_v1.parallel_env(scenario, finished="leave", **kwargs, **overrides)
        policy = PPOPolicy(env, path)
        obs, _ = env.reset(seed=0)
        steps = 0
        while env.agents and steps < 40:
            actions, _ = policy.predict({a: obs[a] for a in env.deciding})
            ((a, act),) = actions.items()
            assert obs[a]["action_mask"][act], (scenario, overrides, steps)
            obs, _, _, _, infos = env.step(actions)
            assert not infos[a]["masked_action"]
            steps += 1
        assert steps == 40 or not env.agents  # ran to the end of its episode
    fixed = small(**{**config.__dict__, "any_size": False, "run_name": "fixed"})
    fixed_path = train(fixed, log=lambda *_: None) / "model.zip"
    with pytest.raises(ValueError, match="expects observation 'action_features' of shape"):
        PPOPolicy(object_search_v1.parallel_env("office", **kwargs), fixed_path)
    with pytest.raises(ConfigError, match="any_size=True: expected false unless action_feat"):
        TrainConfig(any_size=True, action_features=False)


def test_the_ablations_read_only_their_inputs():
    """``inputs="no_rate"``: the logits do not move when rate, p_new and log_p_new change
    (and do when another column does); ``"features_only"``: they do not move when the
    maps and the vector change. A bad value is an error naming it."""
    import torch

    from cosearch.agents.networks import ActionScoringFeatures, ActionScoringHead
    from cosearch.agents.train_config import ABLATED_COLUMNS
    from cosearch.envs import native_env
    from cosearch.envs.features import ACTION_FEATURES

    env = native_env("v1")("tiny", map_view="2d", action_features=True)
    obs, _ = env.reset(seed=0)
    one = {k: torch.as_tensor(np.array(v))[None] for k, v in obs[env.deciding[0]].items()}
    space = env.observation_space("searcher_0")

    def logits(inputs, obs):
        torch.manual_seed(0)
        fe = ActionScoringFeatures(space, 32, inputs=inputs, channels=(4,), teammates=1)
        head = ActionScoringHead(fe.context_dim, fe.action_shape)
        return head.forward_actor(fe(obs))

    dropped = [ACTION_FEATURES.index(f) for f in ABLATED_COLUMNS["no_rate"]]
    changed = {**one, "action_features": one["action_features"].clone()}
    changed["action_features"][..., dropped] = torch.rand_like(
        changed["action_features"][..., dropped]
    )
    assert torch.equal(logits("no_rate", one), logits("no_rate", changed))
    assert not torch.equal(logits("all", one), logits("all", changed))
    other = {**one, "action_features": one["action_features"].clone()}
    other["action_features"][..., ACTION_FEATURES.index("time")] += 0.5
    assert not torch.equal(logits("no_rate", one), logits("no_rate", other))
    maps = {
        **one,
        "belief": torch.rand_like(one["belief"]),
        "vector": torch.rand_like(one["vector"]),
    }
    assert torch.equal(logits("features_only", one), logits("features_only", maps))
    assert not torch.equal(logits("all", one), logits("all", maps))
    with pytest.raises(ConfigError, match="inputs='no_rate': expected one of"):
        TrainConfig(inputs="no_rate", action_features=False)
    with pytest.raises(ConfigError, match="inputs='maps': expected one of"):
        TrainConfig(inputs="maps")


def test_a_rate_prior_starts_the_policy_at_the_rule(tmp_path):
    """``rate_prior``: an untrained model's deterministic action has the best rate of the
    allowed actions (to 1 %) in every decision of an episode, which an untrained model
    without the prior does not; the prior needs the rate column."""
    from cosearch.agents.ppo import _config_vec_env, build_model
    from cosearch.envs import native_env
    from cosearch.envs.features import ACTION_FEATURES

    rate = ACTION_FEATURES.index("rate")
    hits = {}
    for prior in (0.0, 10.0):
        config = small(scenario="tiny", action_features=True, rate_prior=prior, seed=1)
        model = build_model(config, _config_vec_env(config), 1)
        env = native_env("v1")("tiny", action_features=True, map_view="2d")
        obs, _ = env.reset(seed=0)
        best = []
        while env.agents:
            (a,) = env.deciding
            o = obs[a]
            batch = {k: o[k][None] for k in model.observation_space.spaces}
            act, _ = model.predict(batch, deterministic=True, action_masks=o["action_mask"][None])
            rates = o["action_features"][:, rate] * o["action_mask"]
            best.append(rates[int(act[0])] >= 0.99 * rates.max())
            obs, *_ = env.step({a: int(act[0])})
        hits[prior] = np.mean(best)
    assert hits[10.0] == 1.0 and hits[0.0] < 0.9, hits  # without: 0.54 (tiny has many ties)
    with pytest.raises(ConfigError, match="rate_prior=10.0: expected >= 0, and 0 unless"):
        TrainConfig(rate_prior=10.0, inputs="no_rate")
    with pytest.raises(ConfigError, match="rate_prior=-1.0"):
        TrainConfig(rate_prior=-1.0)
    # without a prior every recipe stays valid (the ablations' saved configs load)
    assert TrainConfig(inputs="no_rate").rate_prior == 0.0
    assert TrainConfig(action_features=False).rate_prior == 0.0  # maps only


def test_one_model_trained_on_a_distribution_runs_on_every_team(tmp_path):
    """``randomize``: a run over tiny's teams of 1 to 3 and two budgets trains one any-size
    model, which loads from its run and plays tiny with 1 and 3 agents and office with 4,
    choosing allowed actions only; a randomize without any_size, or with fusion weights,
    is an error naming the field."""
    from cosearch.envs import object_search_v1

    config = TrainConfig(
        scenario="tiny", override="{agents: {starts: random}}", any_size=True,
        randomize="{agents: {count: [1, 2, 3]}, budget: [10, 20]}", total_timesteps=512,
        n_steps=64, batch_size=64, run_dir=str(tmp_path), run_name="mix",
    )  # fmt: skip
    path = train(config, log=lambda *_: None) / "model.zip"
    kwargs = run_env_kwargs(path)
    for scenario, overrides in (
        ("tiny", {"agents": {"count": 1, "starts": "random"}}),
        ("tiny", {"agents": {"count": 3, "starts": "random"}}),
        ("office", {}),
    ):
        env = object_search_v1.parallel_env(scenario, finished="leave", **kwargs, **overrides)
        policy = PPOPolicy(env, path)
        obs, _ = env.reset(seed=0)
        for _ in range(20):
            if not env.agents:
                break
            actions, _ = policy.predict({a: obs[a] for a in env.deciding})
            ((a, act),) = actions.items()
            assert obs[a]["action_mask"][act], (scenario, overrides)
            obs, *_ = env.step(actions)
    with pytest.raises(ConfigError, match="randomize=.*expected empty unless any_size"):
        TrainConfig(randomize="{budget: [10, 20]}")
    with pytest.raises(ConfigError, match="randomize=.*without fusion"):
        TrainConfig(randomize="{budget: [10, 20]}", any_size=True, fusion="w.json")
    with pytest.raises(ConfigError, match="randomize.budget must be a non-empty list"):
        TrainConfig(randomize="{budget: 10}", any_size=True)


def test_cnn_strides_set_the_convolutions_and_travel_with_the_model(tmp_path):
    """``cnn_strides`` gives each convolution its stride (empty: 1 then 2, the networks of
    every run saved before the field); a saved model keeps them, and bad ones are named."""
    import torch

    config = small(
        scenario="tiny", total_timesteps=64, n_steps=32, batch_size=32, cnn_channels=(4, 8),
        cnn_strides=(2, 2), run_dir=str(tmp_path),
    )  # fmt: skip
    run = train(config, log=lambda *_: None)
    from cosearch.envs import object_search_v1

    env = object_search_v1.parallel_env("tiny", **run_env_kwargs(run / "model.zip"))
    policy = PPOPolicy(env, run / "model.zip")
    convs = [m for m in policy.model.policy.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [c.stride for c in convs] == [(2, 2), (2, 2)]
    from cosearch.agents.ppo import _config_vec_env, build_model

    plain = small(scenario="tiny", cnn_channels=(4, 8))
    default = build_model(plain, _config_vec_env(plain), 1)
    convs = [m for m in default.policy.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [c.stride for c in convs] == [(1, 1), (2, 2)]
    with pytest.raises(ConfigError, match="cnn_strides"):
        TrainConfig(cnn_strides=(2,))  # two layers, one stride
    with pytest.raises(ConfigError, match="cnn_strides"):
        TrainConfig(cnn_strides=(1, 5))
    assert train_cli.parse_train(["--cnn_strides", "2,2"]).cnn_strides == (2, 2)
