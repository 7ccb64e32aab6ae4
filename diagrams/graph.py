"""The direct-feedthrough graph of a block diagram, as plain data.

A node is one output port of one block, ``(block, port)``.  Every output
lists the input ports of its own block that it depends on directly (its
direct feedthrough); every input port lists the outputs that drive it.  That
is all an evaluation order and an algebraic-loop check need, so this module
knows nothing of CasADi or Systems: composition uses it, and so can a
co-simulation master stepping FMUs.

    graph = build_graph({"a": {"y": ["u"]}, "b": {"y": ["u"]}},
                        [(("a", "y"), ("b", "u")), (("b", "y"), ("a", "u"))])
    evaluation_order(graph)   # AlgebraicLoop: a.y -> a.u -> b.y -> b.u -> a.y
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Iterator, Mapping, Sequence

from motorblocks.core.errors import MotorblocksError

#: an output port of a block: (block, output port)
Node = tuple[str, str]
#: an input port of a block: (block, input port)
InPort = tuple[str, str]


@dataclass(frozen=True)
class Graph:
    """Direct feedthrough inside blocks plus the connections between them."""

    #: block -> output port -> the same block's input ports it depends on directly
    feedthrough: Mapping[str, Mapping[str, tuple[str, ...]]]
    #: (block, input port) -> the outputs that drive it, in connection order
    drivers: Mapping[InPort, tuple[Node, ...]]

    @property
    def nodes(self) -> list[Node]:
        """Every output port, block by block, in declaration order."""
        return [(blk, port) for blk, outs in self.feedthrough.items() for port in outs]

    def upstream(self, node: Node) -> list[tuple[str, Node]]:
        """``(own input port, driving output)`` for every output ``node`` depends on directly."""
        blk, port = node
        return [(iport, src) for iport in self.feedthrough[blk][port] for src in self.drivers.get((blk, iport), ())]


def build_graph(
    feedthrough: Mapping[str, Mapping[str, Iterable[str]]],
    edges: Iterable[tuple[Node, InPort]],
) -> Graph:
    """The graph of ``feedthrough`` (block -> output -> its direct inputs) and
    ``edges`` (source output, driven input port); a source driving one port
    several times (element by element) counts once."""
    ft = {blk: {port: tuple(ins) for port, ins in outs.items()} for blk, outs in feedthrough.items()}
    drivers: dict[InPort, list[Node]] = {}
    for src, dst in edges:
        if src[0] not in ft or src[1] not in ft[src[0]]:
            raise ValueError(f"edge {_name(src)} -> {_name(dst)}: {_name(src)} is not an output of the graph")
        if dst[0] not in ft:
            raise ValueError(f"edge {_name(src)} -> {_name(dst)}: block {dst[0]!r} is not in the graph")
        srcs = drivers.setdefault(dst, [])
        if src not in srcs:
            srcs.append(src)
    return Graph(ft, {dst: tuple(srcs) for dst, srcs in drivers.items()})


class AlgebraicLoop(MotorblocksError):
    """Outputs that depend directly on each other's inputs, with the chain of
    ports: an output, the input of its own block it feeds through from, the
    output driving that input, ..., back to the first output."""

    def __init__(self, chain: Sequence[str]):
        self.chain = tuple(chain)
        super().__init__(f"algebraic loop: {self.text}")

    @property
    def text(self) -> str:
        """The chain as ``a.y -> a.u -> b.y -> b.u -> a.y``."""
        return " -> ".join(self.chain)


_ON_PATH, _DONE = 1, 2


@dataclass
class _Frame:
    """One node on the search path: what is left upstream of it, and the input port gone through."""

    node: Node
    todo: Iterator[tuple[str, Node]]
    via: str = ""


def _search(graph: Graph) -> tuple[list[Node], tuple[str, ...] | None]:
    """Depth-first search upstream from every node in turn: (every node with
    its direct dependencies before it, None), or (the order so far, the chain
    of the first loop met)."""
    state: dict[Node, int] = {}
    order: list[Node] = []
    for root in graph.nodes:
        if root in state:
            continue
        state[root] = _ON_PATH
        path = [_Frame(root, iter(graph.upstream(root)))]
        while path:
            top = path[-1]
            step = next(top.todo, None)
            if step is None:
                path.pop()
                state[top.node] = _DONE
                order.append(top.node)
                continue
            iport, src = step
            if state.get(src) == _DONE:
                continue
            top.via = _name((top.node[0], iport))
            if state.get(src) == _ON_PATH:
                start = next(k for k, f in enumerate(path) if f.node == src)
                chain = [name for f in path[start:] for name in (_name(f.node), f.via)] + [_name(src)]
                return order, tuple(chain)
            state[src] = _ON_PATH
            path.append(_Frame(src, iter(graph.upstream(src))))
    return order, None


def find_loop(graph: Graph) -> tuple[str, ...] | None:
    """The chain of ports of the first algebraic loop (the outputs searched
    in declaration order), e.g. ``("a.y", "a.u", "b.y", "b.u", "a.y")``; None if there is none."""
    return _search(graph)[1]


def evaluation_order(graph: Graph) -> list[Node]:
    """Every output, each after the outputs it depends on directly (ties in
    declaration order); AlgebraicLoop with the chain of ports when there is none."""
    order, loop = _search(graph)
    if loop is not None:
        raise AlgebraicLoop(loop)
    return order


def _name(node: Node | InPort) -> str:
    return f"{node[0]}.{node[1]}"
