"""tddp's exceptions. Every one carries a message written for the person who caused it."""

from __future__ import annotations


class TddpError(Exception):
    """Base of every error tddp raises on purpose."""


class PluginError(TddpError):
    """An unknown, duplicate or malformed plugin."""


class ValidationError(TddpError):
    """A task or experiment definition is invalid; ``problems`` lists each located problem."""

    def __init__(self, problems: list[str] | str, source: str | None = None):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        self.source = source
        super().__init__("\n".join(self.problems))


class GraphError(ValidationError):
    """The stages and processes do not form a valid graph."""


class EpisodeFailure(TddpError):
    """An environment could not complete an episode (simulator error, NaN observation...).

    The learning loop records the episode as failed with ``reason`` and goes on.
    """

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


class DatabaseError(TddpError):
    """The episode database cannot be opened or written as asked."""


class PluginFault(EpisodeFailure):
    """A plugin raised, or returned something unusable, while it was asked for something.

    ``kind`` (model, reward, planner, environment), ``plugin`` (its registered name) and
    ``where`` (the stage or process it served) say whose fault it is; ``reason`` says all
    three and the plugin's own message. During an episode it is recorded as a failed
    episode, like any [`EpisodeFailure`][tddp.EpisodeFailure].
    """

    def __init__(self, kind: str, plugin: str, where: str, message: str):
        self.kind, self.plugin, self.where = kind, plugin, where
        super().__init__(f"{kind} plugin {plugin!r} at {where}: {message}")


class MissingExtra(TddpError, ImportError):
    """An optional dependency is not installed; the message names the extra to install.

    An ``ImportError`` too, so that code catching a failed import still catches it.
    """

    def __init__(self, what: str, library: str, extra: str):
        super().__init__(
            f"{what} needs {library}, which is not installed; "
            f'install it with: pip install "tddp[{extra}]"'
        )
        self.extra = extra
