"""A short team search on a shipped scenario, over the domain model alone.

Each agent in turn takes the look of highest P(f) at its viewpoint under its own belief and
broadcasts its EV(f); the team-consistent belief gives P[F] after every round.
Run: ``python -m cosearch.demo [scenario] [rounds] [seed]``.
"""

from __future__ import annotations

import sys

import numpy as np

from cosearch import Belief, CameraState, SearchModel, fuse_priors, load_scenario


def main(argv: list[str]) -> None:
    name = argv[0] if argv else "office"
    rounds = int(argv[1]) if len(argv) > 1 else 10
    seed = int(argv[2]) if len(argv) > 2 else 0
    model = SearchModel(load_scenario(name))
    rng = np.random.default_rng(seed)
    ep = model.sample_episode(rng)
    p0 = fuse_priors(ep.priors, np.full(model.m, 1.0 / model.m))
    beliefs = [Belief(p0) for _ in range(model.m)]
    team = Belief(p0)
    clocks = np.zeros(model.m)
    states = [CameraState(int(v), 0, 0, 0) for v in ep.starts]
    print(
        f"{name}: n = {model.n} cells, {len(model.region.viewpoints)} viewpoints, "
        f"{model.detection.n_looks} looks, m = {model.m}, K = {model.scenario.budget} s"
    )
    for r in range(rounds):
        for i, state in enumerate(states):
            table = model.detection.table(state.viewpoint)
            look = int(np.argmax(beliefs[i].score(table.b)))
            idx, val = table.row(look)
            clocks[i] += model.cost.action_time(state, state.viewpoint, look)
            pan, tilt, zoom, _ = model.detection.look_components(look)
            states[i] = CameraState(state.viewpoint, pan, tilt, zoom)
            beliefs[i].update(idx, val)
            team.update(idx, val)
        print(f"round {r + 1:2d}: team P[F] = {1 - team.mass:.4f}, clocks {np.round(clocks, 1)}")


if __name__ == "__main__":
    main(sys.argv[1:])
