"""B copies of object_search_v1 stepped together, observations written into preallocated
arrays with a leading batch axis (:class:`ObjectSearchVectorEnv`)."""

from __future__ import annotations

import reprlib
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from cosearch import batched
from cosearch._checks import BOOLS, INTEGERS, as_count
from cosearch.belief import CertainDetection
from cosearch.envs.adapter import scenario_source, top_view
from cosearch.envs.features import action_feature_rows
from cosearch.envs.object_search_v1 import ObjectSearchV1Env, team_reward

# the ObjectSearchV1Env arguments a copy takes (rendering is per env, not batched)
ENV_OPTIONS = ("action_encoding", "map_view", "reward", "fusion_weights", "action_features")


class ObjectSearchVectorEnv(VectorEnv):
    """A ``gymnasium.vector.VectorEnv`` (autoreset in the same step) of ``num_envs``
    independent copies of object_search_v1, one slot per copy: the agent due to decide in
    that copy (busy agents have nothing to decide, so they have no slot).

    ``reset`` and ``step`` return numpy arrays with a leading axis of length ``num_envs``:
    observations as a dict of the single env's fields (``single_observation_space``,
    ``action_mask`` included), then rewards (float64), terminations, truncations (bool)
    and infos (a dict of arrays). ``step(actions)`` takes one Discrete action per copy,
    for its agent due; copy k's decision runs on copy k's own core and its own RNG, so copy
    k's slot sees exactly what a single ``object_search_v1.parallel_env`` seeded like it
    shows its deciding agent under the same actions (tested bit for bit).

    Episodes reset automatically, in the same step: a copy whose team search ended (the
    target found, or every agent out of budget) reports ``terminations[k] = True`` with the
    last observation of its slot in ``infos["final_observation"][k]`` (the decider's, with
    ``due`` = 0) and its episode's return and length in ``infos["episode_return"]`` /
    ``["episode_length"]``, then holds the first observation of its next episode (reset
    without a seed: its RNG continues, as a single env's does). Running out of budget is
    terminal here, as in :class:`cosearch.agents.sb3_env.DecisionVecEnv`: the remaining
    budget is part of the observation and nothing can be earned after it, so
    ``truncations`` is always False.

    With ``copy=True`` (default) a returned observation array is never written again (each
    step writes new arrays; ``occupancy``, which changes only with a copy's layout, is the
    same array from step to step until a reset changes a layout: do not write to it); with
    ``copy=False`` they are the env's own buffers, overwritten by the next step.

    ``scenario`` and ``**overrides`` as object_search_v1's; every copy shares one model (and
    so one detection cache). ``action_encoding`` must be ``"discrete"``.

    ``engine``: ``"compiled"`` steps the copies on :class:`cosearch.batched.BatchedEventSearch`
    (any channel, either map view, action features; one call for every copy on a fixed
    layout, one per copy where the layout is drawn per episode; the env projects its 3-D
    maps to the 2-D view and computes the action features from its state with the single
    env's code; ``batched.unsupported`` names what it does not cover); ``"python"`` steps
    each copy's own EventSearch in turn (every configuration); ``"auto"`` (default) takes
    the compiled one wherever it applies. Both give the same bits. ``env`` is one single
    env of the same options: its spaces, encoders and model serve every copy. On the
    Python engine ``envs[k]`` is copy k's own env (its search and generator); the compiled
    engine holds the copies' state itself and one generator per copy, and ``envs`` is None.
    """

    metadata: dict[str, Any] = {
        "name": "object_search_v1_vector",
        "autoreset_mode": AutoresetMode.SAME_STEP,  # gymnasium's vector wrappers read it
    }
    render_mode = None

    def __init__(
        self,
        num_envs: int,
        scenario: Any = "office",
        copy: bool = True,
        engine: str = "auto",
        **kwargs: Any,
    ) -> None:
        num_envs = as_count(num_envs, "num_envs")
        if kwargs.get("action_encoding", "discrete") != "discrete":
            raise ValueError(
                "ObjectSearchVectorEnv takes one Discrete action per copy: action_encoding "
                f"must be 'discrete', got {kwargs['action_encoding']!r}"
            )
        options = {k: kwargs.pop(k) for k in ENV_OPTIONS if k in kwargs}
        source = scenario_source(scenario, kwargs)  # one model shared by every copy
        self.env = first = ObjectSearchV1Env(source, **options)
        self.num_envs = num_envs
        self.copy = bool(copy)
        self.agent_names = list(first.possible_agents)
        self.single_observation_space: spaces.Dict = first.observation_space(self.agent_names[0])
        self.single_action_space: spaces.Space = first.action_space(self.agent_names[0])
        b = self.num_envs
        self.observation_space = batch_space(self.single_observation_space, b)
        self.action_space = batch_space(self.single_action_space, b)
        self.closed = False
        self._buf = {
            key: np.zeros((b, *(space.shape or ())), dtype=space.dtype)
            for key, space in self.single_observation_space.spaces.items()
        }
        self._returns = np.zeros(b)
        self._lengths = np.zeros(b, dtype=np.int64)
        self._due = np.zeros(b, dtype=np.int64)
        # copy k's belief row in _buf already holds a belief of its current episode, so it is
        # 0 off the support and the next write need only touch the support (only copy=False
        # keeps rows from one step to the next)
        self._clean = np.zeros(b, dtype=bool)
        self._started = False
        self._occupancy_owned = True  # False once returned with copy=True
        self._maps3: dict[str, np.ndarray] | None = None  # the compiled engine's 3-D maps
        self._clean3 = np.ones(b, dtype=bool)
        self._copies = self._make_engine(engine)
        self.engine = "python" if self._copies is None else "compiled"
        # the Python engine steps one env per copy (env is copy 0); the compiled one keeps
        # the copies' state and needs only their generators (unseeded, as a new env's)
        self.envs: list[ObjectSearchV1Env] | None = None
        self._rngs: list[np.random.Generator] = []
        if self._copies is None:
            self.envs = [first, *(ObjectSearchV1Env(source, **options) for _ in range(b - 1))]
        else:
            self._rngs = [np.random.default_rng() for _ in range(b)]

    # -- API -------------------------------------------------------------------------------

    def reset(self, seed: int | list[int] | None = None, options: dict | None = None):
        """Reset every copy: copy k with ``seed + k`` (an int), ``seed[k]`` (a list) or
        its own RNG (None). Returns (observations, infos)."""
        b = self.num_envs
        seeds: list[int | None]
        if seed is None:
            seeds = [None] * b
        elif isinstance(seed, INTEGERS) and not isinstance(seed, BOOLS):
            seeds = [int(seed) + k for k in range(b)]
        elif isinstance(seed, list | tuple) and len(seed) == b:
            seeds = list(seed)  # each checked by the copy's reset
        else:
            raise ValueError(
                f"seed must be None, an integer or {b} seeds (one per copy), got {seed!r}"
            )
        for k, s in enumerate(seeds):  # all checked before any copy resets: all or nothing
            if s is not None and (isinstance(s, BOOLS) or not isinstance(s, INTEGERS) or s < 0):
                raise ValueError(f"seed of copy {k} must be None or an integer >= 0, got {s!r}")
        self._started = False
        if self.copy:
            self._buf = {key: np.empty_like(buf) for key, buf in self._buf.items()}
        self._occupancy_owned = True  # not returned yet
        for k, s in enumerate(seeds):
            self._reset_copy(k, s, options)
        self._started = True
        return dict(self._buf), {"due": self._due.copy()}

    def step(self, actions: Any):
        """One decision in every copy. Returns (observations, rewards, terminations,
        truncations, infos), each with a leading axis of length ``num_envs``."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        acts = np.asarray(actions)
        if acts.shape != (self.num_envs,) or not np.issubdtype(acts.dtype, np.integer):
            raise ValueError(
                f"actions must be {self.num_envs} integers (one per copy), got {actions!r}"
            )
        n = self.env.n_actions
        bad = np.flatnonzero((acts < 0) | (acts >= n))
        if bad.size:  # checked before any copy steps: a step is all or nothing
            k = int(bad[0])
            raise ValueError(f"action for copy {k} must lie in [0, {n}), got {acts[k]!r}")
        b = self.num_envs
        res = {  # what each copy's decision led to, filled by the engine's step
            "rewards": np.zeros(b),
            "done": np.zeros(b, dtype=bool),
            "elapsed": np.zeros(b),
            "executed": np.zeros(b, dtype=bool),
            "found_by": np.full(b, -1, dtype=np.int64),
            "found_time": np.full(b, -1.0),
            "episode_return": np.zeros(b),
            "episode_length": np.zeros(b, dtype=np.int64),
        }
        final: list[dict[str, np.ndarray] | None] = [None] * b
        shown = self._buf["action_mask"]
        masked = shown[np.arange(b), acts] == 0
        last = self._buf
        if self.copy:  # new arrays, every row written below; occupancy changes only at resets
            self._buf = {
                key: buf if key == "occupancy" else np.empty_like(buf) for key, buf in last.items()
            }
            self._occupancy_owned = False
            self._clean[:] = False
        if self._copies is None:
            self._step_copies(acts, last, res, final)
        else:
            self._step_compiled(acts, last, res, final)
        infos: dict[str, Any] = {"due": self._due.copy()}
        infos.update(elapsed=res["elapsed"], executed=res["executed"], masked_action=masked)
        for key in ("found_by", "found_time", "episode_return", "episode_length"):
            infos[key] = res[key]
        infos["final_observation"] = final
        # a new dict each time: the engine writes into self._buf's arrays, so an entry the
        # caller replaces must not become the next step's output
        return dict(self._buf), res["rewards"], res["done"], np.zeros(b, dtype=bool), infos

    def _step_copies(
        self, acts: np.ndarray, last: dict[str, np.ndarray], res: dict[str, np.ndarray], final: list
    ) -> None:
        """:meth:`step` on the Python engine: each copy's EventSearch decides in turn."""
        assert self.envs is not None
        rewards, done, executed = res["rewards"], res["done"], res["executed"]
        elapsed, found_by, found_time = res["elapsed"], res["found_by"], res["found_time"]
        returns, lengths = res["episode_return"], res["episode_length"]
        for k, (env, action) in enumerate(zip(self.envs, acts.tolist(), strict=True)):
            s = env.search
            assert s.due is not None  # a copy is reset as soon as its episode ends
            move, look = env.parse_action(self.agent_names[s.due], action)
            out = s.decide(move, look, env.np_random)
            r = env.decision_reward(out)
            rewards[k] = r
            self._returns[k] += r
            self._lengths[k] += 1
            executed[k] = out.decision.executed
            due = s.due
            if due is None:  # the team search is over: report it, start the next
                done[k] = True
                found_by[k] = -1 if s.found_by is None else s.found_by
                found_time[k] = -1.0 if s.found_time is None else s.found_time
                returns[k], lengths[k] = self._returns[k], self._lengths[k]
                final[k] = self._final_observation(last, k)
                self._reset_copy(k, None, None)
            else:
                self._write(k, due)
                elapsed[k] = s.now - s.last_decision[due]

    def reset_copies(self, indices: Any, options: dict | None = None) -> dict[str, np.ndarray]:
        """Start a new episode in the copies ``indices`` only (each from its own RNG, as its
        auto-reset does); returns the observations of every copy (for libraries that reset
        finished copies themselves, e.g. TorchRL)."""
        if not self._started:
            raise RuntimeError("call reset() before reset_copies()")
        arr = np.asarray(indices)
        if arr.size and arr.dtype.kind not in "iu":  # floats would be truncated, or overflow
            raise ValueError(f"copy indices must be integers, got {reprlib.repr(indices)}")
        ks = arr.ravel().tolist()
        bad = [k for k in ks if not 0 <= k < self.num_envs]
        if bad:
            raise ValueError(f"copy index {bad[0]} is not in [0, {self.num_envs})")
        if self.copy and ks:
            self._buf = {key: buf.copy() for key, buf in self._buf.items()}
            self._occupancy_owned = True
        for k in ks:
            self._reset_copy(k, None, options)
        return dict(self._buf)

    def observations(self) -> dict[str, np.ndarray]:
        """The current observation of every copy's slot (the arrays the last call returned)."""
        return dict(self._buf)

    def action_masks(self) -> np.ndarray:
        """(num_envs, n_actions) bool: the action mask of every copy's agent due."""
        return self._buf["action_mask"].astype(bool)

    def close(self, **kwargs: Any) -> None:
        # also from __del__ after a failed __init__: only what was built
        for env in getattr(self, "envs", None) or [getattr(self, "env", None)]:
            if env is not None:
                env.close()
        self.closed = True

    # -- internals -------------------------------------------------------------------------

    def _make_engine(self, engine: str) -> _CompiledCopies | None:
        if engine not in ("auto", "compiled", "python"):
            raise ValueError(f"engine must be 'auto', 'compiled' or 'python', got {engine!r}")
        if engine == "python":
            return None
        first = self.env
        why = batched.unsupported(first.search)
        if why is not None:
            if engine == "compiled":
                raise ValueError(f"engine 'compiled' does not cover this configuration: {why}")
            return None
        if first.map_view == "2d":  # the kernels write 3-D maps here, the env projects them
            n = first.model.n
            self._maps3 = {
                "belief": np.zeros((self.num_envs, n), np.float32),  # 0 off the support:
                "examined": np.zeros((self.num_envs, n), np.float32),  # clean from the start
            }
        return _CompiledCopies(first, self.num_envs)

    @property
    def _engine(self) -> batched.BatchedEventSearch | None:
        """The compiled engine of every copy (one fixed layout; None otherwise)."""
        copies = self._copies
        return None if copies is None or copies.tables is not None else copies.engines[0]

    def _engine_out(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The arrays the compiled engine writes an observation into, and their ``clean``
        flags: the returned buffers, or (2-D view) the 3-D maps the env projects."""
        if self._maps3 is None:
            return self._buf, self._clean
        return {**self._buf, **self._maps3}, self._clean3

    def _derive(self, ks: np.ndarray) -> None:
        """What the compiled engine leaves to the env in copies ``ks``' observations, with
        the single env's own writers: the 2-D view of the 3-D maps, and the action features
        from what each agent due knows (:meth:`BatchedEventSearch.knowledge`)."""
        copies, buf = self._copies, self._buf
        assert copies is not None
        if self._maps3 is not None and ks.size:
            shape = (ks.size, *self.env.model.region.shape)  # one region size for all layouts
            belief, examined = top_view(
                self._maps3["belief"][ks].reshape(shape),
                self._maps3["examined"][ks].reshape(shape),
            )
            buf["belief"][ks], buf["examined"][ks] = belief, examined
        if "action_features" in buf:
            features = buf["action_features"]
            for k in ks.tolist():
                eng, r = copies.slot(k)
                agent = int(eng.due[r])
                values = eng.knowledge(r, agent).action_values(eng.known_repeats(r, agent))
                region = eng.model.region
                dests = region.neighbours[eng.cam[r, agent, 0]]
                features[k] = action_feature_rows(values, dests, region.max_step)

    def _step_compiled(
        self, acts: np.ndarray, last: dict[str, np.ndarray], res: dict[str, np.ndarray], final: list
    ) -> None:
        """:meth:`step` on the compiled engine: one call decides in every copy (or in each
        copy's own layout) and writes the observations; detections' last terms and the
        resets are done here."""
        copies = self._copies
        assert copies is not None
        gain, gain_p, executed, hit = copies.step(acts, *self._engine_out())
        due = copies.field("due")
        self._derive(np.flatnonzero(due >= 0))
        mode = self.env.reward_mode
        rewards = res["rewards"]
        budget = self.env.search.budget
        found_time = copies.field("found_time")
        rewards[:] = team_reward(mode, gain, gain_p, None, budget)  # every copy at once
        for k in np.flatnonzero(hit).tolist():  # the detecting look's own terms, as EventSearch
            eng, r = copies.slot(k)
            q, p_f = eng.hit_terms(r)
            expected = gain[k] + q * (1.0 - found_time[k] / budget)
            delta_p = gain_p[k] + p_f * eng.team_mass(r)
            rewards[k] = team_reward(mode, expected, delta_p, found_time[k], budget)
        self._returns += rewards
        self._lengths += 1
        done = res["done"]
        done[:] = due < 0
        res["executed"][:] = executed
        res["found_by"][done] = copies.field("found_by")[done]
        res["found_time"][done] = found_time[done]
        res["episode_return"][done] = self._returns[done]
        res["episode_length"][done] = self._lengths[done]
        going = np.flatnonzero(~done)
        now, last_decision = copies.field("now"), copies.field("last")
        res["elapsed"][going] = now[going] - last_decision[going, due[going]]
        for k in np.flatnonzero(done).tolist():
            final[k] = self._final_observation(last, k)
            self._reset_copy(k, None, None)
        self._due[going] = due[going]

    def _reset_copy(self, k: int, seed: int | None, options: dict | None) -> None:
        if self.envs is not None:
            env = self.envs[k]
            layout = env.layout
            env.reset_search(seed, options)
        else:  # the engine draws the episode from the copy's generator, as its search would
            assert self._copies is not None
            env, layout = self.env, self._copies.layout[k]
            env.np_random = self._rngs[k]  # the checks and seeding of the env's reset
            target = env.reset_search(seed, options, core=False)  # the env takes its layout
            self._rngs[k] = env.np_random
            if self._copies.reset(k, self._rngs[k], target) and self._maps3 is not None:
                for maps in self._maps3.values():  # another support: clean again
                    maps[k] = 0.0
        self._returns[k] = 0.0
        self._lengths[k] = 0
        self._clean[k] = False
        if not self._started or env.layout != layout:
            if not self._occupancy_owned:  # returned already: never written again
                self._buf["occupancy"] = self._buf["occupancy"].copy()
                self._occupancy_owned = True
            self._buf["occupancy"][k] = env.occupancy
        if self._copies is None:
            due = env.search.due
        else:
            eng, r = self._copies.slot(k)
            due = int(eng.due[r])
        assert due is not None  # after a reset an agent is due
        self._write(k, due)

    def _write(self, k: int, agent: int) -> None:
        """Copy k's slot takes the observation of its agent due to decide (occupancy aside:
        it changes only with the layout, at a reset)."""
        self._due[k] = agent
        if self.envs is None:
            assert self._copies is not None
            self._copies.observe(k, *self._engine_out())
            self._derive(np.array([k]))
            return
        self.envs[k].write_observation(agent, self._buf, k, clean=bool(self._clean[k]))
        self._clean[k] = True

    def _final_observation(self, buf: dict[str, np.ndarray], k: int) -> dict[str, np.ndarray]:
        """The slot's last observation as the decider sees it after deciding (``due`` 0,
        only action 0 allowed, the read-only mask), as the single env returns it."""
        return self.env.idle_observation({key: b[k].copy() for key, b in buf.items()})


class _CompiledCopies:
    """The compiled engine's copies of a vector env: one :class:`BatchedEventSearch` of
    every copy (one fixed layout), or, for a scenario that draws its layout per episode,
    one engine of one copy per copy over that episode's layout, each layout's tables built
    on first use and kept (``tables``: their memory grows with the layouts drawn)."""

    def __init__(self, env: ObjectSearchV1Env, b: int) -> None:
        self.env, self.b = env, b
        self.layout: list[int | None] = [None] * b  # each copy's layout, from its first reset
        self.tables: dict[int, batched.EngineTables] | None = None
        self.engines: list[batched.BatchedEventSearch]
        if env.layouts is None:
            self.layout = [env.layout] * b
            self.engines = [batched.BatchedEventSearch(env.search, b, env.pose_encoding)]
        else:  # each copy's engine is built at its first reset, on the layout it draws
            self.tables = {}
            self.engines = []

    def _engine(self) -> batched.BatchedEventSearch:
        """An engine of one copy over the env's current layout."""
        env, tables, layout = self.env, self.tables, self.env.layout
        assert tables is not None and layout is not None
        if layout not in tables:
            tables[layout] = batched.engine_tables(env.search, env.pose_encoding)
        return batched.BatchedEventSearch(env.search, 1, env.pose_encoding, tables[layout])

    def slot(self, k: int) -> tuple[batched.BatchedEventSearch, int]:
        """Copy k's engine and its row there."""
        return (self.engines[0], k) if self.tables is None else (self.engines[k], 0)

    def field(self, name: str) -> np.ndarray:
        """An engine state array (``due``, ``now``, ...) of every copy, copy k in row k."""
        if self.tables is None:
            return getattr(self.engines[0], name)
        return np.concatenate([getattr(eng, name) for eng in self.engines])

    def reset(self, k: int, rng: np.random.Generator, target: int | None) -> bool:
        """A new episode in copy k over the env's current layout; True if copy k changed
        layouts (its observation rows hold another support)."""
        moved = self.tables is not None and (
            k >= len(self.engines) or self.engines[k].model is not self.env.model
        )
        if moved and k >= len(self.engines):  # copies reset in order the first time
            self.engines.append(self._engine())
        elif moved:
            self.engines[k] = self._engine()
        self.layout[k] = self.env.layout
        eng, r = self.slot(k)
        eng.reset(r, rng, target)
        return moved

    def step(
        self, actions: np.ndarray, out: dict[str, np.ndarray], clean: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """:meth:`BatchedEventSearch.step` of every copy: (gain, gain_p, executed, hit)."""
        if self.tables is None:
            return self.engines[0].step(actions, out, clean)
        results = []
        for k, eng in enumerate(self.engines):
            rows = {key: a[k : k + 1] for key, a in out.items()}
            try:
                results.append(eng.step(actions[k : k + 1], rows, clean[k : k + 1]))
            except (CertainDetection, RuntimeError) as exc:  # its engine's copy 0 is copy k
                raise type(exc)(str(exc).replace("copy 0", f"copy {k}", 1)) from None
        return tuple(np.concatenate(parts) for parts in zip(*results, strict=True))

    def observe(self, k: int, out: dict[str, np.ndarray], clean: np.ndarray) -> None:
        """Write copy k's observation into row k of ``out``."""
        eng, r = self.slot(k)
        if self.tables is None:
            eng.observe(np.array([k]), out, clean)
        else:
            rows = {key: a[k : k + 1] for key, a in out.items()}
            eng.observe(np.array([0]), rows, clean[k : k + 1])
