"""In which order the master evaluates components, and what it does about loops.

Under Gauss-Seidel the master brings outputs to each communication point in an order
(:mod:`cosim.engine.master`): components whose outputs depend only on their state first (plants,
sources), then direct-feedthrough components (controllers) each after the components that
feed it. A cycle of direct-feedthrough components has no such order: an algebraic loop.

Whether a component feeds through comes from, in this order of authority:

``user``
    the scenario's ``feedthrough = true|false`` for that component;
``declared``
    a catalogue model's declaration, or an FMU whose ModelStructure lists its outputs'
    dependencies (an empty list: no feedthrough);
``assumed``
    an FMU whose outputs have no ``dependencies`` attribute, which FMI 2.0 reads as "may
    depend on every input" -- common among exporters (plain pythonfmu among them).

A cycle that closes only because of an *assumed* dependency is broken at one such
component (the first in system order), with a warning that names it and says how to
declare it; only a cycle of declared (or user-declared) feedthrough is an error. Jacobi
delays every connection by one step, so it has no loops and never refuses.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from cosim.core.catalog import KINDS, get_model
from cosim.core.errors import ConfigurationError
from cosim.engine.fmu_info import read_fmu

__all__ = ["Feedthrough", "Schedule", "feedthrough_of", "schedule", "KIND_RANK"]

#: the order in which components of each group report (only ties among equals)
KIND_RANK = {kind: i for i, kind in enumerate(KINDS)}


@dataclass(frozen=True)
class Feedthrough:
    """Whether a component's outputs depend directly on its inputs, and who says so."""

    direct: bool
    authority: str  # "user" | "declared" | "assumed"


def fmu_feedthrough(path: Path) -> Feedthrough:
    """What an FMU's modelDescription says about its outputs' dependencies on its inputs."""

    info = read_fmu(path)
    return Feedthrough(info.feedthrough, "assumed" if info.feedthrough_assumed else "declared")


def feedthrough_of(spec: object) -> Feedthrough:
    """The feedthrough of a :class:`cosim.engine.system.ComponentSpec`."""

    if getattr(spec, "feedthrough", None) is not None:
        return Feedthrough(bool(spec.feedthrough), "user")
    if spec.model is not None:
        return Feedthrough(bool(get_model(spec.model).feedthrough), "declared")
    return fmu_feedthrough(spec.fmu)


@dataclass(frozen=True)
class Schedule:
    """The evaluation order of one system under Gauss-Seidel.

    ``state_driven`` report first, then ``feedthrough`` in this order; ``broken`` lists
    components whose assumed feedthrough was dropped to break a loop (``warnings`` says
    so, for the user and result.json).
    """

    state_driven: tuple[str, ...]
    feedthrough: tuple[str, ...]
    broken: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()


def schedule(names: Sequence[str], kinds: Mapping[str, str], feedthrough: Mapping[str, Feedthrough],
             connections: Iterable[tuple[tuple[str, str], tuple[str, str]]], algorithm: str) -> Schedule:
    """Order the components ``names`` (system order breaks ties) for ``algorithm``.

    Raises
    ------
    ConfigurationError
        A loop of declared direct feedthrough under Gauss-Seidel.
    """
    position = {n: i for i, n in enumerate(names)}
    key = lambda n: (KIND_RANK.get(kinds.get(n, ""), len(KIND_RANK)), position[n])  # noqa: E731
    direct = {n for n in names if feedthrough[n].direct}
    if algorithm == "jacobi":
        return Schedule(tuple(sorted(set(names) - direct, key=key)), tuple(sorted(direct, key=key)))
    edges = [(src, dst) for (src, _), (dst, _) in connections]
    broken: list[str] = []
    warnings: list[str] = []
    while True:
        cycle = _find_cycle(sorted(direct, key=key), edges)
        if cycle is None:
            break
        assumed = [n for n in sorted(set(cycle), key=position.__getitem__) if feedthrough[n].authority == "assumed"]
        loop = " -> ".join(cycle)
        if not assumed:
            if len(cycle) == 2 and cycle[0] == cycle[1]:
                raise ConfigurationError(
                    f"algebraic loop: {cycle[0]} feeds its own input and its outputs depend on its inputs "
                    "(use algorithm = \"jacobi\" to delay the connection by one step)")
            raise ConfigurationError(
                f"algebraic loop between direct-feedthrough components: {loop} "
                "(use algorithm = \"jacobi\", or declare feedthrough = false for a component whose outputs "
                "do not depend on its inputs)")
        cut = assumed[0]
        direct.discard(cut)
        broken.append(cut)
        warnings.append(
            f"{cut}: its FMU gives no output dependencies, so it may feed its inputs straight through, "
            f"which closes the loop {loop}; it is run as not direct-feedthrough (its outputs depend on its "
            f"state only). Declare feedthrough = false for {cut} in the scenario to confirm this, "
            "or feedthrough = true with algorithm = \"jacobi\"")
    order: list[str] = []
    pending = sorted(direct, key=key)
    while pending:
        ready = next(n for n in pending if all(src in order or src not in direct or src == n
                                                for src, dst in edges if dst == n))
        order.append(ready)
        pending.remove(ready)
    return Schedule(tuple(sorted(set(names) - direct, key=key)), tuple(order), tuple(broken), tuple(warnings))


def _find_cycle(nodes: list[str], edges: list[tuple[str, str]]) -> list[str] | None:
    """A cycle among ``nodes`` (closing node repeated, ``[a, b, a]``), or None."""
    members = set(nodes)
    successors: dict[str, list[str]] = {n: [] for n in nodes}
    for src, dst in edges:
        if src in members and dst in members and dst not in successors[src]:
            successors[src].append(dst)
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in successors[node]:
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in nodes:
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None
