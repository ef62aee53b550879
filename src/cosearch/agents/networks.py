"""Policy network pieces for object_search_v0 observations (torch, SB3)."""

from __future__ import annotations

from typing import Any, NamedTuple, cast

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from cosearch.envs.adapter import ACTION_FEATURES, VECTOR_FIELDS, vector_slices

from . import fused_scoring
from .train_config import ABLATED_COLUMNS

try:  # sb3-contrib is part of the train extra; plain PPO does not need it
    from sb3_contrib.common.maskable.policies import MaskableMultiInputActorCriticPolicy

    HAVE_SB3_CONTRIB = True
except ImportError:  # pragma: no cover
    HAVE_SB3_CONTRIB = False

MAPS = ("belief", "examined", "occupancy")
RATE_FLOOR = 1e-6  # log(rate) of an action with no new mass (rate 0), finite


def _shape(space: spaces.Dict, key: str) -> tuple[int, ...]:
    """The shape of a Box field of the observation space."""
    shape = space[key].shape
    if shape is None:
        raise ValueError(f"observation field {key!r} has no shape: {space[key]!r}")
    return tuple(shape)


def _conv_layers(
    dims: int, channels: tuple[int, ...], strides: tuple[int, ...] | None = None
) -> tuple[list[nn.Module], int]:
    """The convolutions over the stacked maps and position channels (Conv2d or Conv3d,
    3 wide, each with a ReLU; strides 1 then 2 unless given, one per layer) and their
    output channels."""
    if strides is None:
        strides = tuple(1 if i == 0 else 2 for i in range(len(channels)))
    if len(strides) != len(channels):
        raise ValueError(f"one stride per convolution: {channels} channels, {strides} strides")
    conv = nn.Conv2d if dims == 2 else nn.Conv3d
    layers: list[nn.Module] = []
    c_in = len(MAPS) + 2
    for c, stride in zip(channels, strides, strict=True):
        layers += [conv(c_in, c, kernel_size=3, stride=stride, padding=1), nn.ReLU()]
        c_in = c
    return layers, c_in


class MapFeatures(BaseFeaturesExtractor):
    """A small CNN over the stacked maps, joined with an MLP over ``vector``.

    The maps (belief, examined, occupancy) and two position channels form a (5, ny, nx)
    image with ``map_view="2d"`` (Conv2d) or a (5, nz, ny, nx) volume with ``"3d"``
    (Conv3d). The position channels mark the agent's own cell and its teammates' last
    broadcast cells (from ``vector``), so the convolutions see where the agent stands
    relative to the belief. The belief is divided by its per-sample maximum first: a belief
    over thousands of cells is ~1e-4 per cell, far below the scale the convolutions start at.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        features_dim: int = 128,
        channels: tuple[int, ...] = (16, 32),
        vector_hidden: int = 64,
        teammates: int | None = None,
        any_size: bool = False,
        strides: tuple[int, ...] | None = None,
    ) -> None:
        super().__init__(observation_space, features_dim)
        shape = _shape(observation_space, "belief")
        if len(shape) not in (2, 3):
            raise ValueError(f"maps must be 2-D or 3-D, got shape {shape}")
        self.any_size = any_size
        self._map_dims = tuple(range(1, len(shape) + 1))
        self._memory_format = torch.channels_last if len(shape) == 2 else torch.channels_last_3d
        if any_size:
            self._init_any_size(
                observation_space, shape, features_dim, channels, vector_hidden, strides
            )
            return
        pool = nn.AdaptiveAvgPool2d(4) if len(shape) == 2 else nn.AdaptiveAvgPool3d((2, 4, 4))
        layers, _ = _conv_layers(len(shape), channels, strides)
        layers += [pool, nn.Flatten()]
        self.cnn = nn.Sequential(*layers)
        with torch.no_grad():
            n_cnn = self.cnn(torch.zeros(1, len(MAPS) + 2, *shape)).shape[1]
        n_vec = _shape(observation_space, "vector")[0]
        # ``vector`` by name (cosearch.envs.adapter.vector_slices); teammates None:
        # v0's layout of an old run, teammates fill the rest
        fields = vector_slices(1 + (teammates or 0), due=False)
        self._own_xy = slice(fields["x"].start, fields["y"].stop)
        mates = fields["mates"]
        self._mates = mates if teammates is not None else slice(mates.start, None)
        self.vector = nn.Sequential(nn.Linear(n_vec, vector_hidden), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(n_cnn + vector_hidden, features_dim), nn.ReLU())

    def _positions(
        self, xy: torch.Tensor, like: torch.Tensor, present: torch.Tensor | None = None
    ) -> torch.Tensor:
        """A (batch, ny, nx) map with 1 at each normalised (x, y) in ``xy`` (batch, k, 2),
        at the size of the maps ``like``, broadcast over z for 3d maps; ``present``
        (batch, k), if given, leaves out the positions it marks False."""
        batch = xy.shape[0]
        ny, nx = like.shape[-2], like.shape[-1]
        ix = (xy[..., 0] * nx).long().clamp(0, nx - 1)
        iy = (xy[..., 1] * ny).long().clamp(0, ny - 1)
        flat = torch.zeros(batch, ny * nx, device=xy.device)
        if present is None:
            flat.scatter_(1, iy * nx + ix, 1.0)
        else:  # amax, so an absent slot on a teammate's cell does not clear it
            flat.scatter_reduce_(1, iy * nx + ix, present.to(flat.dtype), reduce="amax")
        plane = flat.view(batch, ny, nx)
        return plane.unsqueeze(1).expand_as(like) if like.dim() == 4 else plane

    def _init_any_size(
        self,
        observation_space: spaces.Dict,
        shape: tuple[int, ...],
        features_dim: int,
        channels: tuple[int, ...],
        vector_hidden: int,
        strides: tuple[int, ...] | None = None,
    ) -> None:
        """``any_size``: nothing depends on the map's size, the team's size or the number
        of actions. The convolutions end in global average and max pooling, ``vector`` is
        read as the agent's own fields (and v1's ``due``) plus a set of teammate positions,
        each embedded relative to the agent and pooled (mean and max; zeros alone), and the
        position channels are drawn at the input's own size."""
        layers, c_in = _conv_layers(len(shape), channels, strides)
        self.cnn = nn.Sequential(*layers)
        fields = vector_slices(1, due=False)
        self._own = len(VECTOR_FIELDS)  # x, y, pose, budget_left, p_out
        self._own_xy = slice(fields["x"].start, fields["y"].stop)
        # v1's vector ends with ``due``: 8 + 2 (m - 1) + 1 entries, the only odd length
        # (vector_slices)
        self._due = _shape(observation_space, "vector")[0] % 2 == 1
        own_in = self._own + int(self._due)
        self.vector = nn.Sequential(nn.Linear(own_in, vector_hidden), nn.ReLU())
        self.mate_embed = nn.Sequential(nn.Linear(4, vector_hidden), nn.ReLU())
        self._team_width = 2 * vector_hidden
        width = 2 * c_in + 3 * vector_hidden
        self.head = nn.Sequential(nn.Linear(width, features_dim), nn.ReLU())

    def _forward_any_size(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        belief, vec = obs["belief"], obs["vector"]
        batch = vec.shape[0]
        end = vec.shape[1] - int(self._due)
        own_xy = vec[:, self._own_xy]
        mates_xy = vec[:, self._own : end].reshape(batch, -1, 2)
        peak = belief.amax(dim=self._map_dims, keepdim=True).clamp_min(1e-12)
        # a padded team (cosearch.envs.mixture) marks its empty teammate slots at x = -1
        present = mates_xy[..., 0] >= 0.0
        padded = not bool(present.all())
        own = self._positions(own_xy[:, None], belief)
        mates = self._positions(mates_xy, belief, present if padded else None)
        maps = torch.stack([belief / peak, obs["examined"], obs["occupancy"], own, mates], dim=1)
        x = self.cnn(maps.contiguous(memory_format=self._memory_format)).flatten(2)
        pooled = torch.cat([x.mean(dim=2), x.amax(dim=2)], dim=1)
        own_vec = torch.cat([vec[:, : self._own], vec[:, end:]], dim=1)
        if mates_xy.shape[1]:
            rel = torch.cat([mates_xy - own_xy[:, None], mates_xy], dim=2)
            e = self.mate_embed(rel)
            if padded:  # the present slots only; zeros when nobody is present
                w = present.unsqueeze(2).to(vec.dtype)
                e = e * w  # >= 0 (ReLU): a 0 never wins the max
                mean = e.sum(dim=1) / w.sum(dim=1).clamp_min(1.0)
            else:
                mean = e.mean(dim=1)
            team = torch.cat([mean, e.amax(dim=1)], dim=1)
        else:  # alone: no teammate to pool
            team = vec.new_zeros(batch, self._team_width)
        return self.head(torch.cat([pooled, self.vector(own_vec), team], dim=1))

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        if self.any_size:
            return self._forward_any_size(obs)
        belief, vec = obs["belief"], obs["vector"]
        peak = belief.amax(dim=self._map_dims, keepdim=True).clamp_min(1e-12)
        own = self._positions(vec[:, None, self._own_xy], belief)
        mates = self._positions(vec[:, self._mates].reshape(vec.shape[0], -1, 2), belief)
        maps = torch.stack([belief / peak, obs["examined"], obs["occupancy"], own, mates], dim=1)
        # oneDNN's convolutions run about twice as fast on channels-last input
        maps = maps.contiguous(memory_format=self._memory_format)
        return self.head(torch.cat([self.cnn(maps), self.vector(vec)], dim=1))


class ScoringFeatures(NamedTuple):
    """What :class:`ActionScoringFeatures` hands :class:`ActionScoringHead` (SB3 passes the
    features extractor's output to the mlp_extractor as it is): the map context and the
    action rows, apart, so neither is copied into one tensor and sliced out again (the copy,
    and the zero gradient a slice's backward writes over the rows, cost ~15 % of an update)."""

    context: torch.Tensor  # (batch, context_dim)
    rows: torch.Tensor  # (batch, actions, features): observations, no gradient


class ActionScoringFeatures(MapFeatures):
    """:class:`MapFeatures` and the ``action_features`` rows, passed through untouched for
    :class:`ActionScoringHead` to score (a :class:`ScoringFeatures`). ``inputs`` is
    TrainConfig's ablation: the rows without the columns of ``ABLATED_COLUMNS[inputs]``, or
    the rows alone (``"features_only"``, a zero context)."""

    _keep: torch.Tensor  # a buffer: 1 for each column the network reads

    def __init__(
        self,
        observation_space: spaces.Dict,
        features_dim: int = 128,
        inputs: str = "all",
        rate_prior: float = 0.0,
        **kwargs,
    ) -> None:
        if "action_features" not in observation_space.spaces:
            raise ValueError("ActionScoringFeatures needs the env option action_features=True")
        if inputs not in ABLATED_COLUMNS:
            raise ValueError(f"inputs must be one of {list(ABLATED_COLUMNS)}, got {inputs!r}")
        rows = _shape(observation_space, "action_features")
        super().__init__(observation_space, features_dim, **kwargs)
        self.context_dim = features_dim
        self.action_shape = rows
        self._features_dim = features_dim + rows[0] * rows[1]
        self.inputs = inputs
        self.rate_prior = rate_prior  # read by the head (TrainConfig.rate_prior)
        keep = torch.ones(rows[1])
        keep[[ACTION_FEATURES.index(f) for f in ABLATED_COLUMNS[inputs]]] = 0.0
        self.register_buffer("_keep", keep, persistent=False)

    def forward(self, obs: dict[str, torch.Tensor]) -> ScoringFeatures:  # type: ignore[override]
        rows = obs["action_features"]
        if ABLATED_COLUMNS[self.inputs]:
            rows = rows * self._keep  # the ablated columns read 0
        if self.inputs == "features_only":  # no maps, no vector: the context is 0
            context = rows.new_zeros(rows.shape[0], self.context_dim)
        else:
            context = super().forward(obs)
        return ScoringFeatures(context, rows)


class ActionScoringHead(nn.Module):
    """SB3's ``mlp_extractor`` for action scoring: logit(a) = phi(x_a) . (W g + w0), with x_a
    the agent's feature row of action a, phi a small MLP shared by all actions and g the map
    context, so the same weights rank any number of actions; the critic reads g and the
    max and mean of the rows. ``latent_pi`` is the logits (the policy's action_net is the
    identity)."""

    def __init__(
        self,
        context_dim: int,
        action_shape: tuple[int, int],
        hidden: int = 16,
        rate_prior: float = 0.0,
    ):
        super().__init__()
        # updates score through agents.fused_scoring where it applies (False: torch's ops)
        self.fused = True
        # TrainConfig.rate_prior: the logits start as rate_prior x log(rate), the rule
        self.rate_prior = float(rate_prior)
        self._rate = ACTION_FEATURES.index("rate")
        self.context_dim = context_dim
        self.action_shape = tuple(action_shape)
        n_actions, n_features = self.action_shape
        self.embed = nn.Sequential(nn.Linear(n_features, hidden), nn.ReLU())
        self.weights = nn.Linear(context_dim, hidden)
        self.critic = nn.Sequential(nn.Linear(context_dim + 2 * n_features, 64), nn.Tanh())
        self.latent_dim_pi = n_actions
        self.latent_dim_vf = 64

    def _split(self, features: ScoringFeatures) -> tuple[torch.Tensor, torch.Tensor]:
        """The context and the action rows. The rows are observations, with no parameter
        upstream: detached, so backward carries no gradient into them."""
        context, rows = features
        return context, rows.detach()

    def _actor(self, context: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        u = self.weights(context)
        linear = cast(nn.Linear, self.embed[0])
        if self.fused and torch.is_grad_enabled() and fused_scoring.applies(rows, linear.weight, u):
            # an update: the compiled pass (the same logits to float32 rounding, in a third
            # of the time); rollouts and evaluations keep torch's ops, so they are unchanged
            scores = fused_scoring.fused_scores(rows, linear.weight, linear.bias, u)
        else:
            scores = torch.einsum("bah,bh->ba", self.embed(rows), u)
        if self.rate_prior:  # a residual on the rule: argmax rate where the net adds 0
            scores = scores + self.rate_prior * rows[..., self._rate].clamp_min(RATE_FLOOR).log()
        return scores

    def _critic(self, context: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        # max(dim).values, not amax: the same values, ~4x faster over the action axis
        return self.critic(torch.cat([context, rows.max(dim=1).values, rows.mean(dim=1)], dim=1))

    def forward_actor(self, features: ScoringFeatures) -> torch.Tensor:
        return self._actor(*self._split(features))

    def forward_critic(self, features: ScoringFeatures) -> torch.Tensor:
        return self._critic(*self._split(features))

    def forward(self, features: ScoringFeatures) -> tuple[torch.Tensor, torch.Tensor]:
        context, rows = self._split(features)
        return self._actor(context, rows), self._critic(context, rows)


def scoring_logits(
    policy: Any, obs: dict[str, torch.Tensor], masks: torch.Tensor | None, fill: float = -torch.inf
) -> torch.Tensor:
    """The action-scoring head's logits of the SB3 policy ``policy`` on ``obs`` (any shape:
    SB3's own shape checks are not run), the actions ``masks`` excludes set to ``fill``."""
    features = policy.extract_features(obs, policy.pi_features_extractor)
    logits = policy.mlp_extractor.forward_actor(features)
    return logits if masks is None else logits.masked_fill(~masks, fill)


class _ActionScoring:
    """Mixin for SB3 actor-critic policies: the ActionScoringHead as mlp_extractor, no
    action_net, and a near-uniform initial policy."""

    # provided by the SB3 policy class it is mixed into
    features_extractor: Any
    optimizer_class: Any
    optimizer_kwargs: dict[str, Any]
    parameters: Any

    def _build_mlp_extractor(self) -> None:
        fe = self.features_extractor
        self.mlp_extractor = ActionScoringHead(
            fe.context_dim, fe.action_shape, rate_prior=fe.rate_prior
        )

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)  # type: ignore[misc]  # the SB3 base's, after the mixin
        self.action_net = nn.Identity()
        nn.init.orthogonal_(self.mlp_extractor.weights.weight, gain=0.01)
        nn.init.zeros_(self.mlp_extractor.weights.bias)
        self.optimizer = self.optimizer_class(
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )


def scoring_policy(algo: str) -> type:
    """The action-scoring policy class for ``ppo`` or ``maskable_ppo``."""
    return ScoringMaskablePolicy if algo == "maskable_ppo" else ScoringPolicy


class ScoringPolicy(_ActionScoring, MultiInputActorCriticPolicy):  # type: ignore[misc]
    """PPO policy over ActionScoringFeatures."""


if HAVE_SB3_CONTRIB:

    class ScoringMaskablePolicy(_ActionScoring, MaskableMultiInputActorCriticPolicy):  # type: ignore[misc]
        """MaskablePPO policy over ActionScoringFeatures."""
