"""Write tests/data/longest_hints.json: the longest hint sentence (in word-level tokens) of each dataset given.

    python -m tools.longest_hints runs/data/helsinki runs/data/monaco

The test that the shipped model's context length holds them (tests/export/test_context_length.py) reads it, so
a change of listing, taxonomy or templates that makes hints longer fails there until the model is retrained.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from maps.dataset import load_dataset
from maps.templates import hint_token_count, word_pre_tokenizer

OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "longest_hints.json"


def longest_hint(data_dir: Path) -> dict[str, object]:
    """The dataset's longest hint sentence over every split, with its token count (+ [EOS])."""
    ds = load_dataset(data_dir)
    splitter = word_pre_tokenizer()
    best = max(
        (sentence for split in ds.splits() for q in ds.queries(split) for sentence in q.hints),
        key=lambda s: hint_token_count(s, splitter),
    )
    return {
        "sentence": best,
        "tokens_with_eos": hint_token_count(best, splitter),
        "listing": ds.meta["listing"],
    }


def main(argv: list[str]) -> None:
    """Record the longest hint of each dataset folder named on the command line."""
    record = {Path(d).name: longest_hint(Path(d)) for d in argv}
    OUT.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    print(json.dumps(record, sort_keys=True))


if __name__ == "__main__":
    main(sys.argv[1:])
