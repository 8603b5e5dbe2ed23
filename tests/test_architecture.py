"""The layout shows the pipeline: data flows one way between studio's packages, no import
cycles, no importlib between studio's own modules, no paper constant below ``studio.paper``."""

import ast
import re
from pathlib import Path

import pytest

STUDIO = Path(__file__).resolve().parent.parent / "studio"

#: the layers, bottom first; a module may import from its own layer or the ones before it
LAYERS = [
    {"errors", "fileio", "interrupts", "jit", "parallel"},
    {"models"},
    {"settings"},
    {"problem"},
    {"excitation", "synthesis"},
    {"controllers"},
    {"metrics", "frontier"},
    {"report"},  # names, intensity measures, figures, the HTML page, progress: presentation of the layers above
    {"simulation"},
    {"identification"},  # its chirp experiment runs in the simulator
    {"bound"},  # the clairvoyant bound replays its optimum in the simulator
    {"codegen"},
    {"study", "tuning"},
    {"paper"},
    {"api", "cli", "__init__", "__main__"},
]
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}
#: imports made when a function runs, not at import time, that point up the layers, each with its why
DEFERRED_UPWARD: set[tuple[str, str]] = set()  # none today


def modules():
    for path in sorted(STUDIO.rglob("*.py")):
        rel = path.relative_to(STUDIO.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def imports(path: Path):
    """(imported studio module, at module level?) for every import statement in the file."""
    tree = ast.parse(path.read_text())
    top = {id(n) for n in tree.body}
    typing_only = {id(n) for block in tree.body if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test)
                   for n in ast.walk(block)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # "from pkg import mod" imports the submodule; "from mod import name" the module
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in ALL else node.module
                     for a in node.names]
        else:
            continue
        for name in names:
            if name == "studio" or name.startswith("studio."):
                yield name, id(node) in top


ALL = dict(modules())


def resolve(name: str) -> str | None:
    while name and name not in ALL:
        name = name.rpartition(".")[0]
    return name or None


def test_no_importlib_between_studio_modules():
    for module, path in ALL.items():
        text = path.read_text()
        assert not re.search(r"import_module|__import__\(", text), f"{module} loads modules through importlib"


@pytest.mark.parametrize("module", sorted(ALL))
def test_imports_follow_the_layers(module):
    mine = RANK[package(module)]
    for name, at_top in imports(ALL[module]):
        target = resolve(name)
        if target is None or target == "studio":
            continue
        theirs = RANK[package(target)]
        if theirs > mine:
            key = (module, ".".join(target.split(".")[:2]))
            assert not at_top and key in DEFERRED_UPWARD, \
                f"{module} (layer {package(module)}) imports {target} (layer {package(target)}), further down the pipeline"


def test_no_import_cycles_at_module_level():
    def parent(a, b):  # a submodule importing its own package's __init__ is how packages work
        return a.startswith(b + ".")

    graph = {m: {resolve(n) for n, top in imports(p) if top and resolve(n) not in (None, m) and not parent(m, resolve(n))}
             for m, p in ALL.items()}
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for n in graph.get(m, ()):
            if n == "studio" or n is None:
                continue
            if state.get(n) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack + [n]))
            if n not in state:
                visit(n, stack + [n])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [m])


def test_library_below_paper_holds_no_paper_constant():
    """The paper's identified damper values live in its problem file and in studio.paper only."""
    pattern = re.compile(r"\b0\.35\b.*\b0\.05\b|\b26\.7\b")
    for module, path in ALL.items():
        if package(module) == "paper":
            continue
        assert not pattern.search(path.read_text()), f"{module} holds the paper's damper values"
