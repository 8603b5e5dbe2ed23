"""Tests of the studio.excitation package itself: one concept per module, every public name
re-exported from the package, and imports between the modules that only point down to motion."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import studio.excitation as excitation
from studio.excitation import at2, motion, records, shaker, synthetic

MODULES = {"motion": motion, "at2": at2, "records": records, "synthetic": synthetic,
           "shaker": shaker}
# what each module may import from its siblings: data flows from motion outwards, no cycles
ALLOWED = {"motion": set(), "at2": {"motion"}, "records": {"at2", "motion"},
           "synthetic": {"motion"}, "shaker": {"motion"}}


def sibling_imports(module) -> set[str]:
    tree = ast.parse(Path(module.__file__).read_text())
    found = set()
    for node in ast.walk(tree):
        module = getattr(node, "module", None) or ""
        if isinstance(node, ast.ImportFrom) and module.startswith("studio.excitation"):
            found.add(module.removeprefix("studio.excitation").lstrip("."))
        elif isinstance(node, ast.Import):
            found |= {a.name.removeprefix("studio.excitation.") for a in node.names
                      if a.name.startswith("studio.excitation")}
    return found


def test_package_exports_exactly_the_modules_public_names():
    names = [name for mod in MODULES.values() for name in mod.__all__]
    assert len(names) == len(set(names)), "a public name is defined in two modules"
    assert sorted(excitation.__all__) == sorted(names)
    for mod in MODULES.values():
        for name in mod.__all__:
            assert getattr(excitation, name) is getattr(mod, name), name


@pytest.mark.parametrize("name", sorted(MODULES))
def test_modules_import_only_downwards(name):
    assert sibling_imports(MODULES[name]) <= ALLOWED[name]


def test_public_classes_and_functions_live_in_their_module():
    for modname, mod in MODULES.items():
        for name in mod.__all__:
            obj = getattr(mod, name)
            if callable(obj):
                assert obj.__module__ == f"studio.excitation.{modname}", name
