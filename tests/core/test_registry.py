"""The plugin registry: decorators, errors, and lazily loaded entry points."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import tddp
from tddp.core import registry


def test_unknown_name_lists_close_matches():
    with pytest.raises(tddp.PluginError, match="did you mean 'quadratic'"):
        registry.lookup("reward", "quadratc")


def test_unknown_kind():
    with pytest.raises(tddp.PluginError, match="unknown plugin kind"):
        registry.lookup("widget", "x")


def test_duplicate_name_is_an_error():
    @tddp.reward("test-dup-reward")
    class First(tddp.Reward):
        class Config(tddp.PluginConfig):
            pass

    with pytest.raises(tddp.PluginError, match="duplicate reward plugin name 'test-dup-reward'"):

        @tddp.reward("test-dup-reward")
        class Second(tddp.Reward):
            class Config(tddp.PluginConfig):
                pass


def test_a_plugin_needs_a_pydantic_config():
    with pytest.raises(tddp.PluginError, match="pydantic `Config`"):

        @tddp.model("test-no-config")
        class NoConfig:
            pass


def test_config_forbids_extra_keys():
    with pytest.raises(Exception, match="Extra inputs are not permitted"):
        tddp.make("planner", {"plugin": "random", "sampels": 3})


def test_make_builds_from_a_block():
    planner = tddp.make("planner", {"plugin": "random", "samples": 7})
    assert planner.config.samples == 7


def test_function_model_and_reward_decorators():
    @tddp.function_model("test-double")
    def double(x, a):
        return 2 * x + a

    @tddp.function_reward("test-neg-square")
    def neg_square(x):
        return -(x[:, 0] ** 2)

    task = tddp.load_task(
        {
            "name": "fn",
            "stages": {
                "a": {"state": {"x": [-1, 1]}, "action": {"u": [-1, 1]}},
                "b": {"state": {"y": None}, "reward": {"plugin": "test-neg-square"}},
            },
            "processes": [{"from": ["a"], "to": "b", "model": {"plugin": "test-double"}}],
            "planner": {"plugin": "random"},
        }
    )
    result = task.evaluate("a", {"x": 0.25}, {"a": {"u": 0.1}})
    assert result.beliefs["b"][0][0] == pytest.approx(0.6)
    assert result.value == pytest.approx(-0.36, abs=1e-9)
    assert result.gradient["a"]["u"] == pytest.approx(-1.2, rel=1e-6)
    entry = registry.lookup("model", "test-double")
    assert entry.origin == __name__


PLUGIN_PACKAGE = {
    "tiny_tddp_plugin/__init__.py": """
        import numpy as np
        import tddp

        @tddp.model("tiny-identity")
        class Identity(tddp.Model):
            '''Copies its input to its output.'''
            class Config(tddp.PluginConfig):
                pass

            def predict(self, mean, cov):
                b, d = mean.shape
                return mean, cov, np.broadcast_to(np.eye(d), (b, d, d))
    """,
    "broken_tddp_plugin/__init__.py": "raise RuntimeError('this plugin is broken')\n",
    "tiny_tddp_plugin-0.1.dist-info/METADATA": "Metadata-Version: 2.1\nName: tiny-tddp-plugin\n"
    "Version: 0.1\n",
    "tiny_tddp_plugin-0.1.dist-info/entry_points.txt": "[tddp.plugins]\n"
    "tiny = tiny_tddp_plugin\n"
    "broken = broken_tddp_plugin\n",
}


def test_entry_point_plugins_load_lazily_and_broken_ones_only_warn(tmp_path):
    for name, text in PLUGIN_PACKAGE.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    script = textwrap.dedent("""
        import sys, warnings
        import tddp
        assert "tiny_tddp_plugin" not in sys.modules, "loaded at import tddp"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            entry = tddp.core.registry.lookup("model", "tiny-identity")
        assert "tiny_tddp_plugin" in sys.modules
        assert "tiny (tiny-tddp-plugin)" in entry.origin, entry.origin
        messages = [str(w.message) for w in caught]
        assert any("'broken'" in m and "this plugin is broken" in m for m in messages), messages
        print("ok")
    """)
    env = {"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"}
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_plugins_command_lists_kinds_and_origins():
    from typer.testing import CliRunner

    from tddp.cli import app

    result = CliRunner().invoke(app, ["plugins"])
    assert result.exit_code == 0, result.output
    for name in ("linear", "quadratic", "simulated", "random"):
        assert name in result.output


def test_identity_example_matches_protocol_shapes():
    model = tddp.make("model", {"plugin": "linear", "A": [[1.0, 0.0]], "B": [[2.0]]})
    mean, cov, jac = model.predict(np.ones((4, 3)), np.zeros((4, 3, 3)))
    assert mean.shape == (4, 1) and cov.shape == (4, 1, 1) and jac.shape == (4, 1, 3)


def test_import_tddp_imports_no_standard_plugin_module():
    """Issue 27.3: the standard plugins are registered by name; cma (scipy.stats) and lwr
    (numba) are imported when first used, not by ``import tddp`` (it took 3 s)."""
    script = textwrap.dedent("""
        import sys
        import tddp
        from tddp.core import registry
        heavy = [m for m in ("cma", "scipy.stats", "numba", "tddp.plugins.models.lwr",
                             "tddp.plugins.planners.cma", "jax") if m in sys.modules]
        assert not heavy, heavy
        entry = registry.lookup("planner", "cma")
        assert not entry.loaded and "tddp.plugins.planners.cma" not in sys.modules
        assert entry.factory.Config.model_fields  # first use imports the module
        assert entry.loaded and "cma" in sys.modules
        assert entry.origin == "tddp.plugins.planners.cma"
        print("ok")
    """)
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_every_standard_plugin_resolves_to_the_class_its_module_registers():
    from tddp.plugins import STANDARD

    for kind, name, target in STANDARD:
        entry = registry.lookup(kind, name)
        module, _, qualname = target.partition(":")
        assert entry.factory.__module__ == module and entry.factory.__qualname__ == qualname
        assert entry.factory.plugin_name == name  # registered by the module's decorator


def test_a_lazy_plugin_whose_module_fails_names_the_plugin_and_module():
    registry.register_lazy("model", "test-lazy-broken", "tddp_no_such_module_xyz:Model")
    try:
        with pytest.raises(tddp.PluginError, match="model plugin 'test-lazy-broken': importing "
                           "tddp_no_such_module_xyz failed: ModuleNotFoundError"):  # fmt: skip
            tddp.make("model", {"plugin": "test-lazy-broken"})
    finally:
        del registry._entries["model"]["test-lazy-broken"]


def test_a_lazy_name_taken_by_another_target_is_a_duplicate():
    with pytest.raises(tddp.PluginError, match="duplicate planner plugin name 'cma'"):
        registry.register_lazy("planner", "cma", "somewhere.else:CMA")
    with pytest.raises(tddp.PluginError, match="is not 'module:Class'"):
        registry.register_lazy("planner", "test-bad-target", "no_colon_here")
