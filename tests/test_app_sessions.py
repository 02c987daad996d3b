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


def test_a_session_closed_before_its_page_was_ready_is_garbage_collected(sched):
    """The tab closed before the browser reported the document ready: Panel's ``onload``
    registry still holds the dashboard's callback under the document (a value leading back to
    its own weak key); the session-destroyed callback must drop it, or the dashboard lives on."""
    from types import SimpleNamespace

    import panel as pn
    from bokeh.document import Document

    from app.main import Dashboard

    d = Dashboard(query={}, sched=sched)
    d.__panel__()
    doc = Document()
    d._doc = doc  # as served: the dashboard holds its document
    pn.state._onload[doc] = [(d._on_loaded, False)]  # what pn.state.onload registered
    ref = weakref.ref(d)
    d._destroyed(SimpleNamespace(_document=doc))
    del d, doc
    gc.collect()
    assert ref() is None


# --- the Monte Carlo estimate: failures / trials inside the scan, as the library -----------
OUTSIDE = {"scan_radius": 1500.0, "track_pitch": 400.0, "lsd": 0.0}  # ~23 % outside, no jitter


def _wait(cond, timeout=60.0):
    import time

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = cond()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"condition not met in {timeout} s")


@pytest.fixture
def real_sched():
    s = scheduler.Scheduler(max_workers=1, executor_factory=lambda: ThreadPoolExecutor(1),
                            run="linkacq.mc:run")
    yield s
    s.shutdown()


def test_real_engine_point_is_the_library_estimate(real_sched):
    import json
    import math

    from linkacq import mc
    from linkacq.scenario import Scenario

    sc = Scenario(**OUTSIDE)
    s = real_sched.open_session()
    s.start([(math.nan, sc.to_spec())], 3000, seed=4, max_batches=1, first_batch=3000)
    _wait(lambda: not s.busy)
    (pt,) = s.results()
    lib = mc.run(sc, 3000, scheduler.batch_seed(4, json.dumps(sc.to_spec(), sort_keys=True),
                                                       0), executor="serial")
    assert lib.outside_scan > 0 and lib.p_fail != lib.failures / lib.trials
    assert (pt["p_fail"], (pt["ci_low"], pt["ci_high"])) == (lib.p_fail, lib.ci95)
    assert (pt["trials"], pt["inside"], pt["outside"]) == (lib.trials, lib.inside, lib.outside_scan)
    assert pt["p_outside"] == lib.p_outside
    s.close()


def test_dashboard_card_shows_failures_over_trials_inside_the_scan(real_sched):
    from app.main import Dashboard

    # lsd 1 µrad/√Hz, not 0: a spectrum of zero variance makes the γ view raise (ρ undefined)
    d = Dashboard(query={**{k: str(v) for k, v in OUTSIDE.items()}, "lsd": "1"}, sched=real_sched)
    d.trials.value = 1000
    op = _wait(lambda: getattr(d, "_mc_op", None))
    d.mc.close()
    assert op["outside"] > 0 and op["inside"] == op["trials"] - op["outside"]
    assert op["p_fail"] == op["failures"] / op["inside"]
    card = d.card.object
    assert f"{op['failures']} failures in {op['inside']} trials inside the scan" in card
    assert f"{op['outside']} of {op['trials']} targets outside the scan" in card
    assert f"({100 * op['outside'] / op['trials']:.3g} %)" in card


def test_fake_engine_reports_targets_outside_the_scan(monkeypatch):
    import math

    from app import fakemc
    from linkacq.scenario import Scenario

    sc = Scenario(**OUTSIDE)
    r = fakemc.run(sc, 20_000, 3, block_s=0)
    p_out = math.exp(-0.5 * (1500.0 / sc.sigma_uc) ** 2)  # Rayleigh tail beyond R_max
    assert abs(r.outside_scan / r.trials - p_out) < 5 * math.sqrt(p_out * (1 - p_out) / r.trials)
    assert r.p_fail == r.failures / (r.trials - r.outside_scan)
    assert fakemc.run(Scenario(), 5000, 3, block_s=0).outside_scan <= 1  # R_max ≈ 5.3 σ_uc


def test_scheduler_with_the_fake_engine_divides_by_trials_inside(sched):
    import math

    from linkacq.scenario import Scenario

    s = sched.open_session()
    s.start([(math.nan, Scenario(**OUTSIDE).to_spec())], 2000, seed=2, max_batches=2)
    _wait(lambda: not s.busy)
    (pt,) = s.results()
    assert pt["outside"] > 0 and pt["trials"] == 1000 + 2000
    assert pt["p_fail"] == pt["failures"] / (pt["trials"] - pt["outside"])
    s.close()
