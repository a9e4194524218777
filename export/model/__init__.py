"""The TOLoc model: text and map encoders, direction-aware pooling, PE heads, assembled in `toloc.TOLocModel`."""

from export.model.toloc import TOLocModel

__all__ = ["TOLocModel"]
