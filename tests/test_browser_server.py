"""The served dashboard never blocks: heavy sessions compute off the event loop (Chromium).

Three sessions open share links whose analytic views take seconds (many integration windows
per passage; within any cost limit), while a fourth session moves a slider: its curves are
redrawn while the heavy ones are still computing, and ``/liveness`` keeps answering. The
server runs as in ``tests/test_browser.py`` (``linkacq serve``'s command line, fake MC).
Bounds here only catch a blocked loop (generous); latency figures are in ``benchmarks/``.
"""

from __future__ import annotations

import os
import threading
import time
import urllib.request

import pytest
from playwright.sync_api import expect

from test_browser import CURVE_SUMS, SET_PITCH, _open, _serve, wait_until

pytestmark = pytest.mark.browser

#: Share links that take seconds to compute (view + card, measured on 2 idle cores before the
#: cost model: 4.6 s, 3.5 s + 1.8 s, 4.6 s; T_int small = many windows per passage). The
#: cost model's default limit refuses them (its limit is "a few seconds"); the test server
#: raises it (LINKACQ_MAX_WORK), as an operator of a bigger machine would, so that they run.
#: Swept views: their results are patched into the plots in milliseconds. (The geometry,
#: spectrum and beam views are still redrawn by HoloViews on the loop when their result comes:
#: ~0.5 s for a beam view of 2,000 windows on a loaded machine.)
HEAVY = ["/main?integration_time=0.002",
         "/main?view=fcut&integration_time=0.003",
         "/main?view=gamma&integration_time=0.002"]


@pytest.fixture(scope="module")
def server():
    # inherited by the server and its workers: heavy jobs allowed and not stopped by the time
    # budget on a loaded machine
    env = {"LINKACQ_MAX_WORK": "1e11", "LINKACQ_VIEW_BUDGET_S": "300"}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield from _serve("fake")
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class LivenessPoller(threading.Thread):
    """Polls /liveness every 50 ms and records each answer's duration (None = no answer)."""

    def __init__(self, base):
        super().__init__(daemon=True)
        self.url, self.times, self.stop = base + "/liveness", [], threading.Event()

    def run(self):
        while not self.stop.is_set():
            t0 = time.monotonic()
            try:
                ok = urllib.request.urlopen(self.url, timeout=10).status == 200
            except OSError:
                ok = False
            self.times.append(time.monotonic() - t0 if ok else None)
            self.stop.wait(0.05)


def _answer_time(base) -> float:
    t0 = time.monotonic()
    urllib.request.urlopen(base + "/liveness", timeout=10)
    return time.monotonic() - t0


def _computing(pg) -> bool:
    # Playwright's text matching pierces the panes' shadow DOM (inner_text would not)
    return pg.locator(".view-note", has_text="computing").count() > 0


def test_heavy_sessions_do_not_block_a_light_one(server, context):
    light = context.new_page()
    _open(light, server + "/main")
    poll = LivenessPoller(server)
    heavy = []
    try:
        for url in HEAVY:
            pg = context.new_page()
            pg.goto(server + url, wait_until="commit")  # the session exists; don't wait
            heavy.append(pg)
        for pg in heavy:  # their pages are up and say so while they compute
            expect(pg.locator(".view-note")).to_contain_text("computing", timeout=30_000)
        # from here on the loop has only the computations' results to apply: building a new
        # session's page and syncing it with the browser happen on the loop in Bokeh (about a
        # second each under load) and are not what this test is about
        for pg in heavy:
            pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0",
                                 timeout=30_000)
        wait_until(lambda: _answer_time(server) < 0.2, timeout=30, interval=0.1)
        poll.start()
        before = light.evaluate(CURVE_SUMS)
        t0 = time.monotonic()
        light.evaluate(SET_PITCH, 160)
        wait_until(lambda: light.evaluate(CURVE_SUMS) != before, timeout=20)
        redraw = time.monotonic() - t0
        still = [pg.url for pg in heavy if _computing(pg)]
        assert still, f"the heavy sessions were done before the light one redrew ({redraw:.2f} s)"
        # the heavy ones finish with their own results
        for pg in heavy:
            expect(pg.locator(".key-numbers")).to_contain_text("T_rev", timeout=120_000)
            expect(pg.locator(".view-note")).not_to_contain_text("computing", timeout=120_000)
            expect(pg.locator(".view-note")).not_to_contain_text("Not computed")
    finally:
        poll.stop.set()
        if poll.is_alive():
            poll.join(timeout=15)
    # every poll answered (each within urlopen's 10 s: a hang bound); the answer times are a
    # figure, printed here and measured by benchmarks/bench_heavy_sessions.py, not asserted
    answered = [t for t in poll.times if t is not None]
    assert len(answered) == len(poll.times) and len(answered) >= 10, poll.times
    print(f"\n/liveness while computing: {len(answered)} answers, max {max(answered):.3f} s, "
          f"light redraw {redraw:.2f} s with {len(still)}/3 heavy sessions still computing")
    for pg in heavy:
        pg.close()
