"""How long ``linkacq serve`` takes to stop, with all its processes, after SIGTERM / SIGINT.

For each signal and state it starts ``python -m linkacq serve`` on a free 127.0.0.1 port, waits
for ``/liveness``, and either opens one page (``idle``: the Monte Carlo pool is up, nothing
runs) or (``busy``) drives a headless Chromium session with the real engine on a slow scenario
(LIM) until a pool worker is computing, while three threads keep requesting pages; then it
sends the signal and prints the seconds until no process of the tree runs any more, and the
exit status (0: the server shut down by itself; 143 / 130: killed after the 2.5 s grace).

    python benchmarks/bench_serve_stop.py [--repeat N] [--states idle,busy]

Needs the test dependencies (playwright) and Chromium (``CHROMIUM_PATH``, default
/usr/bin/chromium) for ``busy``.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait(cond, timeout=120.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise RuntimeError("timed out")


def running(p: psutil.Process) -> bool:
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def one(sig: int, state: str, browser) -> tuple[float, int, int]:
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "LINKACQ_MC": "linkacq.mc:run"}
    proc = subprocess.Popen([sys.executable, "-m", "linkacq", "serve", "--port", str(port)],
                            env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    me = psutil.Process(proc.pid)

    def live():
        try:
            return urllib.request.urlopen(base + "/liveness", timeout=2).status == 200
        except OSError:
            return False

    def workers():
        server = me.children()[0].pid
        return [p for p in me.children(recursive=True) if p.ppid() not in (server, proc.pid)
                and "forkserver" in " ".join(p.cmdline())]

    stop = threading.Event()
    page = None
    try:
        wait(live)
        if state == "idle":
            urllib.request.urlopen(base + "/main", timeout=120).read()
            wait(workers)
        else:
            page = browser.new_page()
            page.goto(base + "/main?model=lim", timeout=120_000)
            w = wait(lambda: next((w for w in workers() if sum(w.cpu_times()[:2]) > 0.3), None))
            t = sum(w.cpu_times()[:2])
            wait(lambda: sum(w.cpu_times()[:2]) > t + 0.2)

            def hammer():
                while not stop.is_set():
                    try:
                        urllib.request.urlopen(base + "/main", timeout=120).read()
                    except OSError:
                        return

            for _ in range(3):
                threading.Thread(target=hammer, daemon=True).start()
            time.sleep(0.5)
        tree = [me, *me.children(recursive=True)]
        t0 = time.monotonic()
        proc.send_signal(sig)
        while any(running(p) for p in tree) and time.monotonic() - t0 < 30:
            time.sleep(0.01)
        dt = time.monotonic() - t0
        left = sum(running(p) for p in tree)
        return dt, proc.wait(timeout=30), left
    finally:
        stop.set()
        if page is not None:
            page.close()
        if proc.poll() is None:
            for p in [me, *me.children(recursive=True)]:
                try:
                    p.kill()
                except psutil.NoSuchProcess:
                    pass
            proc.wait()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--states", default="idle,busy")
    a = ap.parse_args()
    states = [s for s in a.states.split(",") if s]
    pw = browser = None
    if "busy" in states:
        from playwright.sync_api import sync_playwright

        pw = sync_playwright().start()
        browser = pw.chromium.launch(
            executable_path=os.environ.get("CHROMIUM_PATH", "/usr/bin/chromium"),
            args=["--no-sandbox", "--headless=new", "--disable-gpu"])
    try:
        print(f"load average before: {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)")
        for state in states:
            for sig in (signal.SIGTERM, signal.SIGINT):
                runs = [one(sig, state, browser) for _ in range(a.repeat)]
                ts = [r[0] for r in runs]
                name = signal.Signals(sig).name
                print(f"{state:4s} {name:7s}: stop {statistics.median(ts):.2f} s median, "
                      f"{max(ts):.2f} s max over {len(ts)}; exit codes "
                      f"{sorted({r[1] for r in runs})}; processes left running: "
                      f"{sum(r[2] for r in runs)}", flush=True)
    finally:
        if browser is not None:
            browser.close()
            pw.stop()


if __name__ == "__main__":
    main()
