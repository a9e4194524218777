"""How a tool hands over its JSON report: printed whole, and saved where asked (indented, keys sorted)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def print_and_save(report: dict[str, Any], out: Path | None) -> None:
    """Print the report as indented JSON and, with `out`, write the same text there."""
    text = json.dumps(report, indent=1, sort_keys=True)
    print(text)
    if out is not None:
        out.write_text(text + "\n", encoding="utf-8")
