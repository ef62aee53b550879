"""Imitation of a teacher policy (the rollout planner by default) by the PPO network:
behaviour cloning on the teacher's decisions, saved as a run that ``ppo:<run>/model.zip``
loads like any trained model.

    python benchmarks/imitation.py --decisions 20000 --run_name bc_planner_s0

The teacher plays episodes of the config's scenario (the train layouts of
office_procgen_ppo by default; episode seeds 1,000,000 + 100,000 w + i, disjoint from the
test seeds 0-99 and the tuning seeds 100,000-100,099), each decision's observation of the
deciding agent and the teacher's action are kept, and the network of the config (with its
``rate_prior``, if set) is fitted by cross-entropy of its masked logits to the teacher's
actions. ``--workers`` processes collect in parallel. It prints the teacher's and the
student's agreement on held-out decisions and the time of each phase.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("belief", "examined", "occupancy", "vector", "action_features", "action_mask")
SEED_BASE = 1_000_000


def collect(config_fields: dict, teacher: str, decisions: int, worker: int) -> dict:
    """``decisions`` (observation, teacher action) pairs from whole episodes."""
    from cosearch.agents.heuristics import make_policy
    from cosearch.agents.train_config import TrainConfig, env_kwargs
    from cosearch.envs import native_env
    from cosearch.layouts import search_models

    config = TrainConfig(**config_fields)
    env = native_env("v1")(search_models(config.load_scenario()), **env_kwargs(config))
    policy = make_policy(teacher, env)
    rows: dict[str, list] = {k: [] for k in (*KEYS, "action")}
    episode = 0
    while len(rows["action"]) < decisions:
        obs, _ = env.reset(seed=SEED_BASE + 100_000 * worker + episode)
        policy.seed(SEED_BASE + 100_000 * worker + episode)
        start = True
        while env.agents:
            acting = {a: obs[a] for a in env.deciding}
            actions, _ = policy.predict(acting, episode_start=start)
            start = False
            for a, act in actions.items():
                for k in KEYS:
                    rows[k].append(obs[a][k])
                rows["action"].append(int(act))
            obs, *_ = env.step(actions)
        episode += 1
    return {k: np.stack(v) for k, v in rows.items()}


def fit(model, data: dict, epochs: int, batch: int, lr: float, seed: int, log=print) -> float:
    """Cross-entropy of the masked logits to the teacher's actions; returns the last
    epoch's mean loss."""
    import torch

    from cosearch.agents.networks import scoring_logits

    policy = model.policy
    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)
    n = len(data["action"])
    rng = np.random.default_rng(seed)
    obs_keys = list(model.observation_space.spaces)
    loss_mean = float("nan")
    for epoch in range(epochs):
        order = rng.permutation(n)
        losses = []
        for start in range(0, n, batch):
            idx = order[start : start + batch]
            obs = {k: torch.as_tensor(data[k][idx]) for k in obs_keys}
            mask = torch.as_tensor(data["action_mask"][idx].astype(bool))
            target = torch.as_tensor(data["action"][idx])
            logits = scoring_logits(policy, obs, mask, fill=-1e9)
            loss = torch.nn.functional.cross_entropy(logits, target)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
        loss_mean = float(np.mean(losses))
        log(f"epoch {epoch + 1}/{epochs}: cross-entropy {loss_mean:.4f}")
    return loss_mean


def agreement(model, data: dict) -> float:
    """The share of decisions where the model's masked argmax is the teacher's action."""
    import torch

    from cosearch.agents.networks import scoring_logits

    policy = model.policy
    keys = list(model.observation_space.spaces)
    hits = 0
    with torch.no_grad():
        for start in range(0, len(data["action"]), 512):
            sl = slice(start, start + 512)
            obs = {k: torch.as_tensor(data[k][sl]) for k in keys}
            mask = torch.as_tensor(data["action_mask"][sl].astype(bool))
            logits = scoring_logits(policy, obs, mask)
            hits += int((logits.argmax(dim=1).numpy() == data["action"][sl]).sum())
    return hits / len(data["action"])


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(ROOT / "src"))
    import torch

    from cosearch.agents.ppo import _config_vec_env, build_model, save_atomic, write_run_config
    from cosearch.agents.train_config import TrainConfig
    from cosearch.table_cache import write_atomic

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="office_procgen_ppo", help="training config (network)")
    p.add_argument("--teacher", default="planner", help="a policy name of evaluate.py")
    p.add_argument("--decisions", type=int, default=20_000, help="teacher decisions to fit")
    p.add_argument("--held_out", type=int, default=1_000, help="decisions to measure on")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--rate_prior", type=float, default=10.0, help="TrainConfig.rate_prior")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--override", default="", help="scenario overrides (YAML)")
    p.add_argument("--run_dir", default="runs")
    p.add_argument("--run_name", required=True)
    p.add_argument(
        "--data", default="", help=".npz of collected decisions: read if it exists, else written"
    )
    args = p.parse_args(argv)
    base = TrainConfig.load(args.config)
    config = dataclasses.replace(
        base,
        seed=args.seed,
        rate_prior=args.rate_prior,
        run_dir=args.run_dir,
        run_name=args.run_name,
        override=args.override or base.override,
        total_timesteps=args.decisions,
    )
    fields = dataclasses.asdict(config)
    t0 = time.perf_counter()
    if args.data and Path(args.data).is_file():
        with np.load(args.data) as f:
            data = {k: f[k] for k in f.files}
    else:
        workers = max(1, args.workers)
        share = -(-(args.decisions + args.held_out) // workers)
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            parts = list(pool.map(collect, [fields] * workers, [args.teacher] * workers,
                                  [share] * workers, range(workers)))  # fmt: skip
        data = {k: np.concatenate([part[k] for part in parts]) for k in parts[0]}
        if args.data:  # atomically: a run started beside this one never reads half a file
            buffer = io.BytesIO()
            np.savez(buffer, **data)
            write_atomic(Path(args.data), buffer.getvalue())
    n = len(data["action"])
    held = {k: v[n - args.held_out :] for k, v in data.items()}
    train = {k: v[: n - args.held_out] for k, v in data.items()}
    t_collect = time.perf_counter() - t0
    print(f"{len(train['action'])} + {args.held_out} teacher decisions in {t_collect:.0f} s")
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    model = build_model(config, _config_vec_env(config), 1)
    before = agreement(model, held)
    t1 = time.perf_counter()
    fit(model, train, args.epochs, args.batch, args.lr, args.seed)
    t_fit = time.perf_counter() - t1
    after = agreement(model, held)
    print(
        f"agreement with {args.teacher} on {args.held_out} held-out decisions: "
        f"{before:.3f} before fitting, {after:.3f} after ({t_fit:.0f} s of fitting)"
    )
    run = Path(config.run_dir) / config.run_name
    run.mkdir(parents=True, exist_ok=True)
    write_run_config(config, run)
    save_atomic(model, run / "model.zip")
    print(f"wrote {run / 'model.zip'} (evaluate with ppo:{run / 'model.zip'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
