"""atomic_open: the whole new file or the old one, never a part, and no temporary left."""

from __future__ import annotations

import pytest

from tddp.core.files import atomic_open


def test_a_clean_write_replaces_the_file(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old")
    with atomic_open(path) as handle:
        handle.write("new")
        assert path.read_text() == "old"  # readers see the old file until the end
    assert path.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_an_error_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old")
    with pytest.raises(RuntimeError, match="midway"):
        with atomic_open(path) as handle:
            handle.write("half")
            raise RuntimeError("midway")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]
