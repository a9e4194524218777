"""Property tests on query text: anything at all gets a clear refusal (UsageError) or a valid answer."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from maps.templates import template_manifest
from toloc_edge.errors import UsageError
from toloc_edge.hints import MAX_TEXT_BYTES, HintReader
from toloc_edge.runtime import Localizer

TEMPLATES = template_manifest()
READER = HintReader(TEMPLATES)
CLASSES = st.sampled_from(list(TEMPLATES["classes"]))  # type: ignore[arg-type]
DIRECTION = st.sampled_from(list(TEMPLATES["directions"]))  # type: ignore[arg-type]
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@st.composite
def hint_sentence(draw: st.DrawFn) -> str:
    """One hint in a random letter case, sometimes in the authors' colon form."""
    direction = draw(DIRECTION)
    classes = draw(st.lists(CLASSES, max_size=4))
    text = READER.sentence(direction, classes)
    if draw(st.booleans()):
        text = text.replace(" of ", " of: ").replace(",", "").replace(" and ", " ")
    return "".join(c.upper() if draw(st.booleans()) else c for c in text) if draw(st.booleans()) else text


def _check(localizer: Localizer, text: str) -> None:
    """A refusal is a UsageError with the hint shape; an answer is finite with five canonical sentences."""
    try:
        answer = localizer.localize(text)
    except UsageError as exc:
        assert "\n" not in str(exc)
        return
    assert len(answer.hints.sentences) == 5
    assert all(math.isfinite(v) for v in (answer.lat_deg, answer.lon_deg, answer.x_m, answer.y_m))
    assert READER.read(" ".join(answer.hints.sentences)).sentences == answer.hints.sentences


@SETTINGS
@given(st.text(max_size=400))
def test_arbitrary_unicode_is_refused_or_answered(localizer: Localizer, text: str) -> None:
    _check(localizer, text)


@SETTINGS
@given(st.text(alphabet=st.characters(codec="utf-8", categories=["Cc", "Cf", "Zs", "Zl", "Zp"]), max_size=200))
def test_control_and_space_characters_alone_are_refused(localizer: Localizer, text: str) -> None:
    with pytest.raises(UsageError, match="hint") as refused:
        localizer.localize(text)
    assert "\n" not in str(refused.value)


@SETTINGS
@given(st.lists(hint_sentence(), min_size=1, max_size=100), st.sampled_from([" ", "\n", "  ", "\t"]))
def test_any_mix_of_up_to_100_hints_is_answered(localizer: Localizer, hints: list[str], sep: str) -> None:
    answer = localizer.localize(sep.join(hints), top_k_tiles=5)
    assert len(answer.candidates) == 5


@SETTINGS
@given(st.lists(hint_sentence(), min_size=1, max_size=10), st.text(max_size=60))
def test_hints_with_noise_between_them_are_refused_or_answered(
    localizer: Localizer, hints: list[str], noise: str
) -> None:
    _check(localizer, noise.join(hints))


@SETTINGS
@given(hint_sentence(), hint_sentence())
def test_reading_is_idempotent_on_its_own_output(first: str, second: str) -> None:
    hints = READER.read(first + " " + second)
    assert READER.read(" ".join(hints.sentences)).sentences == hints.sentences


def test_one_megabyte_of_text_is_refused_with_one_line(localizer: Localizer) -> None:
    text = "The pose is north of tree. " * ((1 << 20) // 27 + 1)
    assert len(text.encode()) > 1 << 20
    try:
        localizer.localize(text)
    except UsageError as exc:
        assert "KiB" in str(exc)
    else:
        raise AssertionError("1 MB of text was not refused")


def test_text_just_under_the_limit_is_answered(localizer: Localizer) -> None:
    unit = "The pose is north of tree. "
    text = unit * (MAX_TEXT_BYTES // len(unit))
    assert len(localizer.localize(text, top_k_tiles=5).candidates) == 5
