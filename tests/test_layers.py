"""Import arrows point down: `navjax.config` imports no other navjax module, the robot package
does not import the world package (the world's scene is built around the robot), and the
policy protocol sits below its consumers. Read from the source (AST), nothing is imported."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "navjax"


def navjax_imports(path: Path) -> set[str]:
    """Every navjax module `path` imports, at any depth of the file (lazy imports included)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith("navjax")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("navjax"):
            found |= {f"{node.module}.{alias.name}" for alias in node.names} | {node.module}
    return found


def test_config_imports_no_navjax_module():
    assert navjax_imports(PACKAGE / "config.py") == set()


@pytest.mark.parametrize("path", sorted((PACKAGE / "robot").glob("*.py")), ids=lambda p: p.name)
def test_the_robot_package_does_not_import_the_world(path):
    assert not {m for m in navjax_imports(path) if m.startswith("navjax.world")}


def test_the_policy_protocol_imports_only_the_bundle():
    assert navjax_imports(PACKAGE / "policies.py") == {"navjax.agents.policy", "navjax.agents.policy.PolicyBundle"}
