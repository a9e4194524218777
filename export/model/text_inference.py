"""The text encoder in the form that is exported: the same weights and the same result, less work per query.

Two exact shortcuts for a causal tower pooled at one token (our [EOS], or CLIP's argmax token):
- Pooled row: after the last block only the pooled row is read, so in the last block only that row's query,
  attention output and MLP are computed (every other block still needs all rows: they are the next block's
  keys and values).
- Fixed prefix: hint slot p always starts with the same P tokens ("the pose is north ..."): the template
  fixes them. In a causal tower those rows never see later tokens, so their key/value inputs in every block
  are constants, computed here once; the graph computes only the rows after the prefix.
Towers that pool otherwise, or attend both ways, run unchanged.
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

    def forward(self, text: torch.Tensor) -> torch.Tensor:
        """token ids [N, L] -> pooled, projected features [N, H]."""
        tower = self.tower
        length = text.shape[1]
        mask = tower.attn_mask[:length, :length]
        x = tower.token_embedding(text) + tower.positional_embedding[:length]
        for block in list(tower.transformer.resblocks)[:-1]:
            x = block(x, attn_mask=mask)
        keys = tower.transformer.resblocks[-1].ln_1(x)
        return _last_block_on_pooled_row(tower, x, pooled_index(tower, text), keys, mask)


def pooled_index(tower: TextTransformer, text: torch.Tensor) -> torch.Tensor:
    """[N] position of the pooled token of each sequence, as open_clip's text_global_pool picks it."""
    if tower.pool_type == "eos":
        return (text == tower.eos_id).int().argmax(dim=-1)
    return text.argmax(dim=-1)


def _last_block_on_pooled_row(
    tower: TextTransformer, x: torch.Tensor, index: torch.Tensor, context: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """The last block on row `index` of x [N, S, W] only, then ln_final and the projection -> [N, H].

    `context` [N, K, W] is the block's key/value input (ln_1 of every row the pooled row may see) and `mask`
    [S, K] the causal mask of x's rows over it; the pooled row uses its own row of that mask.
    """
    last = tower.transformer.resblocks[-1]
    row = x[torch.arange(x.shape[0]), index].unsqueeze(1)
    row_mask = mask[index].unsqueeze(1).unsqueeze(1)  # [N, 1, 1, K]
    row = row + last.ls_1(last.attention(q_x=last.ln_1(row), k_x=context, v_x=context, attn_mask=row_mask))
    row = row + last.ls_2(last.mlp(last.ln_2(row)))
    pooled = tower.ln_final(row[:, 0])
    if isinstance(tower.text_projection, nn.Linear):
        return tower.text_projection(pooled)
    return pooled @ tower.text_projection


class PrefixCachedTower(nn.Module):
    """PooledRowTower for [B, 5, L] ids whose slot p starts with prefix_ids[p] (P tokens): only rows P.. run.

    The result equals the full tower's for such ids; for ids without the prefix it is meaningless, which is why
    the bundle records the prefix and the runtime checks its tokenizer against it at load.
    """

    def __init__(self, tower: TextTransformer, prefix_ids: torch.Tensor) -> None:
        super().__init__()
        if not pools_one_causal_row(tower):
            raise ValueError("PrefixCachedTower needs a causal tower pooled at one token, without pad mask or cls")
        self.tower = tower
        self.prefix_length = int(prefix_ids.shape[1])
        with torch.no_grad():
            x = tower.token_embedding(prefix_ids) + tower.positional_embedding[: self.prefix_length]
            mask = tower.attn_mask[: self.prefix_length, : self.prefix_length]
            key_inputs = []
            for block in tower.transformer.resblocks:
                key_inputs.append(block.ln_1(x))
                x = block(x, attn_mask=mask)
        self.register_buffer("prefix_keys", torch.stack(key_inputs), persistent=False)  # [blocks, 5, P, W]

    def forward(self, token_ids: torch.Tensor) -> torch.Tensor:
        """token ids [B, 5, L] -> pooled, projected features [B * 5, H]."""
        tower, prefix = self.tower, self.prefix_length
        batch, parts, length = token_ids.shape
        suffix = token_ids[:, :, prefix:].reshape(batch * parts, length - prefix)
        keys = self.prefix_keys.unsqueeze(1).expand(-1, batch, -1, -1, -1)
        keys = keys.reshape(keys.shape[0], batch * parts, prefix, keys.shape[-1])
        causal = tower.attn_mask[prefix:length, :length]  # suffix rows see the whole prefix and earlier rows
        x = tower.token_embedding(suffix) + tower.positional_embedding[prefix:length]
        blocks = list(tower.transformer.resblocks)
        for level, block in enumerate(blocks[:-1]):
            own = block.ln_1(x)
            context = torch.cat([keys[level], own], dim=1)
            x = x + block.ls_1(block.attention(q_x=own, k_x=context, v_x=context, attn_mask=causal))
            x = x + block.ls_2(block.mlp(block.ln_2(x)))
        context = torch.cat([keys[-1], blocks[-1].ln_1(x)], dim=1)
        return _last_block_on_pooled_row(tower, x, pooled_index(tower, suffix), context, causal)


class InferenceTextEncoder(nn.Module):
    """TextEncoder.forward for export: token_ids [B, 5, L] -> (d_T [B, D], hint_tokens [B, 5, H]).

    prefix_ids [5, P] (the tokens every hint of slot p starts with) enables the fixed-prefix shortcut.
    """

    def __init__(self, text: TextEncoder, prefix_ids: torch.Tensor | None = None) -> None:
        super().__init__()
        if text.paragraph:
            raise ValueError("only per-hint text encoders export")
        self.text = text
        row_pooled = pools_one_causal_row(text.tower)
        self.prefix: PrefixCachedTower | None = None
        if row_pooled and prefix_ids is not None and prefix_ids.shape[1] > 0:
            self.prefix = PrefixCachedTower(text.tower, prefix_ids)
        self.tower: nn.Module = PooledRowTower(text.tower) if row_pooled else text.tower

    def forward(self, token_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The five hints through the tower, concatenated, through the head MLP, L2-normalized."""
        batch, parts, length = token_ids.shape
        if self.prefix is not None:
            flat = self.prefix(token_ids)
        else:
            flat = self.tower(token_ids.reshape(batch * parts, length))
        features = flat.reshape(batch, parts, -1)
        d_t = functional.normalize(self.text.head(features.reshape(batch, -1)), dim=-1)
        return d_t, features
