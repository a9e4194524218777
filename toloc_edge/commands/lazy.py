"""Lazy import of the build side, so a runtime-only install answers with the extra to install."""

from __future__ import annotations

import importlib
from types import ModuleType

from toloc_edge.errors import MissingExtraError


def import_build_module(name: str, extra: str) -> ModuleType:
    """Import `name`, or fail with one line naming the pip extra that provides it."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        missing = exc.name or name
        raise MissingExtraError(
            f"this command needs the [{extra}] extra ({missing} is not installed): pip install 'toloc-edge[{extra}]'"
        ) from exc
