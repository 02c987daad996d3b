"""``/stats``: the server's Monte Carlo scheduler and process figures, as JSON text.

Used by the leak test (sessions opened and closed must leave no jobs or threads behind) and
handy for operators. Exposes counts only, no scenario data.
"""

import gc
import json
import os
import threading

import panel as pn

from app import scheduler


def snapshot() -> dict:
    gc.collect()  # so that "dashboards" counts only documents still reachable
    s = scheduler.get_scheduler().stats()
    s["dashboards"] = len(scheduler.LIVE_DASHBOARDS)
    s["threads"] = threading.active_count()
    from app import compute

    if compute._POOL is not None:  # the dashboards' off-loop computations (app.compute)
        s.update(compute._POOL.stats())
    from panel.links import Callback

    # sources in Panel's class-wide JS-callback registry (each session adds its own; see
    # app.lifecycle.release_js_callbacks): back to the baseline once closed sessions are gone
    s["js_callback_sources"] = len(Callback.registry)
    try:
        import psutil

        proc = psutil.Process(os.getpid())
        s["rss_mb"] = round(proc.memory_info().rss / 2**20, 1)
        s["children"] = len(proc.children(recursive=True))
    except Exception:
        pass
    from bokeh.server.contexts import ApplicationContext

    # [app, connections, ms since last disconnect, expiration blocks] of every Bokeh session:
    # tells a session Bokeh has not discarded yet from one whose cleanup did not run
    s["bokeh_sessions"] = [
        [ac.url, ss.connection_count, int(ss.milliseconds_since_last_unsubscribe),
         ss.expiration_blocked_count]
        for ac in gc.get_objects() if isinstance(ac, ApplicationContext) for ss in ac.sessions]
    s["sessions_served"] = len(pn.state.session_info.get("sessions", {}))
    return s


if __name__.startswith("bokeh_app"):
    from app.resources import use_local_resources

    use_local_resources()
    pn.pane.Str(json.dumps(snapshot(), sort_keys=True), css_classes=["stats"]).servable(
        title="linkacq stats")
