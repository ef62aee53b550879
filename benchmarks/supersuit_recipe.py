"""What SuperSuit 3.11's SB3 recipe does with object_search_v1 (why we ship our own adapter).

``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` needs a flat Box and a constant
set of agents, so it runs only on ``observation_layout="flat", finished="wait"``. Prints,
for uniform random actions on office: the share of slot transitions that are decisions
(the others are busy agents whose actions the env ignores, paid the team reward all the
same) and the share of decisions that took an action the mask excluded (SuperSuit's
VecEnv has no ``action_masks``, so MaskablePPO cannot mask).
Run: ``pip install supersuit==3.11.0 && python benchmarks/supersuit_recipe.py``.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    import supersuit as ss

    from cosearch.envs import object_search_v1

    warnings.simplefilter("ignore")
    env = object_search_v1.parallel_env("office", observation_layout="flat", finished="wait")
    venv = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0, base_class="stable_baselines3"
    )
    venv.reset()
    rng = np.random.default_rng(0)
    slots = masked = 0
    for _ in range(args.steps):
        _, _, _, infos = venv.step(rng.integers(0, venv.action_space.n, size=venv.num_envs))
        slots += venv.num_envs
        masked += sum(bool(i.get("masked_action", False)) for i in infos)
    from importlib.metadata import version

    print(f"SuperSuit {version('supersuit')}:")
    print(f"  slot transitions {slots}, decisions {args.steps} ({args.steps / slots:.0%})")
    print(f"  decisions with an action the mask excluded: {masked} ({masked / args.steps:.1%})")
    print(f"  has action_masks: {hasattr(venv, 'action_masks')}")


if __name__ == "__main__":
    main()
