"""Every option's help shows its default: on/off for flags, and for options without a value what happens then.

Click prints no default for a flag or an option whose default is None. Help texts here say that case in a
trailing "[...]" or "; default: ..." (e.g. "Tile spacing in metres [trajectory 3, grid 25]."); this moves it
into the default slot, and says "none" where the help names nothing.
"""

from __future__ import annotations

import re
from typing import Any

_TRAILING = re.compile(r"\s*(?:\[(?:default:\s*)?(?P<bracket>[^\[\]]+)\]|;\s*default:\s*(?P<semi>[^;]+?))\.?\s*$")


def split_default(help_text: str) -> tuple[str, str]:
    """(help without its trailing default phrase, that phrase or "none")."""
    m = _TRAILING.search(help_text)
    if m is None:
        return help_text, "none"
    phrase = (m.group("bracket") or m.group("semi")).strip()
    rest = help_text[: m.start()].rstrip()
    return (rest + "." if rest and not rest.endswith((".", ":")) else rest), phrase


def show_every_default(command: Any) -> None:
    """Give every option of `command` and its subcommands a default to show (click objects, changed in place)."""
    for sub in getattr(command, "commands", {}).values():
        show_every_default(sub)
    for param in command.params:
        if param.param_type_name != "option" or param.required or param.name == "help":
            continue
        if isinstance(param.show_default, str):
            continue
        if isinstance(param.default, bool) and not param.secondary_opts:
            param.show_default = "on" if param.default else "off"
        elif param.default is None:
            param.help, param.show_default = split_default(param.help or "")
