"""Offline resources for served sessions (no GUI state beyond the session's document)."""

import panel as pn


def use_local_resources(doc=None) -> None:
    """Make every stylesheet of this session load from the server's own /static (no CDN).

    Panel gives a model's stylesheets cdn.holoviz.org URLs and rewrites them to the server's
    ``static/extensions/panel/`` only once the page is rendered (``dist_url`` of the document's
    template variables); a model created before that — or one whose stylesheet was cached
    under the CDN URL — can keep the CDN link, which fails offline and in air-gapped
    deployments. Setting ``dist_url`` before the first model is built rewrites them all at
    creation. Resources stay in Bokeh's "server" mode (``BOKEH_RESOURCES=server``, set by
    ``linkacq serve``): "inline"/"cdn" modes would point Panel's global CSS at the CDN.
    """
    from panel.io.resources import LOCAL_DIST

    doc = doc or pn.state.curdoc
    if doc is None or doc.session_context is None:
        return
    rel = pn.state.rel_path
    doc._template_variables.setdefault("dist_url", f"{rel}/{LOCAL_DIST}" if rel else LOCAL_DIST)
