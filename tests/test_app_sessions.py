"""A closed dashboard session leaves nothing behind (no server, no browser: the fast half of
``tests/test_browser.py::test_twenty_sessions_leave_nothing_behind``)."""

import gc
import weakref
from concurrent.futures import ThreadPoolExecutor

import pytest

from app import lifecycle, scheduler


@pytest.fixture
def sched(monkeypatch):
    monkeypatch.setenv("LINKACQ_FAKE_BLOCK_S", "0.01")
    s = scheduler.Scheduler(max_workers=1, executor_factory=lambda: ThreadPoolExecutor(1),
                            run="app.fakemc:run")
    yield s
    s.shutdown()


def _registered(layout):
    from panel.links import Callback

    ids = {id(o) for o in layout.select()}
    return sum(1 for k in list(Callback.registry.keys()) if id(k) in ids)


def test_release_js_callbacks_drops_the_layouts_registry_entries(sched):
    from app.main import Dashboard

    d = Dashboard(query={}, sched=sched)
    layout = d.__panel__()
    assert layout is d.__panel__()  # one layout per dashboard: the one that is cleaned up
    n = _registered(layout)
    assert n >= 1  # the editable sliders' text boxes
    assert lifecycle.release_js_callbacks(layout) == n
    assert _registered(layout) == 0
    assert lifecycle.release_js_callbacks(None) == 0
    d.mc.close()


def test_destroyed_dashboard_is_garbage_collected(sched):
    from app.main import Dashboard

    d = Dashboard(query={"track_pitch": "150"}, sched=sched)
    d.__panel__()
    ref = weakref.ref(d)
    d._destroyed(None)  # what the session-destroyed callback does
    del d
    gc.collect()
    assert ref() is None
    assert ref not in scheduler.LIVE_DASHBOARDS
    assert sched.stats()["sessions"] == 0
