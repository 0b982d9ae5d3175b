"""`tddp plot` writes every figure with labelled axes; malformed experiment files give
located errors (file, line, field)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tddp.cli import app
from tddp.core.errors import ValidationError
from tddp.experiments import load_experiment, run_experiment
from tddp.experiments.plots import draw, moving_average, plot_results

DATA = Path(__file__).parent / "data"
TASK = (DATA.parent.parent / "data" / "learn-task.yaml").resolve()


@pytest.fixture(scope="module", params=["online", "offline"])
def results(request, tmp_path_factory):
    directory = tmp_path_factory.mktemp(request.param)
    experiment = load_experiment(DATA / f"{request.param}.yaml")
    report = run_experiment(
        experiment, directory, {"plugin": "local", "workers": 0}, progress=False
    )
    assert not report.failed
    return request.param, directory


def test_every_figure_is_written_non_empty_with_labelled_axes(results, tmp_path):
    kind, directory = results
    figures = draw(directory)
    assert set(figures) == ({"curves", "surface"} if kind == "online" else {"bars", "surface"})
    for name, figure in figures.items():
        axes = [a for a in figure.axes if a.get_label() != "<colorbar>"]
        assert axes, name
        for axis in axes:
            assert axis.get_xlabel() and axis.get_ylabel(), (name, axis.get_title())
            assert axis.has_data(), name
    written = plot_results(directory, tmp_path)
    assert sorted(p.suffix for p in written) == [".png", ".png", ".svg", ".svg"]
    assert all(p.stat().st_size > 5000 for p in written)


def test_cli_plot_with_a_chosen_surface(results, tmp_path):
    kind, directory = results
    outcome = CliRunner().invoke(
        app, ["plot", str(directory), "--out", str(tmp_path), "--stage", "start",
              "--x", "u", "--y", "p"],
    )  # fmt: skip
    assert outcome.exit_code == 0, outcome.output
    assert len(list(tmp_path.glob("*-surface.png"))) == 1


def test_moving_average_skips_failed_episodes():
    values = [1.0, float("nan"), 3.0, 5.0]
    assert moving_average(values, 2).tolist() == [1.0, 1.0, 3.0, 4.0]


def write(tmp_path, text: str) -> Path:
    path = tmp_path / "exp.yaml"
    path.write_text(textwrap.dedent(text).replace("TASK", str(TASK)))
    return path


GOOD = """\
    name: x
    task: TASK
    kind: online
    trials: 2
    online: {episodes: 3}
    conditions:
      A:
      B: {planner: {samples: 8}}
"""


@pytest.mark.parametrize(
    "change, where, words",
    [
        (("trials: 2", "trails: 2"), "exp.yaml:4: trails:", "unknown key"),
        (("trials: 2", "trials: -1"), "exp.yaml:4: trials:", "greater than or equal to 1"),
        (("kind: online", "kind: offlne"), "exp.yaml:3: kind:", "'offline'"),
        (("online: {episodes: 3}", "offline: {model_sets: {M: 3}}"), "exp.yaml:3: kind:",
         "needs an `online` block"),
        (("samples: 8", "samples: many"), "exp.yaml:8: conditions.B.planner.samples:",
         "valid integer"),
        (("samples: 8", "smaples: 8"), "exp.yaml:8: conditions.B.planner.smaples:",
         "unknown key"),
        (("B: {planner", "B: {task: nowhere.yaml, planner"), "exp.yaml:8: conditions.B.task:",
         "no such task file"),
        (("B: {planner: {samples: 8}}", "B: {models: {linear: {A: [[1.0]]}}}"),
         "exp.yaml:8: conditions.B.models.linear:", "no process"),
        (("B: {planner: {samples: 8}}",
          "B: {override: {stages: {start: {state: {p: [1, 0, 2]}}}}}"),
         "exp.yaml:8: conditions.B.override.stages.start.state.p", ""),
        (("conditions:", "defaults: {task: other.yaml}\n    conditions:"),
         "exp.yaml:6: defaults.task:", "cannot name a task file"),
        (("conditions:", "executor: {plugin: dusk}\n    conditions:"),
         "exp.yaml:6: executor.plugin:",
         "did you mean 'dask'"),
    ],
)  # fmt: skip
def test_malformed_experiment_gives_a_located_error(tmp_path, change, where, words):
    old, new = change
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ValidationError) as caught:
        load_experiment(path)
    text = str(caught.value)
    assert str(tmp_path / where) in text, text
    assert words in text, text


def test_an_error_in_the_task_file_points_into_the_task_file(tmp_path):
    task = tmp_path / "task.yaml"
    task.write_text(TASK.read_text().replace("samples: 64", "samples: -3"))
    path = write(tmp_path, GOOD.replace("TASK", "task.yaml"))
    path.write_text(path.read_text().replace(str(TASK), "task.yaml"))
    with pytest.raises(ValidationError) as caught:
        load_experiment(path)
    assert f"{task}:16: planner.samples:" in str(caught.value)


def test_cli_reports_located_errors_and_exit_1(tmp_path):
    path = write(tmp_path, GOOD.replace("trials: 2", "trails: 2"))
    outcome = CliRunner().invoke(app, ["experiment", str(path), "--check"])
    assert outcome.exit_code == 1
    assert f"{path}:4: trails: unknown key" in outcome.output


def test_cli_check_accepts_the_pouring_experiments():
    pytest.importorskip("tddp_pouring")
    folder = DATA.parent.parent.parent / "tasks" / "pouring" / "experiments"
    files = sorted(folder.glob("*.yaml"))
    assert len(files) >= 6
    for path in files:
        outcome = CliRunner().invoke(app, ["experiment", str(path), "--check"])
        assert outcome.exit_code == 0, outcome.output


def test_surface_panels_share_one_colour_scale_and_state_what_is_held(results):
    kind, directory = results
    figure = draw(directory)["surface"]
    panels = [a for a in figure.axes if a.get_label() != "<colorbar>"]
    colorbars = [a for a in figure.axes if a.get_label() == "<colorbar>"]
    assert len(colorbars) == 1  # one scale for every panel
    levels = {tuple(np.round(c.levels, 12)) for a in panels for c in a.collections[:1]
              if hasattr(c, "levels")}  # fmt: skip
    assert len(levels) <= 1
    if len(panels) > 1:  # two columns, not a strip
        assert len({round(a.get_position().x0, 3) for a in panels}) == 2
    legend = figure.legends[0].get_texts()[0].get_text()
    assert "observed samples" in legend
    # What is held has its own place: below the panels (or each panel), not in a title.
    notes = figure.get_supxlabel() + " ".join(t.get_text() for a in panels for t in a.texts)
    assert "held at the samples' medians" in notes or "nothing else held fixed" in notes
    titles = figure.get_suptitle() + " ".join(
        a.get_title(loc=where) for a in panels for where in ("left", "center", "right")
    )
    assert "held" not in titles


def test_curves_mark_the_early_windows_and_can_draw_every_trial(results):
    kind, directory = results
    if kind != "online":
        pytest.skip("learning curves are drawn for on-line experiments")
    from tddp.experiments.plots import curves_figure, load_results

    experiment, runs = load_results(directory)
    plain = curves_figure(experiment, runs, window=3, per_trial=False)
    labels = plain.axes[0].get_legend_handles_labels()[1]
    assert any("episodes 1-2: averaged over fewer than 3" in label for label in labels)
    styles = {line.get_linestyle() for line in plain.axes[0].get_lines()}
    assert len(styles) == len(labels) - 1  # one line style per condition
    every = curves_figure(experiment, runs, window=3, per_trial=True)
    assert len(every.axes[0].get_lines()) == len(plain.axes[0].get_lines()) + len(runs)


def test_surface_draws_one_row_per_trial_on_one_colour_scale(results):
    kind, directory = results
    from tddp.experiments.plots import load_results

    trials = {r["trial"] for r in load_results(directory)[1]}
    assert len(trials) >= 2
    figure = draw(directory, surface={"trials": "all"})["surface"]
    panels = [a for a in figure.axes if a.get_label() != "<colorbar>"]
    titles = sorted(a.get_title() for a in panels)
    conditions = {t.rsplit(" (trial", 1)[0] for t in titles}
    assert {int(t.rsplit("(trial ", 1)[1][:-1]) for t in titles} == trials  # every trial
    assert len(panels) == len(trials) * len(conditions)
    rows = {round(a.get_position().y0, 3) for a in panels}
    columns = {round(a.get_position().x0, 3) for a in panels}
    assert len(rows) == len(trials) and len(columns) == len(conditions)  # a row per trial
    limits = {tuple(np.round(a.collections[0].get_clim(), 9)) for a in panels}
    assert len(limits) == 1  # one colour scale across every panel
    assert len([a for a in figure.axes if a.get_label() == "<colorbar>"]) == 1
    one = draw(directory, surface={"trials": [1]})["surface"]
    assert all("(trial 1)" in a.get_title() for a in one.axes if a.get_label() != "<colorbar>")


def test_surface_axes_and_held_values_carry_the_task_units(tmp_path):
    import tddp
    from tddp.experiments.plots.estimate import axis_label
    from tddp.experiments.plots.surface import _held

    path = tmp_path / "units.yaml"
    path.write_text(
        TASK.read_text().replace(
            "    action: {u: [-1.0, 1.0]}\n",
            "    action: {u: [-1.0, 1.0]}\n    units: {p: m, u: m/s}\n",
        )
    )
    task = tddp.load_task(path)
    assert task.hash == tddp.load_task(TASK).hash  # units describe, they do not define
    assert axis_label(task, "start", "state", 0) == "start state p [m]"
    assert axis_label(task, "start", "action", 0) == "start action u [m/s]"
    assert axis_label(task, "end", "state", 0) == "end state r"  # none declared
    assert "start.p = 0.25 m" in _held({"start.p": 0.25}, {"start.p": "m"}, 100)


def test_units_must_name_a_dimension_of_the_stage(tmp_path):
    import tddp

    path = tmp_path / "bad.yaml"
    path.write_text(
        TASK.read_text().replace(
            "    action: {u: [-1.0, 1.0]}\n", "    action: {u: [-1.0, 1.0]}\n    units: {pp: m}\n"
        )
    )
    with pytest.raises(ValidationError) as caught:
        tddp.load_task(path)
    assert "bad.yaml:7" in str(caught.value) and "did you mean 'p'" in str(caught.value)


@pytest.mark.parametrize(
    "surface, words",
    [
        (
            "{stage: start, x: p, y: u, trials: [0, 5]}",
            "no trial 5; the experiment has trials 0..1",
        ),
        ("{stage: start, x: p, y: u, trial: 1, trials: all}", "give trial (one) or trials"),
        ("{stage: start, x: p, y: u, trials: some}", "plots.surface.trials"),
    ],
)
def test_surface_trials_are_checked(tmp_path, surface, words):
    path = write(tmp_path, GOOD + f"    plots:\n      surface: {surface}\n")
    with pytest.raises(ValidationError) as caught:
        load_experiment(path)
    assert words in str(caught.value), str(caught.value)


def test_cli_plot_refuses_malformed_trials(results, tmp_path):
    kind, directory = results
    outcome = CliRunner().invoke(app, ["plot", str(directory), "--trials", "0,x"])
    assert outcome.exit_code == 1 and "--trials must be all or numbers" in outcome.output


def test_held_values_wrap_between_terms_never_inside_one():
    from tddp.experiments.plots.surface import _held

    names = ["rcv_y", "h_g", "pour_z", "rcv_x", "flow_var", "a_rcv", "neg_a_spill", "v_rcv"]
    values = [-0.000642, 0.178, 0.447, 0.711, 1.5e-05, 0.25, -0.0125, 0.03]
    fixed = {f"x1.{n}": v for n, v in zip(names, values, strict=True)}
    units = {"x1.flow_var": "m²", "x1.h_g": "m"}
    text = _held(fixed, units, 60)
    lines = text.splitlines()
    assert len(lines) > 2 and lines[0].startswith("held at the samples' medians: x1.")
    lines[0] = lines[0].removeprefix("held at the samples' medians:")
    terms = [t.strip() for line in lines for t in line.rstrip(",").split(",")]
    expected = [f"{k} = {v:.3g}" + (f" {units[k]}" if k in units else "") for k, v in fixed.items()]
    assert terms == expected  # every line ends between two terms
    assert all(len(line) <= 60 for line in lines)


@pytest.fixture(scope="module")
def sum_and_ucb(tmp_path_factory):
    """One trial of a Sum and a UCB condition of the analytic task, with a surface."""
    directory = tmp_path_factory.mktemp("ucb")
    path = directory / "ucb.yaml"
    path.write_text(
        f"name: sum-and-ucb\ntask: {TASK}\nkind: online\ntrials: 1\nseed: 7\n"
        "online: {episodes: 6}\nconditions:\n  Sum/Random:\n"
        "  UCB/Random: {evaluation: {kind: ucb, f_ucb: 1.0}}  # the upper confidence bound\n"
        "plots:\n  surface: {stage: start, x: p, y: u, grid: 7}\n"
    )
    report = run_experiment(
        load_experiment(path), directory / "out", {"plugin": "local", "workers": 0}, progress=False
    )
    assert not report.failed
    return directory / "out"


def test_a_ucb_panel_gets_its_own_labelled_colour_scale_with_round_ticks(sum_and_ucb):
    figure = draw(sum_and_ucb)["surface"]
    panels = {a.get_title(): a for a in figure.axes if a.get_label() != "<colorbar>"}
    bars = [a for a in figure.axes if a.get_label() == "<colorbar>"]
    assert len(bars) == 2  # one per quantity: Σ E[R] and the UCB
    labels = sorted(bar.get_ylabel() for bar in bars)
    assert "Σ E[R] (sum, Eq. 1)" in labels[0] + labels[1]
    assert any("UCB, Eq. 2" in label and "f_UCB" not in label for label in labels)
    assert all(label.startswith("J at start = ") and "total reward" in label for label in labels)
    sums, ucb = panels["Sum/Random (trial 0)"], panels["UCB/Random (trial 0)"]
    assert sums.collections[0].norm is not ucb.collections[0].norm  # separate scales
    for bar in bars:
        low, high = bar.get_ylim()
        ticks = [t for t in bar.get_yticks() if low - 1e-12 <= t <= high + 1e-12]
        assert len(ticks) >= 3
        step = np.diff(ticks)
        assert np.allclose(step, step[0])  # evenly spaced ...
        mantissa = step[0] / 10 ** np.floor(np.log10(step[0]))
        assert any(np.isclose(mantissa, m) for m in (1, 2, 2.5, 5))  # ... at round values
        assert np.allclose(np.round(np.asarray(ticks) / step[0]), np.asarray(ticks) / step[0])


def test_one_quantity_keeps_one_colour_bar_over_every_panel(results):
    kind, directory = results
    figure = draw(directory)["surface"]
    bars = [a for a in figure.axes if a.get_label() == "<colorbar>"]
    assert len(bars) == 1 and "one scale for all panels" in bars[0].get_ylabel()


def test_curves_explain_each_condition_and_mark_the_declared_rewards(sum_and_ucb):
    import json

    from tddp.experiments.plots import curves_figure, load_results

    experiment, runs = load_results(sum_and_ucb)
    described = {c["name"]: c["description"] for c in experiment["conditions"]}
    assert described == {
        "Sum/Random": "the task as written",
        "UCB/Random": "evaluation.kind = ucb, evaluation.f_ucb = 1.0; the upper confidence bound",
    }
    plain = curves_figure(experiment, runs)
    legend = [t.get_text() for t in plain.legends[0].get_texts()]
    assert any(t.startswith("UCB/Random (1 trials): evaluation.kind = ucb") for t in legend)
    assert not any("reward" in t for t in legend)  # the task declares no reward levels
    for run in runs:
        task = run["configuration"]["task"]
        task["best_reward"] = 0.55
        task["reward_reference"] = {"reachable": 0.35}
    marked = curves_figure(experiment, runs)
    levels = {
        line.get_label(): line.get_ydata()[0]
        for line in marked.axes[0].get_lines()
        if "reward" in line.get_label()
    }
    assert levels == {
        "reachable reward 0.35 (the task's reward_reference)": 0.35,
        "best possible reward 0.55 (the task's best_reward)": 0.55,
    }
    del runs[0]["configuration"]["task"]["reward_reference"]  # the tasks disagree: no line
    lines = [line.get_label() for line in curves_figure(experiment, runs).axes[0].get_lines()]
    assert not any("reachable" in label for label in lines)
    assert json.loads((sum_and_ucb / "experiment.json").read_text())["conditions"][0]["description"]


def test_the_pouring_conditions_are_described_from_the_experiment_file():
    from tddp.experiments.run import describe_condition

    fig8 = load_experiment(DATA.parents[2] / "tasks/pouring/experiments/fig8.yaml")
    assert describe_condition(fig8, "Sum/Grad/NoNoise") == "planner.noise = false"
    assert describe_condition(fig8, "Sum/iLQR") == (
        "planner.plugin = ilqr; beyond the paper: Gauss-Newton steps, no noise"
    )
    assert describe_condition(fig8, "UCB/Grad") == "evaluation.kind = ucb, evaluation.f_ucb = 1.0"


def test_plot_of_a_folder_that_is_no_results_creates_nothing(tmp_path):
    missing = tmp_path / "runs" / "nope"
    outcome = CliRunner().invoke(app, ["plot", str(missing)])
    assert outcome.exit_code == 1 and "not a results folder" in outcome.output
    assert not (tmp_path / "runs").exists()
    (tmp_path / "empty").mkdir()
    outcome = CliRunner().invoke(app, ["plot", str(tmp_path / "empty")])
    assert outcome.exit_code == 1 and list((tmp_path / "empty").iterdir()) == []
