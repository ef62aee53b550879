"""Drawing of object_search_v0 frames (numpy raster; pygame only for the human window)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

from cosearch.region import FREE, WALL

AGENT_COLOURS = np.array(
    [[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48], [145, 30, 180],
     [70, 240, 240], [240, 50, 230], [210, 245, 60]],
    dtype=np.uint8,
)  # fmt: skip
BAR = 8  # pixel rows per clock bar at the top


class Renderer:
    """Draws the z-collapsed belief heat map (one agent's or the team's), solid cells, the
    examined cells, agents with their viewing frusta, the target once found, and one clock
    bar per agent (elapsed fraction of K)."""

    def __init__(self, env, mode: str) -> None:
        self.env = env
        self.mode = mode
        self._static(env.model.region)
        self.window: Any = None  # pygame's Surface and Clock, once a window is open
        self.clock: Any = None

    def frame(self) -> np.ndarray:
        env, s = self.env, self.env.search
        region = env.model.region
        if region is not self._region:
            self._static(region)
        nz, ny, nx = region.shape
        agent = env.render_agent
        belief = s.team if agent is None else s.beliefs[agent]
        heat = belief.probabilities()[:-1].reshape(nz, ny, nx).sum(axis=0)
        heat = heat / heat.max() if heat.max() > 0 else heat
        img = np.empty((ny, nx, 3), dtype=np.float64)
        img[..., 0] = 40 + 215 * heat
        img[..., 1] = 40 + 170 * heat
        img[..., 2] = 60 * (1 - heat)
        examined = (s.examined_by_team() if agent is None else s.exam.others(agent)) > 0
        examined = examined.reshape(nz, ny, nx).any(axis=0)
        img[examined] = 0.6 * img[examined] + 0.4 * np.array([80, 140, 255])
        img[self.furniture] = [150, 110, 70]
        img[self.wall] = [120, 120, 120]
        k = self.scale
        # y grows upward in the world: flip rows so +y is up on screen
        big = np.repeat(np.repeat(img[::-1], k, axis=0), k, axis=1).astype(np.uint8)
        self._draw_agents(big)
        if s.found_by is not None and s.target < region.n:
            ix = s.target % nx
            iy = (s.target // nx) % ny
            self._cross(big, ix, iy, [255, 0, 0])
        bars = np.full((BAR * env.model.m, big.shape[1], 3), 20, dtype=np.uint8)
        for i in range(env.model.m):
            w = int(round(big.shape[1] * min(1.0, s.clocks[i] / s.budget)))
            bars[i * BAR : (i + 1) * BAR - 1, :w] = AGENT_COLOURS[i % len(AGENT_COLOURS)]
        return np.concatenate([bars, big], axis=0)

    def _to_px(self, x: float, y: float) -> tuple[float, float]:
        region = self.env.model.region
        ny = region.shape[1]
        k = self.scale / region.cell_size
        return x * k, (ny * region.cell_size - y) * k

    def _draw_agents(self, img: np.ndarray) -> None:
        env, s = self.env, self.env.search
        det = env.model.detection
        region = env.model.region
        reach = max(r.b0.max_range for r in det.recognizers)
        tw0 = math.tan(det.reference_zoom[0] / 2)
        th0 = math.tan(det.reference_zoom[1] / 2)
        for i, st in enumerate(s.states):
            colour = AGENT_COLOURS[i % len(AGENT_COLOURS)]
            x, y = region.viewpoint_xy()[st.viewpoint]
            w, h = det.zooms[st.zoom]
            depth = reach / math.sqrt(math.tan(w / 2) * math.tan(h / 2) / (tw0 * th0))
            pan = det.pans[st.pan]
            for side in (-1, 1):
                a = pan + side * w / 2
                self._line(img, (x, y), (x + depth * math.cos(a), y + depth * math.sin(a)), colour)
            px, py = self._to_px(x, y)
            r = max(2, self.scale // 2)
            y0, x0 = int(py) - r, int(px) - r
            img[max(0, y0) : y0 + 2 * r, max(0, x0) : x0 + 2 * r] = colour

    def _line(self, img, a, b, colour) -> None:
        (x0, y0), (x1, y1) = self._to_px(*a), self._to_px(*b)
        steps = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
        xs = np.linspace(x0, x1, steps).astype(int)
        ys = np.linspace(y0, y1, steps).astype(int)
        ok = (xs >= 0) & (xs < img.shape[1]) & (ys >= 0) & (ys < img.shape[0])
        img[ys[ok], xs[ok]] = colour

    def _cross(self, img, ix, iy, colour) -> None:
        cs = self.env.model.region.cell_size
        x, y = (ix + 0.5) * cs, (iy + 0.5) * cs
        d = cs * 1.5
        self._line(img, (x - d, y - d), (x + d, y + d), colour)
        self._line(img, (x - d, y + d), (x + d, y - d), colour)

    def _static(self, region) -> None:
        """What stays fixed for a region (redrawn when a layout family switches layout)."""
        self._region = region
        nz, ny, nx = region.shape
        self.scale = max(2, 640 // max(nx, ny))
        labels = region.labels
        self.wall = (labels == WALL).any(axis=0)
        self.furniture = ((labels != FREE) & (labels != WALL)).any(axis=0)

    def draw(self) -> np.ndarray | None:
        frame = self.frame()
        if self.mode == "rgb_array":
            return frame
        try:
            import pygame
        except ImportError as exc:
            raise DependencyNotInstalled(
                'pygame is needed for render_mode="human": pip install "cosearch[render]"'
            ) from exc
        if self.window is None:
            pygame.init()
            pygame.display.set_caption("object_search_v0")
            self.window = pygame.display.set_mode(frame.shape[1::-1])
            self.clock = pygame.time.Clock()
        pygame.event.pump()
        surface = pygame.surfarray.make_surface(frame.swapaxes(0, 1))
        self.window.blit(surface, (0, 0))
        pygame.display.flip()
        self.clock.tick(self.env.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self.window is not None:
            import pygame

            pygame.display.quit()
            pygame.quit()
            self.window = None
