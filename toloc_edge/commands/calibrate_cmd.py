"""`toloc-edge bundle calibrate`: fit the place search's 10 m confidence on training-region queries."""

from __future__ import annotations

import json
from pathlib import Path

import click

from toloc_edge.commands.lazy import import_build_module
from toloc_edge.commands.params import PATH


@click.command("calibrate")
@click.argument("bundle", type=PATH, help="Bundle (.tolb) with a description grid.")
@click.option("--data", default=None, type=PATH, help="Dataset folder whose queries the fit uses.")
@click.option("--split", default="train", help="Split of --data (never the one you report on).")
@click.option(
    "--select-split",
    default=None,
    help="Split of --data whose queries choose the prior's temperature, off included [default: --split].",
)
@click.option("--out", default=None, type=PATH, help="Bundle to write [default: overwrite BUNDLE].")
@click.option("--threads", type=click.IntRange(min=1), default=1, help="onnxruntime intra-op threads.")
@click.option(
    "--weights-from",
    default=None,
    type=PATH,
    help="Copy the fit of this bundle instead (e.g. for a city never trained on).",
)
def calibrate(
    bundle: Path,
    data: Path | None,
    split: str,
    select_split: str | None,
    out: Path | None,
    threads: int,
    weights_from: Path | None,
) -> None:
    """Fit P(answer within 10 m) on the split's queries and store it in the bundle's manifest."""
    from toloc_edge.errors import UsageError

    calibrate_mod = import_build_module("export.calibrate", "maps")
    if weights_from is not None:
        report = calibrate_mod.copy_confidence(weights_from, bundle, out or bundle)
    elif data is None:
        raise UsageError("bundle calibrate needs --data DIR (queries to fit on) or --weights-from BUNDLE")
    else:
        report = calibrate_mod.calibrate_bundle(bundle, data, split, out or bundle, threads, select_split)
    click.echo(json.dumps(report, sort_keys=True))
