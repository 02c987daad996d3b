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
