"""The library stays layered: frames → airframe/dynamics → envs/transforms → recipes (outside the package)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "torchquad"
LAYER = {"frames": 0, "airframe": 1, "dynamics": 1, "envs": 2, "transforms": 2}


def _layer_of(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] == "recipes":
        return 3
    if parts[0] == "torchquad" and len(parts) > 1:
        return LAYER.get(parts[1])
    return None


def _imports(path: Path) -> list[str]:
    package = ["torchquad", *path.relative_to(PACKAGE).with_suffix("").parts[:-1]]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
                found += [mod] if node.module else [f"{mod}.{a.name}" for a in node.names]
            elif node.module:
                found.append(node.module)
    return found


def test_no_module_imports_a_layer_above_it():
    violations = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE)
        own = LAYER.get(rel.parts[0].removesuffix(".py"))
        if own is None:  # the package __init__ re-exports the lower layers only
            own = 1
        for module in _imports(path):
            layer = _layer_of(module)
            if layer is not None and layer > own:
                violations.append(f"{rel} imports {module}")
    assert not violations, violations


def test_the_checker_sees_relative_and_absolute_imports():
    probe = PACKAGE / "frames.py"
    assert "torch" in _imports(probe)
    # `from ..airframe import x` (two dots) and `from . import _step_kernel` (a module by name)
    assert "torchquad.airframe" in _imports(PACKAGE / "transforms" / "delay.py")
    assert "torchquad.envs._step_kernel" in _imports(PACKAGE / "envs" / "point_to_point.py")
    # and a breach is reported: a frames module importing the env layer would sit above its own layer
    assert _layer_of("torchquad.envs.point_to_point") > LAYER["frames"]
