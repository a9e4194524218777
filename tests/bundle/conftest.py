"""Fixtures for bundle tests: a tiny valid bundle per test, and its writer inputs to tamper with."""

from __future__ import annotations

from pathlib import Path

import pytest

from tools.bundle_fixture import fixture_payloads, write_fixture_bundle


@pytest.fixture
def bundle_path(tmp_path: Path) -> Path:
    return write_fixture_bundle(tmp_path / "tiny.tolb")


@pytest.fixture
def payloads() -> tuple[dict, dict, dict]:
    return fixture_payloads()
