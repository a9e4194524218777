"""The text encoder in the form that is exported: the same weights and the same result, less work per query.

Three exact shortcuts for a causal tower pooled at one token (our [EOS], or CLIP's argmax token):
- Pooled row: after the last block only the pooled row is read, so in the last block only that row's query,
  attention output and MLP are computed (every other block still needs all rows: they are the next block's
  keys and values).
- Fixed prefix: hint slot p always starts with the same P tokens ("the pose is north ..."): the template
  fixes them. In a causal tower those rows never see later tokens, so their keys and values in every block
  are constants, computed here once; the graph computes only the rows after the prefix.
- Projection tables: the first block's input is a token embedding plus a position embedding, so its LayerNorm
  splits into per-row statistics and two linear parts: ln_1(e_t + p_j) W^T equals
  ((e_t G W^T + p_j G W^T) - mean * (G W^T 1)) / std + (W b + bias), G the LayerNorm gain, b its bias. The
  first block's query/key/value projection of a row is then two gathers from [vocab, 3W] and [L, 3W] tables,
  not a matrix product.
Towers that pool otherwise, or attend both ways, run unchanged.
"""

from __future__ import annotations

import torch
from open_clip.transformer import Attention, ResidualAttentionBlock, TextTransformer
from torch import nn
from torch.nn import functional

from export.model.text import TextEncoder

_ROW_POOLS = ("eos", "argmax")


def _plain_attention(block: nn.Module) -> bool:
    """Whether the block is open_clip's pre-norm block with scaled dot-product attention of packed, biased
    projections (no cosine scaling, per-head scaling or inner norm): what `_attend` reproduces."""
    if not isinstance(block, ResidualAttentionBlock) or hasattr(block, "ln_1_kv"):
        return False
    attn = block.attn
    return (
        isinstance(attn, Attention)
        and attn.in_proj_weight is not None
        and attn.in_proj_bias is not None
        and attn.logit_scale is None
        and attn.head_scale is None
        and isinstance(attn.ln_inner, nn.Identity)
        and isinstance(block.ln_1, nn.LayerNorm)
        and block.ln_1.weight is not None
    )


def pools_one_causal_row(tower: TextTransformer) -> bool:
    """Whether the tower is causal, without pad mask or class token, pools a single row chosen by the ids, and
    its blocks are plain pre-norm attention blocks."""
    return (
        tower.pool_type in _ROW_POOLS
        and tower.attn_mask is not None
        and tower.cls_emb is None
        and not tower.use_pad_mask
        and tower.text_projection is not None
        and all(_plain_attention(block) for block in tower.transformer.resblocks)
    )


def _project(block: ResidualAttentionBlock, rows: torch.Tensor) -> torch.Tensor:
    """The block's packed query/key/value projection of its normalized input rows [..., 3W]."""
    return functional.linear(block.ln_1(rows), block.attn.in_proj_weight, block.attn.in_proj_bias)


def _attend(attn: Attention, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """open_clip Attention on projected q [N, Sq, W], k and v [N, Sk, W] with an additive mask -> [N, Sq, W]."""
    n, width = q.shape[0], q.shape[-1]
    heads, per_head = attn.num_heads, attn.head_dim
    q = attn.ln_q(q.reshape(n, -1, heads, per_head).transpose(1, 2))
    k = attn.ln_k(k.reshape(n, -1, heads, per_head).transpose(1, 2))
    v = v.reshape(n, -1, heads, per_head).transpose(1, 2)
    scores = (q * attn.scale) @ k.transpose(-1, -2) + mask
    x = torch.softmax(scores, dim=-1) @ v
    return attn.out_proj(x.transpose(1, 2).reshape(n, -1, width))


class ProjectionTables(nn.Module):
    """The first block's q/k/v projection of (token, position) rows by table lookups (see the module text)."""

    def __init__(self, tower: TextTransformer) -> None:
        super().__init__()
        block = tower.transformer.resblocks[0]
        ln, attn = block.ln_1, block.attn
        with torch.no_grad():
            scaled = attn.in_proj_weight * ln.weight  # W G: [3W, W]
            self.register_buffer("token_qkv", tower.token_embedding.weight @ scaled.t(), persistent=False)
            self.register_buffer("position_qkv", tower.positional_embedding @ scaled.t(), persistent=False)
            self.register_buffer("mean_qkv", scaled.sum(dim=1), persistent=False)
            self.register_buffer("bias_qkv", attn.in_proj_weight @ ln.bias + attn.in_proj_bias, persistent=False)
        self.eps = ln.eps

    def forward(self, ids: torch.Tensor, rows: torch.Tensor, start: int, stop: int) -> torch.Tensor:
        """q/k/v [N, S, 3W] of ids [N, S] at positions start..stop-1, `rows` their embedded input [N, S, W]."""
        mean = rows.mean(dim=-1, keepdim=True)
        inv_std = torch.rsqrt((rows - mean).square().mean(dim=-1, keepdim=True) + self.eps)
        raw = self.token_qkv[ids] + self.position_qkv[start:stop]
        return (raw - mean * self.mean_qkv) * inv_std + self.bias_qkv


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
        qkv = _project(tower.transformer.resblocks[-1], x)
        return _last_block_on_pooled_row(tower, x, pooled_index(tower, text), qkv, qkv[..., qkv.shape[-1] // 3 :], mask)


def pooled_index(tower: TextTransformer, text: torch.Tensor) -> torch.Tensor:
    """[N] position of the pooled token of each sequence, as open_clip's text_global_pool picks it."""
    if tower.pool_type == "eos":
        return (text == tower.eos_id).int().argmax(dim=-1)
    return text.argmax(dim=-1)


def _last_block_on_pooled_row(
    tower: TextTransformer,
    x: torch.Tensor,
    index: torch.Tensor,
    qkv: torch.Tensor,
    context_kv: torch.Tensor,
    mask: torch.Tensor,
) -> torch.Tensor:
    """The last block on row `index` of x [N, S, W] only, then ln_final and the projection -> [N, H].

    `qkv` [N, S, 3W] is the block's projection of x's rows, `context_kv` [N, K, 2W] the keys and values of every
    row the pooled row may see, and `mask` [S, K] the causal mask of x's rows over them.
    """
    last = tower.transformer.resblocks[-1]
    rows = torch.arange(x.shape[0])
    width = x.shape[-1]
    row = x[rows, index].unsqueeze(1)
    query = qkv[rows, index, :width].unsqueeze(1)
    keys, values = context_kv[..., :width], context_kv[..., width:]
    row_mask = mask[index].unsqueeze(1).unsqueeze(1)  # [N, 1, 1, K]
    row = row + last.ls_1(_attend(last.attn, query, keys, values, row_mask))
    row = row + last.ls_2(last.mlp(last.ln_2(row)))
    pooled = tower.ln_final(row[:, 0])
    if isinstance(tower.text_projection, nn.Linear):
        return tower.text_projection(pooled)
    return pooled @ tower.text_projection


class PrefixCachedTower(nn.Module):
    """PooledRowTower for [B, 5, L] ids whose slot p starts with prefix_ids[p] (P tokens): only rows P.. run,
    the first block's projections by ProjectionTables.

    The result equals the full tower's for such ids; for ids without the prefix it is meaningless, which is why
    the bundle records the prefix and the runtime checks its tokenizer against it at load.
    """

    def __init__(self, tower: TextTransformer, prefix_ids: torch.Tensor) -> None:
        super().__init__()
        if not pools_one_causal_row(tower):
            raise ValueError("PrefixCachedTower needs a causal tower pooled at one token, without pad mask or cls")
        self.tower = tower
        self.prefix_length = int(prefix_ids.shape[1])
        self.tables = ProjectionTables(tower)
        with torch.no_grad():
            x = tower.token_embedding(prefix_ids) + tower.positional_embedding[: self.prefix_length]
            mask = tower.attn_mask[: self.prefix_length, : self.prefix_length]
            context = []
            for block in tower.transformer.resblocks:
                context.append(_project(block, x)[..., x.shape[-1] :])
                x = block(x, attn_mask=mask)
        self.register_buffer("prefix_kv", torch.stack(context), persistent=False)  # [blocks, 5, P, 2W]

    def forward(self, token_ids: torch.Tensor) -> torch.Tensor:
        """token ids [B, 5, L] -> pooled, projected features [B * 5, H]."""
        tower, prefix = self.tower, self.prefix_length
        batch, parts, length = token_ids.shape
        suffix = token_ids[:, :, prefix:].reshape(batch * parts, length - prefix)
        prefix_kv = self.prefix_kv.unsqueeze(1).expand(-1, batch, -1, -1, -1)
        prefix_kv = prefix_kv.reshape(prefix_kv.shape[0], batch * parts, prefix, prefix_kv.shape[-1])
        causal = tower.attn_mask[prefix:length, :length]  # suffix rows see the whole prefix and earlier rows
        x = tower.token_embedding(suffix) + tower.positional_embedding[prefix:length]
        blocks = list(tower.transformer.resblocks)
        width = x.shape[-1]
        qkv = self.tables(suffix, x, prefix, length)
        for level, block in enumerate(blocks[:-1]):
            if level > 0:
                qkv = _project(block, x)
            context = torch.cat([prefix_kv[level], qkv[..., width:]], dim=1)
            attended = _attend(block.attn, qkv[..., :width], context[..., :width], context[..., width:], causal)
            x = x + block.ls_1(attended)
            x = x + block.ls_2(block.mlp(block.ln_2(x)))
        if len(blocks) > 1:
            qkv = _project(blocks[-1], x)
        context = torch.cat([prefix_kv[-1], qkv[..., width:]], dim=1)
        return _last_block_on_pooled_row(tower, x, pooled_index(tower, suffix), qkv, context, causal)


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
