"""Text encoder: an open_clip TextTransformer run on each of the five hints (or on one paragraph) -> d_T."""

from __future__ import annotations

import torch
from open_clip.transformer import TextTransformer
from torch import nn
from torch.nn import functional

from export.configs import ModelConfig

N_HINTS = 5


def mlp(in_dim: int, hidden_dim: int, out_dim: int) -> nn.Sequential:
    """Two-layer GELU MLP used for descriptor heads."""
    return nn.Sequential(nn.Linear(in_dim, hidden_dim), nn.GELU(), nn.Linear(hidden_dim, out_dim))


class TextEncoder(nn.Module):
    """token_ids [B, 5, L] (hints in T, N, S, W, E order) -> (d_T [B, D] L2-normalized, hint_tokens [B, 5, H]).

    With text_fusion="paragraph" the input is [B, 1, L_p] (the five sentences as one sequence, CT2Loc-like);
    hint_tokens then repeats the one paragraph feature five times so the graph signature stays the same.
    """

    def __init__(self, cfg: ModelConfig, vocab_size: int, pad_id: int, eos_id: int) -> None:
        super().__init__()
        self.paragraph = cfg.text_fusion == "paragraph"
        context = cfg.paragraph_context_length if self.paragraph else cfg.context_length
        self.tower = TextTransformer(
            context_length=context,
            vocab_size=vocab_size,
            width=cfg.text_width,
            heads=cfg.text_heads,
            layers=cfg.text_layers,
            output_dim=cfg.hint_dim,
            no_causal_mask=not cfg.text_causal,
            pad_id=pad_id,
            eos_id=eos_id,
            pool_type=cfg.text_pool,
        )
        n_parts = 1 if self.paragraph else N_HINTS
        self.head = mlp(n_parts * cfg.hint_dim, 2 * cfg.embed_dim, cfg.embed_dim)

    def forward(self, token_ids: torch.Tensor, dedup: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Encode [B, P, L] token ids (P = 5 hints or 1 paragraph).

        dedup=True (training only; not for export) runs the tower once per distinct sequence: the template
        corpus repeats sentences heavily (Helsinki train: 5.9K distinct in 151K), so a batch of 320 hints holds
        far fewer distinct ones. The result is identical; indexing routes the gradients back to every use.
        """
        batch, parts, length = token_ids.shape
        flat = token_ids.reshape(batch * parts, length)
        if dedup:
            distinct, inverse = torch.unique(flat, dim=0, return_inverse=True)
            features = self.tower(distinct)[inverse].reshape(batch, parts, -1)
        else:
            features = self.tower(flat).reshape(batch, parts, -1)
        d_t = functional.normalize(self.head(features.reshape(batch, -1)), dim=-1)
        hint_tokens = features.expand(batch, N_HINTS, features.shape[-1]) if self.paragraph else features
        return d_t, hint_tokens
