"""The layering of docs/architecture.md: import-linter's contracts (pyproject.toml) hold."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_are_kept():
    # The same check as `lint-imports` on the command line, from the project's config.
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from importlinter.cli import lint_imports; "
            "sys.exit(lint_imports(no_cache=True, no_logo=True))",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_the_protocols_module_imports_nothing_of_tddp():
    graph = grimp.build_graph("tddp")
    imported = graph.find_modules_directly_imported_by("tddp.core.protocols")
    assert not {m for m in imported if m.split(".")[0] == "tddp"}
