"""The Python API's edges: what it refuses (UsageError, BundleError from the package root), a batch that keeps
its good answers when one text is bad, and a Localizer closed by `with` or close()."""

from __future__ import annotations

from pathlib import Path

import pytest

import toloc_edge
from tests.runtime.conftest import QUERY
from toloc_edge import Answer, BundleError, Localizer, UsageError
from toloc_edge import errors as errors_module


def test_the_errors_a_user_catches_come_from_the_package_root(tmp_path: Path) -> None:
    assert UsageError is errors_module.UsageError and BundleError is errors_module.BundleError
    assert {"UsageError", "BundleError"} <= set(toloc_edge.__all__)
    with pytest.raises(BundleError):
        Localizer.open(tmp_path / "nowhere.tolb")


def test_an_unknown_method_is_refused_not_answered_by_toa(localizer: Localizer) -> None:
    with pytest.raises(UsageError, match="method must be one of search, toa"):
        localizer.localize(QUERY, method="bogus")


@pytest.mark.parametrize("k", [-5, -1, 1.5, True, "3"])
def test_top_k_tiles_must_be_a_whole_number_not_below_zero(localizer: Localizer, k: object) -> None:
    with pytest.raises(UsageError, match="top_k_tiles"):
        localizer.localize(QUERY, top_k_tiles=k)  # type: ignore[arg-type]


@pytest.mark.parametrize("text", [None, 42, b"The pose is on top of road.", ["The pose is on top of road."]])
def test_a_text_that_is_not_a_str_is_a_usage_error(localizer: Localizer, text: object) -> None:
    with pytest.raises(UsageError, match="query text must be a str"):
        localizer.localize(text)  # type: ignore[arg-type]


def test_one_bad_text_does_not_lose_the_batch_when_errors_are_returned(localizer: Localizer) -> None:
    texts = [QUERY, "nothing here describes a place", QUERY, None]
    out = localizer.localize_batch(texts, errors="return")  # type: ignore[arg-type]
    assert [type(item) for item in out] == [Answer, UsageError, Answer, UsageError]
    good = out[0]
    assert isinstance(good, Answer) and good.to_dict() == localizer.localize(QUERY).to_dict()


def test_a_raising_batch_names_the_text_it_refused(localizer: Localizer) -> None:
    with pytest.raises(UsageError, match=r"^text 1: "):
        localizer.localize_batch([QUERY, "nothing here describes a place"])
    with pytest.raises(UsageError, match="errors must be one of raise, return"):
        localizer.localize_batch([QUERY], errors="skip")  # type: ignore[call-overload]
    with pytest.raises(UsageError, match="not one str"):
        localizer.localize_batch(QUERY)


def test_a_localizer_closes_by_with_and_refuses_afterwards(bundle_path: Path) -> None:
    with Localizer.open(bundle_path) as localizer:
        inside = localizer.localize(QUERY, top_k_tiles=2)
    assert localizer.closed and inside.top is not None
    with pytest.raises(UsageError, match="closed"):
        localizer.localize(QUERY)
    again = Localizer.open(bundle_path)
    again.close()
    again.close()  # twice is harmless
    with pytest.raises(UsageError, match="closed"):
        again.localize_batch([QUERY])
