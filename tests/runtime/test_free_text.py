"""Reading free English: direction phrases, the two meanings of "north of", facings, underfoot, the lexicon,
typos, negation, unknown words, the read-as line, and the manifest's lexicon in the bundle contract."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from maps.lexicon import lexicon_manifest
from maps.templates import template_manifest
from toloc_edge.bundle.contract import _check_templates
from toloc_edge.errors import BundleError, UsageError
from toloc_edge.hints import HintReader, Hints
from toloc_edge.reader import words

MANIFEST = template_manifest()
READER = HintReader(MANIFEST)
T, N, S, W, E = range(5)


def _classes(text: str) -> tuple[tuple[str, ...], ...]:
    return READER.read(text).classes


@pytest.mark.parametrize(
    "text",
    ["a road to the north", "north of me a road", "to my north there is a road", "a road northwards",
     "there's a road north", "road in the north", "behind me to the north is a road", "N: road", "north - road"],
)  # fmt: skip
def test_each_way_of_saying_north_puts_the_road_north(text: str) -> None:
    assert _classes(text) == ((), ("road",), (), (), ())


def test_the_papers_template_keeps_the_papers_convention() -> None:
    # "The pose is north of building": the reader lists the building under north, as the generator wrote it
    assert READER.read("The pose is north of building.").classes[N] == ("building",)


def test_english_in_the_first_person_keeps_english_meaning() -> None:
    assert _classes("There is a building north of me.")[N] == ("building",)
    assert _classes("A building lies to my north.")[N] == ("building",)
    got = _classes("I am north of the park.")
    assert got[S] == ("park",) and got[N] == ()
    got = _classes("I'm standing just south of a big shop and north of the car park.")
    assert got[N] == ("shop",) and got[S] == ("parking",)


def test_north_of_a_landmark_without_a_speaker_places_nothing_and_says_so() -> None:
    got = READER.read("There is a road to the east. North of the church there is a tree.")
    assert got.classes == ((), (), (), (), ("road",))
    assert "tree" in got.unplaced and "tree" not in got.unknown_words


def test_several_directions_in_one_clause() -> None:
    got = _classes("north and west: road and sidewalk")
    assert got[N] == got[W] == ("road", "path") and got[S] == got[E] == ()


def test_left_and_right_need_a_stated_facing() -> None:
    assert _classes("facing north, on my left a shop, on my right a bar")[W:] == (("shop",), ("bar",))
    assert _classes("On my left is a shop. I'm facing east.")[N] == ("shop",)
    assert _classes("With my back to the north, I see a church in front of me.")[S] == ("building",)
    got = READER.read("On my left a shop. A road to the north.")
    assert got.classes[N] == ("road",) and got.classes[W] == got.classes[E] == () and got.unplaced == ("shop",)


@pytest.mark.parametrize(
    "text", ["I'm on the sidewalk.", "standing on a sidewalk", "I am in the middle of the sidewalk",
             "Underfoot: sidewalk", "sidewalk under my feet", "Position: sidewalk", "on top of a sidewalk"],
)  # fmt: skip
def test_what_is_underfoot(text: str) -> None:
    assert _classes(text)[T] == ("path",)


@pytest.mark.parametrize(
    ("word", "cls"),
    [("sidewalk", "path"), ("pavement", "path"), ("footpath", "path"), ("walkway", "path"), ("street", "road"),
     ("lane", "road"), ("avenue", "road"), ("crosswalk", "crossing"), ("zebra crossing", "crossing"),
     ("lamp post", "street lamp"), ("street light", "street lamp"), ("bin", "waste basket"),
     ("trash can", "waste basket"), ("car park", "parking"), ("traffic light", "traffic signal"),
     ("bike rack", "bicycle parking"), ("pond", "water"), ("lake", "water"), ("river", "water"),
     ("statue", "artwork"), ("sculpture", "artwork"), ("drinking fountain", "water fountain"),
     ("fast food", "restaurant"), ("cafe", "restaurant"), ("pub", "bar"), ("petrol station", "gas station")],
)  # fmt: skip
def test_everyday_and_osm_words_name_their_class(word: str, cls: str) -> None:
    assert _classes(f"to the east there is a {word}")[E] == (cls,)


def test_plurals_articles_adjectives_and_counts_are_ignored() -> None:
    got = READER.read("to the south two tall old buildings, some benches and three lamp posts")
    assert got.classes[S] == ("building", "bench", "street lamp") and got.unknown_words == ()


def test_small_typos_are_read_and_ambiguous_ones_are_not_guessed() -> None:
    assert _classes("I'm on the sidewlak, a bulding to the nroth")[:2] == (("path",), ("building",))
    got = READER.read("a streat to the west and a bench to the east")  # as near to "street" as to "stream"
    assert got.classes[W] == () and "streat" in got.unknown_words and got.classes[E] == ("bench",)


def test_a_short_word_is_read_through_one_swap_of_neighbouring_letters_only() -> None:
    assert _classes("im on the raod, a tere to the north")[:2] == (("road",), ("tree",))
    got = READER.read("flower pots to the west, a shop to the east")  # "pots" is a word, not "post" mistyped
    assert got.classes[W] == () and "pots" in got.unknown_words and got.classes[E] == ("shop",)
    assert "raed" in READER.read("a raed to the north, a road south").unknown_words  # no swap gives a word


def test_nothing_open_and_denied_classes() -> None:
    got = READER.read("a road to the north, nothing to the west, open to the east, no buildings to the south")
    assert got.classes == ((), ("road",), (), (), ())
    assert "west" not in got.missing and "east" not in got.missing  # stated "nothing there"
    assert "south" in got.missing and got.denied[S] == ("building",)  # an absence says nothing else is absent
    assert got.denied[N] == got.denied[W] == ()


def test_the_rest_and_all_around() -> None:
    got = READER.read("I'm on a path with trees to the north. Everything else is empty.")
    assert got.classes == (("path",), ("tree",), (), (), ()) and got.missing == ()
    assert _classes("surrounded by buildings")[N:] == (("building",),) * 4


def test_unknown_words_are_reported_never_guessed_into_a_class() -> None:
    got = READER.read("a spaceship to the north and a bench to the south")
    assert got.classes[N] == () and "north" in got.missing and "spaceship" in got.unknown_words
    assert got.classes[S] == ("bench",)


def test_a_text_with_nothing_to_place_is_refused_with_one_line() -> None:
    for text in ["I am lost, please help", "there is a tree", "no trees to the north"]:
        with pytest.raises(UsageError) as info:
            READER.read(text)
        assert "\n" not in str(info.value)


def test_the_read_as_line_says_what_was_understood() -> None:
    got = READER.read("I'm on the sidewalk; north of me there's the street with a crosswalk, nothing to the west")
    assert got.read_as() == "read as: on top of path; north: road, crossing; west: nothing; south and east: not said"
    got = READER.read("no buildings to the south. a bench to the east")
    assert got.read_as() == "read as: south: no building; east: bench; underfoot, north and west: not said"


def test_hints_built_without_denied_still_work() -> None:
    hints = Hints(("a",) * 5, ((),) * 5, ("top",), (), (), ())
    assert hints.denied == () and hints.read_as().endswith("not said")


def test_a_bundle_without_a_lexicon_reads_class_names_only() -> None:
    bare = {k: v for k, v in MANIFEST.items() if k != "lexicon"}
    got = HintReader(bare).read("a path to the north and a sidewalk to the south")
    assert got.classes[N] == ("path",) and got.classes[S] == () and "sidewalk" in got.unknown_words


def test_template_forms_read_the_same_with_or_without_the_lexicon() -> None:
    bare = HintReader({k: v for k, v in MANIFEST.items() if k != "lexicon"})
    text = "The pose is on top of road. The pose is north of the building. The pose is west of: tree bench"
    assert bare.read(text) == READER.read(text)


def test_the_contract_accepts_the_lexicon_and_refuses_a_broken_one() -> None:
    _check_templates(dict(MANIFEST))
    for broken in (
        "words",
        {"version": 1, "classes": {"spaceship": ["ufo"]}},
        {"version": 1, "classes": {"road": ["street"], "path": ["street"]}},
        {"version": 1, "classes": {"road": [""]}},
        {"classes": {"road": ["street"]}},
    ):
        with pytest.raises(BundleError, match="lexicon"):
            _check_templates({**MANIFEST, "lexicon": broken})


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("a bank to the north, the river bank to the south", {N: ("building",), S: ("water",)}),
        ("I am on the town square with a hospital to the east", {T: ("road",), E: ("building",)}),
        ("a clock tower to the west and a tower to the east", {W: ("clock",), E: ("building",)}),
        ("standing on a plaza, the cathedral north of me", {T: ("road",), N: ("building",)}),
        ("bikes parked to the west, a bike lane to the east", {W: ("bicycle parking",), E: ("cycleway",)}),
        ("on the footbridge, a road bridge to the north", {T: ("path",), N: ("road",)}),
    ],
)
def test_everyday_places_read_as_what_the_map_draws_them_as(text: str, expected: dict[int, tuple[str, ...]]) -> None:
    classes = _classes(text)
    for direction, named in expected.items():
        assert classes[direction] == named, text


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("grass everywhere except to the north", {N: (), S: ("grass",), W: ("grass",), E: ("grass",)}),
        ("Surrounded by buildings except to the west where there is a park.",
         {N: ("building",), S: ("building",), W: ("park",), E: ("building",)}),
        ("Surrounded by buildings and trees, except to the west.",
         {N: ("building", "tree"), W: (), E: ("building", "tree")}),
        ("trees all around, apart from the east where there is water", {S: ("tree",), E: ("water",)}),
        ("On the road. Buildings everywhere else except the west.",
         {N: ("building",), S: ("building",), W: (), E: ("building",)}),
        ("On the road. A park to the north, buildings everywhere else but the east.",
         {N: ("park",), S: ("building",), W: ("building",), E: ()}),
    ],
)  # fmt: skip
def test_an_exception_takes_its_direction_out_of_all_around(text: str, expected: dict[int, tuple[str, ...]]) -> None:
    classes = _classes(text)
    for direction, named in expected.items():
        assert classes[direction] == named, text


@pytest.mark.parametrize(
    ("text", "where", "named", "beside"),
    [
        ("I am at the edge of the park, a road to the south", S, ("road",), "park"),
        ("I am at the corner of the street with shops to the north", N, ("shop",), "street"),
        ("I stand at the end of the road, buildings north.", N, ("building",), "road"),
    ],
)
def test_the_speaker_at_the_edge_of_a_thing_is_beside_it_in_no_said_direction(
    text: str, where: int, named: tuple[str, ...], beside: str
) -> None:
    got = READER.read(text)
    assert got.classes[where] == named and got.unplaced == (beside,)


def test_a_thing_at_the_edge_of_another_keeps_its_direction() -> None:
    assert _classes("a bench at the edge of the park to the north")[N] == ("bench", "park")


@pytest.mark.parametrize(
    ("text", "top", "unplaced"),
    [
        ("Walking along a cycle path, a hedge to the west.", ("cycleway",), ()),
        ("I am cycling along the bike lane; buildings west", ("cycleway",), ()),
        ("I walk along the river, trees north", (), ("river",)),
        ("a fence runs along the north side", (), ()),
    ],
)
def test_a_speaker_moving_along_a_way_is_on_it(text: str, top: tuple[str, ...], unplaced: tuple[str, ...]) -> None:
    got = READER.read(text)
    assert got.classes[T] == top and got.unplaced == unplaced


@pytest.mark.parametrize(
    "text", ["im on the road theres a building north", "I'm on the road there is a building north and trees south"]
)
def test_a_run_on_starts_a_new_statement_at_there_is(text: str) -> None:
    classes = _classes(text)
    assert classes[T] == ("road",) and classes[N] == ("building",)


def test_one_letter_directions_may_open_terse_sentences() -> None:
    classes = _classes("On road. N building. S road, tree. W path. E building, street lamp.")
    assert classes == (("road",), ("building",), ("road", "tree"), ("path",), ("building", "street lamp"))
    assert _classes("S Main Street is to the north")[N] == ("road",)  # a street's name, not a heading


def test_every_lexicon_phrase_reads_as_its_class() -> None:
    for cls, phrases in lexicon_manifest()["classes"].items():  # type: ignore[union-attr]
        for phrase in phrases:
            assert _classes(f"to the west: {phrase}")[W] == (cls,), phrase


_GRAMMAR = (
    words.FILLER | set(words.CARDINAL_WORDS) | set(words.RELATIVE_WORDS) | words.EMPTY_WORDS | words.NEGATIONS
    | words.BESIDE_WORDS | words.FACING_VERBS | words.UNDERFOOT_PREPOSITIONS | {"sidewalk", "road", "tree", "of"}
)  # fmt: skip
_VOCAB = [*sorted(_GRAMMAR), ",", ":", ";", "-", ".", "\n", "The pose is north of", "which", "else", "next to me"]


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_no_bytes_make_a_traceback(data: bytes) -> None:
    for text in (data.decode("utf-8", errors="replace"), data.decode("latin-1")):
        with contextlib.suppress(UsageError):
            READER.read(text).read_as()


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(_VOCAB), max_size=40))
def test_any_soup_of_grammar_words_is_read_or_refused(parts: list[str]) -> None:
    try:
        got = READER.read(" ".join(parts))
    except UsageError:
        return
    names = set(MANIFEST["classes"])  # type: ignore[arg-type]
    assert all(set(c) <= names for c in got.classes) and got.read_as().startswith("read as: ")


def test_a_class_named_where_no_direction_can_be_read_is_reported_apart_from_unknown_words() -> None:
    got = READER.read("I'm at a crosswalk with traffic lights, a bus stop north of me. On my left a hedge.")
    assert got.classes[T] == ("crossing",) and got.classes[N] == ("bus stop",)
    assert got.unplaced == ("traffic lights", "hedge") and got.unknown_words == ()
    # named twice, once with a direction: placed, not reported
    got = READER.read("I'm on a footpath next to a river; the river is to my east.")
    assert got.classes[E] == ("water",) and got.unplaced == ()
    with pytest.raises(UsageError, match="no direction read for: hedge"):
        READER.read("There is a hedge on my left.")


def test_a_bracket_of_compass_words_clarifies_the_direction_before_it() -> None:
    got = _classes("There is a hedge to my left (west) and a fence on my right (east); I'm on a gravel path.")
    assert got[W] == ("hedge",) and got[E] == ("fence",) and got[T] == ("path",)
    assert _classes("A shop (north-east) and a bar [south].")[N:] == (("shop",), ("bar",), (), ("shop",))
    assert _classes("a shop to the north (near the lake)")[N] == ("shop",)
    got = _classes("A big parking lot in front of me to the north, behind me (south) is a supermarket.")
    assert got[N] == ("parking",) and got[S] == ("shop",)


def test_a_thing_on_one_side_of_the_street_lies_that_way() -> None:
    got = _classes("I'm on a street corner, there's a cafe on the north side of the street and a shop to the east")
    assert got[T] == ("road",) and got[N] == ("restaurant",) and got[E] == ("shop",)
    assert _classes("I'm on the north side of the park.")[S] == ("park",)  # the speaker's side: the park lies south
    with pytest.raises(UsageError, match="no direction read for: tree, church"):  # a landmark's side places nothing
        READER.read("North side of the church: a tree.")


def test_the_speaker_beside_a_thing_stands_on_what_follows() -> None:
    got = READER.read("I am standing next to a bus shelter on a main road; shops to the north.")
    assert got.classes[T] == ("road",) and got.classes[N] == ("shop",) and got.unplaced == ("bus shelter",)
    assert _classes("I'm standing next to a shop on the north side.")[T] == ()


def test_a_thing_right_beside_the_speakers_ground_is_underfoot_unless_a_direction_says_where() -> None:
    # "on top of" covers the few metres around the speaker: the road beside the pavement is in it
    assert _classes("I'm on the pavement next to the road. A bus stop to the north.")[:2] == (
        ("path", "road"),
        ("bus stop",),
    )
    assert _classes("I'm on a path by the road.")[T] == ("path", "road")
    got = _classes("I'm on the road next to a building to the north.")
    assert got[T] == ("road",) and got[N] == ("building",)
    assert READER.read("I'm on the road across from a park.").unplaced == ("park",)  # across: not close


def test_a_one_letter_direction_ends_a_list_of_them() -> None:
    got = _classes("Road under me, building N, nothing S, trees W, shop E")
    assert got[W] == ("tree",) and got[E] == ("shop",)
    assert READER.read("I'm at gate E").unknown_words == ("e",)  # no other letter direction: a name, not east


def test_a_thing_in_between_lies_in_no_one_direction_and_distances_are_no_unknown_words() -> None:
    got = READER.read("Shops to the north and to the south, a road in between.")
    assert got.classes[N] == got.classes[S] == ("shop",) and got.unplaced == ("road",)
    got = READER.read("I am on the grass, a playground about 10 m north and a cafe 20 metres to the east.")
    assert got.classes[N] == ("playground",) and got.classes[E] == ("restaurant",) and got.unknown_words == ()
