"""Map encoder: an open_clip VisionTransformer over the tile -> patch features F_O [B, Q*Q, C]."""

from __future__ import annotations

import torch
from open_clip.transformer import VisionTransformer
from torch import nn
from torch.nn import functional

from export.configs import ModelConfig
from export.model.map_input import MapInput


class MapEncoder(nn.Module):
    """uint8 tiles [B, 3, 200, 200] -> F_O [B, Q*Q, C], patches in row-major order, row 0 = north."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.map_input = MapInput(cfg)
        self.tower = VisionTransformer(
            image_size=cfg.image_size,
            patch_size=cfg.patch_size,
            width=cfg.vision_width,
            layers=cfg.vision_layers,
            heads=cfg.vision_heads,
            mlp_ratio=4.0,
            output_dim=cfg.embed_dim,
            output_tokens=True,
        )
        if self.map_input.channels != 3:
            self.tower.conv1 = nn.Conv2d(
                self.map_input.channels, cfg.vision_width, cfg.patch_size, stride=cfg.patch_size, bias=False
            )
        self.tower_grid = cfg.image_size // cfg.patch_size
        self.f_o_grid = cfg.f_o_grid
        self.project = nn.Linear(cfg.vision_width, cfg.map_token_dim)

    def forward(self, tiles_uint8: torch.Tensor) -> torch.Tensor:
        """Encode uint8 tiles."""
        return self.encode_input(self.map_input(tiles_uint8))

    def encode_input(self, tower_input: torch.Tensor) -> torch.Tensor:
        """Encode an already transformed input (training caches it); a finer tower grid is pooled to Q x Q."""
        _, tokens = self.tower(tower_input)
        if self.tower_grid != self.f_o_grid:
            batch, _, width = tokens.shape
            grid = tokens.transpose(1, 2).reshape(batch, width, self.tower_grid, self.tower_grid)
            tokens = functional.adaptive_avg_pool2d(grid, self.f_o_grid).flatten(2).transpose(1, 2)
        return self.project(tokens)
