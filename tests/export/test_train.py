"""Training: losses, the validity mask on the top-1 tile, a step that learns, checkpoints and resume (1 thread)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from export.checkpoint import build_model, load_model, read_checkpoint
from export.configs import TINY
from export.tokenizer import HintTokenizer, train_wordlevel
from export.train import TrainOptions, lr_factor, pe_loss, pr_loss, train
from export.train_data import TileInputs, load_queries
from tests.export.synthetic import SyntheticDataset

torch.set_num_threads(1)


def test_pr_loss_is_symmetric_infonce_and_ignores_same_tile_negatives() -> None:
    logits = torch.tensor([[2.0, 0.0, 1.0], [0.5, 3.0, 0.0], [1.0, 0.0, 2.5]])
    tiles = torch.tensor([0, 1, 2])
    target = torch.arange(3)
    expected = torch.nn.functional.cross_entropy(logits, target) + torch.nn.functional.cross_entropy(logits.T, target)
    assert torch.isclose(pr_loss(logits, tiles), expected)
    # queries 0 and 2 share a tile: each drops the other from its negatives, row-wise and column-wise alike
    shared = pr_loss(logits, torch.tensor([7, 1, 7]))
    rows = [([2.0, 0.0], 0), ([0.5, 3.0, 0.0], 1), ([0.0, 2.5], 1)]  # logits[i] less the other query of its tile
    cols = [([2.0, 0.5], 0), ([0.0, 3.0, 0.0], 1), ([0.0, 2.5], 1)]  # logits[:, j] likewise
    want = sum(-torch.log_softmax(torch.tensor(v), 0)[t] for v, t in rows) / 3
    want = want + sum(-torch.log_softmax(torch.tensor(v), 0)[t] for v, t in cols) / 3
    assert torch.isclose(shared, want)


class _FixedOffset(torch.nn.Module):
    """Stands in for the model in pe_loss: the offset is a learnable constant."""

    def __init__(self) -> None:
        super().__init__()
        self.offset = torch.nn.Parameter(torch.tensor([1.0, -2.0]))

    def toa(self, d_t: torch.Tensor, hint_tokens: torch.Tensor, f_o: torch.Tensor) -> torch.Tensor:
        return self.offset.expand(len(d_t), 2) + 0.0 * f_o.sum(dim=(1, 2), keepdim=False)[:, None]


def test_pe_loss_uses_the_top1_tile_and_masks_queries_whose_top1_is_far() -> None:
    model = _FixedOffset()
    centres = torch.tensor([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]])
    positions = torch.tensor([[3.0, 4.0], [101.0, 0.0], [0.0, 90.0]])
    # query 0 retrieves tile 0 (L1 distance 7 < 25: valid), query 1 retrieves tile 0 (L1 102: masked),
    # query 2 retrieves tile 2 (L1 10: valid)
    logits = torch.tensor([[5.0, 0.0, 0.0], [5.0, 1.0, 0.0], [0.0, 0.0, 5.0]])
    f_o = torch.zeros(3, 4, 2)
    loss, valid = pe_loss(model, torch.zeros(3, 8), torch.zeros(3, 5, 8), f_o, logits, centres, positions, 25.0)
    # predicted = centre_top1 + (1, -2): query 0 -> (1, -2), error |1-3| + |-2-4| = 8; query 2 -> (1, 98): 1 + 8 = 9
    assert loss.item() == pytest.approx((8.0 + 9.0) / 2)
    assert valid.item() == pytest.approx(2 / 3)


def test_learning_rate_warms_up_then_decays_to_five_percent() -> None:
    assert lr_factor(0, 100, 10) == pytest.approx(0.1)
    assert lr_factor(9, 100, 10) == pytest.approx(1.0)
    assert lr_factor(10, 100, 10) == pytest.approx(1.0)
    assert lr_factor(100, 100, 10) == pytest.approx(0.05)


def _fixed_batch() -> tuple:
    torch.manual_seed(0)
    ds = SyntheticDataset(n_side=4)
    corpus = [h for q in ds.queries("train") for h in q.hints]
    tok_json = train_wordlevel(corpus, TINY.context_length)
    model = build_model(TINY, tok_json)
    queries = load_queries(ds, "train", HintTokenizer(tok_json))
    tiles = TileInputs(ds, queries.tile_ids, TINY)
    idx = np.arange(8)
    batch = (
        queries.token_ids[idx],
        tiles.batch(tiles.rows(queries.tile_ids[idx])),
        torch.from_numpy(queries.tile_ids[idx]),
        torch.from_numpy(queries.tile_centres_xy[idx]).float(),
        torch.from_numpy(queries.positions_xy[idx]).float(),
    )
    return model, batch


@pytest.mark.parametrize("stage", ["pr", "pe"])
def test_training_step_lowers_loss_on_fixed_batch(stage: str) -> None:
    model, (ids, x, tile_ids, centres, positions) = _fixed_batch()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)

    def loss_now() -> torch.Tensor:
        d_t, hints = model.text(ids, dedup=True)
        f_o = model.map.encode_input(x)
        logits = model.similarity_logits(d_t, model.pooling(f_o))
        if stage == "pr":
            return pr_loss(logits, tile_ids)
        # the own tile as top-1, so the PE target stays fixed while the head learns
        own = torch.eye(len(ids)) * 100.0
        return pe_loss(model, d_t, hints, f_o, own, centres, positions, 25.0)[0]

    before = loss_now().item()
    for _ in range(20):
        optimizer.zero_grad()
        loss_now().backward()
        optimizer.step()
    assert loss_now().item() < 0.8 * before


def test_text_dedup_gives_the_same_features_as_the_plain_path() -> None:
    tok_json = train_wordlevel(["the pose is north of road .", "the pose is on top of tree ."], TINY.context_length)
    model = build_model(TINY, tok_json).eval()
    ids = torch.from_numpy(HintTokenizer(tok_json).encode([["The pose is north of road."] * 3 + ["x"] * 2] * 2))
    with torch.no_grad():
        plain, plain_hints = model.text(ids)
        deduped, deduped_hints = model.text(ids, dedup=True)
    assert torch.allclose(plain, deduped, atol=1e-6) and torch.allclose(plain_hints, deduped_hints, atol=1e-6)


def test_train_writes_a_weights_only_checkpoint_and_resume_continues(tmp_path: Path) -> None:
    ds = SyntheticDataset(n_side=4)
    records: list[dict] = []
    options = TrainOptions(
        data_dir=tmp_path,
        out_dir=tmp_path / "run",
        epochs_pr=1,
        epochs_joint=1,
        batch_size=4,
        steps_per_epoch=2,
        val_queries=8,
        threads=1,
        warmup_steps=1,
    )
    path = train(options, records.append, dataset=ds)
    payload = read_checkpoint(path)
    assert payload["epoch_done"] == 2 and [r["stage"] for r in records] == ["pr", "joint"]
    assert (tmp_path / "run" / "pr_end.pt").is_file()
    model, tokenizer, _ = load_model(path)
    assert model.cfg == TINY and tokenizer.encode([ds.queries("val")[0].hints]).shape == (1, 5, 16)
    options.epochs_joint = 2
    options.resume = True
    train(options, records.append, dataset=ds)
    assert [r["epoch"] for r in records] == [1, 2, 3]
    assert read_checkpoint(path)["epoch_done"] == 3
