"""The import graph of semkp, read from the source (ast, no import is run).

- No circle among semkp's modules, counting every import: the ones at the top of a file,
  the ones inside functions and the ones under TYPE_CHECKING.
- No circle among its families either (semkp.augment, semkp.inference, semkp.robustness,
  ... and the top-level modules, each one node): data flows one way (docs/DESIGN.md).
- `semkp.train` reaches nothing of semkp.robustness: an experiment's post-training step is
  named in its config (`after_training`), not imported by training.
- No module is named with the prefix of a family (augment_*, robustness_*, fault_*):
  a family is a package.
"""
from __future__ import annotations

import ast
from pathlib import Path

SEMKP = Path(__file__).resolve().parent.parent / "semkp"


def _name(path: Path) -> str:
    parts = path.relative_to(SEMKP.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_name(p): p for p in sorted(SEMKP.rglob("*.py"))}


def _parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(2, len(parts))]  # not the root `semkp`


def imports_of(name: str) -> set[str]:
    """The semkp modules `name` imports (a package counts as its __init__), with the
    packages each import runs on the way (semkp.a.b runs semkp.a first), except the
    module's own packages, which are running already."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from its package
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in MODULES else module
                       for a in node.names]
        else:
            continue
        for t in targets:
            if t in MODULES and t != "semkp":
                found.add(t)
                found.update(p for p in _parents(t) if not (name == p or name.startswith(p + ".")))
    found.discard(name)
    return found


GRAPH = {name: imports_of(name) for name in MODULES}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of the graph (its nodes in order, the first repeated), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


#: Modules that are a family of their own: semkp.pretrained holds the bundled weights,
#: which semkp.inference loads (`ckpt=pretrained`), and its export command, which runs
#: them through semkp.inference.evaluate: the command stands above inference, the weights
#: below it.
#: The same for semkp.shape's command (`python -m semkp.shape`: store, __main__), which
#: loads a checkpoint through semkp.inference, whose predictor decodes with semkp.shape.
OWN_FAMILY = {"semkp.pretrained.export", "semkp.shape.store", "semkp.shape.__main__"}


def _family(name: str) -> str:
    return name if name in OWN_FAMILY else ".".join(name.split(".")[:2])


def test_no_import_circle_among_modules():
    assert _cycle(GRAPH) is None, " -> ".join(_cycle(GRAPH))


def test_no_import_circle_among_families():
    families: dict[str, set[str]] = {}
    for n, targets in GRAPH.items():
        families.setdefault(_family(n), set()).update(
            _family(t) for t in targets if _family(t) != _family(n))
    assert _cycle(families) is None, " -> ".join(_cycle(families))


def test_training_does_not_reach_the_robustness_package():
    seen, todo = set(), ["semkp.train"]
    while todo:
        n = todo.pop()
        if n not in seen:
            seen.add(n)
            todo.extend(GRAPH[n])
    assert not {n for n in seen if _family(n) == "semkp.robustness"}, \
        sorted(n for n in seen if _family(n) == "semkp.robustness")


def test_the_graph_is_read():  # the checks above would pass on an empty graph
    assert "semkp.robustness.command" in GRAPH["semkp.robustness"]
    assert {"semkp.inference", "semkp.robustness.faults"} <= GRAPH["semkp.robustness.run"]
    assert "semkp.augment.below_legs" in GRAPH["semkp.augment.cloud_end"]
    assert "semkp.augment.params" in GRAPH["semkp.augment.transforms"]  # and not back:
    assert _cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]


def test_no_module_named_with_a_family_prefix():
    bad = [str(p.relative_to(SEMKP.parent)) for p in SEMKP.rglob("*.py")
           if p.stem.startswith(("augment_", "robustness_", "fault_"))]
    assert not bad, bad
