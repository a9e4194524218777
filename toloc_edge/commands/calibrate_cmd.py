"""`toloc-edge bundle calibrate`: fit the place search's 10 m confidence on training-region queries."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from toloc_edge.commands.lazy import import_build_module
from toloc_edge.shipped import SHIPPED_NAME, resolve_bundle


def calibrate(
    bundle: Path = typer.Argument(..., help="Bundle (.tolb) with a description grid."),
    data: Path = typer.Option(None, "--data", help="Dataset folder whose queries the fit uses."),
    split: str = typer.Option("train", "--split", help="Split of --data (never the one you report on)."),
    select_split: str = typer.Option(
        None,
        "--select-split",
        help="Split of --data whose queries choose the prior's temperature, off included [default: --split].",
    ),
    out: Path = typer.Option(None, "--out", help="Bundle to write [default: overwrite BUNDLE]."),
    threads: int = typer.Option(1, "--threads", min=1, help="onnxruntime intra-op threads."),
    observers: str = typer.Option(
        None,
        "--observers",
        help="Comma-separated observer presets whose descriptions (of the split's positions) the fit sees "
        "[default: export.calibrate's careful, careless and terse ones; the report lists them].",
    ),
    weights_from: Path = typer.Option(
        None,
        "--weights-from",
        help="Copy the fit of this bundle instead, with the observer styles it was fitted for (e.g. for a city "
        f"never trained on); '{SHIPPED_NAME}': the one shipped in the package.",
    ),
) -> None:
    """Fit P(answer within 10 m) on the split's queries and store it in the bundle's manifest."""
    from toloc_edge.errors import UsageError

    calibrate_mod = import_build_module("export.calibrate", "maps")
    if weights_from is not None:
        report = calibrate_mod.copy_confidence(resolve_bundle(weights_from), bundle, out or bundle)
    elif data is None:
        raise UsageError("bundle calibrate needs --data DIR (queries to fit on) or --weights-from BUNDLE")
    else:
        names = calibrate_mod.CALIBRATION_OBSERVERS
        if observers is not None:
            names = tuple(name.strip() for name in observers.split(",") if name.strip())
        preset = import_build_module("maps.observer", "maps").preset
        try:
            for name in names or ("",):
                preset(name)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        report = calibrate_mod.calibrate_bundle(bundle, data, split, out or bundle, threads, select_split, names)
    typer.echo(json.dumps(report, sort_keys=True))
