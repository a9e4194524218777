"""Pose-estimation heads: TOA (paper 4.2) and the MLP baseline, each -> offset_m [B, 2] from the tile centre.

The paper's cross-attention, softmax(F_sa d_T'^T / sqrt(C)) F_sa, is dimensionally inconsistent as printed: with a
single text vector as the only key the softmax runs over one element (always 1), and the values are the map tokens
themselves. We use standard multi-head cross-attention in which the map tokens (queries) attend to six text tokens:
the five per-hint features and d_T, each projected by MLP_T and tagged with a learned slot embedding.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional

from export.configs import ModelConfig
from export.model.pooling import patch_centres_m
from export.model.text import N_HINTS, mlp


class _AttentionBlock(nn.Module):
    """Pre-norm attention + FFN; self-attention when context is None, else cross-attention to context."""

    def __init__(self, width: int, heads: int) -> None:
        super().__init__()
        self.norm_q = nn.LayerNorm(width)
        self.norm_kv = nn.LayerNorm(width)
        self.attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.norm_ff = nn.LayerNorm(width)
        self.ff = mlp(width, 4 * width, width)

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        q = self.norm_q(x)
        kv = q if context is None else self.norm_kv(context)
        x = x + self.attn(q, kv, kv, need_weights=False)[0]
        return x + self.ff(self.norm_ff(x))


class TOAHead(nn.Module):
    """MLP_O / MLP_T projections, self-attention over map patches, cross-attention map -> text, readout.

    Readout `heatmap`: a softmax over patches gives a soft-argmax of the patch centres, plus a residual bounded
    by half a patch (so |offset| <= 25 m); `flatten`: all fused tokens flattened into an MLP, tanh * 25 m.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        width, n_patches = cfg.toa_width, cfg.f_o_grid**2
        self.max_offset_m = cfg.max_offset_m
        self.half_patch_m = cfg.patch_size_m / 2.0
        self.readout = cfg.pe_readout
        self.map_proj = mlp(cfg.map_token_dim, width, width)
        self.map_pos = nn.Parameter(torch.randn(n_patches, width) * 0.02)
        self.hint_proj = mlp(cfg.hint_dim, width, width)
        self.desc_proj = mlp(cfg.embed_dim, width, width)
        self.text_slot = nn.Parameter(torch.randn(N_HINTS + 1, width) * 0.02)
        self.self_attn = _AttentionBlock(width, cfg.toa_heads)
        self.cross_attn = _AttentionBlock(width, cfg.toa_heads)
        self.norm_out = nn.LayerNorm(width)
        centres = torch.from_numpy(patch_centres_m(cfg.f_o_grid)).float()
        self.register_buffer("patch_centres_m", centres, persistent=False)
        if self.readout == "heatmap":
            self.score = nn.Linear(width, 1)
            self.residual = nn.Linear(width, 2)
        else:
            self.regress = mlp(n_patches * width, 256, 2)

    def forward(self, d_t: torch.Tensor, hint_tokens: torch.Tensor, f_o: torch.Tensor) -> torch.Tensor:
        """(d_T [B, D], hint_tokens [B, 5, H], F_O [B, Q*Q, C]) -> offset_m [B, 2] (dx east, dy north)."""
        return self.decode(d_t, hint_tokens, self.memory(f_o))

    def memory(self, f_o: torch.Tensor) -> torch.Tensor:
        """The text-independent part, F_O [B, Q*Q, C] -> map tokens after self-attention [B, Q*Q, W].

        It depends on the tile only, so the bundle stores it per tile and the runtime graph runs `decode` alone.
        """
        return self.self_attn(self.map_proj(f_o) + self.map_pos)

    def decode(self, d_t: torch.Tensor, hint_tokens: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        """(d_T, hint_tokens, memory of the tile) -> offset_m [B, 2]: cross-attention to the text, readout."""
        return self.offset(self.cross_attn(memory, self.text_tokens(d_t, hint_tokens)))

    def text_tokens(self, d_t: torch.Tensor, hint_tokens: torch.Tensor) -> torch.Tensor:
        """The six text tokens the map tokens attend to [B, 6, W]: MLP_T of each hint feature and of d_T, slotted."""
        return torch.cat([self.hint_proj(hint_tokens), self.desc_proj(d_t).unsqueeze(1)], dim=1) + self.text_slot

    def offset(self, x: torch.Tensor) -> torch.Tensor:
        """Map tokens after cross-attention [B, Q*Q, W] -> offset_m [B, 2] (the readout)."""
        x = self.norm_out(x)
        if self.readout == "heatmap":
            weights = torch.softmax(self.score(x).squeeze(-1), dim=-1)
            centre = weights @ self.patch_centres_m
            pooled = (weights.unsqueeze(1) @ x).squeeze(1)
            return centre + torch.tanh(self.residual(pooled)) * self.half_patch_m
        return torch.tanh(self.regress(x.flatten(1))) * self.max_offset_m


class MLPHead(nn.Module):
    """The paper's MLP baseline: an MLP on the concatenated descriptors [d_T, d_O], tanh * 25 m."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.max_offset_m = cfg.max_offset_m
        self.regress = mlp(2 * cfg.embed_dim, 256, 2)

    def forward(self, d_t: torch.Tensor, d_o: torch.Tensor) -> torch.Tensor:
        """(d_T [B, D], d_O [B, D]) -> offset_m [B, 2]."""
        return torch.tanh(self.regress(torch.cat([d_t, d_o], dim=-1))) * self.max_offset_m


def zero_offset(d_t: torch.Tensor) -> torch.Tensor:
    """PR only: the tile centre, offset (0, 0)."""
    return functional.pad(d_t[:, :0], (0, 2))
