"""The TOA decode in the form that is exported: the same weights and the same result, less work per query.

The map tokens (100 queries) attend to six text tokens, so the text side is folded into the weights once per
query: per head h, the scores (LN(m) Wq_h^T + bq_h) K_h^T / sqrt(d) equal LN(m) (K_h Wq_h)^T / sqrt(d) plus
K_h bq_h / sqrt(d), and the output projection of the heads, sum_h P_h V_h Wo_h^T, is P times the stacked
V_h Wo_h^T. The map tokens then meet two matmuls with 6 x heads columns instead of the query projection, the
per-head products and the output projection, in a graph of fewer nodes (every reshape static but the batch).
"""

from __future__ import annotations

import torch
from torch import nn

from export.model.pe_heads import TOAHead


class FoldedToaDecode(nn.Module):
    """TOAHead.decode with the text folded into the cross-attention weights: (d_T, hint_tokens, memory) ->
    offset_m [B, 2]."""

    def __init__(self, head: TOAHead) -> None:
        super().__init__()
        attn = head.cross_attn.attn
        if not attn._qkv_same_embed_dim or attn.in_proj_bias is None or attn.dropout:
            raise ValueError("FoldedToaDecode needs one packed, biased input projection and no dropout")
        self.head = head

    def forward(self, d_t: torch.Tensor, hint_tokens: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        head, block = self.head, self.head.cross_attn
        attn = block.attn
        width, heads = attn.embed_dim, attn.num_heads
        per_head = width // heads
        text = block.norm_kv(head.text_tokens(d_t, hint_tokens))  # [B, T, W]
        slots = text.shape[1]
        w_q, w_k, w_v = attn.in_proj_weight.chunk(3)
        b_q, b_k, b_v = attn.in_proj_bias.chunk(3)
        k = (text @ w_k.t() + b_k).reshape(-1, slots, heads, per_head).transpose(1, 2)  # [B, H, T, d]
        v = (text @ w_v.t() + b_v).reshape(-1, slots, heads, per_head).transpose(1, 2)
        scale = per_head**-0.5
        keys = (k @ (w_q.reshape(heads, per_head, width) * scale)).reshape(-1, heads * slots, width)
        key_bias = (k @ (b_q.reshape(heads, per_head, 1) * scale)).reshape(-1, 1, heads * slots)
        w_o = attn.out_proj.weight.reshape(width, heads, per_head).permute(1, 2, 0)  # [H, d, W]: Wo_h^T
        values = (v @ w_o).reshape(-1, heads * slots, width)
        scores = block.norm_q(memory) @ keys.transpose(1, 2) + key_bias  # [B, M, H * T]
        patches = memory.shape[1]
        weights = torch.softmax(scores.reshape(-1, patches, heads, slots), dim=-1).reshape(-1, patches, heads * slots)
        x = memory + weights @ values + attn.out_proj.bias
        x = x + block.ff(block.norm_ff(x))
        return head.offset(x)
