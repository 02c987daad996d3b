"""The dashboard's off-loop computations and in-place redraws, without a browser.

* :class:`app.compute.ComputePool`: one job per session (latest wins), errors and the time budget
  come back as messages, the quick slot serves a light session while heavy ones run;
* the generation check that drops a superseded result (:class:`app.compute.Latest`, applied by
  ``Dashboard._apply_result``);
* patching a live plot's Bokeh data sources gives the same models as drawing the view afresh.
"""

from __future__ import annotations

import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from app import compute, curves, scheduler
from linkacq.scenario import PRESETS, Scenario


def wait_until(cond, timeout=30.0, interval=0.02):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return True
        time.sleep(interval)
    raise AssertionError(f"condition not met in {timeout} s")


class Collect:
    def __init__(self):
        self.out, self.ev = [], threading.Event()

    def __call__(self, tag):
        def cb(o):
            self.out.append((tag, o))
            self.ev.set()
        return cb


@pytest.fixture
def pool():
    p = compute.ComputePool(workers=1, budget_s=2.0, quick=True)
    yield p
    p.shutdown()


def test_pool_computes_a_view_and_reports_errors_as_messages(pool):
    got = Collect()
    pool.submit("s", "app.compute:compute_view", (Scenario().to_json(), "rms", 0), got("ok"))
    wait_until(lambda: len(got.out) == 1)
    o = got.out[0][1]
    assert o.ok and isinstance(o.value["vd"], curves.ViewData)
    assert o.value["scales"].keys() == curves.scales(Scenario()).keys()
    assert o.value["scales"]["p_fail"] == curves.scales(Scenario())["p_fail"]
    assert len(o.value["mc_points"]) == curves.N_MC_POINTS
    # a scenario the model refuses: its one-line message, not a traceback
    pool.submit("s", "app.compute:compute_view", ('{"track_pitch": -5}', "rms", 0), got("bad"))
    wait_until(lambda: len(got.out) == 2)
    o = got.out[1][1]
    assert not o.ok and "track_pitch" in o.error and "Traceback" not in o.error


def test_pool_stops_a_job_over_its_time_budget_and_keeps_working(pool):
    got = Collect()
    pool.submit("s", "time:sleep", (60,), got("slow"))
    wait_until(lambda: len(got.out) == 1, timeout=30)
    o = got.out[0][1]
    assert not o.ok and "time budget of 2 s" in o.error and o.seconds < 30
    pool.submit("s", "math:hypot", (3.0, 4.0), got("next"))  # a fresh worker takes the next job
    wait_until(lambda: len(got.out) == 2)
    assert got.out[1][1].ok and got.out[1][1].value == 5.0


def test_latest_job_of_a_session_replaces_its_queued_one(pool):
    got = Collect()
    pool.submit("s", "time:sleep", (0.5,), got("running"))
    wait_until(lambda: pool.stats()["compute_running"] == 1)
    for i in range(5):  # queued behind the running job; each replaces the one before
        pool.submit("s", "math:sqrt", (float(i * i),), got(f"q{i}"))
    wait_until(lambda: len(got.out) == 2)
    time.sleep(0.3)
    assert [t for t, _ in got.out] == ["running", "q4"] and got.out[1][1].value == 4.0


def test_a_session_forgotten_while_its_job_runs_leaves_no_entry(pool):
    """A closed session's key is dropped even when its job was running at the time: the job's
    end must not re-add the key's timing hint (one entry per closed session, forever)."""
    got = Collect()
    pool.submit("s", "time:sleep", (0.5,), got("running"))
    wait_until(lambda: pool.stats()["compute_running"] == 1)
    pool.forget("s")
    wait_until(lambda: len(got.out) == 1)
    wait_until(lambda: pool.stats()["compute_running"] == 0)
    assert pool.stats()["compute_hints"] == 0
    pool.submit("t", "math:hypot", (3.0, 4.0), got("kept"))  # a live session keeps its hint
    wait_until(lambda: len(got.out) == 2)
    wait_until(lambda: pool.stats()["compute_running"] == 0)
    assert pool.stats()["compute_hints"] == 1


def test_quick_slot_serves_a_light_session_while_heavy_ones_run():
    p = compute.ComputePool(workers=1, budget_s=30.0, quick=True)
    try:
        got = Collect()
        p.submit("light", "math:sqrt", (4.0,), got("warm"))  # makes "light" a quick session
        wait_until(lambda: len(got.out) == 1)
        for k in ("h1", "h2", "h3"):
            p.submit(k, "time:sleep", (3.0,), got(k))
        wait_until(lambda: p.stats()["compute_running"] >= 1)
        t0 = time.monotonic()
        p.submit("light", "math:sqrt", (9.0,), got("light"))
        wait_until(lambda: any(t == "light" for t, _ in got.out), timeout=30)
        waited = time.monotonic() - t0
        done_heavy = [t for t, _ in got.out if t.startswith("h")]
        # served before the heavy jobs queued ahead of it were all done (each takes 3 s)
        assert len(done_heavy) < 3, (done_heavy, waited)
    finally:
        p.shutdown()


def test_latest_generation_counter():
    g = compute.Latest()
    a = g.next()
    b = g.next()
    assert not g.is_current(a) and g.is_current(b)


# --- the dashboard object (no server): stale results are dropped ---------------------------
@pytest.fixture
def sched(monkeypatch):
    monkeypatch.setenv("LINKACQ_FAKE_BLOCK_S", "0.01")
    s = scheduler.Scheduler(max_workers=1, executor_factory=lambda: ThreadPoolExecutor(1),
                            run="app.fakemc:run")
    yield s
    s.shutdown()


@pytest.fixture
def dash(sched):
    from app.main import Dashboard

    d = Dashboard(query={"preset": "M1"}, sched=sched)
    yield d
    d.mc.close()


def _outcome(sc, view="rms"):
    return compute.Outcome(True, compute.compute_view(sc.to_json(), view, 0))


def test_a_superseded_result_is_not_applied(dash):
    """Two requests in flight; the older result arrives last and must not overwrite the newer."""
    old_sc, new_sc = dash.scenario.replace(track_pitch=150.0), dash.scenario.replace(track_pitch=250.0)
    g_old = dash._latest.next()
    g_new = dash._latest.next()
    dash._apply_result(g_new, "rms", new_sc, _outcome(new_sc), defer=False)
    shown = dash._data["rms"].curves["N tracks"][1].copy()
    dash._apply_result(g_old, "rms", old_sc, _outcome(old_sc), defer=False)  # stale: dropped
    assert np.array_equal(dash._data["rms"].curves["N tracks"][1], shown)
    assert dash._result_sc.track_pitch == 250.0
    expect = curves.view_data("rms", new_sc).curves["N tracks"][1]
    assert np.allclose(shown, expect)


def test_a_failed_computation_is_an_escaped_message_in_note_and_card(dash):
    g = dash._latest.next()
    msg = "cost: T_int = 1e-4 s <img src=x onerror=alert(1)> is too small"
    dash._apply_result(g, "rms", dash.scenario, compute.Outcome(False, error=msg), defer=False)
    for html in (dash.view_note.object, dash.card.object):
        assert "<img" not in html and "&lt;img src=x onerror=alert(1)&gt;" in html
    assert dash.mc_point_list() == []
    assert "not computed" in dash._csv().read()


# --- patching a live plot = drawing it afresh ---------------------------------------------
def _render(dash, view):
    from bokeh.document import Document

    pane = dash._panes[view][0]
    root = pane.get_root(Document())
    return pane._plots[root.ref["id"]][0]


def _models(plot):
    out = []
    for sp in plot.subplots.values():
        h = sp.handles
        src = h.get("source")
        data = {k: np.asarray(v).tolist() for k, v in src.data.items()} if src is not None else None
        g = h["glyph"]
        props = {k: getattr(g, k) for k in ("location", "line_alpha", "size") if hasattr(g, k)}
        out.append((type(g).__name__, data, props))
    st = plot.state
    out.append(("ranges", st.x_range.start, st.x_range.end, st.y_range.start, st.y_range.end))
    return out


def _same(a, b):
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-12, abs_tol=0)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a == b


@pytest.mark.parametrize("view,change", [
    ("rms", {"track_pitch": 170.0}),
    ("fcut", {"psd_shape": "lorentz", "f_rolloff": 0.05}),
    ("fcut", {"psd_shape": "none"}),  # no frequency to sweep: blank curves, hidden marks
    ("gamma", {"scan_speed": 30.0, "drift_per_rev": 10.0}),
])
def test_patched_plot_equals_a_fresh_drawing(sched, view, change):
    from app.main import Dashboard, _patch_mc, _patch_sweep

    a = Dashboard(query={"preset": "M1", "view": view}, sched=sched)
    b = Dashboard(query={"preset": "M1", "view": view}, sched=sched)
    a.mc.close()  # no MC pushes into the plots while they are compared
    b.mc.close()
    try:
        live = _render(a, view)
        new_sc = Scenario(**{**PRESETS["M1"], **change})
        vd = curves.view_data(view, new_sc)
        pts = [{"x": float(x), "p_fail": 0.01 * (i + 1), "ci_low": 0.005 * i,
                "ci_high": 0.02 * (i + 1), "trials": 1000 * (i + 1)}
               for i, (x, _) in enumerate(curves.mc_points(view, new_sc, vd))]
        before = _models(live)
        assert _patch_sweep(live, vd)
        assert _patch_mc(live, view, pts)
        assert not _same(_models(live), before)
        b._shown[view], b._mc_shown[view] = vd, pts  # what b's plot reads when drawn
        got, want = _models(live), _models(_render(b, view))
        assert len(got) == len(want)
        diff = [(i, g, w) for i, (g, w) in enumerate(zip(got, want)) if not _same(g, w)]
        assert not diff, diff
    finally:
        a.mc.close()
        b.mc.close()


@pytest.mark.parametrize("view,change", [
    ("geometry", {"sigma_uc": 100.0}),
    ("spectrum", {"f_cut": 5.0}),
    ("beam", {"beam_waist": 40.0}),
    ("time", {"sigma_uc": 100.0}),
])
def test_a_redrawn_view_has_the_ranges_of_a_fresh_drawing(sched, view, change):
    """The views that are redrawn (not patched) rescale to the new scenario: before, the
    geometry kept the first drawing's ±5,500 µrad axes at σ_uc = 100 µrad (HoloViews'
    framewise on the overlay only, and data_aspect, keep a DynamicMap's first ranges)."""
    from app.main import Dashboard

    a = Dashboard(query={"preset": "M1", "view": view}, sched=sched)
    fresh = Dashboard(query={"preset": "M1", "view": view, **{k: str(v) for k, v in
                                                              change.items()}}, sched=sched)
    a.mc.close()
    fresh.mc.close()
    try:
        live = [_render(a, view)] + [p for p in a._live_plots(view)][1:]
        before = [(p.state.x_range.start, p.state.x_range.end) for p in a._live_plots(view)]
        a._apply(change)
        got = [(p.state.x_range.start, p.state.x_range.end, p.state.y_range.start,
                p.state.y_range.end) for p in a._live_plots(view)]
        _render(fresh, view)
        want = [(p.state.x_range.start, p.state.x_range.end, p.state.y_range.start,
                 p.state.y_range.end) for p in fresh._live_plots(view)]
        assert live and got and _same(got, want), (before, got, want)
        assert not _same([g[:2] for g in got], before)
    finally:
        a.mc.close()
        fresh.mc.close()
