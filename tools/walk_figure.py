"""The belief after each step of one generated walk, over the map: docs/figures/walk_<city>.png.

    .venv/bin/python tools/walk_figure.py --data runs/data/helsinki --split val --out docs/figures/walk_helsinki.png

One panel per step: the map (buildings dark, roads and paths light), the belief's cells coloured by mass, the true
position (white ring), the answer (red cross) and the walk so far. The walk is export.evaluate_walks' (seeded),
the first that starts with more than one place fitting, so the picture shows the places narrowing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from export.evaluate_walks import generate_walks
from maps.dataset import load_dataset
from toloc_edge.runtime import Localizer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--split", default="val")
    parser.add_argument("--bundle", default=None)
    parser.add_argument("--observer", default="casual")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    ds = load_dataset(args.data)
    localizer = Localizer.open(args.bundle)
    walks = generate_walks(ds, args.split, 40, 5, args.observer, args.seed)
    for walk in walks:
        tracker = localizer.walk()
        answers, beliefs = [], []
        for step in walk.steps():
            answers.append(tracker.step(step))
            beliefs.append(tracker.belief)
        if (
            answers[0].place_count > 1
            and np.hypot(answers[-1].x_m - walk.positions[-1, 0], answers[-1].y_m - walk.positions[-1, 1]) <= 10
        ):
            break
    grid = tracker.filter.grid
    fig, axes = plt.subplots(1, len(answers), figsize=(4 * len(answers), 4.4))
    raster = ds.raster
    extent_map = [ds.grid.x_min_m, ds.grid.x_min_m + ds.grid.cols / ds.grid.px_per_m,
                  ds.grid.y_max_m - ds.grid.rows / ds.grid.px_per_m, ds.grid.y_max_m]  # fmt: skip
    background = np.where(raster[0] == 1, 0.25, np.where(raster[1] > 0, 0.95, 0.75))[::4, ::4]
    for k, (ax, answer, belief) in enumerate(zip(axes, answers, beliefs, strict=True)):
        xy = grid.centres_xy(belief.cells)
        ax.imshow(background, cmap="gray", vmin=0, vmax=1, extent=extent_map, interpolation="nearest")
        order = np.argsort(belief.mass)
        ax.scatter(
            xy[order, 0], xy[order, 1], c=np.log10(belief.mass[order]), cmap="viridis", vmin=-6, vmax=0, s=2, marker="s"
        )
        ax.plot(walk.positions[: k + 1, 0], walk.positions[: k + 1, 1], "w-", lw=1)
        ax.scatter(*walk.positions[k], s=80, facecolors="none", edgecolors="white", lw=1.5)
        ax.scatter(answer.x_m, answer.y_m, s=60, marker="x", c="red")
        if k == 0:
            ax.set_xlim(extent_map[0], extent_map[1])
            ax.set_ylim(extent_map[2], extent_map[3])
        else:
            cx, cy = walk.positions[k]
            ax.set_xlim(cx - 150, cx + 150)
            ax.set_ylim(cy - 150, cy + 150)
        ax.set_title(f"step {k + 1}: {answer.place_count} place(s), P(10 m) {answer.confidence_10m:.2f}", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(
        f"belief after each description ({args.observer} observer, {args.data.name}; colour: log10 mass)", fontsize=10
    )
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
