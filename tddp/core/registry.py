"""The plugin registry: models, rewards, planners, environments and executors by name.

Plugins register with the decorators of this module (re-exported as ``tddp.model`` etc.).
The standard plugins are registered by name with `register_lazy` (``"module:Class"``, as
Gymnasium's ``register`` does): their module is imported when the plugin is first looked
at (``entry.factory``), so ``import tddp`` imports neither cma/scipy.stats nor numba.
Installed distributions add plugins through the entry-point group ``tddp.plugins``; those
are imported lazily, on the first lookup of a name that is not registered yet (or by
`load_entry_points`), never at ``import tddp``.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.metadata
import importlib.util
import sys
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import pydantic

from tddp.core.errors import PluginError, TddpError
from tddp.core.protocols import PluginConfig  # noqa: F401  (plugins import it from here too)

KINDS = ("model", "reward", "planner", "environment", "executor")
ENTRY_POINT_GROUP = "tddp.plugins"


class Entry:
    """One registered plugin; a lazy one (``target`` ``"module:Class"``) imports on first use.

    ``factory`` is the plugin class: reading it imports the module of a lazy entry (whose
    class decorator then registers it); a module that fails to import raises a
    [`PluginError`][tddp.PluginError] naming the plugin, the module and the error.
    """

    __slots__ = ("kind", "name", "origin", "target", "_factory")

    def __init__(self, kind: str, name: str, factory: Any, origin: str, target: str | None = None):
        self.kind, self.name, self.origin, self.target = kind, name, origin, target
        self._factory = factory

    @property
    def loaded(self) -> bool:
        """Whether the plugin's class is imported (always, for a non-lazy entry)."""
        return self._factory is not None

    @property
    def module(self) -> str:
        """The module that defines the plugin (without importing a lazy one)."""
        if self._factory is None:
            return self.target.partition(":")[0]
        return getattr(self._factory, "__module__", None) or "?"

    @property
    def factory(self) -> Any:
        if self._factory is None:
            _load_lazy(self)
        return self._factory

    def __repr__(self) -> str:
        what = self.target if self._factory is None else self._factory
        return f"Entry({self.kind!r}, {self.name!r}, {what!r}, {self.origin!r})"


def _load_lazy(entry: Entry) -> None:
    module_name, _, qualname = entry.target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except TddpError:
        raise
    except Exception as error:
        raise PluginError(
            f"{entry.kind} plugin {entry.name!r}: importing {module_name} failed: "
            f"{type(error).__name__}: {error}"
        ) from None
    if entry._factory is None:  # the module defines the class without registering it
        factory = getattr(module, qualname, None)
        if factory is None:
            raise PluginError(
                f"{entry.kind} plugin {entry.name!r}: {module_name} has no {qualname!r}"
            )
        _check_config(entry.kind, entry.name, factory)
        entry._factory = factory


_entries: dict[str, dict[str, Entry]] = {kind: {} for kind in KINDS}
_entry_points_loaded = False


_current_origin: str | None = None


def origin_of(obj: Any) -> str:
    """Where a plugin being registered comes from: its entry point, file or module."""
    module = getattr(obj, "__module__", None) or "?"
    return _current_origin or module


def register(kind: str, name: str, factory: Any, origin: str | None = None) -> Any:
    """Register ``factory`` (a class with a pydantic ``Config``) as plugin ``name`` of ``kind``."""
    if kind not in KINDS:
        raise PluginError(f"unknown plugin kind {kind!r}; expected one of {', '.join(KINDS)}")
    if not isinstance(name, str) or not name:
        raise PluginError(f"a {kind} plugin needs a non-empty string name, got {name!r}")
    _check_config(kind, name, factory)
    existing = _entries[kind].get(name)
    if existing is not None:
        if existing._factory is None and existing.target == _target_of(factory):
            existing._factory = factory  # the lazy entry's module is being imported
            return factory
        if existing._factory is factory:
            return factory
        raise PluginError(
            f"duplicate {kind} plugin name {name!r}: already registered from {existing.origin}"
        )
    _entries[kind][name] = Entry(kind, name, factory, origin or origin_of(factory))
    return factory


def _check_config(kind: str, name: str, factory: Any) -> None:
    config = getattr(factory, "Config", None)
    if not (isinstance(config, type) and issubclass(config, pydantic.BaseModel)):
        raise PluginError(
            f"{kind} plugin {name!r} ({factory!r}) needs a pydantic `Config` class attribute"
        )


def _target_of(factory: Any) -> str:
    return f"{getattr(factory, '__module__', '?')}:{getattr(factory, '__qualname__', '?')}"


def register_lazy(kind: str, name: str, target: str, origin: str | None = None) -> None:
    """Register plugin ``name`` of ``kind`` by ``target`` ``"module:Class"``, not importing it.

    The module is imported on the first use of the entry's ``factory`` (a lookup that
    builds the plugin, a listing with descriptions); its class decorator then completes
    the entry. ``origin`` defaults to the module's name, as for an imported plugin.
    """
    if kind not in KINDS:
        raise PluginError(f"unknown plugin kind {kind!r}; expected one of {', '.join(KINDS)}")
    module_name, colon, qualname = target.partition(":")
    if not (module_name and colon and qualname):
        raise PluginError(f"{kind} plugin {name!r}: target {target!r} is not 'module:Class'")
    existing = _entries[kind].get(name)
    if existing is not None:
        if existing.target == target or _target_of(existing._factory) == target:
            return
        raise PluginError(
            f"duplicate {kind} plugin name {name!r}: already registered from {existing.origin}"
        )
    _entries[kind][name] = Entry(kind, name, None, origin or module_name, target)


def register_function(kind: str, name: str, base: type, function: Callable, **attributes) -> type:
    """Register a plain ``function`` as plugin ``name``: a subclass of ``base`` holding it.

    Used by ``tddp.function_model`` and ``tddp.function_reward``; the class is also set on
    the function as ``function.plugin_class``.
    """
    cls = type(
        f"{base.__name__}_{name}",
        (base,),
        {
            "function": staticmethod(function),
            "__doc__": function.__doc__ or f"Function {kind} {name!r}.",
            "__module__": getattr(function, "__module__", __name__),
            **attributes,
        },
    )
    register(kind, name, cls)
    cls.plugin_name = name
    function.plugin_class = cls
    return cls


def _decorator(kind: str) -> Callable[[str], Callable[[Any], Any]]:
    def decorator(name: str) -> Callable[[Any], Any]:
        def wrap(factory: Any) -> Any:
            register(kind, name, factory)
            factory.plugin_name = name
            return factory

        return wrap

    decorator.__name__ = kind
    decorator.__doc__ = f"Class decorator: register a {kind} plugin under ``name``."
    return decorator


model = _decorator("model")
reward = _decorator("reward")
planner = _decorator("planner")
environment = _decorator("environment")
executor = _decorator("executor")


def load_entry_points() -> list[str]:
    """Import every ``tddp.plugins`` entry point once; warn about (and skip) broken ones.

    Returns the names of the entry points that failed.
    """
    global _entry_points_loaded, _current_origin
    if _entry_points_loaded:
        return []
    _entry_points_loaded = True
    failed = []
    for point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(point.dist, "name", None) or "?"
        _current_origin = f"entry point {point.name} ({dist})"
        try:
            loaded = point.load()
            if callable(loaded) and not isinstance(loaded, type):
                loaded()
        except Exception as error:  # a broken plugin must not break tddp
            failed.append(point.name)
            warnings.warn(
                f"tddp plugin entry point {point.name!r} ({point.value}, from {dist}) "
                f"failed to load and is skipped: {type(error).__name__}: {error}",
                RuntimeWarning,
                stacklevel=2,
            )
        finally:
            _current_origin = None
    return failed


def load_module(path_or_name: str) -> None:
    """Import a plugin module given as a file path or a dotted module name."""
    global _current_origin
    path = Path(path_or_name)
    _current_origin = str(path_or_name)
    try:
        if path.suffix == ".py" or path.exists():
            if not path.is_file():
                raise PluginError(f"{path_or_name}: no such plugin file")
            module_name = f"tddp_user_plugins_{abs(hash(str(path.resolve())))}"
            if module_name in sys.modules:
                return
            spec = importlib.util.spec_from_file_location(module_name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[module_name] = module
            try:
                spec.loader.exec_module(module)
            except Exception:
                del sys.modules[module_name]
                raise
        else:
            importlib.import_module(path_or_name)
    finally:
        _current_origin = None


def load_modules(modules: list[str] | None) -> None:
    """Import plugin modules (the command line's ``--plugins``, an experiment's workers).

    A module that fails to import raises a [`PluginError`][tddp.PluginError] naming it and
    the error.
    """
    for module in modules or []:
        try:
            load_module(module)
        except TddpError:
            raise
        except Exception as error:
            raise PluginError(
                f"--plugins {module}: failed to import: {type(error).__name__}: {error}"
            ) from None


def lookup(kind: str, name: str) -> Entry:
    """The plugin ``name`` of ``kind``; loads entry points once if it is not registered yet."""
    if kind not in KINDS:
        raise PluginError(f"unknown plugin kind {kind!r}; expected one of {', '.join(KINDS)}")
    entry = _entries[kind].get(name)
    if entry is None and not _entry_points_loaded:
        load_entry_points()
        entry = _entries[kind].get(name)
    if entry is None:
        known = sorted(_entries[kind])
        close = difflib.get_close_matches(str(name), known, n=3, cutoff=0.5)
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        listing = ", ".join(known) or "none"
        raise PluginError(
            f"unknown {kind} plugin {name!r}{hint} (registered: {listing}); a plugin "
            "defined in your own module is registered by importing it first: "
            "--plugins MODULE.py on the command line, import it in Python"
        )
    return entry


def entries(kind: str | None = None) -> list[Entry]:
    """Every registered plugin (of one kind, or all), after loading the entry points."""
    load_entry_points()
    kinds = [kind] if kind else list(KINDS)
    return [e for k in kinds for _, e in sorted(_entries[k].items())]


def config_of(kind: str, block: Mapping[str, Any]) -> tuple[Entry, pydantic.BaseModel]:
    """Validate a plugin block ``{"plugin": name, **options}``; returns the entry and its Config."""
    if not isinstance(block, Mapping):
        raise PluginError(f"a {kind} block must be a mapping with a 'plugin' key, got {block!r}")
    if "plugin" not in block:
        raise PluginError(f"a {kind} block needs a 'plugin' key naming a registered {kind}")
    if not isinstance(block["plugin"], str):
        raise PluginError(f"a {kind} plugin is named by a string, got {block['plugin']!r:.80}")
    options = {k: v for k, v in block.items() if k != "plugin"}
    entry = lookup(kind, block["plugin"])
    return entry, entry.factory.Config.model_validate(options)


def make(kind: str, block: Mapping[str, Any], context: Any = None) -> Any:
    """Build the plugin that ``block`` names: ``factory(config, context)``.

    Args:
        kind: ``model``, ``reward``, ``planner``, ``environment`` or ``executor``.
        block: ``{"plugin": name, **options}``; the options are validated by the
            plugin's ``Config``.
        context: a [`ProcessContext`][tddp.ProcessContext] for models, a
            [`StageContext`][tddp.StageContext] for rewards, the task for environments
            and planners, ``None`` for executors.

    Returns:
        The plugin instance.
    """
    entry, config = config_of(kind, block)
    return entry.factory(config, context)
