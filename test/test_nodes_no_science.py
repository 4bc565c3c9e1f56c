"""The nodes hold no science: geometry, trigonometry and calculus live in wheelchair_ros.analysis
and wheelchair_ros.model, where live and offline share them. A node only translates messages
(unit conversions at the clinical boundary, np.degrees / np.radians, are translation)."""

from __future__ import annotations

import ast
from pathlib import Path

NODES = Path(__file__).resolve().parents[1] / "wheelchair_ros" / "nodes"
SCIENCE = {"linalg", "cross", "dot", "einsum", "inner", "outer", "arctan2", "arctan", "arcsin", "arccos", "sin", "cos",
           "tan", "hypot", "sqrt", "gradient", "diff", "unwrap", "atan2", "atan", "asin", "acos", "dist", "norm",
           "svd", "cumsum", "trapz", "interp"}
MODULES = {"np", "numpy", "math", "scipy"}


def science_calls(source: str) -> list[str]:
    """``module.function`` (or ``np.linalg.x``) names of the calls of numerical science in ``source``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            chain, base = [], node.func
            while isinstance(base, ast.Attribute):
                chain.append(base.attr)
                base = base.value
            if isinstance(base, ast.Name) and base.id in MODULES and SCIENCE & set(chain):
                found.append((node.lineno, ".".join([base.id, *reversed(chain)]) + f" (line {node.lineno})"))
        elif isinstance(node, ast.ImportFrom):
            names = [a.name for a in node.names]
            if (node.module or "").split(".")[0] in ("scipy", "math", "numpy") and SCIENCE & set(names):
                found.append((node.lineno, f"from {node.module} import {', '.join(names)} (line {node.lineno})"))
    found = [text for _, text in sorted(found)]
    return found


def test_the_checker_finds_science():
    assert science_calls("import numpy as np\nx = np.linalg.norm(v)\ny = math.atan2(a, b)\nz = np.arctan2(1, 2)\n"
                         "from math import hypot\n") == ["np.linalg.norm (line 2)", "math.atan2 (line 3)",
                                                         "np.arctan2 (line 4)", "from math import hypot (line 5)"]
    assert science_calls("v = np.degrees(x)\nw = np.isfinite(x).all()\n") == []


def test_no_node_module_computes_science():
    offenders = {p.name: calls for p in sorted(NODES.glob("*.py")) if (calls := science_calls(p.read_text()))}
    assert offenders == {}, offenders
