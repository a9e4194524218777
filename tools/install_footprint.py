"""Installed size of every distribution in this interpreter's environment, as JSON on stdout.

Run it with the interpreter of a fresh runtime-only venv: `python3.11 -m venv /tmp/venv_rt &&
/tmp/venv_rt/bin/pip install . && /tmp/venv_rt/bin/python tools/install_footprint.py`. Sizes are the sums of each
distribution's RECORD files (what `pip uninstall` would remove), in MiB.
"""

from __future__ import annotations

import json
import os
import sysconfig
from importlib.metadata import distributions
from typing import Any


def footprint() -> dict[str, Any]:
    """Every installed distribution with its version, MiB on disk and unconditional requirements, largest first."""
    site = sysconfig.get_paths()["purelib"]
    rows: list[dict[str, Any]] = []
    for dist in distributions():
        paths = (os.path.join(site, str(f)) for f in dist.files or [])
        size = sum(os.path.getsize(p) for p in paths if os.path.isfile(p))
        requires = [r.split(";")[0].strip() for r in dist.requires or [] if "extra ==" not in r]
        rows.append(
            {"package": dist.metadata["Name"], "version": dist.version, "mib": size / 2**20, "requires": requires}
        )
    rows.sort(key=lambda r: -r["mib"])
    total = sum(r["mib"] for r in rows)
    return {"site_packages_mib": round(total, 1), "packages": [{**r, "mib": round(r["mib"], 2)} for r in rows]}


if __name__ == "__main__":
    print(json.dumps(footprint(), indent=1))
