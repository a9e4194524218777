"""Turn a uint8 class raster tile [B, 3, 200, 200] into what the map tower reads.

`histogram` (tiny, from scratch): per channel, the share of each class value in every pool_px x pool_px cell,
i.e. one-hot embedding averaged to a coarse grid (50 x 50 for 4 px). Embedding at full resolution before the patch
conv ran 6x slower (DESIGN.md); the patch conv on these shares is the same linear map as a per-channel embedding
summed over the patch, at 1/16 of the cost. `rgb` (CLIP backbones): a fixed colour per class, node over way over
area, resized to the tower's image size.
"""

from __future__ import annotations

import colorsys

import torch
from torch import nn
from torch.nn import functional

from export.configs import CHANNEL_CLASS_COUNTS, ModelConfig


def class_histogram(tiles_uint8: torch.Tensor, pool_px: int) -> torch.Tensor:
    """[B, 3, S, S] uint8 -> [B, sum(CHANNEL_CLASS_COUNTS), S / pool_px, S / pool_px] float class shares.

    Counted with one bincount per channel over (tile, class, cell) keys: the same shares as a one-hot map
    average-pooled, without materializing the [B, 52, S, S] one-hot (5x faster at batch 64 on this CPU).
    """
    batch, _, side, _ = tiles_uint8.shape
    cells = side // pool_px
    cell_of = torch.arange(side, device=tiles_uint8.device) // pool_px
    cell_index = (cell_of.view(side, 1) * cells + cell_of.view(1, side)).view(1, side, side)
    tile_index = torch.arange(batch, device=tiles_uint8.device).view(batch, 1, 1)
    planes = []
    for channel, n_values in enumerate(CHANNEL_CLASS_COUNTS):
        key = (tile_index * n_values + tiles_uint8[:, channel].long()) * (cells * cells) + cell_index
        counts = torch.bincount(key.reshape(-1), minlength=batch * n_values * cells * cells)
        planes.append(counts.view(batch, n_values, cells, cells))
    return torch.cat(planes, dim=1).float() / float(pool_px * pool_px)


def _palette(n_values: int, hue_offset: float, value: float) -> torch.Tensor:
    colours = [(0.0, 0.0, 0.0)] + [
        colorsys.hsv_to_rgb((hue_offset + i / max(n_values - 1, 1)) % 1.0, 0.8, value) for i in range(n_values - 1)
    ]
    return torch.tensor(colours, dtype=torch.float32)


class MapInput(nn.Module):
    """The fixed (parameter-free) input transform chosen by cfg.map_input."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.kind = cfg.map_input
        self.pool_px = cfg.histogram_pool_px
        self.image_size = cfg.image_size
        palettes = [
            _palette(n, h, v) for n, h, v in zip(CHANNEL_CLASS_COUNTS, (0.0, 0.33, 0.66), (0.5, 0.8, 1.0), strict=True)
        ]
        for name, palette in zip(("area", "way", "node"), palettes, strict=True):
            self.register_buffer(f"palette_{name}", palette, persistent=False)

    @property
    def channels(self) -> int:
        """Input channels of the tower's patch conv."""
        return sum(CHANNEL_CLASS_COUNTS) if self.kind == "histogram" else 3

    def forward(self, tiles_uint8: torch.Tensor) -> torch.Tensor:
        """uint8 tiles -> float tower input."""
        if self.kind == "histogram":
            return class_histogram(tiles_uint8, self.pool_px)
        area, way, node = (tiles_uint8[:, c].long() for c in range(3))
        rgb = self.palette_area[area]
        rgb = torch.where((way > 0).unsqueeze(-1), self.palette_way[way], rgb)
        rgb = torch.where((node > 0).unsqueeze(-1), self.palette_node[node], rgb)
        rgb = rgb.permute(0, 3, 1, 2)
        return functional.interpolate(rgb, size=(self.image_size, self.image_size), mode="nearest")
