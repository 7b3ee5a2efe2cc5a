"""The code's layers import one way, and no module imports itself through others.

`make lint` runs import-linter on the layers contract in pyproject.toml (kernel <- functional
half <- components <- machine <- analysis <- experiments <- CLI). This test adds what a layers
contract cannot see: a cycle between modules of one layer. Function-local imports count; only
imports under ``if TYPE_CHECKING:`` are left out (they never run).
"""

from __future__ import annotations

import grimp
import pytest

PACKAGES = ("streamray_des", "components", "workloads", "scenes", "experiments")


def import_cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Each strongly connected set of two or more modules (Tarjan's algorithm, iterative)."""
    order: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    for root in sorted(graph.modules):
        if root in order:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        order[root] = low[root] = len(order)
        stack.append(root)
        on_stack.add(root)
        while work:
            module, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in order:
                    order[child] = low[child] = len(order)
                    stack.append(child)
                    on_stack.add(child)
                    imported = sorted(graph.find_modules_directly_imported_by(child))
                    work.append((child, iter(imported)))
                elif child in on_stack:
                    low[module] = min(low[module], order[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[module])
            if low[module] == order[module]:
                members = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    members.append(member)
                    if member == module:
                        break
                if len(members) > 1:
                    cycles.append(sorted(members))
    return cycles


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    return grimp.build_graph(*PACKAGES, exclude_type_checking_imports=True)


def test_no_module_imports_itself_through_others(graph: grimp.ImportGraph) -> None:
    assert import_cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    toy = grimp.ImportGraph()
    for name in ("pkg", "pkg.a", "pkg.b", "pkg.c", "pkg.d"):
        toy.add_module(name)
    toy.add_import(importer="pkg.a", imported="pkg.b")
    toy.add_import(importer="pkg.b", imported="pkg.c")
    toy.add_import(importer="pkg.c", imported="pkg.a")
    toy.add_import(importer="pkg.c", imported="pkg.d")
    assert import_cycles(toy) == [["pkg.a", "pkg.b", "pkg.c"]]
