"""Training samples drawn on the fly from city rasters: fresh positions, random tile offsets, hard negatives.

A sample is a position on a standable pixel of a city's train region (an element pixel by preference, as the
dataset builder places queries), its five hints from the real generator, and the tile window around a centre
= position - offset, offset uniform over the tile's central 25 m square on the pixel grid (centres on pixel
corners), so training sees every offset a 25 m-stride deployment grid produces.

A batch is built from groups of GROUP_SIZE samples sharing one city (cities in equal shares) and one symmetry:
an anchor drawn from the epoch's pool, a position NEAR_RANGE_M away from it (a tile near the positive), the pool
entry of the same city whose hint codes (classes seen per direction) look most like the anchor's (a look-alike
description), and a random pool entry. Every sample carries its position and tile centre in a frame of its own
city and symmetry, placed FRAME_SPACING_M apart from the others, so distances between samples of different
frames are huge: the loss's exclusion (a tile whose centre is within eta of another sample's position is no
negative for it) and the PE validity then need no extra bookkeeping.

With an `observed_share` P > 0, each sample is, with probability P, described by an observer instead of the full
listing (issue 25 item 4: the model sees what people say, not only the generator's exact listing): a kind drawn
uniformly from OBSERVER_FAMILY, then one of its maps/observer.py presets uniformly, draws a description from the
sample's visible classes (maps.observer.observe, the one observer), and the runtime's HintReader rewrites its
sentences as the runtime feeds the model (a sentence left out becomes its None sentence). P = 0 draws nothing
more, so every sample and every random draw stays as without the option.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from export.symmetry import SYMMETRIES, Symmetry
from export.tokenizer import HintTokenizer, special_ids
from export.tower_input import class_counts
from maps.dataset import Dataset
from maps.observer import observe, preset, sentences_of
from maps.queries import hints_for_positions, semantic_mask, standable_mask
from maps.templates import Listing, template_manifest
from maps.tiles import TILE_SIZE_M, crop
from maps.visibility import NUM_CLASSES, RADIUS_M, PackedRaster, PolarGrid, ordered_codes, polar_grid, seen_classes
from toloc_edge.errors import InputFileError
from toloc_edge.hints import HintReader

GROUP_SIZE = 4
NEAR_RANGE_M = (30.0, 60.0)
LOOKALIKE_MIN_DISTANCE_M = 60.0
LOOKALIKE_TOP = 3  # the look-alike is drawn among this many most similar pool entries
FRAME_SPACING_M = 1.0e4  # cities span a few km; float32 keeps 2 cm at 24 frames
_TRIES = 32
CODE_CHUNK = 256  # positions per seen_classes call (bounded memory)
# the observers an observed sample is described by: a kind drawn uniformly, then one of its presets uniformly
OBSERVER_FAMILY: tuple[tuple[str, ...], ...] = (
    ("drop",),
    ("casual",),
    ("mix",),
    ("omit-one",),
    tuple(f"nearest-{k}" for k in range(1, 6)),
)


@dataclass
class Batch:
    """One training batch: token ids, tower inputs, and per sample its position and tile centre (frame metres)."""

    token_ids: torch.Tensor  # [B, 5, L] int64
    tower_input: torch.Tensor  # [B, 52, S, S] float class shares
    positions_xy: torch.Tensor  # [B, 2]
    tile_centres_xy: torch.Tensor  # [B, 2]
    hints: list[list[str]]

    def exclusion(self, eta_m: float) -> torch.Tensor:
        """[B, B] bool: tile j is no negative for text i (j != i and j's centre within eta of i's position,
        or the two texts are identical)."""
        distance = torch.cdist(self.positions_xy.double(), self.tile_centres_xy.double())
        flat = self.token_ids.flatten(1)
        same_text = (flat[:, None, :] == flat[None, :, :]).all(dim=2)
        off_diagonal = ~torch.eye(len(flat), dtype=torch.bool)
        return ((distance <= eta_m) | same_text) & off_diagonal


class CitySource:
    """One city's raster, its train region (rows a position and its tile may use) and the generator state."""

    def __init__(self, name: str, dataset: Dataset, polar: PolarGrid, listing: Listing) -> None:
        self.name = name
        self.raster = dataset.raster
        self.grid = dataset.grid
        self.polar = polar
        self.listing = listing
        self.tile_size_px = dataset.tile_size_px
        self.packed = PackedRaster.from_raster(self.raster, self.grid, polar)
        self.preferred = semantic_mask(self.raster)
        self.standable = standable_mask(self.raster)
        self.reach_px = round(RADIUS_M * self.grid.px_per_m)
        self.south_limit_row = self._south_limit_row(dataset)
        self.preferred_count = int(self.preferred[: max(0, self.south_limit_row - self.reach_px)].sum())
        if self.preferred_count == 0:
            raise InputFileError(f"{dataset.root}: no train-region pixel a query may stand on (map too small?)")

    def _south_limit_row(self, dataset: Dataset) -> int:
        """First raster row no position's view or tile may reach: the train band's south edge (a position keeps
        RADIUS_M from it, so what it sees stays in the band), or no limit for a map without a val split."""
        train_ids = dataset.tile_ids("train")
        if len(train_ids) == 0 or len(dataset.tile_ids("val")) == 0:
            return self.grid.rows + self.reach_px
        band_y_m = float(dataset.tile_centres_xy[train_ids, 1].min()) - TILE_SIZE_M / 2.0
        return int(np.floor((self.grid.y_max_m - band_y_m) * self.grid.px_per_m))

    def _position_ok(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        inside = (rows >= 0) & (cols >= 0) & (rows < self.grid.rows) & (cols < self.grid.cols)
        inside &= rows + self.reach_px < self.south_limit_row
        ok = np.zeros(rows.shape, dtype=bool)
        ok[inside] = self.preferred[rows[inside], cols[inside]]
        return ok

    def draw_positions(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n pixels (row, col) of the train region holding an element, outside buildings, uniformly."""
        out: list[np.ndarray] = []
        have = 0
        while have < n:
            rows = rng.integers(0, self.south_limit_row - self.reach_px, 4 * n + 16)
            cols = rng.integers(0, self.grid.cols, 4 * n + 16)
            ok = self._position_ok(rows, cols)
            picked = np.stack([rows[ok], cols[ok]], axis=1)
            out.append(picked)
            have += len(picked)
        return np.concatenate(out)[:n]

    def draw_near(self, anchors_rc: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """For each anchor pixel, a valid pixel NEAR_RANGE_M away (a fresh random one where none is found)."""
        n = len(anchors_rc)
        radius_px = rng.uniform(*NEAR_RANGE_M, (n, _TRIES)) * self.grid.px_per_m
        angle = rng.uniform(0.0, 2.0 * np.pi, (n, _TRIES))
        rows = anchors_rc[:, :1] + np.round(radius_px * np.sin(angle)).astype(np.int64)
        cols = anchors_rc[:, 1:] + np.round(radius_px * np.cos(angle)).astype(np.int64)
        ok = self._position_ok(rows, cols)
        first = np.argmax(ok, axis=1)
        out = np.stack([rows[np.arange(n), first], cols[np.arange(n), first]], axis=1)
        missing = ~ok.any(axis=1)
        if missing.any():
            out[missing] = self.draw_positions(int(missing.sum()), rng)
        return out

    def tile_corners(self, positions_rc: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Tile centres (pixel corner row, col) with the position in the central square, tile inside the region."""
        half_square_px = round(TILE_SIZE_M / 4.0 * self.grid.px_per_m)
        half_tile_px = self.tile_size_px // 2
        n = len(positions_rc)
        shift = rng.integers(-half_square_px + 1, half_square_px + 1, (n, _TRIES, 2))
        corners = positions_rc[:, None, :] + shift
        ok = corners[..., 0] + half_tile_px <= self.south_limit_row
        first = np.argmax(ok, axis=1)
        picked = corners[np.arange(n), first]
        # no try fits (position at the band's edge): the northmost corner that keeps the position in the square
        fallback = ~ok.any(axis=1)
        picked[fallback, 0] = positions_rc[fallback, 0] - half_square_px + 1
        return picked

    def xy_of_pixels(self, rc: np.ndarray) -> np.ndarray:
        """Pixel centres in metres."""
        return self.grid.pixel_centre_xy(rc)

    def xy_of_corners(self, rc: np.ndarray) -> np.ndarray:
        """Pixel corners (north-west of pixel rc) in metres."""
        x = self.grid.x_min_m + rc[:, 1] / self.grid.px_per_m
        y = self.grid.y_max_m - rc[:, 0] / self.grid.px_per_m
        return np.stack([x, y], axis=1)

    def codes(self, positions_rc: np.ndarray) -> np.ndarray:
        """Classes seen per direction, [n, 5 * 49] float32 (the look-alike measure)."""
        xy = self.xy_of_pixels(positions_rc)
        chunks = [
            seen_classes(self.packed, xy[i : i + CODE_CHUNK], self.polar)[0] for i in range(0, len(xy), CODE_CHUNK)
        ]
        return np.concatenate(chunks).reshape(len(positions_rc), -1).astype(np.float32)

    def visible_codes(self, positions_rc: np.ndarray) -> np.ndarray:
        """What each position sees, uint8 [n, 5, 49]: class index + 1 nearest first, every class (the codes
        maps.oracle.describe_positions writes for maps.observer)."""
        xy = self.xy_of_pixels(positions_rc)
        chunks = [
            ordered_codes(*seen_classes(self.packed, xy[i : i + CODE_CHUNK], self.polar), NUM_CLASSES)
            for i in range(0, len(xy), CODE_CHUNK)
        ]
        return np.concatenate(chunks) if chunks else np.zeros((0, 5, NUM_CLASSES), dtype=np.uint8)

    def hints(self, positions_rc: np.ndarray) -> list[list[str]]:
        """The generator's five sentences per position."""
        return hints_for_positions(self.packed, self.xy_of_pixels(positions_rc), self.polar, self.listing)

    def window(self, corner_rc: np.ndarray) -> np.ndarray:
        """The tile's raster window, uint8 [3, 200, 200]."""
        centre = self.xy_of_corners(corner_rc[None])[0]
        return crop(self.raster, self.grid, (float(centre[0]), float(centre[1])), self.tile_size_px)


@dataclass
class Pool:
    """One epoch's anchors: per city their pixels and normalized hint codes."""

    positions_rc: list[np.ndarray]
    codes: list[np.ndarray]


class Sampler:
    """Draws batches from several cities, each city an equal share of the groups."""

    def __init__(
        self,
        cities: Sequence[CitySource],
        tokenizer: HintTokenizer,
        pool_px: int,
        seed: int,
        hard_negatives: bool = True,
        symmetries: Sequence[Symmetry] = SYMMETRIES,
        observed_share: float = 0.0,
    ) -> None:
        self.cities = list(cities)
        self.tokenizer = tokenizer
        self.pool_px = pool_px
        self.rng = np.random.default_rng(seed)
        self.hard_negatives = hard_negatives
        self.symmetries = tuple(symmetries)
        # equal shares: by area, the two suburban extracts would leave dense Helsinki under a tenth of the samples
        self.city_share = np.full(len(self.cities), 1.0 / len(self.cities))
        self.pool: Pool | None = None
        self.pad_id = special_ids(tokenizer.json)[1]
        self.hints_at_context_limit = 0  # hints filling all L tokens (the context length has no room left)
        self.observed_share = observed_share
        self.observed_samples = 0  # samples described by an observer rather than the full listing
        self.reader = HintReader(template_manifest(self.cities[0].listing)) if self.cities else None

    def refresh_pool(self, size: int) -> None:
        """Draw this epoch's anchors and their hint codes."""
        counts = self.rng.multinomial(size, self.city_share)
        positions, codes = [], []
        for city, n in zip(self.cities, counts, strict=True):
            rc = city.draw_positions(max(int(n), GROUP_SIZE), self.rng)
            code = city.codes(rc)
            code /= np.linalg.norm(code, axis=1, keepdims=True).clip(min=1.0)
            positions.append(rc)
            codes.append(code)
        self.pool = Pool(positions, codes)

    def _lookalike(self, city: int, anchor: int) -> np.ndarray:
        assert self.pool is not None
        rc, codes = self.pool.positions_rc[city], self.pool.codes[city]
        similarity = codes @ codes[anchor]
        far = np.hypot(*(rc - rc[anchor]).T) / self.cities[city].grid.px_per_m > LOOKALIKE_MIN_DISTANCE_M
        similarity[~far] = -1.0
        top = np.argsort(-similarity)[:LOOKALIKE_TOP]
        return rc[int(self.rng.choice(top))]

    def _group(self, city_index: int) -> np.ndarray:
        """GROUP_SIZE pixels of one city: anchor, near, look-alike, random (all random without hard negatives)."""
        assert self.pool is not None
        city = self.cities[city_index]
        rc = self.pool.positions_rc[city_index]
        picks = self.rng.integers(len(rc), size=GROUP_SIZE)
        members = rc[picks].copy()
        if self.hard_negatives:
            members[1] = city.draw_near(members[:1], self.rng)[0]
            members[2] = self._lookalike(city_index, int(picks[0]))
        return members

    def _observe(self, city: CitySource, positions_rc: np.ndarray, hints: list[list[str]]) -> None:
        """Replace, with probability observed_share each, a position's full listing by an observer's description,
        read by the runtime's HintReader (its canonical sentences: a direction not said is its None sentence)."""
        assert self.reader is not None
        chosen = np.flatnonzero(self.rng.random(len(positions_rc)) < self.observed_share)
        if len(chosen) == 0:
            return
        for i, visible in zip(chosen, city.visible_codes(positions_rc[chosen]), strict=True):
            kind = OBSERVER_FAMILY[int(self.rng.integers(len(OBSERVER_FAMILY)))]
            params = preset(kind[int(self.rng.integers(len(kind)))])
            said = [s for s in sentences_of(observe(params, visible, self.rng)) if s]
            hints[i] = list(self.reader.read(" ".join(said)).sentences)
        self.observed_samples += len(chosen)

    def batch(self, batch_size: int) -> Batch:
        """A fresh batch of batch_size (a multiple of GROUP_SIZE) samples."""
        if self.pool is None:
            raise RuntimeError("refresh_pool() before batch()")
        groups = batch_size // GROUP_SIZE
        city_of_group = self.rng.choice(len(self.cities), size=groups, p=self.city_share)
        sym_of_group = self.rng.integers(len(self.symmetries), size=groups)
        members = [self._group(int(c)) for c in city_of_group]
        hints_of_group: list[list[list[str]]] = [[] for _ in range(groups)]
        for c, city in enumerate(self.cities):
            mine = np.flatnonzero(city_of_group == c)
            if len(mine):
                rc = np.concatenate([members[g] for g in mine])
                said = city.hints(rc)
                if self.observed_share > 0:
                    self._observe(city, rc, said)
                for i, g in enumerate(mine):
                    hints_of_group[g] = said[i * GROUP_SIZE : (i + 1) * GROUP_SIZE]
        hints: list[list[str]] = []
        inputs, positions, centres = [], [], []
        for g in range(groups):
            city = self.cities[city_of_group[g]]
            symmetry = self.symmetries[sym_of_group[g]]
            corners = city.tile_corners(members[g], self.rng)
            frame = np.array([FRAME_SPACING_M * (city_of_group[g] * len(SYMMETRIES) + symmetry.index), 0.0])
            positions.append(symmetry.offsets(city.xy_of_pixels(members[g])) + frame)
            centres.append(symmetry.offsets(city.xy_of_corners(corners)) + frame)
            hints.extend(symmetry.hints(five) for five in hints_of_group[g])
            for corner in corners:
                inputs.append(class_counts(symmetry.raster(city.window(corner)), self.pool_px))
        token_ids = torch.from_numpy(self.tokenizer.encode(hints))
        self.hints_at_context_limit += int((token_ids[..., -1] != self.pad_id).sum())
        tower = torch.from_numpy(np.stack(inputs)).float() / float(self.pool_px**2)
        return Batch(
            token_ids,
            tower,
            torch.from_numpy(np.concatenate(positions)).float(),
            torch.from_numpy(np.concatenate(centres)).float(),
            hints,
        )


def city_sources(datasets: Sequence[tuple[str, Dataset]], listing: Listing) -> list[CitySource]:
    """A CitySource per (name, dataset), sharing one polar grid."""
    polar = polar_grid(datasets[0][1].grid.px_per_m)
    return [CitySource(name, ds, polar, listing) for name, ds in datasets]
