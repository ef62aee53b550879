"""A trained PPO model as a policy: loading a saved model without unpickling anything, the
models shipped with the package, and the inference wrapper evaluate.py uses."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from cosearch.scenario import configs_dir

from .base import Policy
from .train_config import TrainConfig, env_kwargs

# what a run config that lacks these fields was trained with (every run writes all its fields)
LEGACY_RUN_FIELDS = {"env_version": "v0", "action_features": False}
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

    from .ppo import _config_vec_env, build_model  # the trainer's model builder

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


PRETRAINED = "pretrained/"


def pretrained_names() -> list[str]:
    """The models shipped with the package (``ppo:pretrained/<name>``)."""
    root = configs_dir() / "pretrained"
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
    return configs_dir() / "pretrained" / name / "model.zip"


def run_config(path: str | Path) -> TrainConfig | None:
    """The TrainConfig of a saved model's run (its config.yaml), or None if it has none.

    A field missing from an older run's file takes the value that run was trained with:
    runs saved before ``env_version`` existed were trained on object_search_v0, and before
    ``action_features`` existed (or became the default) without the rows."""
    path = Path(path)
    for cfg in (path.parent / "config.yaml", path.parent.parent / "config.yaml"):
        if cfg.is_file():
            return TrainConfig.load(cfg, defaults=LEGACY_RUN_FIELDS)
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
        config = run_config(path)  # read once: the env version, the model, any_size
        version = None if config is None else config.env_version
        if version is not None and env.metadata["name"] != f"object_search_{version}":
            raise ValueError(
                f"model {path} was trained on object_search_{version}; the env is "
                f"{env.metadata['name']} (evaluate.py --env {version})"
            )
        self.model = load_model(path, config=config)
        self.masked = type(self.model).__name__ == "MaskablePPO"
        # an any-size model runs on any region, team and camera of its env version
        self.any_size = config is not None and config.any_size
        expected = env.observation_space(env.possible_agents[0])
        have = self.model.observation_space
        if self.any_size:
            missing = sorted(set(have.spaces) - set(expected.spaces))
            if missing:
                raise ValueError(
                    f"model {path} reads observation fields {missing}, which the env does "
                    f"not give (its options differ: action_features, action_encoding)"
                )
            return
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
        if self.any_size:
            actions = self._scores_argmax(batch, kwargs.get("action_masks"), deterministic)
        else:
            actions, _ = self.model.predict(batch, deterministic=deterministic, **kwargs)
        out = {}
        for a, act in zip(agents, actions, strict=True):
            out[a] = int(act) if np.ndim(act) == 0 else np.asarray(act, dtype=np.int64)
        return out, state

    def _scores_argmax(
        self, batch: dict[str, np.ndarray], masks: np.ndarray | None, deterministic: bool
    ) -> np.ndarray:
        """An any-size model's actions on observations of any shape: the action-scoring
        head's logits, masked, then the best or a sample. SB3's own ``predict`` checks each
        field's shape against the training env's, so it is bypassed; on the training
        env's shapes both give the same actions (tested)."""
        import torch

        from .networks import scoring_logits

        with torch.no_grad():
            obs = {k: torch.as_tensor(v) for k, v in batch.items()}
            mask = None if masks is None else torch.as_tensor(masks)
            logits = scoring_logits(self.model.policy, obs, mask)
            if deterministic:
                return logits.argmax(dim=1).numpy()
            return torch.distributions.Categorical(logits=logits).sample().numpy()
