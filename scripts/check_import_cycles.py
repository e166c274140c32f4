#!/usr/bin/env python3
"""No import cycle between the modules of one room: for every package of src/, its children (modules and
subpackages, each standing for everything under it) must import each other without a cycle. Imports
inside functions count (grimp, import-linter's graph).

    check_import_cycles.py [PACKAGE ...]     (default: every package of src/)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]


def room_graph(graph, package: str) -> dict[str, set[str]]:
    """The children of ``package`` and, for each, the siblings that it (or anything under it) imports."""
    children = sorted(graph.find_children(package))
    owner = {}
    for child in children:
        owner[child] = child
        for descendant in graph.find_descendants(child) if graph.find_children(child) else ():
            owner[descendant] = child
    edges = {child: set() for child in children}
    for module, child in owner.items():
        for imported in graph.find_modules_directly_imported_by(module):
            target = owner.get(imported)
            if target is not None and target != child:
                edges[child].add(target)
    return edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in edges[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("packages", nargs="*")
    args = parser.parse_args(argv)
    packages = args.packages or sorted(manifest.parent.name for manifest in (ROOT / "src").glob("*/package.xml"))
    graph = grimp.build_graph(*packages)
    found = []
    for top in packages:
        for package in sorted({top, *graph.find_descendants(top)}):
            if graph.find_children(package):
                found += [f"{package}: {' <-> '.join(c)}" for c in cycles(room_graph(graph, package))]
    print("\n".join(f"import cycle in {line}" for line in found) if found
          else f"no import cycle inside any room of {', '.join(packages)}")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
