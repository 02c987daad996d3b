"""Dashboard under load, in headless Chromium: prints the figures, asserts nothing.

1. sessions: ``--sessions`` (20) tabs opened (until their curves are drawn) and closed, one after
   the other; the server's RSS before (after one warm-up tab) and after, once Bokeh has
   discarded the closed sessions (goal: within 10 %);
2. load: ``--n`` (10) browser contexts on one served app, opened one after the other, then all
   at once moving the track-pitch slider ``--moves`` times (Monte Carlo on, the real engine
   unless ``--mc fake``), with a pause of 0.3–0.6 s between moves: p50 / p95 / max of slider → curves redrawn (the next change of
   the page's curve data sources plus one animation frame), and the error count (a redraw not
   seen within 10 s, a page error, a console error);
3. ``/liveness`` answer times during both phases (p50 / p95 / max; goal ≤ 200 ms).

Server on 127.0.0.1 only, as ``linkacq serve`` builds it; the whole run is bounded by
``--max-seconds``.

    python benchmarks/bench_load.py [--n 10] [--moves 15] [--sessions 20] [--mc fake]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import socket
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

CHROMIUM_ARGS = ["--no-sandbox", "--headless=new", "--disable-gpu",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--disable-quic"]
CURVES_READY = """() => window.Bokeh && Bokeh.documents.length && [...Bokeh.documents[0].all_models]
  .some(m => m.type === 'ColumnDataSource' && m.data && 'P_fail' in m.data
        && m.data.P_fail.length >= 100 && Number.isFinite(m.data.P_fail[0]))"""
# the track-pitch slider (an EditableFloatSlider's inner Slider has no title) is found by the
# value this page last gave it
REDRAW = """async (v) => {
  const doc = Bokeh.documents[0];
  const srcs = [...doc.all_models].filter(m => m.type === 'ColumnDataSource' && m.data
                                          && 'P_fail' in m.data && m.data.P_fail.length >= 100);
  const slider = [...doc.all_models].find(m => m.type === 'Slider' && !m.title
                                          && Math.abs(m.value - window.__pitch) < 1e-9);
  if (!slider) return -2;
  return await new Promise(resolve => {
    const t0 = performance.now();
    let done = false;
    for (const s of srcs) s.connect(s.change, () => { if (!done) { done = true;
      requestAnimationFrame(() => resolve(performance.now() - t0)); } });
    slider.value = v; window.__pitch = v;
    setTimeout(() => { if (!done) resolve(-1) }, 10000);
  });
}"""
STATS = """() => { if (!window.Bokeh || !Bokeh.documents.length) return null;
  const m = [...Bokeh.documents[0].all_models]
  .find(m => typeof m.text === 'string' && m.text.includes('in_flight'));
  if (!m) return null;
  const el = document.createElement('div'); el.innerHTML = m.text;
  const d = document.createElement('div'); d.innerHTML = el.textContent; return d.textContent }"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))] if xs else float("nan")


class Liveness(threading.Thread):
    """/liveness every 0.1 s; answer times [s] (None: no answer within 10 s)."""

    def __init__(self, base):
        super().__init__(daemon=True)
        self.url, self.times, self.stop = base + "/liveness", [], threading.Event()

    def run(self):
        while not self.stop.is_set():
            t0 = time.monotonic()
            try:
                urllib.request.urlopen(self.url, timeout=10).read()
                self.times.append(time.monotonic() - t0)
            except OSError:
                self.times.append(None)
            self.stop.wait(0.1)

    def report(self, what):
        ok = [t for t in self.times if t is not None]
        lost = len(self.times) - len(ok)
        print(f"/liveness during {what}: {len(ok)} answers, p50 {1e3 * _pct(ok, 0.5):.0f} ms, "
              f"p95 {1e3 * _pct(ok, 0.95):.0f} ms, max {1e3 * max(ok, default=float('nan')):.0f} ms"
              f", {lost} unanswered (goal ≤ 200 ms)")


def _rss_mb(pid) -> float:
    import psutil

    return psutil.Process(pid).memory_info().rss / 2**20


async def _stats(browser, base):
    pg = await browser.new_page()
    try:
        await pg.goto(base + "/stats")
        await pg.wait_for_function(STATS, timeout=30_000)
        return json.loads(await pg.evaluate(STATS))
    finally:
        await pg.close()


async def _settled(browser, base, deadline):
    """Stats once every dashboard session is gone (Bokeh discarded the closed tabs)."""
    while time.monotonic() < deadline:
        s = await _stats(browser, base)
        if s["dashboards"] == 0 and s["sessions"] == 0 and s["in_flight"] == 0:
            return s
        await asyncio.sleep(0.5)
    return None


async def _open(ctx, url, errors):
    pg = await ctx.new_page()
    pg.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
    pg.on("console", lambda m: errors.append(f"console: {m.text}") if m.type == "error" else None)
    await pg.goto(url, timeout=120_000)
    await pg.wait_for_function(CURVES_READY, timeout=120_000)
    return pg


async def sessions_phase(browser, base, pid, n, deadline):
    errors = []
    ctx = await browser.new_context()
    pg = await _open(ctx, base + "/main", errors)  # warm-up: pools, caches, imports
    await pg.close()
    s0 = await _settled(browser, base, deadline)
    rss0 = _rss_mb(pid)
    for i in range(n):
        if time.monotonic() > deadline:
            break
        pg = await _open(ctx, base + "/main", errors)
        await pg.close()
    await ctx.close()
    s1 = await _settled(browser, base, deadline)
    rss1 = _rss_mb(pid)
    print(f"sessions: {n} tabs opened and closed: server RSS {rss0:.0f} MB before, {rss1:.0f} MB "
          f"after ({100 * (rss1 - rss0) / rss0:+.1f} %, goal within 10 %); live dashboards "
          f"{s0 and s0['dashboards']} → {s1 and s1['dashboards']}; errors {len(errors)}")
    for e in errors[:5]:
        print("   ", e[:200])


async def _mover(pg, moves, times, errors, deadline, rnd):
    if pg is None:
        return
    await pg.evaluate("() => { window.__pitch = 203 }")
    for i in range(moves):
        if time.monotonic() > deadline:
            break
        v = float(f"{rnd.uniform(150, 250):.1f}")
        try:
            t = await pg.evaluate(REDRAW, v)
        except Exception as exc:  # noqa: BLE001
            errors.append(f"evaluate: {exc}")
            continue
        if t < 0:
            errors.append("redraw not seen within 10 s" if t == -1 else "slider not found")
        else:
            times.append(t)
        await asyncio.sleep(rnd.uniform(0.3, 0.6))
    await pg.close()


async def load_phase(browser, base, n, moves, deadline, live):
    times, errors = [], []
    ctxs = [await browser.new_context() for _ in range(n)]
    pages = []
    for c in ctxs:  # opened one after the other (building a page is not what is measured)
        try:
            pages.append(await _open(c, base + "/main?preset=M1", errors))
        except Exception as exc:  # noqa: BLE001 -- counted, the run goes on
            errors.append(f"open: {exc}")
            pages.append(None)
    live.report(f"opening {n} sessions")
    live.times = []
    rnd = random.Random(1)
    t0 = time.monotonic()
    await asyncio.gather(*[_mover(pg, moves, times, errors, deadline,
                                  random.Random(rnd.random())) for pg in pages])
    wall = time.monotonic() - t0
    for c in ctxs:
        await c.close()
    print(f"load: {n} concurrent sessions × {moves} slider moves (MC on), {wall:.0f} s of moves: "
          f"{len(times)} redraws, p50 {_pct(times, 0.5):.0f} ms, p95 {_pct(times, 0.95):.0f} ms, "
          f"max {max(times, default=float('nan')):.0f} ms; errors {len(errors)} "
          "(goal p95 ≤ 300 ms, 0 errors)")
    for e in errors[:5]:
        print("   ", e[:200])
    live.report("the slider moves")


async def run(a, base, pid):
    from playwright.async_api import async_playwright

    deadline = time.monotonic() + a.max_seconds
    async with async_playwright() as p:
        browser = await p.chromium.launch(
            executable_path=os.environ.get("CHROMIUM_PATH", "/usr/bin/chromium"),
            args=CHROMIUM_ARGS)
        live = Liveness(base)
        live.start()
        if a.sessions:
            await sessions_phase(browser, base, pid, a.sessions, deadline)
            live.report("the sessions phase")
            live.times = []
        if a.n:
            await load_phase(browser, base, a.n, a.moves, deadline, live)
        live.stop.set()
        await browser.close()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10, help="concurrent sessions moving sliders")
    ap.add_argument("--moves", type=int, default=15, help="slider moves per session")
    ap.add_argument("--sessions", type=int, default=20, help="tabs opened and closed (0: skip)")
    ap.add_argument("--mc", default=os.environ.get("LINKACQ_MC", "linkacq.mc:run"))
    ap.add_argument("--max-seconds", type=float, default=300.0, help="bound on the whole run")
    ap.add_argument("--server-log", help="write the server's output to this file")
    a = ap.parse_args()
    from linkacq.commands import serve

    port = _free_port()
    args = Namespace(port=port, address="127.0.0.1", allow_websocket_origin=None, dask=None,
                     unused_session_lifetime=500, check_unused_sessions=250)
    env = serve.environment(args)
    env["LINKACQ_MC"] = a.mc
    log = open(a.server_log, "w") if a.server_log else subprocess.DEVNULL
    proc = subprocess.Popen(serve.build_command(args), env=env, stdout=log,
                            stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(240):
            try:
                if urllib.request.urlopen(base + "/liveness", timeout=1).status == 200:
                    break
            except OSError:
                time.sleep(0.25)
        print(f"server {base} (pid {proc.pid}), MC {a.mc}, {os.cpu_count()} CPUs, "
              f"load average {os.getloadavg()[0]:.1f} at start")
        asyncio.run(run(a, base, proc.pid))
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


if __name__ == "__main__":
    main()
