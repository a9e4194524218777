"""toloc-edge: offline text-to-OpenStreetMap localization on CPU.

    from toloc_edge import Localizer
    answer = Localizer.open().localize("The pose is on top of road. The pose is north of building.")

`Localizer` and `Answer` are imported on first use, so `toloc-edge --version` stays instant. What the API refuses
raises `UsageError` (bad arguments or text without a hint) or `BundleError` (a bundle missing, corrupt or of an
unsupported version), both importable from here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from toloc_edge.errors import BundleError, UsageError

__version__ = "0.1.0"
__all__ = ["Answer", "BundleError", "Localizer", "UsageError", "__version__"]

if TYPE_CHECKING:
    from toloc_edge.runtime import Answer, Localizer


def __getattr__(name: str) -> Any:
    """The public API's classes, from toloc_edge.runtime, imported when first asked for."""
    if name in ("Answer", "Localizer"):
        from toloc_edge import runtime

        return getattr(runtime, name)
    raise AttributeError(f"module 'toloc_edge' has no attribute {name!r}")
