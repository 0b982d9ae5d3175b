"""Every relative link of the repository's Markdown names a committed file.

The pages read on a code host as well as in the built site: a link to a page that only a
build writes, or to a file that moved, is a broken link on the code host.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
PAGES = sorted(
    [
        ROOT / "README.md",
        *(ROOT / "docs").rglob("*.md"),
        *(ROOT / "tasks").rglob("README.md"),
        *(ROOT / "examples").rglob("*.md"),
        *(ROOT / "paper").rglob("README.md"),
    ]
)
LINK = re.compile(r"\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)
CODE = re.compile(r"`[^`\n]*`")


def relative_links(page: Path) -> list[str]:
    """The link targets of ``page`` outside code, without web addresses or in-page anchors."""
    text = CODE.sub("", FENCE.sub("", page.read_text(encoding="utf-8")))
    return [
        target
        for target in LINK.findall(text)
        if not re.match(r"[a-z][a-z0-9+.-]*:", target) and not target.startswith("#")
    ]


def test_the_pages_have_links_to_check():
    assert sum(len(relative_links(page)) for page in PAGES) > 50


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_names_a_committed_file(page):
    broken = [
        target
        for target in relative_links(page)
        if not (page.parent / target.split("#", 1)[0]).resolve().exists()
    ]
    assert not broken, f"{page.relative_to(ROOT)} links to missing files: {broken}"


def test_the_new_task_skeleton_points_at_pages_that_exist():
    from tddp import scaffold

    text = Path(scaffold.__file__).read_text(encoding="utf-8")
    pages = set(re.findall(r"docs/[\w./-]+\.md", text))
    assert pages, "the skeleton names no documentation page"
    missing = sorted(page for page in pages if not (ROOT / page).is_file())
    assert not missing, f"tddp new-task's skeleton names missing pages: {missing}"
