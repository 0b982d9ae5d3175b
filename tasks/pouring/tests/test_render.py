"""The matplotlib sphere-path picture works without any GL."""

from __future__ import annotations

from tddp_pouring.render import plot_paths


def test_sphere_paths_picture(over, tmp_path):
    path = tmp_path / "paths.png"
    plot_paths(over, path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 20_000


def _database(path, rewards):
    import tddp

    with tddp.Database(path) as database:
        for index, reward in enumerate(rewards):
            episode = database.begin_episode(index, 100 + index)
            database.record_observation(episode, "x0", [0.7, 0.0], [0.1 + index / 10])
            database.record_observation(episode, "x1", [0.7, 0.0, 0.1], [0.6 + index / 10, 0.4])
            database.finish_episode(episode, "done", total_reward=reward)


def test_render_takes_the_best_or_a_given_episode_from_a_database(tmp_path):
    import pytest
    import tddp

    from tddp_pouring.render import from_database

    path = tmp_path / "run.sqlite"
    _database(path, [0.1, 0.4, 0.2])
    seed, h_g, pour_x, pour_z, which = from_database(path, None)
    assert (seed, h_g, pour_x, pour_z) == (101, 0.2, 0.7, 0.4) and "best episode, 2" in which
    assert from_database(path, 3)[0] == 102
    with pytest.raises(tddp.TddpError, match="no finished episode 9"):
        from_database(path, 9)
    with pytest.raises(tddp.TddpError, match="no such database"):
        from_database(tmp_path / "none.sqlite", None)


def test_render_help_explains_every_option_with_examples(capsys):
    import pytest

    from tddp_pouring.render import main

    with pytest.raises(SystemExit):
        main(["--help"])
    shown = capsys.readouterr().out
    assert "examples:" in shown and "--db runs/pouring-st5.sqlite" in shown
    for option in ("--seed", "--out", "--h-g", "--pour-x", "--pour-z", "--db", "--episode"):
        line = next(l for l in shown.splitlines() if l.strip().startswith(option))
        assert len(line.split(None, 2)) == 3, line  # the option, its metavar and a help text


def test_render_refuses_a_skill_graph_episode(tmp_path):
    import pytest
    import tddp

    from tddp_pouring.render import from_database

    path = tmp_path / "skills.sqlite"
    with tddp.Database(path) as database:
        episode = database.begin_episode(0, 7)
        database.record_observation(episode, "x0", [0.7, 0.0], [0.3])
        database.record_observation(episode, "x1", [0.7, 0.0, 0.3], [0.55, 0.35])
        database.record_observation(episode, "shake", [0.0] * 5, [0.8, 0.07, 0.0])
        database.finish_episode(episode, "done", total_reward=0.3)
    with pytest.raises(tddp.TddpError, match=r"episode 1 is a skill-graph episode \(shake\)"):
        from_database(path, None)
