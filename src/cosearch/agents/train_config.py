"""The PPO training config (TrainConfig): one frozen dataclass, its YAML file, its checks."""

from __future__ import annotations

import ast
import inspect
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from cosearch.config import ConfigError, build
from cosearch.envs.adapter import ACTION_ENCODINGS, MAP_VIEWS
from cosearch.envs.object_search_v0 import REWARDS as REWARDS_V0
from cosearch.envs.object_search_v1 import REWARDS_V1
from cosearch.scenario import configs_dir, read_yaml

ALGOS = ("ppo", "maskable_ppo")
REWARDS = {"v1": REWARDS_V1, "v0": REWARDS_V0}  # the env versions' own reward modes
# upper bounds of the sizes a config sets (each far above any useful run on one machine)
MAX_COPIES = 1024
MAX_ROLLOUT = 1 << 20  # samples in one rollout buffer
MAX_WIDTH = 4096  # features_dim and convolution channels
# TrainConfig.inputs: the action feature columns each ablation hides from the network
ABLATED_COLUMNS: dict[str, tuple[str, ...]] = {
    "all": (),
    "no_rate": ("rate", "p_new", "log_p_new"),
    "features_only": (),  # every column, and no maps or vector
}
INPUTS = tuple(ABLATED_COLUMNS)
MAX_TIMESTEPS = 10**11


def _one_of(value: Any, options: Any) -> tuple[bool, str]:
    return value in options, f"one of {list(options)}"


@dataclass(frozen=True)
class TrainConfig:
    """PPO training on object_search_v1 (or v0); every field is also a ``train.py`` flag.

    The defaults are the shipped office run (``make run``, ``configs/train/office_ppo.yaml``)
    and are written only here: a config file sets what differs from them."""

    scenario: str = "office"
    """shipped scenario name or YAML path"""
    override: str = ""
    """YAML mapping of scenario keys merged over the scenario, as evaluate.py's --override
    (e.g. "{agents: {count: 2, starts: random}}"); empty: none"""
    randomize: str = ""
    """YAML mapping of scenario keys whose leaves are lists of values: every episode draws
    one value of each, independently (cosearch.envs.mixture.ScenarioMixture), e.g.
    "{agents: {count: [2, 4, 8]}, budget: [40, 60]}"; empty: one scenario. Needs env_version
    v1 and any_size; the spaces are the largest team's"""
    env_version: str = "v1"
    """v1 (the paper's asynchronous team, one slot per env copy) or v0 (lockstep legacy,
    one slot per agent)"""
    algo: str = "maskable_ppo"
    """ppo (SB3) or maskable_ppo (sb3-contrib, uses the action masks)"""
    total_timesteps: int = 500_000
    """agent-steps (decisions) to train for (a v0 env step gives m of them, a v1 step one)"""
    seed: int = 0
    """seed of the env copies (copy k gets seed + k, v0: seed + k * m) and of torch"""
    n_copies: int = 8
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
    n_steps: int = 256
    """rollout length per slot"""
    batch_size: int = 512
    """minibatch size"""
    n_epochs: int = 4
    """epochs per update"""
    learning_rate: float = 5e-4
    """Adam step size"""
    anneal_lr: bool = False
    """decay the step size linearly from learning_rate to 0 over the run (resumed: over the
    steps already taken and total_timesteps more, as SB3 counts progress)"""
    gamma: float = 0.995
    """discount"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_range: float = 0.2
    """PPO clip range"""
    ent_coef: float = 0.01
    """entropy bonus"""
    features_dim: int = 64
    """width of the joint map + vector features"""
    cnn_channels: tuple[int, ...] = (8, 16)
    """channels of the convolution layers"""
    cnn_strides: tuple[int, ...] = ()
    """stride of each convolution layer (empty: 1, then 2 for the others). 2,2 halves the
    first layer's resolution: on office_procgen (3 seeds, 100k decisions) it trained 1.26x
    faster at the same J on the test layouts (docs/performance.md)"""
    action_features: bool = True
    """score every action from its action_features row (env option) instead of one logit
    per action from the map features (needs action_encoding discrete)"""
    inputs: str = "all"
    """what the action-scoring network reads (an ablation; needs action_features): all,
    no_rate (the rows without rate, p_new and log_p_new: the unexamined mass and the ratio
    must come from P(f), t(f), fits and the maps) or features_only (the rows, no maps or
    vector). The map-only network is action_features false."""
    rate_prior: float = 0.0
    """a residual on the best simple rule: the action logits are rate_prior x log(rate)
    (the rate column, floored at 1e-6) plus the network's scores, whose last layer starts
    near 0, so training starts from a softened argmax of rate (0: no prior; needs
    action_features and inputs that show rate)"""
    any_size: bool = False
    """one model for any region, team size and camera: the convolutions end in global
    pooling and the teammates are a pooled set, so the model runs on other scenarios than
    its own (needs action_features)"""
    checkpoint_every: int = 50_000
    """agent-steps between checkpoints"""
    run_dir: str = "runs"
    """parent directory of the run directories"""
    run_name: str = ""
    """name of the run directory (empty: {scenario}__{algo}__{seed}__{time})"""
    threads: int = 1
    """torch threads of the updates (rollouts run on one); on a 2-core machine two were
    1.36x faster when it was quiet, 1.4x slower than one beside a busy process"""
    resume: str = ""
    """checkpoint .zip to continue from (empty: start fresh)"""

    def __post_init__(self) -> None:
        c = self
        # (holds, what is expected); the upper bounds keep a typo (or a crafted config.yaml
        # beside a model zip) from allocating until the process is killed
        checks = {
            "algo": _one_of(c.algo, ALGOS),
            "env_version": _one_of(c.env_version, REWARDS),
            "total_timesteps": (0 < c.total_timesteps <= MAX_TIMESTEPS, "in [1, 1e11]"),
            "n_copies": (1 <= c.n_copies <= MAX_COPIES, f"in [1, {MAX_COPIES}]"),
            "workers": (1 <= c.workers <= c.n_copies, "in [1, n_copies]"),
            "map_view": _one_of(c.map_view, MAP_VIEWS),
            "action_encoding": _one_of(c.action_encoding, ACTION_ENCODINGS),
            "reward": _one_of(c.reward, REWARDS.get(c.env_version, ())),
            "n_steps": (2 <= c.n_steps <= MAX_ROLLOUT, f"in [2, {MAX_ROLLOUT}]"),
            "batch_size": (2 <= c.batch_size <= MAX_ROLLOUT, f"in [2, {MAX_ROLLOUT}]"),
            "n_epochs": (1 <= c.n_epochs <= 1000, "in [1, 1000]"),
            "learning_rate": (c.learning_rate > 0, "> 0"),
            "gamma": (0 < c.gamma <= 1, "in (0, 1]"),
            "gae_lambda": (0 <= c.gae_lambda <= 1, "in [0, 1]"),
            "clip_range": (c.clip_range > 0, "> 0"),
            "ent_coef": (c.ent_coef >= 0, ">= 0"),
            "features_dim": (1 <= c.features_dim <= MAX_WIDTH, f"in [1, {MAX_WIDTH}]"),
            "cnn_channels": (
                1 <= len(c.cnn_channels) <= 8
                and 1 <= min(c.cnn_channels) <= max(c.cnn_channels) <= MAX_WIDTH,
                f"1 to 8 layers of 1 to {MAX_WIDTH} channels",
            ),
            "cnn_strides": (
                not c.cnn_strides
                or (
                    len(c.cnn_strides) == len(c.cnn_channels)
                    and 1 <= min(c.cnn_strides) <= max(c.cnn_strides) <= 4
                ),
                "empty, or one stride in [1, 4] per cnn_channels layer",
            ),
            "checkpoint_every": (c.checkpoint_every >= 1, ">= 1"),
            "threads": (1 <= c.threads <= 256, "in [1, 256]"),
            "seed": (0 <= c.seed < 2**32, "in [0, 2**32)"),
            "action_features": (
                not c.action_features or c.action_encoding == "discrete",
                "false unless action_encoding is discrete",
            ),
            "inputs": (
                c.inputs in INPUTS and (c.inputs == "all" or c.action_features),
                f"one of {list(INPUTS)}, and all unless action_features is true",
            ),
            "any_size": (
                not c.any_size or c.action_features,
                "false unless action_features is true (the action rows are the head)",
            ),
            "rate_prior": (
                c.rate_prior >= 0
                and (
                    not c.rate_prior
                    or (c.action_features and "rate" not in ABLATED_COLUMNS.get(c.inputs, ()))
                ),
                ">= 0, and 0 unless action_features is true and inputs show rate",
            ),
            "randomize": (
                not c.randomize or (c.any_size and c.env_version == "v1" and not c.fusion),
                "empty unless any_size is true and env_version v1, without fusion (its "
                "weights fix the team size)",
            ),
        }  # fmt: skip
        if c.n_steps * c.n_copies > MAX_ROLLOUT:
            checks["n_steps"] = (False, f"such that n_steps x n_copies <= {MAX_ROLLOUT}")
        for f in fields(self):  # inf passes "> 0" and turns the logits into NaN
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                checks[f.name] = (False, "finite")
        bad = [k for k, (ok, _) in checks.items() if not ok]
        if bad:
            raise ConfigError(
                f"bad training config value {bad[0]}={getattr(self, bad[0])!r}: expected "
                f"{checks[bad[0]][1]}"
            )
        self.scenario_overrides()  # a malformed override is an error here, not mid-run
        self.randomize_spec()

    def randomize_spec(self) -> dict[str, Any]:
        """``randomize`` as a mapping whose leaves are lists (a ConfigError otherwise)."""
        from cosearch.envs.mixture import randomize_axes
        from cosearch.scenario import parse_overrides

        spec = parse_overrides(self.randomize, "randomize")
        if spec:
            randomize_axes(spec)
        return spec

    def scenario_overrides(self) -> dict[str, Any]:
        """``override`` as a mapping (a ScenarioError, a ConfigError, unless it is one)."""
        from cosearch.scenario import parse_overrides

        return parse_overrides(self.override, "override")

    def load_scenario(self):
        """The run's scenario: ``scenario`` with ``override`` merged in, validated."""
        from cosearch import load_scenario

        return load_scenario(self.scenario, **self.scenario_overrides())

    @classmethod
    def from_mapping(cls, data: dict, source: str = "config") -> TrainConfig:
        """A config from a mapping (a YAML file's, ``source`` names it in messages)."""
        return build(
            cls,
            data,
            lambda k: f"{k} in {source}",
            lambda k, known: f"unknown key {k!r} in {source} (known: {known})",
        )

    @classmethod
    def load(cls, path: str | Path, defaults: dict | None = None) -> TrainConfig:
        """A YAML file of fields, or the name of a shipped one (``office_ppo``: see
        :func:`shipped_configs`); ``defaults`` fill the missing fields. Every mistake is a
        one-line ConfigError naming the file."""
        path = _config_path(path)
        # an empty file: every default
        data = read_yaml(path, "training config", error=ConfigError) or {}
        if not isinstance(data, dict):
            raise ConfigError(f"training config {path} must hold a mapping")
        return cls.from_mapping((defaults or {}) | data, str(path))


def shipped_configs() -> dict[str, Path]:
    """The training configs the package ships (cosearch/configs/train/), by name."""
    folder = configs_dir() / "train"
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def _config_path(path: str | Path) -> Path:
    """``path`` itself, or the shipped config a bare name (no folder, no suffix) names."""
    given = Path(path)
    if given.exists() or given.suffix or given.parent != Path("."):
        return given
    shipped = shipped_configs()
    if str(path) not in shipped:
        raise ConfigError(
            f"training config {str(path)!r} is neither a file nor a shipped config "
            f"(shipped: {sorted(shipped)})"
        )
    return shipped[str(path)]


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
