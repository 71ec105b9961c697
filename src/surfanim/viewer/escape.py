"""Text from files shown on the page: escaped, never markup.

Space, sequence and clip names come from the user's files (a spaces file, a glTF's clip names,
a folder's name) and controller messages quote them. The page renders its markdown and HTML
elements as markup, so a name like ``<img src=x onerror=...>`` would run in every page that
opens the viewer (remote ones too with ``--host 0.0.0.0``). Everything interpolated into
them goes through one of these two functions.
"""

from __future__ import annotations

import html
import re

__all__ = ["html_text", "markdown_text"]

# Markdown's punctuation: escaped with a backslash so a name is never emphasis, a link or a
# heading ([x](javascript:...) included).
_MARKDOWN = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")


def html_text(text: str) -> str:
    """``text`` for an HTML element: ``& < > " '`` as entities.

    Parameters
    ----------
    text : str

    Returns
    -------
    str
    """
    return html.escape(str(text), quote=True)


def markdown_text(text: str) -> str:
    """``text`` for a markdown element: HTML escaped, then markdown's punctuation
    backslash-escaped, so it reads exactly as written.

    Parameters
    ----------
    text : str

    Returns
    -------
    str
    """
    return _MARKDOWN.sub(r"\\\1", html_text(text))
