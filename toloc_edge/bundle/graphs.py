"""Check a bundle's two ONNX graphs against the manifest: their onnxruntime sessions' signatures.

The runtime checks each session it creates (toloc_edge.runtime), `bundle verify` and the writer both graphs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import Bundle
from toloc_edge.errors import BundleError
from toloc_edge.joined_graph import NAME as JOINED_NAME
from toloc_edge.joined_graph import TILE
from toloc_edge.sessions import make_session

if TYPE_CHECKING:
    import onnxruntime as ort

# Expected I/O per graph: name -> (onnxruntime type, dims); an int dim is fixed, a str names a manifest dim,
# "B" is the batch axis, which must be dynamic.
Signature = dict[str, tuple[str, tuple[int | str, ...]]]
Arg = tuple[str, str, list]


def expected_signatures(bundle: Bundle) -> dict[str, tuple[Signature, Signature]]:
    """(inputs, outputs) each graph must have, from docs/INTERFACES.md and the bundle's array shapes, and the
    graph the runtime joins from the two (toloc_edge.joined_graph)."""
    f32, i64 = "tensor(float)", "tensor(int64)"
    context = bundle.manifest["tokenizer"]["context_length"]
    dim = bundle.payload(s.D_O).shape[1]
    patches, channels = bundle.memory_dims()
    text_in: Signature = {"token_ids": (i64, ("B", 5, context))}
    text_out: Signature = {"d_T": (f32, ("B", dim)), "hint_tokens": (f32, ("B", 5, "H"))}
    toa_in: Signature = {
        "d_T": (f32, ("B", dim)),
        "hint_tokens": (f32, ("B", 5, "H")),
        "memory": (f32, ("B", patches, channels)),
    }
    toa_out: Signature = {"offset_m": (f32, ("B", 2))}
    joined_out: Signature = {**text_out, TILE: (i64, ("B",)), **toa_out}
    return {
        s.TEXT_GRAPH: (text_in, text_out),
        s.TOA_GRAPH: (toa_in, toa_out),
        JOINED_NAME: (text_in, joined_out),
    }


def open_session(model: bytes, name: str, threads: int = 1) -> ort.InferenceSession:
    """An onnxruntime CPU session for a graph blob, as the runtime opens it; BundleError if it cannot load."""
    return make_session(model, threads, name)


def _read_args(session: ort.InferenceSession, name: str) -> tuple[list[Arg], list[Arg]]:
    """(inputs, outputs) as plain (name, type, shape) tuples; a corrupt graph may hold undecodable strings."""
    try:
        inputs = [(a.name, a.type, list(a.shape)) for a in session.get_inputs()]
        outputs = [(a.name, a.type, list(a.shape)) for a in session.get_outputs()]
    except Exception as exc:
        raise BundleError(f"bundle graph {name!r} has unreadable inputs or outputs ({type(exc).__name__})") from exc
    return inputs, outputs


def _check_args(
    name: str, role: str, args: list[Arg], expected: Signature, bound: dict[str, int], batch: int | None
) -> None:
    got = {arg[0]: arg for arg in args}
    if len(got) != len(args) or set(got) != set(expected):
        raise BundleError(f"bundle graph {name!r} has {role}s {sorted(got)}, expected {sorted(expected)}")
    for arg_name, (dtype, dims) in expected.items():
        _, arg_type, shape = got[arg_name]
        if arg_type != dtype or len(shape) != len(dims):
            raise BundleError(
                f"bundle graph {name!r} {role} {arg_name!r} is {arg_type} rank {len(shape)}, "
                f"expected {dtype} rank {len(dims)}"
            )
        for axis, (have, want) in enumerate(zip(shape, dims, strict=True)):
            if want == "B":
                if isinstance(have, int) and have != batch:
                    raise BundleError(f"bundle graph {name!r} {role} {arg_name!r} has a fixed batch axis ({have})")
                continue
            if isinstance(want, str):
                want = bound.setdefault(want, have) if isinstance(have, int) else bound.get(want, have)
            if isinstance(have, int) and have != want:
                raise BundleError(
                    f"bundle graph {name!r} {role} {arg_name!r} axis {axis} is {have}, manifest says {want}"
                )


def check_graph(
    bundle: Bundle, name: str, session: ort.InferenceSession, bound: dict[str, int], batch: int | None = None
) -> None:
    """Check one graph's session: input/output names, ranks, dtypes and dims; `bound` carries the dims (H)
    both graphs must share, so pass the same dict for both. `batch`: the size a session fixed the batch axis to
    (make_options' fixed_dims), else the axis must be dynamic."""
    inputs, outputs = expected_signatures(bundle)[name]
    graph_inputs, graph_outputs = _read_args(session, name)
    _check_args(name, "input", graph_inputs, inputs, bound, batch)
    _check_args(name, "output", graph_outputs, outputs, bound, batch)


def check_graphs(bundle: Bundle) -> None:
    """Open both graphs in onnxruntime and check their input/output names, ranks, dtypes and dims."""
    bound: dict[str, int] = {}
    for name in (s.TEXT_GRAPH, s.TOA_GRAPH):
        check_graph(bundle, name, open_session(bundle.blob(name), name), bound)
