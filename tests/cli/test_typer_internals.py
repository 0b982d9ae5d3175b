"""The typer internals that tddp/cli/common.py replaces exist, are replaced, and do what
the command line's help relies on; typer is pinned in pyproject.toml for them."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

import tddp
from tddp.cli import common

ROOT = Path(__file__).parents[2]


def test_the_installed_typer_is_the_pinned_one():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    (pin,) = [d for d in project["project"]["dependencies"] if d.startswith("typer")]
    low, high = re.fullmatch(r"typer>=(\d+\.\d+),<(\d+\.\d+)", pin).groups()
    version = tuple(int(p) for p in typer.__version__.split(".")[:2])
    assert tuple(map(int, low.split("."))) <= version < tuple(map(int, high.split(".")))


@pytest.mark.parametrize("owner, name", common.TYPER_INTERNALS, ids=lambda v: str(v))
def test_each_replaced_internal_is_tddps_own(owner, name):
    assert getattr(owner, name).__module__ == common.__name__


def test_a_missing_internal_is_one_clear_import_error():
    class Bare:
        pass

    with pytest.raises(ImportError, match=r"typer's Bare\.gone, which typer .* does not have"):
        common._replace(Bare, "gone", None)


def test_help_shows_cli_style_value_names_and_usage():
    demo = tddp.command_app()

    @demo.command()
    def run(path: Path, count: int = typer.Option(3, help="How many.")):
        """Run."""

    shown = CliRunner().invoke(demo, ["--help"], env={"COLUMNS": "200"})
    assert shown.exit_code == 0, shown.output
    assert "INTEGER" in shown.output and "<int>" not in shown.output
    assert "PATH" in shown.output.split("Usage:", 1)[1].splitlines()[0]
