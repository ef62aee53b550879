"""Policy network pieces for object_search_v0 observations (torch, SB3)."""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

MAPS = ("belief", "examined", "occupancy")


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
    ) -> None:
        super().__init__(observation_space, features_dim)
        shape = observation_space["belief"].shape
        if len(shape) not in (2, 3):
            raise ValueError(f"maps must be 2-D or 3-D, got shape {shape}")
        conv = nn.Conv2d if len(shape) == 2 else nn.Conv3d
        pool = nn.AdaptiveAvgPool2d(4) if len(shape) == 2 else nn.AdaptiveAvgPool3d((2, 4, 4))
        layers: list[nn.Module] = []
        c_in = len(MAPS) + 2
        for i, c in enumerate(channels):
            layers += [
                conv(c_in, c, kernel_size=3, stride=1 if i == 0 else 2, padding=1),
                nn.ReLU(),
            ]
            c_in = c
        layers += [pool, nn.Flatten()]
        self.cnn = nn.Sequential(*layers)
        with torch.no_grad():
            n_cnn = self.cnn(torch.zeros(1, len(MAPS) + 2, *shape)).shape[1]
        n_vec = observation_space["vector"].shape[0]
        self.vector = nn.Sequential(nn.Linear(n_vec, vector_hidden), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(n_cnn + vector_hidden, features_dim), nn.ReLU())
        self._map_dims = tuple(range(1, len(shape) + 1))
        self._ny, self._nx = shape[-2], shape[-1]

    def _positions(self, xy: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """A (batch, ny, nx) map with 1 at each normalised (x, y) in ``xy`` (batch, k, 2),
        broadcast over z for 3d maps."""
        batch = xy.shape[0]
        ix = (xy[..., 0] * self._nx).long().clamp(0, self._nx - 1)
        iy = (xy[..., 1] * self._ny).long().clamp(0, self._ny - 1)
        flat = torch.zeros(batch, self._ny * self._nx, device=xy.device)
        flat.scatter_(1, iy * self._nx + ix, 1.0)
        plane = flat.view(batch, self._ny, self._nx)
        return plane.unsqueeze(1).expand_as(like) if like.dim() == 4 else plane

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        belief, vec = obs["belief"], obs["vector"]
        peak = belief.amax(dim=self._map_dims, keepdim=True).clamp_min(1e-12)
        own = self._positions(vec[:, None, 0:2], belief)
        mates = self._positions(vec[:, 8:].reshape(vec.shape[0], -1, 2), belief)
        maps = torch.stack([belief / peak, obs["examined"], obs["occupancy"], own, mates], dim=1)
        return self.head(torch.cat([self.cnn(maps), self.vector(vec)], dim=1))
