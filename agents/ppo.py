"""PPO with parameters shared across agents (Stable-Baselines3), its config, and the policy
wrapper that lets evaluate.py load a trained model like any other policy."""

from __future__ import annotations

import ast
import inspect
import io
import math
import sys
import time
import zipfile
from dataclasses import asdict, dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from cosearch.scenario import ScenarioError, read_yaml
from cosearch.table_cache import write_atomic

from .base import Policy

ALGOS = ("ppo", "maskable_ppo")
REWARDS = {"v1": ("expected", "sparse", "p_detect"), "v0": ("anytime", "p_detect", "sparse")}


@dataclass(frozen=True)
class TrainConfig:
    """PPO training on object_search_v1 (or v0); every field is also a ``train.py`` flag."""

    scenario: str = "office"
    """shipped scenario name or YAML path"""
    override: str = ""
    """YAML mapping of scenario keys merged over the scenario, as evaluate.py's --override
    (e.g. "{agents: {count: 2, starts: random}}"); empty: none"""
    env_version: str = "v1"
    """v1 (the paper's asynchronous team, one slot per env copy) or v0 (lockstep legacy,
    one slot per agent)"""
    algo: str = "maskable_ppo"
    """ppo (SB3) or maskable_ppo (sb3-contrib, uses the action masks)"""
    total_timesteps: int = 200_000
    """agent-steps (decisions) to train for (a v0 env step gives m of them, a v1 step one)"""
    seed: int = 0
    """seed of the env copies (copy k gets seed + k, v0: seed + k * m) and of torch"""
    n_copies: int = 4
    """independent env copies; each contributes one slot (v1) or m agent slots (v0)"""
    workers: int = 1
    """processes the env copies are split over (1: in the training process); the same
    episodes either way"""
    map_view: str = "2d"
    """2d (Conv2d over (3, ny, nx)) or 3d (Conv3d over (3, nz, ny, nx))"""
    action_encoding: str = "discrete"
    """discrete or multidiscrete"""
    reward: str = "expected"
    """v1: expected, sparse or p_detect; v0: anytime, p_detect or sparse"""
    fusion: str = ""
    """JSON of learned fusion weights for the common prior (empty: uniform)"""
    n_steps: int = 128
    """rollout length per slot"""
    batch_size: int = 256
    """minibatch size"""
    n_epochs: int = 4
    """epochs per update"""
    learning_rate: float = 3e-4
    """Adam step size"""
    gamma: float = 0.99
    """discount"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_range: float = 0.2
    """PPO clip range"""
    ent_coef: float = 0.01
    """entropy bonus"""
    features_dim: int = 128
    """width of the joint map + vector features"""
    cnn_channels: tuple[int, ...] = (16, 32)
    """channels of the convolution layers"""
    action_features: bool = False
    """score every action from its action_features row (env option) instead of one logit
    per action from the map features (needs action_encoding discrete)"""
    checkpoint_every: int = 50_000
    """agent-steps between checkpoints"""
    run_dir: str = "runs"
    """parent directory of the run directories"""
    run_name: str = ""
    """name of the run directory (empty: {scenario}__{algo}__{seed}__{time})"""
    threads: int = 1
    """torch threads (two threads were ~30x slower on a busy 2-core machine)"""
    resume: str = ""
    """checkpoint .zip to continue from (empty: start fresh)"""

    def __post_init__(self) -> None:
        checks = {
            "algo": self.algo in ALGOS,
            "env_version": self.env_version in REWARDS,
            "total_timesteps": self.total_timesteps > 0,
            "n_copies": self.n_copies >= 1,
            "workers": 1 <= self.workers <= self.n_copies,
            "map_view": self.map_view in ("2d", "3d"),
            "action_encoding": self.action_encoding in ("discrete", "multidiscrete"),
            "reward": self.reward in REWARDS.get(self.env_version, ()),
            "n_steps": self.n_steps >= 2,
            "batch_size": self.batch_size >= 2,
            "n_epochs": self.n_epochs >= 1,
            "learning_rate": self.learning_rate > 0,
            "gamma": 0 < self.gamma <= 1,
            "gae_lambda": 0 <= self.gae_lambda <= 1,
            "clip_range": self.clip_range > 0,
            "ent_coef": self.ent_coef >= 0,
            "features_dim": self.features_dim >= 1,
            "cnn_channels": len(self.cnn_channels) >= 1 and min(self.cnn_channels) >= 1,
            "checkpoint_every": self.checkpoint_every >= 1,
            "threads": self.threads >= 1,
            "seed": 0 <= self.seed < 2**32,
            "action_features": not self.action_features or self.action_encoding == "discrete",
        }
        for f in fields(self):  # inf passes "> 0" and turns the logits into NaN
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                checks[f.name] = False
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ScenarioError(f"bad training config value {bad[0]}={getattr(self, bad[0])!r}")
        self.scenario_overrides()  # a malformed override is an error here, not mid-run

    def scenario_overrides(self) -> dict[str, Any]:
        """``override`` as a mapping (a ScenarioError unless it is one)."""
        from cosearch.scenario import parse_overrides

        return parse_overrides(self.override, "override")

    def load_scenario(self):
        """The run's scenario: ``scenario`` with ``override`` merged in, validated."""
        from cosearch import load_scenario

        return load_scenario(self.scenario, **self.scenario_overrides())

    @classmethod
    def from_mapping(cls, data: dict, source: str = "config") -> TrainConfig:
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ScenarioError(f"unknown key {unknown[0]!r} in {source} (known: {sorted(known)})")
        values = {}
        for k, v in data.items():
            default = known[k].default
            if isinstance(default, bool):
                if not isinstance(v, bool):
                    raise ScenarioError(f"{k} in {source} must be true or false, got {v!r}")
            elif isinstance(default, tuple):
                if not isinstance(v, list | tuple) or not all(isinstance(x, int) for x in v):
                    raise ScenarioError(f"{k} in {source} must be a list of integers, got {v!r}")
                v = tuple(v)
            elif isinstance(v, bool):  # a bool is an int to Python, never a count or a rate
                raise ScenarioError(f"{k} in {source} must be {type(default).__name__}, got {v!r}")
            elif not isinstance(v, type(default)):
                if isinstance(default, float) and isinstance(v, int) and not isinstance(v, bool):
                    v = float(v)
                else:
                    raise ScenarioError(
                        f"{k} in {source} must be {type(default).__name__}, got {v!r}"
                    )
            values[k] = v
        return cls(**values)

    @classmethod
    def load(cls, path: str | Path, defaults: dict | None = None) -> TrainConfig:
        """A YAML file of fields (``defaults`` fill the missing ones); every mistake is a
        one-line ScenarioError naming the file."""
        path = Path(path)
        data = read_yaml(path, "training config") or {}  # an empty file: every default
        if not isinstance(data, dict):
            raise ScenarioError(f"training config {path} must hold a mapping")
        return cls.from_mapping((defaults or {}) | data, str(path))


def field_docs(cls=TrainConfig) -> dict[str, str]:
    """The attribute docstrings of a dataclass (the string right after each field)."""
    tree = ast.parse(inspect.getsource(cls))
    node = tree.body[0]
    if not isinstance(node, ast.ClassDef):
        raise TypeError(f"field_docs needs a class, got {cls!r}")
    body = node.body
    docs = {}
    for a, b in zip(body, body[1:], strict=False):
        if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name):
            if isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
                if isinstance(b.value.value, str):
                    docs[a.target.id] = b.value.value
    return docs


def env_kwargs(config: TrainConfig) -> dict[str, Any]:
    kwargs = {
        "map_view": config.map_view,
        "action_encoding": config.action_encoding,
        "reward": config.reward,
        "action_features": config.action_features,
    }
    if config.fusion:
        from .fusion import load_fusion_weights

        kwargs["fusion_weights"] = load_fusion_weights(config.fusion)
    return kwargs


def _algo_class(name: str):
    if name == "ppo":
        from stable_baselines3 import PPO

        return PPO
    from sb3_contrib import MaskablePPO

    return MaskablePPO


class TrainingInterrupted(Exception):
    """SIGINT or SIGTERM stopped training; the model was saved first (``signal`` names
    which, ``run`` is the run directory)."""

    def __init__(self, message: str, signum: int, run: Path) -> None:
        super().__init__(message)
        self.signum, self.run = signum, run


def run_directory(config: TrainConfig) -> Path:
    """Where a run writes: the resumed checkpoint's run, else run_dir/run_name (or an
    automatic name). ``run_name`` must be one path component, so a run stays in run_dir."""
    if config.resume:
        resume = Path(config.resume)
        return resume.parent.parent if resume.parent.name == "checkpoints" else resume.parent
    name = config.run_name
    if name and (name in (".", "..") or Path(name).name != name or "\\" in name):
        raise ValueError(f"run_name must be a plain directory name inside run_dir, got {name!r}")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    auto = f"{Path(config.scenario).stem}__{config.algo}__{config.seed}__{stamp}"
    return Path(config.run_dir) / (name or auto)


def save_atomic(model, path: Path) -> None:
    """model.save to a temporary file beside ``path``, then an atomic rename: a kill while
    saving leaves the previous file (or none), never a torn one under the final name."""
    buffer = io.BytesIO()
    model.save(buffer)
    write_atomic(path, buffer.getvalue())


def train(config: TrainConfig, log=print) -> Path:
    """Train; returns the run directory holding config.yaml, tb/, checkpoints/, model.zip.

    Everything is checked (a resumed checkpoint loads, run_name stays in run_dir) before
    anything is written. Checkpoints and model.zip are written atomically. SIGINT or SIGTERM
    stop training at the next step, save model.zip and raise :class:`TrainingInterrupted`."""
    import signal
    import threading

    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from cosearch.envs import env_module
    from cosearch.layouts import LayoutSet, search_models

    from .sb3_env import DecisionVecEnv, ProcessVecEnv, SharedParameterVecEnv

    run = run_directory(config)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    model_data = search_models(config.load_scenario())
    kwargs = env_kwargs(config)
    make = env_module(config.env_version).parallel_env
    Vec = DecisionVecEnv if config.env_version == "v1" else SharedParameterVecEnv
    venv: ProcessVecEnv | DecisionVecEnv | SharedParameterVecEnv
    if config.workers > 1:
        venv = ProcessVecEnv(
            Vec, lambda: make(model_data, **kwargs), config.n_copies, config.workers, config.seed
        )
    else:
        venv = Vec(lambda: make(model_data, **kwargs), config.n_copies, config.seed)
    if config.resume:
        model = load_model(config.resume, env=venv, config=config)
        model.tensorboard_log = str(run / "tb")
    else:
        model = build_model(config, venv, model_data.m - 1, tensorboard_log=str(run / "tb"))
    try:  # an unwritable run directory is found here, before the first rollout
        (run / "checkpoints").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create the run directory {run}: {exc.strerror}") from None
    config_text = yaml.safe_dump({k: _plain(v) for k, v in asdict(config).items()}, sort_keys=False)
    write_atomic(run / "config.yaml", config_text.encode())
    if isinstance(model_data, LayoutSet):  # ahead, in parallel, not lazily in rollouts
        log(f"look tables of {len(model_data)} layouts ready in {model_data.build_tables():.0f} s")
    stop: list[int] = []
    every = max(1, config.checkpoint_every // venv.num_envs)

    class Progress(BaseCallback):
        """Progress on the terminal, time to detection into TensorBoard, atomic
        checkpoints, and a stop at the next step after a signal."""

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self.start_steps = self.num_timesteps
            self.last = -1
            self.times: list[float] = []

        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
                if done and "episode" in info:
                    found = info.get("found_time")  # v0: None, v1: -1 until found
                    missed = found is None or found < 0
                    self.times.append(model_data.scenario.budget if missed else found)
            if len(self.times) >= 20:
                self.logger.record("rollout/time_to_detection", float(np.mean(self.times)))
                self.times = []
            if self.n_calls % every == 0:
                name = f"model_{self.num_timesteps}_steps.zip"
                save_atomic(self.model, run / "checkpoints" / name)
            pct = int(100 * (self.num_timesteps - self.start_steps) / config.total_timesteps)
            if pct != self.last:
                self.last = pct
                rate = (self.num_timesteps - self.start_steps) / (time.perf_counter() - self.t0)
                print(f"\rtraining {pct:3d}%  {rate:6.0f} agent-steps/s", end="", file=sys.stderr)
            return not stop

    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            handlers[signum] = signal.signal(signum, lambda signum, _: stop.append(signum))
    t0 = time.perf_counter()
    start = model.num_timesteps
    try:
        model.learn(
            config.total_timesteps,
            callback=Progress(),
            reset_num_timesteps=not config.resume,
            tb_log_name="ppo",
        )
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, handler)
    wall = time.perf_counter() - t0
    print(file=sys.stderr)
    save_atomic(model, run / "model.zip")
    venv.close()
    if stop:
        name = signal.Signals(stop[0]).name
        raise TrainingInterrupted(
            f"{name} at {model.num_timesteps} agent-steps: saved {run / 'model.zip'} "
            f"(continue with --resume {run / 'model.zip'})",
            stop[0],
            run,
        )
    steps = model.num_timesteps - start
    per_step = 1 if config.env_version == "v1" else model_data.m
    log(
        f"trained {steps} agent-steps in {wall:.0f} s: {steps / wall:.0f} agent-steps/s, "
        f"{steps / wall / per_step:.0f} env-steps/s ({model_data.m} agents, "
        f"{config.n_copies} env copies, {config.env_version}); run directory {run}"
    )
    return run


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def build_model(config: TrainConfig, env, teammates: int, tensorboard_log: str | None = None):
    """The SB3 model a run's config describes, on the SB3 VecEnv ``env``, fresh weights."""
    from .networks import ActionScoringFeatures, MapFeatures, scoring_policy

    scoring = config.action_features
    return _algo_class(config.algo)(
        scoring_policy(config.algo) if scoring else "MultiInputPolicy",
        env,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        learning_rate=config.learning_rate,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        seed=config.seed,
        tensorboard_log=tensorboard_log,
        policy_kwargs={
            "features_extractor_class": ActionScoringFeatures if scoring else MapFeatures,
            "features_extractor_kwargs": {
                "features_dim": config.features_dim,
                "channels": tuple(config.cnn_channels),
                "teammates": teammates,
            },
            "normalize_images": False,
        },
        verbose=0,
    )


MAX_MEMBER_BYTES = 256 * 2**20  # a model zip member larger than this is refused unread


def load_model(path: str | Path, env=None, config: TrainConfig | None = None):
    """Load a saved model without running anything from the file.

    SB3's own ``load`` unpickles the classes, spaces and schedules stored in a model zip,
    which runs whatever code a crafted file holds. Here the model is rebuilt from its run's
    config (``config``, else the config.yaml of its run directory) on ``env`` (an SB3
    VecEnv; None: one env copy built from the config), and only the weights
    (``torch.load(weights_only=True)``) and the step count (plain JSON) are read from the
    zip. A missing, corrupt or mismatched file raises a one-line ValueError naming it."""
    import json

    import torch

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {path} does not exist")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"model file {path} is not an SB3 .zip (corrupt or wrong file)")
    config = config or run_config(path)
    if config is None:
        raise ValueError(
            f"model file {path} has no run config.yaml beside it or one directory up: "
            f"models are rebuilt from their run's config, never unpickled"
        )
    try:
        params, steps = {}, 0
        with zipfile.ZipFile(path) as archive:
            for info in archive.infolist():
                if info.file_size > MAX_MEMBER_BYTES:
                    raise ValueError(f"member {info.filename} is {info.file_size} bytes")
            names = archive.namelist()
            if "policy.pth" not in names:
                raise ValueError("it holds no policy.pth (the weights)")
            for name in names:
                if name.endswith(".pth") and name != "pytorch_variables.pth":
                    with archive.open(name) as f:
                        params[name[:-4]] = torch.load(f, map_location="cpu", weights_only=True)
            if "data" in names:  # plain JSON; its ":serialized:" entries are never decoded
                value = json.loads(archive.read("data")).get("num_timesteps", 0)
                steps = value if isinstance(value, int) and value >= 0 else 0
        scenario = config.load_scenario()
        if env is None:
            env = _config_vec_env(config, scenario)
        model = build_model(config, env, scenario.agents.count - 1)
        model.set_parameters(params, exact_match=True, device="cpu")
    except Exception as exc:  # torch, zipfile and SB3 raise many kinds on a damaged archive
        raise ValueError(
            f"model file {path} cannot be loaded: {type(exc).__name__}: {exc}"
        ) from None
    model.num_timesteps = steps
    return model


def _config_vec_env(config: TrainConfig, scenario=None):
    """One env copy of a run's config behind its SB3 adapter: the model's spaces
    (``scenario``: the config's, already loaded)."""
    from cosearch.envs import env_module
    from cosearch.layouts import search_models

    from .sb3_env import DecisionVecEnv, SharedParameterVecEnv

    data = search_models(scenario or config.load_scenario())
    make = env_module(config.env_version).parallel_env
    Vec = DecisionVecEnv if config.env_version == "v1" else SharedParameterVecEnv
    return Vec(lambda: make(data, **env_kwargs(config)), 1, config.seed)


PRETRAINED = "pretrained/"


def pretrained_names() -> list[str]:
    """The models shipped with the package (``ppo:pretrained/<name>``)."""
    root = Path(str(resources.files("cosearch.configs"))) / "pretrained"
    return sorted(p.parent.name for p in root.glob("*/model.zip"))


def resolve_model(path: str | Path) -> Path:
    """``pretrained/<name>`` (a model shipped in the package, with its run config) unless a
    file of that name exists here; any other path as it is."""
    text = str(path)
    if not text.startswith(PRETRAINED) or Path(text).exists():
        return Path(path)
    name = text[len(PRETRAINED) :].removesuffix("/model.zip")
    if name not in pretrained_names():
        raise ValueError(f"no pretrained model {name!r}; shipped: {pretrained_names()}")
    return Path(str(resources.files("cosearch.configs"))) / "pretrained" / name / "model.zip"


def run_config(path: str | Path) -> TrainConfig | None:
    """The TrainConfig of a saved model's run (its config.yaml), or None if it has none.

    Runs saved before ``env_version`` existed were trained on object_search_v0."""
    path = Path(path)
    for cfg in (path.parent / "config.yaml", path.parent.parent / "config.yaml"):
        if cfg.is_file():
            return TrainConfig.load(cfg, defaults={"env_version": "v0"})
    return None


def run_env_kwargs(path: str | Path) -> dict[str, Any]:
    """The env options a saved model was trained with (from its run's config.yaml)."""
    config = run_config(path)
    return {} if config is None else env_kwargs(config)


def run_env_version(path: str | Path) -> str | None:
    """The env version a saved model was trained on (None: the run has no config.yaml)."""
    config = run_config(path)
    return None if config is None else config.env_version


class PPOPolicy(Policy):
    """A trained SB3 model behind the common interface: one batched forward pass over the
    live agents' observations (shared parameters), with action masks for MaskablePPO."""

    name = "ppo"

    def __init__(self, env, path: str | Path) -> None:
        super().__init__(env)
        import torch

        torch.set_num_threads(1)
        version = run_env_version(path)
        if version is not None and env.metadata["name"] != f"object_search_{version}":
            raise ValueError(
                f"model {path} was trained on object_search_{version}; the env is "
                f"{env.metadata['name']} (evaluate.py --env {version})"
            )
        self.model = load_model(path)
        self.masked = type(self.model).__name__ == "MaskablePPO"
        expected = env.observation_space(env.possible_agents[0])
        have = self.model.observation_space
        for key, space in have.spaces.items():
            if key not in expected.spaces or expected[key].shape != space.shape:
                raise ValueError(
                    f"model {path} expects observation {key!r} of shape {space.shape}; the env "
                    f"gives {expected.spaces.get(key)} (map_view or scenario differ)"
                )
        if self.model.action_space != env.action_space(env.possible_agents[0]):
            raise ValueError(
                f"model {path} acts in {self.model.action_space}, the env in "
                f"{env.action_space(env.possible_agents[0])}"
            )

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        agents = list(observation)
        keys = list(self.model.observation_space.spaces)
        batch = {k: np.stack([observation[a][k] for a in agents]) for k in keys}
        kwargs = {}
        if self.masked:
            if "action_mask" in observation[agents[0]]:
                masks = np.stack([observation[a]["action_mask"] for a in agents]).astype(bool)
            else:
                masks = None
            kwargs["action_masks"] = masks
        actions, _ = self.model.predict(batch, deterministic=deterministic, **kwargs)
        out = {}
        for a, act in zip(agents, actions, strict=True):
            out[a] = int(act) if np.ndim(act) == 0 else np.asarray(act, dtype=np.int64)
        return out, state
