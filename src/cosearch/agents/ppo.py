"""PPO with parameters shared across agents (Stable-Baselines3): the trainer and its model
builder. The config is :mod:`.train_config`, the trained-model policy :mod:`.ppo_policy`;
both are re-exported here."""

from __future__ import annotations

import fcntl
import io
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

from cosearch import _kernels
from cosearch.table_cache import write_atomic

from .ppo_policy import (
    MAX_MEMBER_BYTES,
    PRETRAINED,
    PPOPolicy,
    load_model,
    pretrained_names,
    resolve_model,
    run_config,
    run_env_kwargs,
    run_env_version,
)
from .train_config import ALGOS, REWARDS, TrainConfig, env_kwargs, field_docs

__all__ = [
    "ALGOS",
    "MAX_MEMBER_BYTES",
    "PRETRAINED",
    "REWARDS",
    "PPOPolicy",
    "TrainConfig",
    "TrainingInterrupted",
    "build_model",
    "env_kwargs",
    "field_docs",
    "load_model",
    "pretrained_names",
    "resolve_model",
    "run_config",
    "run_env_kwargs",
    "run_env_version",
    "train",
]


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


def keep_freed_memory() -> bool:
    """Have glibc's malloc serve every block from its heap and keep freed memory for reuse
    (mallopt M_MMAP_MAX 0, M_TRIM_THRESHOLD 2 GiB); returns whether it could (False off
    glibc). By default each tensor over 32 MiB (an update's (512, 1296, 16) activations) is
    a fresh mmap whose pages fault in one by one, and the pages of freed ones go back to the
    OS: ~18 % of an update's time (benchmarks/bench_train.py). A setting of the process,
    like torch's threads; the price is that the process keeps its peak heap."""
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    m_trim_threshold, m_mmap_max = -1, -4  # glibc's malloc.h
    return bool(mallopt(m_mmap_max, 0)) and bool(mallopt(m_trim_threshold, 2**31 - 1))


class TimeSplit:
    """Where a training run's wall time goes: stepping the env copies (simulation,
    observations, action features, auto-resets), the rest of the rollouts (the policy's
    forward pass, the buffer), and everything else, which is the updates (minibatch
    forward, backward, optimizer) and the run's set-up."""

    def __init__(self) -> None:
        self.env = self.rollouts = 0.0
        self._start = 0.0

    def time_env(self, venv: Any) -> None:
        """Count the time of ``venv``'s step_async and step_wait (SB3 calls them through
        ``step``, which looks them up on the instance)."""
        for name in ("step_async", "step_wait"):
            method = getattr(venv, name)

            def timed(*args: Any, _method: Any = method) -> Any:
                t = time.perf_counter()
                try:
                    return _method(*args)
                finally:
                    self.env += time.perf_counter() - t

            setattr(venv, name, timed)

    def rollout_start(self) -> None:
        self._start = time.perf_counter()

    def rollout_end(self) -> None:
        self.rollouts += time.perf_counter() - self._start

    def parts(self, wall: float) -> dict[str, float]:
        """Seconds of each part of a run of ``wall`` seconds."""
        forward = max(0.0, self.rollouts - self.env)
        return {
            "env": self.env,
            "policy forward and buffer": forward,
            "updates": max(0.0, wall - self.env - forward),
        }

    def summary(self, wall: float) -> str:
        return "time split: " + ", ".join(
            f"{name} {sec:.1f} s ({100 * sec / wall:.0f} %)"
            for name, sec in self.parts(wall).items()
        )


def train(config: TrainConfig, log=print) -> Path:
    """Train; returns the run directory holding config.yaml, tb/, checkpoints/, model.zip.

    Everything is checked (a resumed checkpoint loads, run_name stays in run_dir) before
    anything is written. Checkpoints and model.zip are written atomically. SIGINT or SIGTERM
    stop training at the next step, save model.zip and raise :class:`TrainingInterrupted`."""

    import torch

    from cosearch.envs.vector import ObjectSearchVectorEnv

    from .sb3_env import (
        BatchedDecisionVecEnv,
        DecisionVecEnv,
        ProcessVecEnv,
        SharedParameterVecEnv,
    )

    run = run_directory(config)
    torch.set_num_threads(config.threads)
    keep_freed_memory()
    # the compiled kernels from the first step: a short process saves numba's ~0.6 s load
    # on the numpy path, a training run would spend its first ~10k decisions there
    _kernels.use_numba()
    torch.manual_seed(config.seed)
    model_data, make_env = _env_copies(config)
    Vec = DecisionVecEnv if config.env_version == "v1" else SharedParameterVecEnv
    venv: ProcessVecEnv | DecisionVecEnv | SharedParameterVecEnv | BatchedDecisionVecEnv
    if config.workers > 1:
        venv = ProcessVecEnv(Vec, make_env, config.n_copies, config.workers, config.seed)
    elif config.env_version == "v1" and not config.randomize:
        # the batched engine: the same rollouts, fewer dicts
        kwargs = env_kwargs(config)
        venv = BatchedDecisionVecEnv(
            lambda b: ObjectSearchVectorEnv(b, model_data, **kwargs), config.n_copies, config.seed
        )
    else:
        venv = Vec(make_env, config.n_copies, config.seed)
    if config.resume:
        model = load_model(config.resume, env=venv, config=config)
        model.tensorboard_log = str(run / "tb")
    else:
        model = build_model(config, venv, model_data.m - 1, tensorboard_log=str(run / "tb"))
    try:  # an unwritable run directory is found here, before the first rollout
        (run / "checkpoints").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create the run directory {run}: {exc.strerror}") from None
    lock = lock_run(run)  # held until this function returns (or the process dies)
    try:
        return _train(config, run, model, venv, model_data, log)
    finally:
        lock.close()


def _clock(seconds: float) -> str:
    """``m:ss`` (or ``h:mm:ss``) of a time estimate."""
    m, sec = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


def lock_run(run: Path) -> IO[str]:
    """An exclusive lock on ``run`` (its ``.lock`` file), or a ValueError if another
    training holds it: two runs into one directory would interleave their checkpoints and
    leave a config.yaml of one beside the model.zip of the other."""
    f = (run / ".lock").open("a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise ValueError(
            f"run directory {run} is in use by another training run; choose another "
            "--run_name (or wait for it to end)"
        ) from None
    return f


def _train(config: TrainConfig, run: Path, model, venv, model_data, log) -> Path:
    """:func:`train`'s run, with the run directory locked."""
    import signal
    import threading

    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from cosearch.envs.mixture import VariantSet
    from cosearch.layouts import LayoutSet

    write_run_config(config, run)
    if isinstance(model_data, LayoutSet | VariantSet):  # ahead, in parallel, not in rollouts
        log(f"look tables ready in {model_data.build_tables():.0f} s")
    stop: list[int] = []
    every = max(1, config.checkpoint_every // venv.num_envs)
    split = TimeSplit()
    split.time_env(venv)

    class Progress(BaseCallback):
        """Progress on the terminal, time to detection into TensorBoard, atomic
        checkpoints, and a stop at the next step after a signal."""

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self.start_steps = self.num_timesteps
            self.last = -1
            self.times: list[float] = []

        def _on_rollout_start(self) -> None:
            # rollouts run the policy on one sample per copy: a second thread only waits
            torch.set_num_threads(1)
            split.rollout_start()

        def _on_rollout_end(self) -> None:
            split.rollout_end()
            torch.set_num_threads(config.threads)

        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
                if done and "episode" in info:
                    found = info.get("found_time")  # v0: None, v1: -1 until found
                    missed = found is None or found < 0
                    budget = info.get("budget", model_data.scenario.budget)  # randomize's K
                    self.times.append(budget if missed else found)
            if len(self.times) >= 20:
                self.logger.record("rollout/time_to_detection", float(np.mean(self.times)))
                self.times = []
            if self.n_calls % every == 0:
                name = f"model_{self.num_timesteps}_steps.zip"
                save_atomic(self.model, run / "checkpoints" / name)
            # SB3 rounds the run up to whole rollouts: the display stops at 100 %
            done = (self.num_timesteps - self.start_steps) / config.total_timesteps
            pct = min(100, int(100 * done))
            if pct != self.last:
                self.last = pct
                taken = self.num_timesteps - self.start_steps
                rate = taken / (time.perf_counter() - self.t0)
                left = max(0, config.total_timesteps - taken) / max(rate, 1e-9)
                print(
                    f"\rtraining {pct:3d}%  {rate:6.0f} decisions/s  {_clock(left)} left ",
                    end="",
                    file=sys.stderr,
                )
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
            f"{name} at {model.num_timesteps} decisions: saved {run / 'model.zip'} "
            f"(continue with --resume {run / 'model.zip'})",
            stop[0],
            run,
        )
    steps = model.num_timesteps - start
    per_step = 1 if config.env_version == "v1" else model_data.m
    team = f"{model_data.m} agents" if not config.randomize else "randomized teams"
    vec = getattr(venv, "vec", None)  # the batched adapter: which engine stepped the copies
    engine = f", the {vec.engine} engine" if vec is not None else ""
    log(
        f"trained {steps} decisions in {wall:.0f} s: {steps / wall:.0f} decisions/s, "
        f"{steps / wall / per_step:.0f} env-steps/s ({team}, "
        f"{config.n_copies} env copies, {config.env_version}{engine}); {split.summary(wall)}; "
        f"run directory {run}"
    )
    return run


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def write_run_config(config: TrainConfig, run: Path) -> None:
    """``run/config.yaml``: every field of ``config`` (what :func:`load_model` rebuilds a
    model from), written atomically."""
    text = yaml.safe_dump({k: _plain(v) for k, v in asdict(config).items()}, sort_keys=False)
    write_atomic(run / "config.yaml", text.encode())


def _schedule(start: float):
    """SB3's learning-rate schedule: ``start`` times the fraction of training left."""
    return lambda progress_remaining: start * progress_remaining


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
        learning_rate=_schedule(config.learning_rate) if config.anneal_lr else config.learning_rate,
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
                **({"strides": tuple(config.cnn_strides)} if config.cnn_strides else {}),
                "teammates": teammates,
                "any_size": config.any_size,
                **({"inputs": config.inputs, "rate_prior": config.rate_prior} if scoring else {}),
            },
            "normalize_images": False,
        },
        verbose=0,
    )


def _env_copies(config: TrainConfig, scenario=None):
    """What a run's env copies are built on (its model, layout set, or with ``randomize``
    its :class:`VariantSet`) and a function that builds one copy (``scenario``: the config's,
    already loaded)."""
    from cosearch.envs import native_env
    from cosearch.envs.mixture import ScenarioMixture, VariantSet
    from cosearch.layouts import search_models

    kwargs = env_kwargs(config)
    if config.randomize:
        variants = VariantSet(config.scenario, config.randomize_spec(), config.scenario_overrides())
        return variants, lambda: ScenarioMixture(variants, **kwargs)
    data = search_models(scenario or config.load_scenario())
    make = native_env(config.env_version)
    return data, lambda: make(data, **kwargs)


def _config_vec_env(config: TrainConfig, scenario=None):
    """One env copy of a run's config behind its SB3 adapter: the model's spaces
    (``scenario``: the config's, already loaded)."""
    from .sb3_env import DecisionVecEnv, SharedParameterVecEnv

    Vec = DecisionVecEnv if config.env_version == "v1" else SharedParameterVecEnv
    return Vec(_env_copies(config, scenario)[1], 1, config.seed)
