"""The generator's training samples on a real Helsinki crop: where they stand, their tiles, hints and negatives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from tokenizers import Tokenizer
from torch.nn import functional

from export.symmetry import IDENTITY
from export.tokenizer import HintTokenizer
from export.tower_input import class_counts
from export.train_generator import pr_loss_excluding, stage_lr_factor, token_counts, vocabulary_tokenizer
from export.train_sampler import (
    FRAME_SPACING_M,
    GROUP_SIZE,
    LOOKALIKE_MIN_DISTANCE_M,
    NEAR_RANGE_M,
    Sampler,
    city_sources,
)
from maps.build import BuildOptions, build_dataset
from maps.dataset import Dataset, load_dataset
from maps.directions import DIRECTIONS
from maps.queries import hints_for_positions
from maps.taxonomy import ALL_CLASSES, BUILDING_VALUE
from maps.templates import Listing, sentence, template_manifest
from maps.tiles import crop
from toloc_edge.hints import HintReader

CROP = Path(__file__).resolve().parents[1] / "data" / "helsinki_crop.osm.pbf"


@pytest.fixture(scope="module")
def crop_dataset(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    out = tmp_path_factory.mktemp("crop") / "ds"
    build_dataset(CROP, out, BuildOptions(stride_m=20.0, seed=0))
    return load_dataset(out)


def _sampler(ds: Dataset, **kwargs: object) -> Sampler:
    cities = city_sources([("crop", ds)], Listing.parse("all"))
    sampler = Sampler(cities, HintTokenizer(vocabulary_tokenizer(64)), 4, seed=1, **kwargs)  # type: ignore[arg-type]
    sampler.refresh_pool(512)
    return sampler


def test_identity_samples_stand_outside_buildings_in_the_train_band_with_the_generators_hints(
    crop_dataset: Dataset,
) -> None:
    sampler = _sampler(crop_dataset, symmetries=(IDENTITY,))
    city = sampler.cities[0]
    batch = sampler.batch(64)
    positions = batch.positions_xy.double().numpy()
    centres = batch.tile_centres_xy.double().numpy()
    rc = crop_dataset.grid.xy_to_pixel(positions)
    raster = crop_dataset.raster
    assert (raster[0, rc[:, 0], rc[:, 1]] != BUILDING_VALUE).all()
    assert raster[:, rc[:, 0], rc[:, 1]].any(axis=0).all()  # an element under every position
    val_top_m = crop_dataset.tile_centres_xy[crop_dataset.tile_ids("train"), 1].min() - 25.0
    assert (positions[:, 1] - 25.0 >= val_top_m).all() and (centres[:, 1] - 25.0 >= val_top_m - 1e-6).all()
    assert np.abs(positions - centres).max() <= 12.5  # inside the tile's central 25 m square
    corner = (centres - [crop_dataset.grid.x_min_m, crop_dataset.grid.y_max_m]) * crop_dataset.grid.px_per_m
    assert np.allclose(corner, np.round(corner), atol=1e-3)  # centres on pixel corners
    assert batch.hints == hints_for_positions(city.packed, positions, city.polar, Listing.parse("all"))
    expected = np.stack([class_counts(crop(raster, crop_dataset.grid, tuple(c), 200), 4) for c in centres])
    assert torch.equal(batch.tower_input, torch.from_numpy(expected).float() / 16.0)


def test_offsets_cover_the_central_square(crop_dataset: Dataset) -> None:
    sampler = _sampler(crop_dataset)
    offsets = np.concatenate(
        [(b.positions_xy - b.tile_centres_xy).numpy() for b in (sampler.batch(64) for _ in range(8))]
    )
    assert offsets.min(axis=0).max() < -11.0 and offsets.max(axis=0).min() > 11.0


def test_groups_hold_a_near_tile_and_a_far_look_alike_in_one_frame(crop_dataset: Dataset) -> None:
    sampler = _sampler(crop_dataset)
    batch = sampler.batch(64)
    positions = batch.positions_xy.double().numpy().reshape(-1, GROUP_SIZE, 2)
    frames = np.floor(positions[..., 0] / FRAME_SPACING_M + 0.5)
    assert (frames == frames[:, :1]).all()  # one city and symmetry per group
    near = np.hypot(*(positions[:, 1] - positions[:, 0]).T)
    alike = np.hypot(*(positions[:, 2] - positions[:, 0]).T)
    assert (near >= NEAR_RANGE_M[0] - 0.5).mean() > 0.9 and (near <= NEAR_RANGE_M[1] + 0.5).mean() > 0.9
    assert (alike > LOOKALIKE_MIN_DISTANCE_M).all()


def test_observed_samples_say_less_than_the_full_listing_in_words_the_runtime_reads(crop_dataset: Dataset) -> None:
    full = _sampler(crop_dataset, symmetries=(IDENTITY,))
    default = full.batch(64)
    assert _sampler(crop_dataset, symmetries=(IDENTITY,), observed_share=0.0).batch(64).hints == default.hints
    observed = _sampler(crop_dataset, symmetries=(IDENTITY,), observed_share=1.0)
    batch = observed.batch(64)
    assert torch.equal(batch.positions_xy, default.positions_xy)  # the same places, described otherwise
    city = full.cities[0]
    listing = hints_for_positions(city.packed, batch.positions_xy.double().numpy(), city.polar, Listing.parse("all"))
    assert default.hints == listing
    assert observed.observed_samples == 64
    assert sum(h != f for h, f in zip(batch.hints, listing, strict=True)) > 32
    reader = HintReader(template_manifest(Listing.parse("all")))
    assert all(list(reader.read(" ".join(five)).sentences) == five for five in batch.hints)
    said_none = [
        " ".join(h).count("None") > " ".join(f).count("None") for h, f in zip(batch.hints, listing, strict=True)
    ]
    assert any(said_none)  # a sentence left out reads as its None sentence
    again = _sampler(crop_dataset, symmetries=(IDENTITY,), observed_share=1.0).batch(64)
    assert again.hints == batch.hints  # seeded


def test_exclusion_marks_tiles_that_also_answer_a_query_and_identical_texts(crop_dataset: Dataset) -> None:
    batch = _sampler(crop_dataset).batch(32)
    exclude = batch.exclusion(25.0)
    distance = torch.cdist(batch.positions_xy.double(), batch.tile_centres_xy.double())
    assert not exclude.diagonal().any()
    close = (distance <= 25.0) & ~torch.eye(32, dtype=torch.bool)
    assert (exclude[close]).all()
    flat = batch.token_ids.flatten(1)
    for i, j in zip(*torch.nonzero(exclude & ~close).T.tolist(), strict=True):
        assert torch.equal(flat[i], flat[j])


def test_excluded_pairs_neither_push_nor_count_and_no_exclusion_is_plain_infonce() -> None:
    logits = torch.tensor([[2.0, 0.0, 1.0], [0.5, 3.0, 0.0], [1.0, 0.0, 2.5]])
    none = torch.zeros(3, 3, dtype=torch.bool)
    target = torch.arange(3)
    plain = functional.cross_entropy(logits, target) + functional.cross_entropy(logits.T, target)
    assert torch.isclose(pr_loss_excluding(logits, none), plain)
    exclude = none.clone()
    exclude[0, 2] = True  # tile 2 also answers text 0
    moved = logits.clone()
    moved[0, 2] = 50.0
    assert torch.isclose(pr_loss_excluding(logits, exclude), pr_loss_excluding(moved, exclude))
    assert pr_loss_excluding(logits, exclude) < plain


def test_each_stage_warms_up_then_decays_to_five_percent() -> None:
    assert stage_lr_factor(0.0, 0, 10) == pytest.approx(0.1)
    assert stage_lr_factor(0.0, 9, 10) == pytest.approx(1.0)
    assert stage_lr_factor(0.5, 500, 10) == pytest.approx(0.525)
    assert stage_lr_factor(1.0, 900, 10) == pytest.approx(0.05)
    assert stage_lr_factor(1.7, 900, 10) == pytest.approx(0.05)


def test_the_vocabulary_covers_every_class_and_template_word_without_unknowns() -> None:
    tokenizer = Tokenizer.from_str(vocabulary_tokenizer(128))
    sentences = [sentence(d, list(ALL_CLASSES)) for d in DIRECTIONS]
    unk = tokenizer.token_to_id("[UNK]")
    assert all(unk not in e.ids for e in tokenizer.encode_batch(sentences))
    counts = token_counts(vocabulary_tokenizer(16), sentences)
    assert counts.min() > 100  # counted without truncation
