"""`bundle verify`, and the writer's last check: load a bundle exactly as `localize` does, and stop there.

Opening runs the manifest contract (toloc_edge.bundle.contract); then every payload's checksum is checked;
building the Localizer reads the templates and the tokenizer and checks its fixed prefix; warming it up creates both
graph sessions (signatures checked) and reads the description grid as an index. So verify passes exactly when
localize can load.
"""

from __future__ import annotations

import os

from toloc_edge.bundle.graphs import check_graphs
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.runtime import Localizer


def verify_bundle(path: str | os.PathLike[str]) -> int:
    """Load and warm up the bundle at `path` as the runtime would, and check that both graphs also take batches;
    returns its payload count (BundleError if not)."""
    with open_bundle(path) as bundle:
        bundle.verify_payloads()
        Localizer(bundle).warm_up()
        check_graphs(bundle)
        return len(bundle.names())
