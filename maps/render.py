"""`maps render`: a tile's three channels side by side, its query position and five sentences, as a PNG."""

from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from maps.dataset import load_dataset
from maps.taxonomy import CHANNEL_NAMES, CLASSES_BY_CHANNEL
from toloc_edge.errors import InputFileError

SCALE = 2
TEXT_HEIGHT_PX = 110


def palette(num_classes: int) -> np.ndarray:
    """A fixed colour per class value (0 = white background), evenly spaced hues."""
    colours = np.full((num_classes + 1, 3), 255, dtype=np.uint8)
    for i in range(num_classes):
        r, g, b = colorsys.hsv_to_rgb(i / num_classes, 0.75, 0.85)
        colours[i + 1] = (int(r * 255), int(g * 255), int(b * 255))
    return colours


def _panel(channel_values: np.ndarray, num_classes: int) -> Image.Image:
    rgb = palette(num_classes)[channel_values]
    return Image.fromarray(rgb, "RGB").resize(
        (channel_values.shape[1] * SCALE, channel_values.shape[0] * SCALE), Image.NEAREST
    )


def _mark(draw: ImageDraw.ImageDraw, u: float, v: float, colour: tuple[int, int, int]) -> None:
    draw.ellipse([u - 5, v - 5, u + 5, v + 5], outline=colour, width=2)
    draw.line([u - 8, v, u + 8, v], fill=colour, width=1)
    draw.line([u, v - 8, u, v + 8], fill=colour, width=1)


def render_tile(data_dir: Path, tile_id: int, out: Path, predicted_xy: tuple[float, float] | None = None) -> None:
    """Write the PNG: area, way and node panels, the query (black) and an optional prediction (red)."""
    ds = load_dataset(data_dir)
    tile = ds.crop_tile(tile_id)
    records = {}
    for split in ds.splits():
        records.update({q.tile_id: q for q in ds.queries(split)})
    if tile_id not in records:
        raise InputFileError(f"tile {tile_id} has no query in {data_dir}")
    query = records[tile_id]
    size = tile.shape[1] * SCALE
    image = Image.new("RGB", (3 * size + 20, size + TEXT_HEIGHT_PX), "white")
    draw = ImageDraw.Draw(image)
    cx, cy = query.tile_centre_xy
    half_m = ds.tile_size_px / ds.grid.px_per_m / 2.0
    for channel in range(3):
        x0 = channel * (size + 10)
        image.paste(_panel(tile[channel], len(CLASSES_BY_CHANNEL[channel])), (x0, 0))
        draw.rectangle([x0, 0, x0 + size - 1, size - 1], outline=(0, 0, 0))
        draw.text((x0 + 4, 4), CHANNEL_NAMES[channel], fill=(0, 0, 0))
        points = [(query.position_xy, (0, 0, 0))] + ([(predicted_xy, (220, 0, 0))] if predicted_xy else [])
        for (px, py), colour in points:
            u = x0 + (px - cx + half_m) * ds.grid.px_per_m * SCALE
            v = (cy + half_m - py) * ds.grid.px_per_m * SCALE
            _mark(draw, u, v, colour)
    for i, hint in enumerate(query.hints):
        draw.text((6, size + 6 + 20 * i), hint, fill=(0, 0, 0))
    out.parent.mkdir(parents=True, exist_ok=True)
    image.save(out)
