"""docs/getting-started.md shows the main job's real output (issue 27.1), and it is today's.

The shown run is 40 pouring episodes (about 5 minutes); this test runs the first 10 in the
reproducible mode and checks the table's frame and header, its first row digit for
digit, and the comparison lines, which come from the task file.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tddp.core import reproducible

ROOT = Path(__file__).parents[2]
PAGE = ROOT / "docs" / "getting-started.md"
MARK = (
    "<!-- main job: tddp learn tasks/pouring/st5.yaml --episodes 40 "
    "--db runs/pouring-st5.sqlite -->"
)


def shown() -> list[str]:
    text = PAGE.read_text()
    assert MARK in text, "getting-started.md lost the main job's output"
    block = text.split(MARK, 1)[1].split("```text\n", 1)[1].split("```", 1)[0]
    return block.splitlines()


def cells(line: str) -> list[str]:
    """A table line's cells without the padding (frame lines become empty cells)."""
    return [cell.strip(" ━─") for cell in re.split(r"[│┃┏┳┓┡╇┩└┴┘]", line)]


def test_the_page_shows_numbers_not_placeholders():
    lines = shown()
    assert not any("..." in line or "…" in line for line in lines)
    rows = [line for line in lines if re.match(r"│ \d+-\d+ ", line)]
    assert [row.split("│")[1].strip() for row in rows] == ["1-10", "11-20", "21-30", "31-40"]
    assert lines[0] == "runs/pouring-st5.sqlite: 40 episodes run, 0 already done"


@pytest.mark.skipif(reproducible.supported() is not None, reason=str(reproducible.supported()))
def test_the_first_ten_episodes_print_what_the_page_shows(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != reproducible.SWITCH}
    done = subprocess.run(
        [sys.executable, "-m", "tddp.cli", "learn", str(ROOT / "tasks/pouring/st5.yaml"),
         "--episodes", "10", "--db", "runs/pouring-st5.sqlite"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    printed = done.stdout.splitlines()
    page = shown()
    assert printed[0] == "runs/pouring-st5.sqlite: 10 episodes run, 0 already done"
    # title, header and the row of episodes 1-10, cell by cell: the columns' widths
    # depend on the widest value of all the rows, and the page shows 40 episodes
    assert [cells(line) for line in printed[1:6]] == [cells(line) for line in page[1:6]]
    assert printed[6].startswith("└") and page[-7].startswith("└")  # the table's bottom
    assert printed[7] == page[-6]  # the reward scale
    assert printed[8].startswith("last 10 episodes (1-10): mean reward ")
    assert printed[9:] == page[-4:]  # what the task file declares to compare with
