"""Golden cases of reading query text into the five canonical hints."""

from __future__ import annotations

import pytest

from maps.templates import Listing, sentence, template_manifest
from toloc_edge.errors import UsageError
from toloc_edge.hints import MAX_TEXT_BYTES, HintReader

READER = HintReader(template_manifest())


def test_paper_form_in_canonical_order_is_kept_verbatim() -> None:
    hints = ["The pose is on top of road.", "The pose is north of building and tree.",
             "The pose is south of None.", "The pose is west of bench, street lamp and bollard.",
             "The pose is east of parking."]  # fmt: skip
    got = READER.read(" ".join(hints))
    assert got.sentences == tuple(hints)
    assert got.missing == () and got.merged == () and got.unknown_words == ()


def test_hints_in_any_order_and_case_are_put_in_tnswe_order() -> None:
    got = READER.read("THE POSE IS EAST OF PARKING. the pose is On Top of Road! The Pose is north of Tree")
    assert got.sentences == (
        "The pose is on top of road.", "The pose is north of tree.", "The pose is south of None.",
        "The pose is west of None.", "The pose is east of parking.",
    )  # fmt: skip
    assert got.missing == ("south", "west")


def test_authors_colon_form_with_space_joined_classes_is_read() -> None:
    got = READER.read("The pose is north of: building tree row street lamp\nThe pose is south of: None")
    assert got.classes[1] == ("building", "tree row", "street lamp")
    assert got.sentences[1] == "The pose is north of building, tree row and street lamp."
    assert got.sentences[2] == "The pose is south of None."
    assert got.missing == ("top", "west", "east")


def test_canonical_sentences_match_the_map_side_templates() -> None:
    got = READER.read("The pose is west of ATM and gas station.")
    assert got.sentences[3] == sentence("west", ["ATM", "gas station"])
    assert got.sentences[0] == sentence("top", [])


def test_repeated_hints_for_one_direction_are_merged_in_order() -> None:
    got = READER.read("The pose is north of building. The pose is north of None. The pose is north of tree, building.")
    assert got.classes[1] == ("building", "tree")
    assert got.merged == ("north",)


def test_unknown_words_are_ignored_and_reported() -> None:
    got = READER.read("The pose is north of the spaceship and building.")
    assert got.classes[1] == ("building",)
    assert got.unknown_words == ("the", "spaceship")


def test_a_hint_with_only_unknown_words_is_missing_not_none() -> None:
    got = READER.read("The pose is south of lava. The pose is north of unicorn and tree.")
    assert got.sentences[2] == "The pose is south of None." and "south" in got.missing
    assert got.classes[1] == ("tree",) and got.unknown_words == ("lava", "unicorn")
    assert got.missing == ("top", "south", "west", "east")


def test_a_text_of_only_unknown_classes_is_refused() -> None:
    with pytest.raises(UsageError, match="unknown: lava"):
        READER.read("The pose is south of lava.")


def test_the_authors_form_on_one_line_reads_as_five_hints() -> None:
    got = READER.read(
        "The pose is on top of: road The pose is north of: building tree The pose is south of: None "
        "The pose is west of: path The pose is east of: bench"
    )
    assert got.classes == (("road",), ("building", "tree"), (), ("path",), ("bench",)) and not got.missing


def test_the_full_listing_keeps_every_class_and_a_capped_listing_drops_beyond_its_cap() -> None:
    names = ["bench", "tree", "pole", "clock", "bar"]
    text = "The pose is east of " + ", ".join(names) + "."
    assert READER.read(text).classes[4] == tuple(names) and not READER.read(text).dropped_classes
    got = HintReader(template_manifest(Listing.parse("nearest-3"))).read(text)
    assert got.classes[4] == tuple(names[:3])
    assert got.dropped_classes == tuple(names[3:])


def test_other_sentences_around_hints_are_skipped() -> None:
    got = READER.read("Hello there. I am lost. The pose is on top of grass. Thanks!")
    assert got.classes[0] == ("grass",)


@pytest.mark.parametrize("text", ["", "   ", "hello world", "north of building", "The pose is up of tree."])
def test_text_without_a_hint_is_refused_with_the_hint_shape(text: str) -> None:
    with pytest.raises(UsageError, match="a hint looks like"):
        READER.read(text)


def test_text_over_the_size_limit_is_refused() -> None:
    with pytest.raises(UsageError, match="KiB"):
        READER.read("The pose is north of tree. " * (MAX_TEXT_BYTES // 20))
