"""The bundle shipped in the package, used whenever no bundle is named."""

from __future__ import annotations

import os
from pathlib import Path

from toloc_edge.errors import BundleError

DEFAULT_BUNDLE = Path(__file__).resolve().parent / "data" / "default.tolb"
# the word that names the shipped bundle wherever one stands (`--weights-from default`, Localizer.open("default"))
SHIPPED_NAME = "default"


def resolve_bundle(bundle: str | os.PathLike[str] | None) -> Path:
    """The bundle to use: the given path, else (None or the word SHIPPED_NAME) the packaged default; BundleError
    (exit 3) naming --bundle if that is absent."""
    if bundle is not None and os.fspath(bundle) != SHIPPED_NAME:
        return Path(bundle)
    if not DEFAULT_BUNDLE.is_file():
        raise BundleError(
            f"no --bundle given and the default bundle is not installed ({DEFAULT_BUNDLE}); pass --bundle PATH"
        )
    return DEFAULT_BUNDLE
