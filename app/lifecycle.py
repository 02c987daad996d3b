"""End-of-session cleanup that Panel does not do by itself (no physics here).

Lives in an importable module, not in ``app/main.py``: Bokeh runs ``main.py`` afresh as a
throw-away module for every session and clears that module when the session ends, so a
session-destroyed callback cannot rely on ``main.py``'s globals.
"""

from __future__ import annotations


def release_js_callbacks(layout) -> int:
    """Drop ``layout``'s entries from Panel's class-wide registry of JS callbacks; returns how many.

    ``panel.links.Callback.registry`` is a WeakKeyDictionary keyed by the source widget, but its
    values (the Callback objects) hold their ``args`` strongly: an EditableFloatSlider registers
    its text box with ``args={'slider': <its own slider>}``, and that slider leads back to the
    text box through the composite widget's watchers. A value that references its own key keeps
    the entry — and, through the watchers, the Dashboard and its whole Bokeh document — alive
    for the life of the server process, so it is removed by hand when the session ends.
    """
    if layout is None:
        return 0
    from panel.links import Callback

    n = 0
    for obj in layout.select():
        if Callback.registry.pop(obj, None) is not None:
            n += 1
    return n


def release_document(doc) -> int:
    """Drop ``doc`` from Panel's class-wide per-document registries; returns how many held it.

    ``pn.state`` keeps per-document state in WeakKeyDictionaries (``_onload``, ``_loaded``,
    ``_change_callbacks``, ``_browsers``, …) whose values are held strongly. Panel's own session
    cleanup clears some of them but not ``_onload``: a tab closed before the browser reported the
    document ready leaves ``[(Dashboard._on_loaded, …)]`` under its document — a value that leads
    back to its own key through the dashboard — so the document and the dashboard would live as
    long as the server. Called when the session is destroyed, after which nothing of Panel's
    needs these entries.
    """
    if doc is None:
        return 0
    import weakref

    import panel as pn

    n = 0
    for name in dir(type(pn.state)):
        registry = getattr(type(pn.state), name, None)
        if isinstance(registry, weakref.WeakKeyDictionary):
            try:
                if registry.pop(doc, None) is not None:
                    n += 1
            except TypeError:  # a registry keyed by something that is not a document
                pass
    return n
