"""The text encoder in the form that is exported: the same weights and the same result, less work per query.

A causal tower pooled at one token (our [EOS], or CLIP's argmax token) reads, after its last block, that one
row only. Every block but the last needs all rows (they are the last block's keys and values); in the last
block only the pooled row's query, attention output and MLP are needed. For the tiny model (2 blocks) this
drops about 40 % of the multiply-adds. Towers that pool otherwise, or attend both ways, run unchanged.
"""

from __future__ import annotations

import torch
from open_clip.transformer import TextTransformer
from torch import nn
from torch.nn import functional

from export.model.text import TextEncoder

_ROW_POOLS = ("eos", "argmax")


def pools_one_causal_row(tower: TextTransformer) -> bool:
    """Whether the tower is causal, without pad mask or class token, and pools a single row chosen by the ids."""
    return (
        tower.pool_type in _ROW_POOLS
        and tower.attn_mask is not None
        and tower.cls_emb is None
        and not tower.use_pad_mask
        and tower.text_projection is not None
    )


class PooledRowTower(nn.Module):
    """open_clip TextTransformer.forward for a causal, row-pooled tower, with the last block on the pooled row."""

    def __init__(self, tower: TextTransformer) -> None:
        super().__init__()
        if not pools_one_causal_row(tower):
            raise ValueError("PooledRowTower needs a causal tower pooled at one token, without pad mask or cls")
        self.tower = tower

    def pooled_index(self, text: torch.Tensor) -> torch.Tensor:
        """[N] position of the pooled token of each sequence, as open_clip's text_global_pool picks it."""
        if self.tower.pool_type == "eos":
            return (text == self.tower.eos_id).int().argmax(dim=-1)
        return text.argmax(dim=-1)

    def forward(self, text: torch.Tensor) -> torch.Tensor:
        """token ids [N, L] -> pooled, projected features [N, H]."""
        tower = self.tower
        length = text.shape[1]
        mask = tower.attn_mask[:length, :length]
        x = tower.token_embedding(text) + tower.positional_embedding[:length]
        blocks = list(tower.transformer.resblocks)
        for block in blocks[:-1]:
            x = block(x, attn_mask=mask)
        last = blocks[-1]
        index = self.pooled_index(text)
        row = x[torch.arange(x.shape[0]), index].unsqueeze(1)
        keys = last.ln_1(x)
        # The pooled query sees the keys up to its own position: row `index` of the causal mask, [N, 1, 1, L].
        row_mask = mask[index].unsqueeze(1).unsqueeze(1)
        row = row + last.ls_1(last.attention(q_x=last.ln_1(row), k_x=keys, v_x=keys, attn_mask=row_mask))
        row = row + last.ls_2(last.mlp(last.ln_2(row)))
        pooled = tower.ln_final(row[:, 0])
        if isinstance(tower.text_projection, nn.Linear):
            return tower.text_projection(pooled)
        return pooled @ tower.text_projection


class InferenceTextEncoder(nn.Module):
    """TextEncoder.forward for export: token_ids [B, 5, L] -> (d_T [B, D], hint_tokens [B, 5, H])."""

    def __init__(self, text: TextEncoder) -> None:
        super().__init__()
        if text.paragraph:
            raise ValueError("only per-hint text encoders export")
        self.text = text
        self.tower: nn.Module = PooledRowTower(text.tower) if pools_one_causal_row(text.tower) else text.tower

    def forward(self, token_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The five hints through the tower, concatenated, through the head MLP, L2-normalized."""
        batch, parts, length = token_ids.shape
        features = self.tower(token_ids.reshape(batch * parts, length)).reshape(batch, parts, -1)
        d_t = functional.normalize(self.text.head(features.reshape(batch, -1)), dim=-1)
        return d_t, features
