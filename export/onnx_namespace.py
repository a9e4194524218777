"""Keep a graph's inner names under its own prefix (bundle schema 2.4), so the runtime can join the text and TOA
graphs into one session (toloc_edge.joined_graph) without a clash. Torch-free: the test fixtures use it too."""

from __future__ import annotations

import onnx


def namespaced(graph: bytes, prefix: str) -> bytes:
    """The graph with every node, initializer and inner value name under `prefix`; inputs and outputs keep
    their names (a pure renaming: the graph computes the same)."""
    model = onnx.compose.add_prefix(onnx.load_from_string(graph), prefix, rename_inputs=False, rename_outputs=False)
    return model.SerializeToString()
