"""The search path of a query: the bundle's description grid as an index, the place search over it with the
learned prior between equally good places, and the calibrated confidence of its answer.

It owns its state (the index, the class codes, the confidence fit, the prior temperature, the nearest-tile lookup
over the database rows); the learned descriptors it needs for the prior come through a callable, so this module
never imports the learned path or the façade.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from toloc_edge.bundle.reader import Bundle
from toloc_edge.bundle.schema import USABLE_CONFIDENCE_FEATURES
from toloc_edge.errors import BundleError
from toloc_edge.grid_payload import GRID_BLOB, index_of_grid
from toloc_edge.hints import HintReader, Hints
from toloc_edge.likelihood import ObserverLikelihood, Statement
from toloc_edge.likelihood_search import DescriptionScorer, StatementTerms, search_likelihood
from toloc_edge.observer import default_search_styles, styles_from_manifest
from toloc_edge.place_search import (
    PRIOR_OFF_TEMPERATURE,
    PRIOR_TEMPERATURE,
    DescriptionIndex,
    NearestTile,
    SearchResult,
)

if TYPE_CHECKING:
    from toloc_edge.retrieval import Descriptors

# a text naming fewer classes than this in all (one or two a direction) is a terse one (chosen on Helsinki select
# by two-fold cross-validation of the fit's ECE, 4-16 tried: tools/terse_threshold_cv.py)
TERSE_NAMED_CLASSES = 8


class SearchPath:
    """The place search of one bundle; thread-safe once built (the index is created under a lock).

    `centres_xy_m` [Z, 2]: the database rows' tile centres; `tile_descriptors`: d_O [Z, D] of those rows (read
    only when a prior is asked for).
    """

    def __init__(
        self,
        bundle: Bundle,
        reader: HintReader,
        centres_xy_m: np.ndarray,
        tile_descriptors: Callable[[], Descriptors],
    ) -> None:
        self.bundle = bundle
        manifest = bundle.manifest
        self._tile_descriptors = tile_descriptors
        self._index: DescriptionIndex | None = None
        self._scorer: DescriptionScorer | None = None
        self._index_lock = threading.Lock()
        self._reader = reader
        try:  # checked by the bundle contract on open; bundles written before the observer model get the default
            self.styles = styles_from_manifest(manifest["observer"]) if "observer" in manifest else []
        except (TypeError, ValueError) as exc:
            raise BundleError(f"bundle observer entry is not usable: {exc}") from None
        self.styles = self.styles or default_search_styles()
        # whether the bundle carries the description grid that the place search needs
        self.can_search = GRID_BLOB in bundle.names() and "description_grid" in manifest
        self._class_index = {name: i for i, name in enumerate(reader.class_names)}
        self.centres_xy_m = centres_xy_m
        self.nearest_tile = NearestTile(centres_xy_m)
        self._confidence = manifest.get("confidence")  # checked by the bundle contract on open
        fitted = self._confidence.get("prior_temperature") if isinstance(self._confidence, dict) else None
        usable = [list(names) for names in USABLE_CONFIDENCE_FEATURES]
        if isinstance(self._confidence, dict) and self._confidence.get("features") not in usable:
            self._confidence = None  # a fit of an earlier search's features: this search has no fitted confidence
        self.prior_temperature = float(fitted) if fitted is not None else PRIOR_TEMPERATURE

    def restrict(self, centres_xy_m: np.ndarray) -> None:
        """Place answers on these database rows only (the learned path's restricted database); not thread-safe."""
        self.centres_xy_m = centres_xy_m
        self.nearest_tile = NearestTile(centres_xy_m)

    def close(self) -> None:
        """Drop the index (what Localizer.close releases)."""
        with self._index_lock:
            self._index = None
            self._scorer = None

    def index(self) -> DescriptionIndex:
        """The bundle's description grid as a search index, built once on first use (thread-safe)."""
        with self._index_lock:
            if self._index is None:
                if not self.can_search:
                    raise BundleError("this bundle carries no description grid; build it with --rerank-grid-m > 0")
                try:
                    grid = self.bundle.blob_view(GRID_BLOB)
                    self._index = index_of_grid(grid, self.bundle.manifest["description_grid"])
                except ValueError as exc:
                    raise BundleError(str(exc)) from exc
            return self._index

    def scorer(self) -> DescriptionScorer:
        """The observer likelihood over the index, built once on first use (thread-safe)."""
        index = self.index()
        with self._index_lock:
            if self._scorer is None:
                reader = self._reader
                likelihood = ObserverLikelihood(index.table, reader.class_names, reader.directions, self.styles)
                self._scorer = DescriptionScorer(index, likelihood)
            return self._scorer

    def statement(self, hints: Hints) -> Statement:
        """What the parsed text states, per direction: the classes named (None where the text says nothing about
        a direction, () for "nothing there") and the classes said to be absent."""
        index = self._class_index
        denied = hints.denied or ((),) * len(hints.classes)
        return Statement(
            tuple(
                None if direction in hints.missing else tuple(index[c] for c in classes)
                for direction, classes in zip(self._reader.directions, hints.classes, strict=True)
            ),
            tuple(tuple(index[c] for c in per_dir if c in index) for per_dir in denied),
        )

    def terms(self, hints: Hints) -> StatementTerms:
        """The parsed text's per-list terms over the grid (DescriptionScorer.terms), with the upper bound of its
        best log-likelihood here: what a region compares before it searches a shard."""
        return self.scorer().terms(self.statement(hints))

    def find(
        self,
        hints: Hints,
        text_descriptor: Callable[[], np.ndarray] | None,
        terms: StatementTerms | None = None,
    ) -> SearchResult | None:
        """The place search over the whole grid, the learned similarity of each place's nearest tile its prior.

        `text_descriptor` gives the query's d_T [D]; it is called only when several places tie (None, or a bundle
        whose fitted temperature is PRIOR_OFF_TEMPERATURE: no prior, the place with the most posterior mass wins).
        `terms`: the text's terms, made already (`terms(hints)`).
        """

        prior = None
        if text_descriptor is not None and self.prior_temperature < PRIOR_OFF_TEMPERATURE:
            descriptor = text_descriptor

            def prior(centroids: np.ndarray) -> np.ndarray:
                return self._tile_descriptors()[self.nearest_tile(centroids)] @ descriptor()

        statement = self.statement(hints) if terms is None else terms.statement
        return search_likelihood(self.scorer(), statement, prior, temperature=self.prior_temperature, terms=terms)

    def confidence(self, found: SearchResult) -> float | None:
        """Calibrated P(within 10 m) of a search answer from the bundle's fit (None when it has none)."""
        if not isinstance(self._confidence, dict):
            return None
        weights = np.asarray(self._confidence["weights"], dtype=np.float64)
        return float(1.0 / (1.0 + np.exp(-(weights @ confidence_features(found)[: len(weights)]))))

    def place_rows(self, found: SearchResult) -> tuple[np.ndarray, np.ndarray]:
        """Each place's nearest database row [P] and the place's offset from that row's centre [P, 2] (metres)."""
        centroids = np.array([[p.x_m, p.y_m] for p in found.places])
        rows = self.nearest_tile(centroids)
        return rows, centroids - self.centres_xy_m[rows]


def confidence_features(found: SearchResult) -> np.ndarray:
    """What the 10 m confidence is fitted on (schema.CONFIDENCE_FEATURES; an older fit reads the first seven or
    five): bias, the logit of the posterior mass within 10 m of the answer, the log of the places that fit equally
    and of their spread, the answer's share, how much the text names with how well the best cell explains it per
    class named (the broad observer's posterior is too sure of a short listing and too unsure of one with a wrong
    class in it: these tell them apart), and how far the text falls short of TERSE_NAMED_CLASSES (one or two
    things a direction leave most of a town in play, however peaked the posterior: a log alone does not bend
    that far)."""
    mass = min(max(found.mass_near, 1e-6), 1.0 - 1e-6)
    named = found.named_classes
    return np.array(
        [
            1.0,
            np.log(mass / (1.0 - mass)),
            np.log(found.place_count),
            np.log1p(found.spread_m),
            found.places[0].share,
            np.log1p(named),
            found.score / max(named, 1),
            max(0.0, TERSE_NAMED_CLASSES - named),
        ],
        dtype=np.float64,
    )
