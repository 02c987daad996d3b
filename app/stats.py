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
    s["dashboard_holders"] = _holders(list(scheduler.LIVE_DASHBOARDS))
    s["threads"] = threading.active_count()
    from app import compute

    s.update(compute.pool_stats())  # the dashboards' off-loop computations (app.compute)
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


def _holders(objs: list, depth: int = 4) -> list[str]:
    """For the live dashboards of sessions Bokeh has already destroyed: the chain of object
    types that still refers to each (type names only), so that a leak report says what holds
    a closed session (the leak test prints it)."""
    out = []
    for d in objs:
        doc = getattr(d, "_doc", None)
        if doc is None or doc.session_context is not None:
            continue  # not served, or still a live session
        chain, obj, seen = [], d, {id(objs)}
        for _ in range(depth):
            refs = [r for r in gc.get_referrers(obj)
                    if id(r) not in seen and r is not chain and not _is_frame(r)]
            if not refs:
                break
            seen.update(id(r) for r in refs)
            obj = refs[0]
            chain.append(" | ".join(sorted({_describe(r) for r in refs}))[:300])
        out.append(" <- ".join(chain))
    return out


def _is_frame(obj) -> bool:
    import types

    return isinstance(obj, types.FrameType)


def _describe(obj) -> str:
    name = type(obj).__qualname__
    if isinstance(obj, dict):
        keys = [k for k in list(obj)[:3] if isinstance(k, str)]
        return f"dict{keys}" if keys else "dict"
    fn = getattr(obj, "__func__", None) or getattr(obj, "func", None)
    if fn is not None:
        return f"{name}({getattr(fn, '__qualname__', type(fn).__qualname__)})"
    return name


if __name__.startswith("bokeh_app"):
    from app.resources import use_local_resources

    use_local_resources()
    pn.pane.Str(json.dumps(snapshot(), sort_keys=True), css_classes=["stats"]).servable(
        title="linkacq stats")
