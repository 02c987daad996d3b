"""/liveness and a light session's redraw while heavy sessions compute: prints, asserts nothing.

The served dashboard (fake Monte Carlo, the heavy share links of
tests/test_browser_server.py with the cost limit raised), in headless Chromium: a light tab is
opened, then the heavy tabs; while they compute, /liveness is polled every 50 ms and the light
tab's track-pitch slider is moved once. Prints the /liveness answer times (p50 / p95 / max; an
answer slower than ~1 s means the event loop was held) and the light tab's redraw time.
The test (tests/test_browser_server.py) asserts the behaviour: the light tab redraws while the
heavy ones still compute, and every poll is answered.

    python benchmarks/bench_heavy_sessions.py [--port 5098] [--server-log F]
"""

import argparse
import os
import statistics
import subprocess
import sys
import threading
import time
import urllib.request
from argparse import Namespace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

HEAVY = ["/main?integration_time=0.002",
         "/main?view=fcut&integration_time=0.003",
         "/main?view=gamma&integration_time=0.002"]
CURVE_SUMS = """() => [...Bokeh.documents[0].all_models]
  .filter(m => m.type === 'ColumnDataSource' && m.data && 'P_fail' in m.data
          && m.data.P_fail.length >= 100)
  .map(m => Array.from(m.data.P_fail).reduce((a, b) => a + b, 0))"""
SET_PITCH = """(v) => { const m = [...Bokeh.documents[0].all_models]
  .find(m => m.type === 'Slider' && !m.title && m.value === 203); m.value = v; return m.value }"""


def _poll(url, times, stop):
    while not stop.is_set():
        t0 = time.monotonic()
        try:
            ok = urllib.request.urlopen(url, timeout=10).status == 200
        except OSError:
            ok = False
        times.append(time.monotonic() - t0 if ok else None)
        stop.wait(0.05)


def _wait(cond, timeout, interval=0.05):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        try:
            if cond():
                return True
        except Exception:  # the page may still be loading
            pass
        time.sleep(interval)
    return False


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, default=5098)
    ap.add_argument("--server-log", help="write the server's output to this file")
    a = ap.parse_args()
    from linkacq.commands import serve
    from playwright.sync_api import sync_playwright

    args = Namespace(port=a.port, address="127.0.0.1", allow_websocket_origin=None, dask=None)
    env = serve.environment(args)
    env.update(LINKACQ_MC="fake", LINKACQ_MAX_WORK="1e11", LINKACQ_VIEW_BUDGET_S="300")
    log = open(a.server_log, "w") if a.server_log else subprocess.DEVNULL
    proc = subprocess.Popen(serve.build_command(args), env=env, stdout=log,
                            stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{a.port}"
    try:
        _wait(lambda: urllib.request.urlopen(base + "/liveness", timeout=1).status == 200, 60)
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=os.environ.get("CHROMIUM_PATH", "/usr/bin/chromium"),
                                  args=["--no-sandbox", "--headless=new", "--disable-gpu",
                                        "--disable-background-networking", "--no-first-run"])
            ctx = b.new_context()
            light = ctx.new_page()
            light.goto(base + "/main")
            _wait(lambda: len(light.evaluate(CURVE_SUMS)) >= 4, 60)
            heavy = []
            for url in HEAVY:
                pg = ctx.new_page()
                pg.goto(base + url, wait_until="commit")
                heavy.append(pg)
            for pg in heavy:
                pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0",
                                     timeout=60_000)
            times, stop = [], threading.Event()
            poller = threading.Thread(target=_poll, args=(base + "/liveness", times, stop),
                                      daemon=True)
            poller.start()
            before = light.evaluate(CURVE_SUMS)
            t0 = time.monotonic()
            light.evaluate(SET_PITCH, 160)
            redrawn = _wait(lambda: light.evaluate(CURVE_SUMS) != before, 30)
            redraw = time.monotonic() - t0
            _wait(lambda: not any(pg.locator(".view-note", has_text="computing").count()
                                  for pg in heavy), 180, interval=0.5)
            stop.set()
            poller.join(timeout=15)
            b.close()
        ok = sorted(t for t in times if t is not None)
        print(f"/liveness while 3 heavy sessions compute: {len(ok)}/{len(times)} answered, "
              f"p50 {1e3 * statistics.median(ok):.0f} ms, p95 {1e3 * ok[int(0.95 * (len(ok) - 1))]:.0f} ms, "
              f"max {1e3 * ok[-1]:.0f} ms (held loop: ≳ 1 s)")
        print(f"light session redraw: {redraw:.2f} s" + ("" if redrawn else " (not seen in 30 s)"))
    finally:
        proc.terminate()
        proc.wait(timeout=10)


if __name__ == "__main__":
    main()
