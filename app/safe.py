"""Escaping by construction: text that may come from a user reaches the page only through here.

A share link is untrusted input. Its keys and values come back on the page — in the notice of
the fields it got wrong, in error messages that quote a value, in an uploaded file's name — and
Panel's HTML pane inserts its text as HTML (and runs scripts), while Markdown passes raw HTML
through. So the dashboard shows messages only as HTML built here, where every piece of text is
escaped, and never hands user-derived text to a Markdown pane.
"""

from __future__ import annotations

from html import escape
from typing import Iterable

__all__ = ["text", "message_html"]


def text(value) -> str:
    """``value`` as HTML text: ``& < > " '`` escaped (safe in element content and attributes)."""
    return escape(str(value), quote=True)


def message_html(title: str, items: Iterable = ()) -> str:
    """An alert's HTML: a bold title and a bulleted list of items, all escaped.

    Parameters
    ----------
    title : str
        First line, e.g. ``"Not applied:"``.
    items : iterable
        One entry per problem; any object (exceptions included) is shown as ``str(item)``.
    """
    parts = [f"<p style='margin:0 0 4px 0'><b>{text(title)}</b></p>"] if title else []
    items = [text(i) for i in items]
    if items:
        parts.append("<ul style='margin:0;padding-left:1.2em'>"
                     + "".join(f"<li>{i}</li>" for i in items) + "</ul>")
    return "".join(parts)
