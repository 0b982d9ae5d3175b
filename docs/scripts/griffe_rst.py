"""A griffe extension for the API pages: reST roles and literals in docstrings as Markdown.

``:class:`Task``` and ``:meth:`Task.evaluate``` become `Task` and `Task.evaluate`;
````x```` becomes `x`. The docstrings stay as they are in the code.
"""

from __future__ import annotations

import re

import griffe

_ROLE = re.compile(r":(?:class|meth|func|attr|mod|exc|data|obj):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")


class RestToMarkdown(griffe.Extension):
    def on_instance(self, *, obj, **kwargs) -> None:
        docstring = obj.docstring
        if docstring is not None:
            docstring.value = _LITERAL.sub(r"`\1`", _ROLE.sub(r"`\1`", docstring.value))
