"""The matplotlib sphere-path picture works without any GL."""

from __future__ import annotations

from tddp_pouring.render import plot_paths


def test_sphere_paths_picture(over, tmp_path):
    path = tmp_path / "paths.png"
    plot_paths(over, path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 20_000
