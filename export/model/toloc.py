"""TOLocModel: the three graph methods (encode_text, encode_map, toa) and the PR similarity."""

from __future__ import annotations

import torch
from torch import nn

from export.configs import ModelConfig
from export.model.map_encoder import MapEncoder
from export.model.pe_heads import MLPHead, TOAHead, zero_offset
from export.model.pooling import MapPooling
from export.model.text import TextEncoder


class TOLocModel(nn.Module):
    """Dual text-map encoder with direction-aware pooling and a PE head chosen by cfg.pe_head.

    Temperature: tau is learnable, as CLIP's logit scale (init 1/0.07, clamped to at most 100).
    The three methods are deterministic and free of data-dependent Python control flow (ONNX export).
    """

    def __init__(self, cfg: ModelConfig, vocab_size: int, pad_id: int, eos_id: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.text = TextEncoder(cfg, vocab_size, pad_id, eos_id)
        self.map = MapEncoder(cfg)
        self.pooling = MapPooling(cfg)
        self.logit_scale = nn.Parameter(torch.tensor(1.0 / 0.07).log())
        self.toa_head = TOAHead(cfg) if cfg.pe_head == "toa" else None
        self.mlp_head = MLPHead(cfg) if cfg.pe_head == "mlp" else None

    def encode_text(self, token_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """token_ids int64 [B, 5, L] (or [B, 1, L_p] for paragraph fusion) -> (d_T [B, D], hint_tokens [B, 5, H])."""
        return self.text(token_ids)

    def encode_map(self, tiles_uint8: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """tiles uint8 [B, 3, 200, 200] -> (d_O [B, D] L2-normalized, F_O [B, Q*Q, C])."""
        f_o = self.map(tiles_uint8)
        return self.pooling(f_o), f_o

    def toa(self, d_t: torch.Tensor, hint_tokens: torch.Tensor, f_o: torch.Tensor) -> torch.Tensor:
        """(d_T, hint_tokens, F_O of the retrieved tile) -> offset_m [B, 2] (dx east, dy north) from its centre."""
        return self.pe_decode(d_t, hint_tokens, self.pe_memory(f_o))

    def pe_memory(self, f_o: torch.Tensor) -> torch.Tensor:
        """The PE head's per-tile input [B, M, C], computed once per tile at export: the TOA map tokens after
        self-attention, or d_O as one token for the MLP and PR-only heads."""
        if self.toa_head is not None:
            return self.toa_head.memory(f_o)
        return self.pooling(f_o).unsqueeze(1)

    def pe_decode(self, d_t: torch.Tensor, hint_tokens: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        """(d_T, hint_tokens, pe_memory of the retrieved tile) -> offset_m [B, 2]: the per-query part of the head."""
        if self.toa_head is not None:
            return self.toa_head.decode(d_t, hint_tokens, memory)
        if self.mlp_head is not None:
            return self.mlp_head(d_t, memory[:, 0])
        return zero_offset(d_t)

    def similarity_logits(self, d_t: torch.Tensor, d_o: torch.Tensor) -> torch.Tensor:
        """[B_text, B_map] cosine similarities divided by tau."""
        return self.logit_scale.exp().clamp(max=100.0) * d_t @ d_o.T
