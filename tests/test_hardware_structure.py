"""The hardware package is a library: it never imports ssm_diagram/ or experiments/,
and hides no import inside a function."""

import ast
from pathlib import Path

import pytest

HARDWARE = Path(__file__).resolve().parents[1] / "hardware"
SOURCES = sorted(p for p in HARDWARE.rglob("*.py") if "generated" not in p.parts)


def _imports(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield node, [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node, [node.module]


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(HARDWARE)))
def test_hardware_imports_no_scenario_layer_and_nothing_locally(path):
    tree = ast.parse(path.read_text())
    for _node, names in _imports(tree):
        for name in names:
            assert not name.startswith(("ssm_diagram", "experiments")), (path, name)
    top_level = {id(node) for node in tree.body}
    local = [names for node, names in _imports(tree) if id(node) not in top_level]
    if path.name == "generate.py":          # lcm-gen lookup: lcm is optional there
        local = [n for n in local if n != ["lcm"]]
    assert not local, (path, local)
