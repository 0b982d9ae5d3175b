"""Hostile task files: each class ends in a located ValidationError, quickly and in bounded
memory, and values that validate cannot crash the run later."""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tddp
from tddp.core import loader, schema
from tddp.core.errors import TddpError, ValidationError
from tddp.plugins.models.lwr import LWRModel

TOY = """\
name: toy
stages:
  start:
    state: {p: [-1.0, 1.0]}
    action: {u: [-0.5, 0.5]}
  end:
    state: {r: null}
    reward: {plugin: quadratic, target: {r: 0.3}}
processes:
  - {from: [start], to: end, model: {plugin: linear, A: [[1.0]], B: [[1.0]]}}
planner: {plugin: random, samples: 8}
environment: {plugin: simulated}
"""
LOCATED = re.compile(r"^\S+:\d+: ")


def refused(text: str, tmp_path, match: str, build_environment: bool = True) -> str:
    """Load ``text`` as a task file (and its environment) and return the error message."""
    path = tmp_path / "task.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValidationError) as caught:
        task = tddp.load_task(path)
        if build_environment and task.spec.environment is not None:
            try:
                task.environment().close()
            except (ValueError, TddpError) as error:
                raise ValidationError(task.lines.message(("environment",), str(error))) from None
    message = str(caught.value)
    assert re.search(match, message), message
    return message


def test_the_toy_task_itself_is_valid(tmp_path):
    path = tmp_path / "task.yaml"
    path.write_text(TOY)
    task = tddp.load_task(path)
    task.environment().close()
    assert list(task.graph.stages) == ["start", "end"]


# -- YAML ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, match",
    [
        ("name: x\nstages: &s {a: *s}\n", r"task\.yaml:2: stages\.a: recursive alias"),
        ("name: x\nstages: &s [1, *s]\n", r"recursive alias"),
        ("name: x\nstages:\n  a: &m\n    b: {c: *m}\n", r"recursive alias"),
    ],
)
def test_recursive_aliases_are_refused_at_their_line(text, match, tmp_path):
    refused(text, tmp_path, match)


@pytest.mark.parametrize("depth", [65, 600, 1000])
@pytest.mark.parametrize("style", ["flow", "block"])
def test_deep_nesting_is_refused_without_recursion_error(depth, style, tmp_path):
    if style == "flow":
        text = "name: x\nstages: " + "[" * depth + "]" * depth + "\n"
    else:
        text = "name: x\nstages:\n" + "".join(" " * (i + 1) + f"k{i}:\n" for i in range(depth))
    message = refused(text, tmp_path, f"nested more than {loader.MAX_DEPTH} levels")
    assert LOCATED.match(message)


def test_nesting_up_to_the_limit_is_read():
    depth = loader.MAX_DEPTH - 1
    data, _ = loader.parse_yaml("a: " + "[" * depth + "]" * depth + "\n")
    for _ in range(depth):
        data = data["a"] if isinstance(data, dict) else data[0] if data else data
    assert data == []


@pytest.mark.parametrize("char", ["\x1b", "\x0c", "\x07", "\x7f", "\ufffe"])
def test_control_characters_give_a_located_error(char, tmp_path):
    text = TOY.replace("name: toy", f"name: toy{char}", 1)
    refused(text, tmp_path, rf"task\.yaml:1: YAML syntax error: character #x{ord(char):04x}")


def test_control_characters_written_as_escapes_are_refused_in_names(tmp_path):
    refused(TOY.replace("name: toy", 'name: "toy\\e[2J"', 1), tmp_path, r":1: name: .*control")


def bomb(levels: int, width: int = 10) -> str:
    lines = ["l0: &l0 [" + ", ".join(["lol"] * width) + "]"]
    for i in range(1, levels + 1):
        lines.append(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]")
    return "name: x\nstages: {}\n" + "\n".join(lines) + "\n"


@pytest.mark.parametrize("levels", [6, 9, 30])
def test_alias_bombs_are_refused_quickly(levels, tmp_path):
    text = bomb(levels)
    assert len(text) < 3000
    start = time.perf_counter()
    refused(text, tmp_path, f"expands to more than {loader.MAX_NODES} values")
    # generous: the refusal walks at most MAX_NODES nodes (~0.2 s)
    assert time.perf_counter() - start < 10


def test_aliases_within_the_limit_are_read_and_shared(tmp_path):
    text = TOY.replace("  end:\n", "  other: &o {state: {q: null}}\n  end:\n").replace(
        "processes:\n", "extra: *o\nprocesses:\n"
    )
    data, _ = loader.parse_yaml(text)
    assert data["extra"] == {"state": {"q": None}}


def test_oversized_files_are_refused_before_parsing(tmp_path):
    path = tmp_path / "task.yaml"
    path.write_text("name: " + "x" * (loader.MAX_DOCUMENT_BYTES + 10) + "\n")
    with pytest.raises(ValidationError, match="larger than 1048576 bytes"):
        tddp.load_task(path)


@pytest.mark.parametrize(
    "text, match",
    [
        ("name: x\nwhen: 2001-13-01\n", r":2: YAML syntax error: cannot read this value: month"),
        ("name: x\nn: 1" + "0" * 5000 + "\n", r":2: YAML syntax error: cannot read this value"),
        ("name: x\n? [a, b]\n: 1\n", r":2: YAML syntax error: found unhashable key"),
        ("name: !!python/object:os.system x\n", r":1: YAML syntax error: could not determine"),
    ],
)
def test_unreadable_scalars_and_tags_are_located(text, match, tmp_path):
    refused(text, tmp_path, match)


def test_a_nul_byte_in_the_path_is_a_clean_error():
    with pytest.raises(ValidationError, match="not a usable file name"):
        tddp.load_task("task\x00.yaml")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.sampled_from(
            [
                "[",
                "]",
                "{",
                "}",
                "&a ",
                "*a",
                "&b ",
                "*b",
                ": ",
                ", ",
                "\n",
                "  ",
                "- ",
                "x",
                "'",
                '"',
                "!!int ",
                "? ",
                "#",
                "\x1b",
                "|",
                ">",
                "%YAML 1.1\n",
                "---\n",
                "<<: ",
            ]
        ),
        max_size=60,
    )
)
def test_any_token_soup_is_data_or_a_located_error(tokens):
    text = "".join(tokens)
    try:
        loader.parse_yaml(text, "soup.yaml")
    except ValidationError as error:
        assert all(p.startswith("soup.yaml") for p in error.problems), error.problems


# -- the graph ------------------------------------------------------------------


def dense_task(n: int) -> str:
    stages = "".join(f"  s{i}: {{state: {{x: null}}}}\n" for i in range(n))
    processes = "".join(
        f"  - {{from: [{', '.join(f's{j}' for j in range(n) if j != i)}], to: s{i}, "
        "model: {plugin: lwr}}\n"
        for i in range(n)
    )
    return f"name: dense\nstages:\n{stages}processes:\n{processes}"


def test_a_dense_cycle_is_found_without_enumerating_cycles(tmp_path):
    # 16 stages each fed by all others: ~1e12 simple cycles, found here in milliseconds
    start = time.perf_counter()
    message = refused(dense_task(16), tmp_path, r"Circular dependencies .* 16 stage\(s\)")
    assert time.perf_counter() - start < 10
    example = re.search(r"for example ([^;)]+)\)", message).group(1).split(" -> ")
    assert example[0] == example[-1] and len(example) >= 3


def test_the_named_cycle_is_a_real_cycle_and_acyclic_stages_are_left_out(tmp_path):
    text = """\
name: c
stages:
  a: {state: {x: null}}
  b: {state: {x: null}}
  c: {state: {x: null}}
  d: {state: {x: null}}
processes:
  - {from: [a], to: b, model: {plugin: lwr}}
  - {from: [b, d], to: c, model: {plugin: lwr}}
  - {from: [c], to: d, model: {plugin: lwr}}
"""
    message = refused(text, tmp_path, r"task\.yaml:7: processes: Circular .* 2 stage\(s\): c, d")
    assert "(for example c -> d -> c)" in message


def test_a_self_loop_is_a_cycle(tmp_path):
    text = "name: s\nstages:\n  a: {state: {x: null}}\nprocesses:\n"
    text += "  - {from: [a], to: a, model: {plugin: lwr}}\n"
    refused(text, tmp_path, r"1 stage\(s\): a \(for example a -> a\)")


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 9), st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), max_size=30))
def test_cycle_reports_agree_with_networkx(n, edges):
    import networkx as nx

    from tddp.core.graph_checks import cycle_problems

    graph = nx.DiGraph()
    graph.add_nodes_from(f"s{i}" for i in range(n))
    graph.add_edges_from((f"s{a % n}", f"s{b % n}") for a, b in edges)
    problems = cycle_problems(graph, [f"s{i}" for i in range(n)], loader.LineMap("t"))
    assert bool(problems) == (not nx.is_directed_acyclic_graph(graph))
    if problems:
        shown = re.search(r"for example ([^;)]+)\)", problems[0]).group(1).split(" -> ")
        assert all(graph.has_edge(u, v) for u, v in zip(shown, shown[1:], strict=False))


# -- sizes -----------------------------------------------------------------------


def test_a_huge_stage_is_refused_before_any_model_is_built(tmp_path):
    dims = ", ".join(f"d{i}: null" for i in range(20_000))
    text = f"name: big\nstages:\n  a: {{state: {{{dims}}}}}\n  b: {{state: {{y: null}}}}\n"
    text += "processes:\n  - {from: [a], to: b, model: {plugin: lwr}}\n"
    refused(text, tmp_path, r"task\.yaml:3: stages\.a\.state: .*20000 state dimensions; at most")


def test_a_process_with_too_many_inputs_is_refused(tmp_path):
    n = schema.MAX_DIMENSIONS // 2 + 1
    dims = ", ".join(f"d{i}: null" for i in range(n))
    stages = f"  a: {{state: {{{dims}}}}}\n  b: {{state: {{{dims}}}}}\n"
    stages += "  c: {state: {y: null}}\n"
    text = f"name: wide\nstages:\n{stages}processes:\n"
    text += "  - {from: [a, b], to: c, model: {plugin: lwr}}\n"
    refused(text, tmp_path, rf"processes\[0\]\.from: the process's input has {2 * n} dimensions")


@pytest.mark.parametrize(
    "old, new, match",
    [
        ("name: toy", "name: " + "n" * 10_000, r"task\.yaml:1: name: String should have at most"),
        ("  start:\n", "  " + "s" * 300 + ":\n", r"stages: .*stage name 'sss.*300 characters"),
        ("{p: [", "{" + "p" * 300 + ": [", r"state dimension name 'ppp.*at most 200"),
    ],
)
def test_huge_names_are_refused_with_a_message(old, new, match, tmp_path):
    message = refused(TOY.replace(old, new, 1), tmp_path, match)
    assert len(message) < 1000


# -- values that validate and then crash later ------------------------------------


@pytest.mark.parametrize(
    "old, new, match",
    [
        ("{p: [-1.0, 1.0]}", "{p: [-.inf, 1.0]}", r"stages\.start\.state: .*finite and within"),
        ("{p: [-1.0, 1.0]}", "{p: [-1.0e308, 1.0e308]}", r"finite and within ±1e\+100"),
        ("{u: [-0.5, 0.5]}", "{u: [-0.5, .inf]}", r"stages\.start\.action: .*finite"),
        ("samples: 8", "samples: 1.0e+12", r":11: planner\.samples: .*less than or equal"),
        ("{plugin: random, samples: 8}", "{plugin: cma, sigma: .inf}", r"planner\.sigma: .*finite"),
        ("{plugin: random, samples: 8}", "{plugin: cma, sigma: 1.0e6}", r"planner\.sigma"),
        ("target: {r: 0.3}", "target: {r: 0.3}, weight: {r: .nan}", r"reward\.weight\.r: .*finite"),
        ("target: {r: 0.3}", "target: {r: .inf}", r"reward\.target\.r: .*finite"),
        (
            "{plugin: simulated}",
            "{plugin: simulated, initial: {nowhere: {p: 0.0}}}",
            r"initial given for 'nowhere', which is not a root stage",
        ),
        (
            "{plugin: simulated}",
            "{plugin: simulated, initial: {end: {r: 0.0}}}",
            r"initial given for 'end', which is not a root stage",
        ),
        (
            "{plugin: simulated}",
            "{plugin: simulated, initial: {start: {q: 0.0}}}",
            r"state of stage 'start': .*missing \['p'\]; unknown \['q'\]",
        ),
        (
            "{plugin: simulated}",
            "{plugin: simulated, noise: {nowhere: 0.1}}",
            r"noise given for 'nowhere', which no process produces",
        ),
        (
            "{plugin: simulated}",
            "{plugin: simulated, noise: {end: [0.1, 0.2]}}",
            r"noise of 'end': one std or 1",
        ),
        ("{plugin: simulated}", "{plugin: simulated, noise: {end: -1}}", r"must be >= 0"),
        ("{plugin: simulated}", "{plugin: simulated, noise: {end: .nan}}", r"finite"),
    ],
)
def test_values_that_used_to_crash_later_are_refused(old, new, match, tmp_path):
    assert old in TOY
    message = refused(TOY.replace(old, new, 1), tmp_path, match)
    assert LOCATED.match(message), message


def test_bounds_at_the_limit_sample_finite_actions(tmp_path):
    text = TOY.replace("{u: [-0.5, 0.5]}", "{u: [-1.0e100, 1.0e100]}")
    task = tddp.load_task(yaml.safe_load(text))
    problem = task.problem("start", task.belief("start", {"p": 0.0}))
    assert np.all(np.isfinite(problem.random(np.random.default_rng(0), 100)))


def test_a_pouring_environment_with_other_stages_is_refused(tmp_path):
    pytest.importorskip("tddp_pouring")
    text = TOY.replace("{plugin: simulated}", "{plugin: pouring, decomposition: st5}")
    refused(text, tmp_path, r"environment: .*the task's stages are start, end; .*x0, x1")


# -- model files ----------------------------------------------------------------


def saved_model(tmp_path):
    model = LWRModel(LWRModel.Config())
    rng = np.random.default_rng(0)
    model.update(rng.uniform(size=(5, 2)), rng.uniform(size=(5, 1)))
    path = tmp_path / "model.npz"
    model.save(path)
    return path


@pytest.mark.parametrize(
    "meta, match",
    [
        ("[1, 2]", r"meta is not an object"),
        ('{"format": "x"}', r"expected a .* file of version"),
        ("{}", r"expected a .* file of version"),
        ("FORMAT_WITHOUT_CONFIG", r"malformed lwr model file: missing 'config'"),
        ("FORMAT_BAD_CONFIG", r"malformed lwr model file: meta\.config\.c_min"),
        ("FORMAT_BAD_CONTEXT", r"malformed lwr model file"),
        ("FORMAT_HUGE_DIMS", r"malformed lwr model file: dimensions \(20000, 1\)"),
        ("not json", r"not a readable lwr model file"),
    ],
)
def test_malformed_model_files_give_a_clean_error(meta, match, tmp_path):
    import json

    from tddp.plugins.models.lwr import FILE_FORMAT, FILE_VERSION

    path = saved_model(tmp_path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    good = json.loads(str(arrays["meta"][()]))
    head = {"format": FILE_FORMAT, "version": FILE_VERSION}
    meta = {
        "FORMAT_WITHOUT_CONFIG": json.dumps(head),
        "FORMAT_BAD_CONFIG": json.dumps(head | {"config": {"c_min": "wide"}}),
        "FORMAT_BAD_CONTEXT": json.dumps(good | {"context": {"name": 3}}),
        "FORMAT_HUGE_DIMS": json.dumps(good | {"input_dim": 20_000}),
    }.get(meta, meta)
    arrays["meta"] = np.array(meta)
    np.savez(path, **arrays)
    with pytest.raises(TddpError, match=match):
        LWRModel.load(path)


# -- any hostile value anywhere: refused, or it runs ------------------------------------

HOSTILE_VALUES = st.sampled_from(
    [float("inf"), float("-inf"), float("nan"), 1e308, -1e308, 1e12, 0, -1, 0.0, 2**64, "",
     "x" * 300, None, [], {}, [1.0, -1.0], [float("nan"), 1.0], {"plugin": "os.system"},
     {"plugin": [1]}, True, "\x1b[2J"]
)  # fmt: skip


def _locations(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _locations(value, prefix + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _locations(value, prefix + (index,))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data(), HOSTILE_VALUES)
def test_a_hostile_value_anywhere_is_refused_or_learns(data, value):
    import copy

    base = yaml.safe_load(TOY)
    where = data.draw(st.sampled_from(list(_locations(base))[1:]))
    mutated = copy.deepcopy(base)
    parent = mutated
    for part in where[:-1]:
        parent = parent[part]
    parent[where[-1]] = value
    try:
        task = tddp.load_task(mutated)
        environment = task.environment()
    except ValidationError as error:
        assert all(p.startswith("<task>") for p in error.problems), error.problems
        return
    except (ValueError, TddpError) as error:  # what `tddp validate` reports for the environment
        assert str(error)
        return
    environment.close()
    # validated: two episodes must run (or be recorded as failed episodes), never raise
    import tempfile

    from tddp.core.learning import learn

    with tempfile.TemporaryDirectory(prefix="tddp-hostile-") as scratch:
        learn(task, 2, Path(scratch) / "episodes.sqlite", seed=0, progress=False)


def test_an_unknown_key_that_looks_like_a_union_tag_is_located():
    spec = {
        "name": "t",
        "stages": {
            "a": {"state": {"p": [0.0, 1.0]}, "action": {"u": [0.0, 1.0]}},
            "b": {"state": {"q": None}},
        },
        "processes": [{"from": ["a"], "to": "b", "model": {"plugin": "lwr", "[": 1}}],
    }
    with pytest.raises(tddp.ValidationError, match=r"processes\[0\]\.model\.\[: unknown key"):
        tddp.load_task(spec)


# -- numbers that must be finite, truth blocks, special files, JSON limits --------------


@pytest.mark.parametrize("value", [".nan", ".NaN", ".NAN", ".inf", "-.inf", "1.0e999", "nan"])
@pytest.mark.parametrize("field", ["evaluation: {kind: ucb, f_ucb: %s}", "best_reward: %s"])
def test_numbers_that_must_be_finite_refuse_nan_and_infinities(field, value, tmp_path):
    text = TOY + field % value + "\n"
    message = refused(text, tmp_path, r"finite number")
    assert LOCATED.match(message) and (".f_ucb" in message or "best_reward" in message), message


@pytest.mark.parametrize(
    ("block", "where", "match"),
    [
        ("{plugin: linear, A: [[1.0]], B: [[1.0]], typo: 3}", "end.typo", "unknown key"),
        ("{plugin: linear, A: [[.nan]], B: [[1.0]]}", r"end.A\[0\]\[0\]", "finite number"),
        ("{plugin: linear, A: x, B: [[1.0]]}", "end.A", "valid list"),
        ("{plugin: nope}", "end.plugin", "unknown model plugin 'nope'"),
        ("{plugin: linear, A: [[1.0, 2.0]], B: [[1.0]]}", "end", "A has 2 columns"),
    ],
)
def test_mistakes_inside_the_truth_are_located_at_their_field(block, where, match, tmp_path):
    text = TOY.replace(
        "environment: {plugin: simulated}",
        f"environment:\n  plugin: simulated\n  truth:\n    end: {block}\n",
    )
    path = tmp_path / "task.yaml"
    path.write_text(text)
    task = tddp.load_task(path)
    with pytest.raises(ValidationError) as caught:
        task.environment()
    problem = caught.value.problems[0]
    assert re.match(rf"^{re.escape(str(path))}:15: environment\.truth\.{where}: ", problem), problem
    assert re.search(match, problem) and "pydantic" not in problem and "\n" not in problem


def test_special_files_are_refused_without_being_read(tmp_path):
    from tddp.core.files import read_json, read_regular, require_regular_file

    pipe = tmp_path / "pipe"
    os.mkfifo(pipe)  # a reader opening it as a file would block: nobody writes
    for path, kind in [(pipe, "a named pipe"), ("/dev/zero", "a device"), (tmp_path, "dir")]:
        if kind == "dir":
            with pytest.raises(IsADirectoryError):
                read_regular(path, "the thing", 10)
            with pytest.raises(TddpError, match="is a directory; the thing must be a regular"):
                require_regular_file(path, "the thing")
            continue
        for call in (
            lambda p=path: read_regular(p, "the thing", 10),
            lambda p=path: read_json(p, "the thing"),
            lambda p=path: require_regular_file(p, "the thing"),
        ):
            with pytest.raises(TddpError, match=f"{path}: is {kind}.*the thing must be a regular"):
                call()
    with pytest.raises(TddpError, match="/proc/self/status: is a file of /proc"):
        read_regular("/proc/self/status", "the thing", 10)
    regular = tmp_path / "x.json"
    regular.write_text('{"a": [1, 2]}')
    assert read_json(regular, "x") == {"a": [1, 2]}
    require_regular_file(regular, "x")
    require_regular_file(tmp_path / "missing", "x")  # left to whoever opens it


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[" * 65 + "]" * 65, "nested more than 64 levels deep"),
        ("[" * 100_000 + "]" * 100_000, "nested more than 64 levels deep"),
        ('{"a":' * 3000 + "1" + "}" * 3000, "nested more than 64 levels deep"),
        ("9" * 5000, "an integer of more than 4300 digits"),
        ("{bad", "not valid JSON: Expecting property name"),
    ],
)
def test_json_gets_the_limits_of_task_files(text, match, tmp_path):
    from tddp.core.files import read_json

    path = tmp_path / "result.json"
    path.write_text(text)
    with pytest.raises(TddpError, match=match):
        read_json(path, "a trial's result")
    assert loader.MAX_DEPTH == 64
    path.write_text("[" * 64 + "]" * 64)
    assert read_json(path, "a trial's result") is not None


def test_json_larger_than_the_limit_is_refused(tmp_path, monkeypatch):
    from tddp.core import files

    monkeypatch.setattr(files, "MAX_JSON_BYTES", 100)
    path = tmp_path / "result.json"
    path.write_text("[" + ",".join(["1"] * 100) + "]")
    with pytest.raises(TddpError, match="larger than 100 bytes"):
        files.read_json(path, "a trial's result")
