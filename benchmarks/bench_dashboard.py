"""Dashboard latency in headless Chromium: prints the figures, asserts nothing.

1. slider → analytic curves redrawn: time from setting the track-pitch slider's Bokeh model in
   the page to the next change of the curve data sources plus one animation frame (target: median
   ≤ 100 ms, p90 ≤ 150 ms, issue #12);
2. preset M1 → first Monte Carlo points visible (target ≤ 3 s).

    python benchmarks/bench_dashboard.py [--n 20] [--mc fake|linkacq.mc:run] [--server-log F]
"""

import argparse
import os
import statistics
import subprocess
import sys
import time
import urllib.request
from argparse import Namespace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

REDRAW = """async (v) => {
  const doc = Bokeh.documents[0];
  const srcs = [...doc.all_models].filter(m => m.type === 'ColumnDataSource' && m.data
                                          && 'P_fail' in m.data && m.data.P_fail.length >= 100);
  const slider = [...doc.all_models].find(m => m.type === 'Slider' && !m.title
                                          && Math.abs(m.value - window.__pitch) < 1e-9);
  return await new Promise(resolve => {
    const t0 = performance.now();
    let done = false;
    for (const s of srcs) s.connect(s.change, () => { if (!done) { done = true;
      requestAnimationFrame(() => resolve(performance.now() - t0)); } });
    slider.value = v; window.__pitch = v;
    setTimeout(() => { if (!done) resolve(-1) }, 5000);
  });
}"""
MC_POINTS = """() => [...Bokeh.documents[0].all_models]
  .filter(m => m.type === 'ColumnDataSource' && m.data && 'trials' in m.data)
  .map(m => m.data.trials.length).reduce((a, b) => a + b, 0)"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--port", type=int, default=5099)
    ap.add_argument("--mc", default=os.environ.get("LINKACQ_MC", "linkacq.mc:run"))
    ap.add_argument("--server-log", help="write the server's output to this file")
    a = ap.parse_args()
    from linkacq.commands import serve
    from playwright.sync_api import sync_playwright

    args = Namespace(port=a.port, address="127.0.0.1", allow_websocket_origin=None, dask=None)
    env = serve.environment(args)
    env["LINKACQ_MC"] = a.mc
    log = open(a.server_log, "w") if a.server_log else subprocess.DEVNULL
    proc = subprocess.Popen(serve.build_command(args), env=env, stdout=log,
                            stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{a.port}"
    try:
        for _ in range(240):
            try:
                if urllib.request.urlopen(base + "/liveness", timeout=1).status == 200:
                    break
            except OSError:
                time.sleep(0.25)
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=os.environ.get("CHROMIUM_PATH", "/usr/bin/chromium"),
                                  args=["--no-sandbox", "--headless=new", "--disable-gpu",
                                        "--disable-background-networking", "--no-first-run"])
            pg = b.new_page(viewport={"width": 1400, "height": 1000})
            pg.goto(base + "/main?preset=M1")
            pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length && [...Bokeh.documents[0].all_models].some(m => m.type === 'ColumnDataSource' && m.data && 'P_fail' in m.data && m.data.P_fail.length >= 100)", timeout=60_000)
            pg.evaluate("() => { window.__pitch = 203 }")
            times = []
            for i in range(a.n):
                v = 160 + 5 * (i % 8)
                if abs(v - pg.evaluate("() => window.__pitch")) < 1e-9:
                    v += 1
                times.append(pg.evaluate(REDRAW, v))
                pg.wait_for_timeout(300)  # let the MC restart settle between samples
            ok = [t for t in times if t >= 0]
            print(f"slider → curves redrawn (Chromium, {len(ok)}/{len(times)} samples): "
                  f"median {statistics.median(ok):.0f} ms, p90 {sorted(ok)[int(0.9 * (len(ok) - 1))]:.0f} ms,"
                  f" max {max(ok):.0f} ms (target: median ≤ 100 ms, p90 ≤ 150 ms)")
            # first MC points after a change on M1
            firsts = []
            for v in (150, 190, 170):
                pg.evaluate("() => { window.__pitch = window.__pitch }")
                t0 = time.monotonic()
                pg.evaluate(REDRAW, v)
                pg.wait_for_function(MC_POINTS.replace("() =>", "() => (") + ") > 0", timeout=60_000)
                firsts.append(time.monotonic() - t0)
            print(f"change on M1 → first MC points visible ({a.mc}): "
                  + ", ".join(f"{t:.2f} s" for t in firsts) + " (target ≤ 3 s)")
            b.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


if __name__ == "__main__":
    main()
