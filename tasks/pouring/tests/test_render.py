"""tddp-pouring-render: the sphere-path picture (no GL needed) and the command."""

from __future__ import annotations

import copy

import matplotlib.pyplot as plt
import numpy as np
import pytest
import tddp

import tddp_pouring
from tddp_pouring import PouringEpisode, simulate_pour
from tddp_pouring.pictures import paths_figure, plot_paths, receiver_positions
from tddp_pouring.render import from_database, main
from tddp_pouring.suite import pouring_suite

from .conftest import OVER


def test_sphere_paths_picture(over, tmp_path):
    path = tmp_path / "paths.png"
    plot_paths(over, path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 20_000


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_the_figure_is_readable(over):
    figure = paths_figure(over, material="bouncy", receiver="default")
    top, side = figure.axes[:2]
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    legend = figure.legends[0].get_window_extent(renderer)
    for axis in (top, side):  # the legend is off the views, so off the source box
        assert not _overlap(legend, axis.get_window_extent(renderer))
    title = figure._suptitle.get_text()
    assert "outcome x4: a_rcv = " in title and "neg_a_spill" in title and "of at best 0.55" in title
    labels = [line.get_label() for line in top.get_lines()]
    assert "receiver at the end (x4)" in labels and "source at the start" in labels
    # The receiver box at the end is drawn where the receiver's joint ended.
    end = receiver_positions(over)["end"]
    box = next(line for line in top.get_lines() if line.get_label() == "receiver at the end (x4)")
    assert np.allclose([np.mean(box.get_xdata()[:4]), np.mean(box.get_ydata()[:4])], end)
    plt.close(figure)


def test_one_sphere_flying_off_does_not_stretch_the_axes(over):
    flown = copy.copy(over)
    flown.positions = over.positions.copy()
    flown.positions[-50:, 0, 0] += 40.0  # one sphere leaves 40 m along x
    flown.qpos = over.qpos  # the receiver where it was
    figures = paths_figure(over), paths_figure(flown)
    normal, stretched = (figure.axes[0].get_xlim() for figure in figures)
    for figure in figures:
        plt.close(figure)
    assert normal[0] == stretched[0] and stretched[1] < normal[1] + 0.15, (normal, stretched)


def test_the_receiver_end_is_where_the_physics_left_it():
    episode = PouringEpisode()
    result = simulate_pour(0, *OVER, episode=episode)
    assert np.allclose(receiver_positions(result)["end"], episode.physics.receiver_position()[:2])


def _database(path, rewards, task=None):
    with tddp.Database(path, task_name=task and task.name, task_hash=task and task.hash) as db:
        for index, reward in enumerate(rewards):
            episode = db.begin_episode(index, 100 + index)
            db.record_observation(episode, "x0", [0.7, 0.0], [0.1 + index / 10])
            db.record_observation(episode, "x1", [0.7, 0.0, 0.1], [0.6 + index / 10, 0.4])
            db.finish_episode(episode, "done", total_reward=reward)


def test_render_takes_the_best_or_a_given_episode_from_a_database(tmp_path):
    path = tmp_path / "run.sqlite"
    _database(path, [0.1, 0.4, 0.2])
    best = from_database(path, None)
    assert (best.seed, best.h_g, best.pour_x, best.pour_z) == (101, 0.2, 0.7, 0.4)
    assert "best episode, 2" in best.which
    assert best.scene == {} and "names no task" in best.task
    assert from_database(path, 3).seed == 102
    with pytest.raises(tddp.TddpError, match="no finished episode 9"):
        from_database(path, 9)
    with pytest.raises(tddp.TddpError, match="no such database"):
        from_database(tmp_path / "none.sqlite", None)


def test_the_scene_comes_from_the_task_that_wrote_the_database(tmp_path):
    wide = tddp.load_task(pouring_suite()["st5-wide"])
    path = tmp_path / "wide.sqlite"
    _database(path, [0.3], wide)
    recorded = from_database(path, None)
    assert recorded.scene["receiver"] == "wide" and recorded.scene["material"] == "bouncy"
    assert "pouring-st5-wide" in recorded.task
    less = tmp_path / "less.yaml"
    import yaml

    less.write_text(yaml.safe_dump(pouring_suite()["st5-less-bouncy"]))
    named = from_database(path, None, task_file=less)
    assert named.scene["material"] == "less_bouncy" and str(less) in named.task


def test_render_refuses_a_skill_graph_episode(tmp_path):
    path = tmp_path / "skills.sqlite"
    with tddp.Database(path) as database:
        episode = database.begin_episode(0, 7)
        database.record_observation(episode, "x0", [0.7, 0.0], [0.3])
        database.record_observation(episode, "x1", [0.7, 0.0, 0.3], [0.55, 0.35])
        database.record_observation(episode, "shake", [0.0] * 5, [0.8, 0.07, 0.0])
        database.finish_episode(episode, "done", total_reward=0.3)
    with pytest.raises(tddp.TddpError, match=r"episode 1 is a skill-graph episode \(shake\)"):
        from_database(path, None)


def test_help_reads_as_tddp_with_examples(capsys):
    assert main(["--help"]) == 0
    shown = capsys.readouterr().out
    assert "Examples:" in shown and "tddp-pouring-render --db runs/pouring-st5.sqlite" in shown
    assert "<int>" not in shown and "<float>" not in shown and "<bool>" not in shown
    assert "[bouncy|less_bouncy|rough]" in shown
    for option in ("--db", "--episode", "--task", "--seed", "--h-g", "--pour-x", "--out"):
        line = next(l for l in shown.splitlines() if l.strip("│ ").startswith(option))
        assert len(line.strip("│ ").split(None, 2)) == 3, line  # option, value name, help


def test_render_from_a_database_with_its_scene(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(tddp_pouring, "USER_GL", "disable")  # no frames: paths.png only
    narrow = tddp.load_task(pouring_suite()["st5-narrow"])
    path = tmp_path / "narrow.sqlite"
    _database(path, [0.1, 0.4], narrow)
    assert main(["--db", str(path), "--out", str(tmp_path / "out")]) == 0
    shown = capsys.readouterr().out
    assert "the best episode, 2" in shown
    assert "receiver narrow (the bundled task 'pouring-st5-narrow')" in shown
    assert (tmp_path / "out" / "paths.png").stat().st_size > 20_000


def test_conflicting_options_are_refused(tmp_path, capsys):
    path = tmp_path / "run.sqlite"
    _database(path, [0.1])
    assert main(["--db", str(path), "--seed", "3"]) == 1
    assert "--seed: the episode comes from --db" in capsys.readouterr().err
    assert main(["--episode", "2"]) == 1
    assert "--episode needs --db" in capsys.readouterr().err


def test_help_paragraphs_are_wrapped_by_the_terminal(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "300")
    assert main(["--help"]) == 0
    lines = [" ".join(line.split()) for line in capsys.readouterr().out.splitlines()]
    paragraph = (
        "The episode is --seed with --h-g, --pour-x and --pour-z, or one of an episode "
        "database (--db); its scene (material, receiver and the receiver's start ranges) is "
        "the task's (--task, or the bundled variant that wrote the database); --material "
        "and --receiver override it."
    )
    assert paragraph in lines
