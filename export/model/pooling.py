"""Direction-aware pooling of F_O (paper eq. 3-5): masked means over the five regions T, N, S, W, E -> d_O.

Each patch of the Q x Q grid gets the direction the text generator's rule gives its centre, seen from the tile
centre. With 5 m patches no patch centre lies within sigma = 3 m of the tile centre (the nearest are 3.54 m away),
so the rule alone would leave `top` empty; `top` is therefore the set of patches overlapping the sigma disc (the
central 2 x 2 for an even Q), and those patches belong to `top` only. `global` pooling (CT2Loc-like) is one mean.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from export.configs import TILE_SIZE_M, ModelConfig
from export.model.text import mlp
from maps.directions import DIRECTIONS, TOP, direction_of_offset


def patch_centres_m(grid: int, tile_size_m: float = TILE_SIZE_M) -> np.ndarray:
    """[Q*Q, 2] (x east, y north) metres of patch centres from the tile centre, row-major, row 0 = north."""
    patch_m = tile_size_m / grid
    offsets = (np.arange(grid) - (grid - 1) / 2.0) * patch_m
    ys, xs = np.meshgrid(-offsets, offsets, indexing="ij")
    return np.stack([xs.ravel(), ys.ravel()], axis=-1)


def direction_masks(grid: int, top_radius_m: float, tile_size_m: float = TILE_SIZE_M) -> np.ndarray:
    """[5, Q*Q] bool masks in DIRECTIONS order; every patch is in exactly one mask."""
    centres = patch_centres_m(grid, tile_size_m)
    half_patch_m = tile_size_m / grid / 2.0
    nearest = np.clip(0.0, centres - half_patch_m, centres + half_patch_m)
    overlaps_top = np.hypot(nearest[:, 0], nearest[:, 1]) < top_radius_m
    labels = np.where(overlaps_top, TOP, direction_of_offset(centres[:, 0], centres[:, 1], top_radius_m))
    return labels[None, :] == np.arange(len(DIRECTIONS))[:, None]


class MapPooling(nn.Module):
    """F_O [B, Q*Q, C] -> d_O [B, D] L2-normalized."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        if cfg.pooling == "direction":
            masks = direction_masks(cfg.f_o_grid, cfg.top_radius_m).astype(np.float32)
        else:
            masks = np.ones((1, cfg.f_o_grid**2), dtype=np.float32)
        weights = torch.from_numpy(masks / masks.sum(axis=1, keepdims=True))
        self.register_buffer("region_weights", weights, persistent=False)
        self.head = mlp(len(masks) * cfg.map_token_dim, 2 * cfg.embed_dim, cfg.embed_dim)

    def forward(self, f_o: torch.Tensor) -> torch.Tensor:
        """Masked means per region, concatenated in T, N, S, W, E order, then MLP."""
        regions = torch.einsum("rp,bpc->brc", self.region_weights, f_o)
        return functional.normalize(self.head(regions.flatten(1)), dim=-1)
