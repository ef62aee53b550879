"""Policy network pieces for object_search_v0 observations (torch, SB3)."""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

MAPS = ("belief", "examined", "occupancy")


class MapFeatures(BaseFeaturesExtractor):
    """A small CNN over the stacked maps, joined with an MLP over ``vector``.

    The maps (belief, examined, occupancy) form the channels of a (3, ny, nx) image with
    ``map_view="2d"`` (Conv2d) or a (3, nz, ny, nx) volume with ``"3d"`` (Conv3d). The belief
    is divided by its per-sample maximum first: a belief over thousands of cells is ~1e-4 per
    cell, far below the scale the convolutions start at.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        features_dim: int = 128,
        channels: tuple[int, ...] = (16, 32),
        vector_hidden: int = 64,
    ) -> None:
        super().__init__(observation_space, features_dim)
        shape = observation_space["belief"].shape
        if len(shape) not in (2, 3):
            raise ValueError(f"maps must be 2-D or 3-D, got shape {shape}")
        conv = nn.Conv2d if len(shape) == 2 else nn.Conv3d
        pool = nn.AdaptiveAvgPool2d(4) if len(shape) == 2 else nn.AdaptiveAvgPool3d((2, 4, 4))
        layers: list[nn.Module] = []
        c_in = len(MAPS)
        for i, c in enumerate(channels):
            layers += [
                conv(c_in, c, kernel_size=3, stride=1 if i == 0 else 2, padding=1),
                nn.ReLU(),
            ]
            c_in = c
        layers += [pool, nn.Flatten()]
        self.cnn = nn.Sequential(*layers)
        with torch.no_grad():
            n_cnn = self.cnn(torch.zeros(1, len(MAPS), *shape)).shape[1]
        n_vec = observation_space["vector"].shape[0]
        self.vector = nn.Sequential(nn.Linear(n_vec, vector_hidden), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(n_cnn + vector_hidden, features_dim), nn.ReLU())
        self._map_dims = tuple(range(1, len(shape) + 1))

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        belief = obs["belief"]
        peak = belief.amax(dim=self._map_dims, keepdim=True).clamp_min(1e-12)
        maps = torch.stack([belief / peak, obs["examined"], obs["occupancy"]], dim=1)
        return self.head(torch.cat([self.cnn(maps), self.vector(obs["vector"])], dim=1))
