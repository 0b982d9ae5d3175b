"""Malformed task files: each gives exit code 1 and a short located message, never a traceback."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import tddp
from tddp.cli import app

VALID = Path(__file__).parents[2] / "examples" / "tasks" / "toy-chain.yaml"
BASE = VALID.read_text()
runner = CliRunner()


def replace(old, new):
    assert old in BASE, old
    return BASE.replace(old, new, 1)


# (name, file text or bytes, fragments the message must contain)
CASES = [
    ("empty file", "", ["empty"]),
    ("only a comment", "# nothing here\n", ["empty"]),
    ("a list", "- a\n- b\n", ["a list"]),
    ("a scalar", "42\n", ["mapping"]),
    ("binary file", b"\x89PNG\r\n\x1a\n\x00\x00\x00", ["binary"]),
    ("not utf-8", b"name: \xff\xfe\n", ["UTF-8"]),
    ("yaml syntax error", replace("  middle:\n", "  middle: [\n"), [":", "YAML syntax"]),
    ("tab indentation", replace("  middle:\n    state:", "  middle:\n\tstate:"), ["YAML"]),
    ("missing name", replace("name: toy-chain\n", ""), ["name", "missing"]),
    ("missing stages", "name: x\nprocesses: []\n", ["stages", "missing"]),
    ("extra top-level key", BASE + "colour: blue\n", [":21:", "colour", "unknown key"]),
    (
        "extra stage key",
        replace("    state:  {q: null}", "    state:  {q: null}\n    spin: 1"),
        ["stages.middle.spin", "unknown key"],
    ),
    (
        "extra process key",
        replace("- {from: [middle],", "- {speed: 2, from: [middle],"),
        ["processes[1].speed"],
    ),
    ("state not a mapping", replace("state:  {q: null}", "state:  [q]"), ["stages.middle.state"]),
    (
        "bound not a number",
        replace("{p: [-1.0, 1.0]}", "{p: [-1.0, high]}"),
        ["stages.start.state.p"],
    ),
    (
        "bound of three",
        replace("{p: [-1.0, 1.0]}", "{p: [-1.0, 0.0, 1.0]}"),
        ["stages.start.state.p"],
    ),
    (
        "low above high",
        replace("{u: [-0.5, 0.5]}", "{u: [0.5, -0.5]}"),
        ["stages.start.action", "low must be below high"],
    ),
    (
        "low equals high",
        replace("{p: [-1.0, 1.0]}", "{p: [1.0, 1.0]}"),
        ["stages.start.state", "low must be below high"],
    ),
    ("action unbounded", replace("{u: [-0.5, 0.5]}", "{u: null}"), ["stages.start.action.u"]),
    ("empty state", replace("state:  {q: null}", "state:  {}"), ["stages.middle.state"]),
    (
        "reward without plugin",
        replace("reward: {plugin: quadratic,", "reward: {"),
        ["stages.end.reward", "plugin"],
    ),
    (
        "unknown reward plugin with close match",
        replace("plugin: quadratic", "plugin: quadratik"),
        ["stages.end.reward.plugin", "did you mean 'quadratic'"],
    ),
    (
        "unknown model plugin with close match",
        replace("model: {plugin: linear, A: [[2.0]]", "model: {plugin: lineer, A: [[2.0]]"),
        ["processes[1].model.plugin", "did you mean 'linear'"],
    ),
    (
        "unknown planner",
        replace("planner: {plugin: random}", "planner: {plugin: randon}"),
        ["planner.plugin", "did you mean 'random'"],
    ),
    (
        "reward weight not a number",
        replace("weight: {r: 1.0}", "weight: {r: heavy}"),
        [":11:", "stages.end.reward.weight.r", "valid number"],
    ),
    (
        "reward names an unknown dimension",
        replace("target: {r: 0.3}", "target: {s: 0.3}"),
        ["stages.end.reward", "'s'"],
    ),
    (
        "model option unknown",
        replace("c: [0.1],", "c: [0.1], D: 1,"),
        ["processes[1].model.D", "unknown key"],
    ),
    (
        "cycle",
        replace("- {from: [middle], to: end,", "- {from: [end], to: middle,").replace(
            "- {from: [start], to: middle,", "- {from: [middle], to: end,"
        ),
        ["Circular dependencies", "middle", "end"],
    ),
    (
        "self loop",
        replace("- {from: [middle], to: end,", "- {from: [end], to: end,"),
        ["Circular dependencies", "end"],
    ),
    (
        "missing input stage",
        replace("- {from: [middle], to: end,", "- {from: [midle], to: end,"),
        ["processes[1].from[0]", "'midle' does not exist", "did you mean 'middle'"],
    ),
    (
        "missing output stage",
        replace("to: end,", "to: finish,"),
        ["processes[1].to", "'finish' does not exist"],
    ),
    (
        "stage produced twice",
        replace("- {from: [middle], to: end,", "- {from: [start], to: middle,"),
        ["processes[1].to", "produced by two processes"],
    ),
    (
        "action feeding no process",
        replace("    state:  {q: null}", "    state:  {q: null}\n    action: {k: [0, 1]}")
        .replace("to: end,", "to: end,", 1)
        .replace(
            "- {from: [middle], to: end, model: {plugin: linear, A: [[2.0]], c: [0.1]",
            "- {from: [start], to: end, model: {plugin: linear, A: [[2.0]], B: [[1.0]], c: [0.1]",
        ),
        ["stages.middle.action", "feeds no process"],
    ),
    (
        "dimension mismatch of an analytic model",
        replace("A: [[2.0]], c: [0.1]", "A: [[2.0], [1.0]], c: [0.1, 0.2]"),
        [":14:", "processes[1].model", "2 rows", "1 state dimensions"],
    ),
    (
        "B missing for an action",
        replace(
            "A: [[1.0]], B: [[1.0]], noise: [[1.0e-3]]}}\n  - ",
            "A: [[1.0]], noise: [[1.0e-3]]}}\n  - ",
        ),
        ["processes[0].model", "give B"],
    ),
    (
        "noise not PSD",
        replace("noise: [[1.0e-4]]", "noise: [[-1.0]]"),
        ["processes[1].model", "positive semi-definite"],
    ),
    (
        "evaluation kind unknown",
        replace("{kind: sum}", "{kind: mean}"),
        ["evaluation.kind", "'sum' or 'ucb'"],
    ),
    (
        "f_ucb not a number",
        replace("{kind: sum}", "{kind: ucb, f_ucb: lots}"),
        ["evaluation.f_ucb"],
    ),
    ("processes not a list", replace("processes:\n", "processes: 3\nunused:\n"), ["processes"]),
    (
        "from not a list of names",
        replace("{from: [start],", "{from: [[start]],"),
        ["processes[0].from[0]"],
    ),
    (
        "duplicate stage name",
        replace("  end:\n", "  middle:\n    state: {z: null}\n  end:\n"),
        ["stages.middle", "duplicate key"],
    ),
    (
        "environment truth for a root",
        replace(
            "    middle: {plugin: linear, A: [[1.0]], B: [[1.0]]",
            "    start: {plugin: linear, A: [[1.0]], B: [[1.0]]",
        ),
        ["environment", "which no process produces"],
    ),
    (
        "python tag is refused",
        replace("name: toy-chain", "name: !!python/object:os.system ls"),
        ["YAML"],
    ),
]


@pytest.mark.parametrize("name,text,fragments", CASES, ids=[c[0] for c in CASES])
def test_malformed_task_file(tmp_path, name, text, fragments):
    path = tmp_path / "task.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    result = runner.invoke(app, ["validate", str(path)])
    out = result.output
    assert result.exit_code == 1, out
    assert "Traceback" not in out
    assert str(path) in out
    assert len(out.splitlines()) <= 25
    for fragment in fragments:
        assert fragment in out, f"{fragment!r} not in:\n{out}"


def test_at_least_thirty_cases():
    assert len(CASES) >= 30


def test_valid_file_passes():
    result = runner.invoke(app, ["validate", str(VALID)])
    assert result.exit_code == 0, result.output
    assert "valid task 'toy-chain'" in result.output


def test_missing_file(tmp_path):
    result = runner.invoke(app, ["validate", str(tmp_path / "nope.yaml")])
    assert result.exit_code == 1
    assert "no such file" in result.output


def _mutations():
    scalars = st.one_of(
        st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True), st.text(max_size=5)
    )
    values = st.recursive(
        scalars,
        lambda inner: st.one_of(
            st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=4), inner, max_size=3)
        ),
        max_leaves=6,
    )
    return st.lists(
        st.tuples(
            st.sampled_from(["delete", "replace", "insert"]),
            st.integers(0, 10_000),
            st.text(max_size=6),
            values,
        ),
        min_size=1,
        max_size=4,
    )


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, prefix + (index,))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutations())
def test_random_mutations_raise_only_validation_errors(mutations):
    data = yaml.safe_load(BASE)
    for action, pick, key, value in mutations:
        paths = [p for p in _paths(data) if p]
        if not paths:
            break
        path = paths[pick % len(paths)]
        parent = data
        for part in path[:-1]:
            parent = parent[part]
        last = path[-1]
        if action == "delete":
            del parent[last]
        elif action == "replace":
            parent[last] = copy.deepcopy(value)
        elif isinstance(parent[last], dict):
            parent[last][key] = copy.deepcopy(value)
    try:
        tddp.load_task(data)
    except tddp.ValidationError as error:
        assert error.problems and all(isinstance(p, str) and p for p in error.problems)
