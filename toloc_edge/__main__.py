"""`python -m toloc_edge`: the same CLI as the `toloc-edge` script."""

from toloc_edge.cli import main

main()
