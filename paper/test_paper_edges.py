"""The edges of paper/: its scripts and tests use tddp only through its public surface.

Every Python file here may import the standard library, numpy, scipy, matplotlib, yaml,
pytest, the files of its own folder (by their bare names, as Python imports a script's
neighbours), and from tddp only ``tddp``'s, ``tddp.experiments``' and ``tddp_pouring``'s
public names (their ``__all__``). None of them puts anything on ``sys.path`` or reads
from bench/ or tests/.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

import tddp
import tddp.experiments

HERE = Path(__file__).resolve().parent
FILES = sorted(p for p in HERE.rglob("*.py") if "__pycache__" not in p.parts)
THIRD_PARTY = {"numpy", "scipy", "matplotlib", "yaml", "pytest"}
OUTSIDE = "bench tests".split()  # folders not to read from (split: not a literal here)


def public_names() -> dict[str, set[str]]:
    import tddp_pouring

    return {
        "tddp": set(tddp.__all__),
        "tddp.experiments": set(tddp.experiments.__all__),
        "tddp_pouring": set(tddp_pouring.__all__),
    }


def problems(path: Path, public: dict[str, set[str]]) -> list[str]:
    """What ``path`` imports or touches beyond paper/'s edges, one line each."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    neighbours = {p.stem for p in path.parent.glob("*.py")}
    allowed = set(sys.stdlib_module_names) | THIRD_PARTY | neighbours
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imports = [(alias.name, None) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                out.append(f"line {node.lineno}: a relative import")
                continue
            imports = [(node.module, alias.name) for alias in node.names]
        elif isinstance(node, ast.Attribute) and node.attr == "path":
            if isinstance(node.value, ast.Name) and node.value.id == "sys":
                out.append(f"line {node.lineno}: sys.path")
            continue
        elif isinstance(node, ast.Constant) and node.value in OUTSIDE:
            out.append(f"line {node.lineno}: a path into {node.value}/")
            continue
        else:
            continue
        for module, name in imports:
            top = module.split(".")[0]
            if top in ("tddp", "tddp_pouring"):
                if module not in public:
                    out.append(f"line {node.lineno}: imports {module}, not a public module")
                elif name is not None and name not in public[module]:
                    out.append(f"line {node.lineno}: {module}.{name} is not public")
            elif top not in allowed:
                out.append(f"line {node.lineno}: imports {module}")
    return out


def test_there_are_scripts_and_tests_to_check():
    names = {p.name for p in FILES}
    assert {"chain_outliers.py", "models.py", "test_why_st5.py", "status.py"} <= names


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(HERE)))
def test_the_file_keeps_to_the_public_surface(path):
    found = problems(path, public_names())
    assert not found, f"paper/{path.relative_to(HERE)}: " + "; ".join(found)


def test_the_check_finds_each_kind_of_crossing(tmp_path):
    script = tmp_path / "script.py"
    script.write_text(
        "import sys\n"
        "from tddp.core.learning import warm_start\n"
        "from tddp.experiments.statistics import wilson\n"
        "from tddp.experiments import comparison_rows\n"
        "import networkx\n"
        "sys.path.insert(0, 'bench')\n"
        "from tddp import learn\n"
        "from tddp.experiments import wilson as w\n",
        encoding="utf-8",
    )
    found = problems(script, public_names())
    assert sorted(found) == [
        "line 2: imports tddp.core.learning, not a public module",
        "line 3: imports tddp.experiments.statistics, not a public module",
        "line 4: tddp.experiments.comparison_rows is not public",
        "line 5: imports networkx",
        "line 6: a path into bench/",
        "line 6: sys.path",
    ]
