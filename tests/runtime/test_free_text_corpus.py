"""The free-English reader on 310 descriptions written by hand (tests/data/free_text_descriptions.jsonl).

Each line holds a text and its gold reading: per direction (top, north, south, west, east) the classes named, or
"none" for a stated "nothing there", or no key when the text does not say; `denied` for classes stated absent.
Scores are per direction and class over the whole set: "nothing there" counts as one more class, so reading a
stated emptiness as "not said" (or the reverse) costs recall (or precision). A text the reader refuses reads as
"not said" everywhere. Run with -s to see the figures.
"""

from __future__ import annotations

import json
from pathlib import Path

from maps.templates import template_manifest
from toloc_edge.errors import UsageError
from toloc_edge.hints import HintReader, Hints

CORPUS = Path(__file__).resolve().parents[1] / "data" / "free_text_descriptions.jsonl"
DIRECTIONS = ("top", "north", "south", "west", "east")
OPPOSITE = {"north": "south", "south": "north", "west": "east", "east": "west"}
NOTHING = "<nothing>"
READER = HintReader(template_manifest())


def _gold(entry: dict) -> tuple[list[set[str]], list[set[str]]]:
    """(classes per direction with NOTHING for "none", denied per direction) of one gold line."""
    named = []
    for d in DIRECTIONS:
        value = entry.get(d)
        named.append({NOTHING} if value == "none" else set(value or ()))
    denied = [set(entry.get("denied", {}).get(d, ())) for d in DIRECTIONS]
    return named, denied


def _read(text: str) -> tuple[list[set[str]], list[set[str]]]:
    """The reader's (classes per direction with NOTHING for a stated emptiness, denied per direction)."""
    try:
        hints: Hints = READER.read(text)
    except UsageError:
        return [set() for _ in DIRECTIONS], [set() for _ in DIRECTIONS]
    named = []
    for k, d in enumerate(DIRECTIONS):
        stated_empty = not hints.classes[k] and d not in hints.missing
        named.append({NOTHING} if stated_empty else set(hints.classes[k]))
    denied = [set(hints.denied[k]) if hints.denied else set() for k in range(len(DIRECTIONS))]
    return named, denied


def _entries() -> list[dict]:
    return [json.loads(line) for line in CORPUS.read_text(encoding="utf-8").splitlines() if line.strip()]


def _scores() -> dict[str, float | int]:
    """Precision and recall of classes per direction, of denied classes, and the count of swapped classes
    (read in a direction whose opposite the gold gives them, and not in their own)."""
    hit = predicted = wanted = 0
    d_hit = d_predicted = d_wanted = 0
    swapped = 0
    for entry in _entries():
        gold, gold_denied = _gold(entry)
        got, got_denied = _read(entry["text"])
        for k, d in enumerate(DIRECTIONS):
            hit += len(got[k] & gold[k])
            predicted += len(got[k])
            wanted += len(gold[k])
            d_hit += len(got_denied[k] & gold_denied[k])
            d_predicted += len(got_denied[k])
            d_wanted += len(gold_denied[k])
            if d in OPPOSITE:
                opposite = gold[DIRECTIONS.index(OPPOSITE[d])]
                swapped += len((got[k] - gold[k] - {NOTHING}) & opposite)
    return {
        "descriptions": len(_entries()),
        "precision": hit / predicted,
        "recall": hit / wanted,
        "denied_precision": d_hit / max(d_predicted, 1),
        "denied_recall": d_hit / max(d_wanted, 1),
        "swapped": swapped,
    }


def test_the_hand_written_set_has_at_least_300_descriptions_with_gold() -> None:
    entries = _entries()
    assert len(entries) >= 300
    assert len({e["text"] for e in entries}) == len(entries)
    names = set(template_manifest()["classes"])  # type: ignore[arg-type]
    for entry in entries:
        gold, denied = _gold(entry)
        assert set().union(*gold, *denied) <= names | {NOTHING}, entry["text"]


def test_free_descriptions_are_read_with_high_precision_and_recall_and_no_direction_swapped() -> None:
    scores = _scores()
    print(
        f"\nfree-text corpus: {scores['descriptions']} descriptions, per-direction class precision "
        f"{scores['precision']:.4f}, recall {scores['recall']:.4f}; denied precision "
        f"{scores['denied_precision']:.4f}, recall {scores['denied_recall']:.4f}; swapped {scores['swapped']}"
    )
    assert scores["precision"] >= 0.97
    assert scores["recall"] >= 0.95
    assert scores["swapped"] == 0
