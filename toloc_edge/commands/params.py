"""Parameter types the verbs share."""

from __future__ import annotations

from pathlib import Path

import click

# A path argument or option, handed to the verb as a pathlib.Path (existence is each verb's one-line check).
PATH = click.Path(path_type=Path)
