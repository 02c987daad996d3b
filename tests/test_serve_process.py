"""``linkacq serve`` as a process: SIGTERM / SIGINT stop the server and its Monte Carlo workers
within 5 s, idle or busy, leaving no process behind; the login secrets are never printed and
never on a command line.

Each test starts ``python -m linkacq serve`` on a free 127.0.0.1 port, as a user would. "Busy":
a headless Chromium session runs the real Monte Carlo engine on a slow scenario (LIM, a pool
worker inside a long block) while further page requests keep the server's event loop working.
The stop bound is the command's own guarantee (a 2.5 s grace, then its process group is killed),
not a performance figure; ``benchmarks/bench_serve_stop.py`` prints the measured times. The
last tests run the supervisor alone on a child that ignores the signals.
"""

from __future__ import annotations

import http.client
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
import urllib.request
from pathlib import Path

import psutil
import pytest

ROOT = Path(__file__).resolve().parents[1]
STOP_BOUND_S = 5.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(cond, timeout=60.0, what="condition"):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"{what} not met in {timeout} s")


class Served:
    """``linkacq serve`` in a subprocess; its output goes to a file (read after the stop)."""

    def __init__(self, tmp_path: Path, env: dict | None = None, args: tuple = (),
                 command: tuple = (sys.executable, "-m", "linkacq", "serve")):
        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.log_path = tmp_path / f"serve-{self.port}.log"
        self.log = open(self.log_path, "w")
        full_env = {**os.environ, **(env or {})}
        full_env["PYTHONPATH"] = str(ROOT) + (os.pathsep + full_env["PYTHONPATH"]
                                              if full_env.get("PYTHONPATH") else "")
        self.proc = subprocess.Popen(
            [*command, "--port", str(self.port), *args],
            env=full_env, cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT)
        _wait(self._live, timeout=90, what="/liveness 200")
        self.server_pid = self._server().pid

    def _live(self):
        if self.proc.poll() is not None:
            raise AssertionError(f"linkacq serve exited with {self.proc.returncode}:\n"
                                 + self.log_path.read_text())
        try:
            return urllib.request.urlopen(self.base + "/liveness", timeout=2).status == 200
        except OSError:
            return False

    def _server(self) -> psutil.Process:
        kids = psutil.Process(self.proc.pid).children()
        assert len(kids) == 1, kids
        return kids[0]

    def tree(self) -> list[psutil.Process]:
        """linkacq serve and every descendant (server, resource tracker, fork server, workers)."""
        me = psutil.Process(self.proc.pid)
        return [me, *me.children(recursive=True)]

    def workers(self) -> list[psutil.Process]:
        return [p for p in self.tree() if "multiprocessing.forkserver" in " ".join(_cmd(p))
                and p.ppid() != self.server_pid]

    def output(self) -> str:
        if not self.log.closed:
            self.log.flush()
        return self.log_path.read_text()

    def cleanup(self):
        for p in self.tree() if self.proc.poll() is None else []:
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass
        self.proc.wait(timeout=30)
        self.log.close()


def _cmd(p: psutil.Process) -> list[str]:
    try:
        return p.cmdline()
    except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
        return []


def _in_group(pgid: int) -> list[int]:
    out = []
    for p in psutil.process_iter():
        try:
            if os.getpgid(p.pid) == pgid and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p.pid)
        except (ProcessLookupError, psutil.NoSuchProcess):
            pass
    return out


def _running(p: psutil.Process) -> bool:
    """Alive and not a zombie (a killed orphan waits for init to reap it, but runs no more)."""
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _stop(served: Served, sig: int) -> float:
    """Send `sig` to linkacq serve; assert every process of its tree is gone within 5 s."""
    tree = served.tree()
    pgid = os.getpgid(served.server_pid)
    t0 = time.monotonic()
    served.proc.send_signal(sig)
    while (alive := [p for p in tree if _running(p)]) and time.monotonic() - t0 < STOP_BOUND_S:
        time.sleep(0.02)
    dt = time.monotonic() - t0
    assert not alive, (f"{signal.Signals(sig).name}: still running {dt:.1f} s later: "
                       + "; ".join(" ".join(_cmd(p))[:120] for p in alive))
    served.proc.wait(timeout=5)
    assert _in_group(pgid) == []  # nothing started later in the server's group either
    print(f"{signal.Signals(sig).name}: {len(tree)} processes stopped in {dt:.2f} s "
          f"(exit {served.proc.returncode})")
    return dt


def _open_main(served: Served):
    """One page request (builds a dashboard session: starts the Monte Carlo pool)."""
    urllib.request.urlopen(served.base + "/main", timeout=120).read()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_stop_signal_ends_an_idle_server_and_its_workers(tmp_path, sig):
    served = Served(tmp_path)
    try:
        _open_main(served)
        _wait(served.workers, what="a Monte Carlo pool worker")
        _stop(served, sig)
        # shut down by itself (0), or killed after the grace (128 + sig) on a loaded machine
        assert served.proc.returncode in (0, 128 + sig), served.output()
    finally:
        served.cleanup()


def test_quick_start_serve_script_serves_and_stops(tmp_path):
    """The README's first command, ``scripts/serve``, in this test's virtual environment: it
    installs linkacq, serves the dashboard and stops with its workers on SIGINT (Ctrl-C)."""
    served = Served(tmp_path, env={"VIRTUAL_ENV": sys.prefix},
                    command=(str(ROOT / "scripts" / "serve"),))
    try:
        assert "Bokeh app running" in served.output()
        _open_main(served)
        _stop(served, signal.SIGINT)
        assert served.proc.returncode in (0, 128 + signal.SIGINT), served.output()
    finally:
        served.cleanup()


def test_killed_linkacq_serve_takes_its_server_and_workers_along(tmp_path):
    """SIGKILL cannot be handled: the server dies with its parent (PR_SET_PDEATHSIG), the fork
    server and the resource tracker see their pipes close, the workers their owner gone."""
    served = Served(tmp_path)
    try:
        _open_main(served)
        _wait(served.workers, what="a Monte Carlo pool worker")
        _stop(served, signal.SIGKILL)
    finally:
        served.cleanup()


@pytest.mark.browser
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_stop_signal_ends_a_busy_server_and_its_workers(tmp_path, page, sig):
    # the real engine, LIM on the default link: ~0.1 s per trial, so a batch's first block keeps
    # a worker busy far longer than this test
    served = Served(tmp_path, env={"LINKACQ_MC": "linkacq.mc:run"})
    try:
        page.goto(served.base + "/main?model=lim", timeout=120_000)
        worker = _wait(lambda: next((w for w in served.workers() if sum(w.cpu_times()[:2]) > 0.3),
                                    None), timeout=120, what="a pool worker computing")
        t_before = sum(worker.cpu_times()[:2])
        _wait(lambda: sum(worker.cpu_times()[:2]) > t_before + 0.2, what="the worker still busy")
        # more sessions being built: the server's event loop is busy too when the signal comes
        stop = threading.Event()

        def hammer():
            while not stop.is_set():
                try:
                    _open_main(served)
                except OSError:
                    return

        threads = [threading.Thread(target=hammer, daemon=True) for _ in range(3)]
        for t in threads:
            t.start()
        time.sleep(0.5)  # the requests are being served (no result is waited for)
        try:
            _stop(served, sig)
        finally:
            stop.set()
        # stopped by itself (0) or killed after the grace (128 + sig), never 137 (SIGKILL)
        assert served.proc.returncode in (0, 128 + sig)
    finally:
        served.cleanup()


def test_secrets_are_not_printed_nor_on_any_command_line(tmp_path):
    password, cookie = "Pass-Word-7Qx", "Cookie-Secret-9Zk"  # mixed case: Panel must get it as is
    served = Served(tmp_path, env={"LINKACQ_BASIC_AUTH": password, "LINKACQ_COOKIE_SECRET": cookie})
    try:
        def login(pw):
            c = http.client.HTTPConnection("127.0.0.1", served.port, timeout=60)
            c.request("POST", "/login", urllib.parse.urlencode({"username": "u", "password": pw}),
                      {"Content-Type": "application/x-www-form-urlencoded"})
            r = c.getresponse()
            return r.status, r.getheader("Set-Cookie") or ""

        status, cookies = login(password)
        assert status == 302 and "user=" in cookies
        status, cookies = login(password.lower())
        assert "user=" not in cookies
        c = http.client.HTTPConnection("127.0.0.1", served.port, timeout=60)
        c.request("GET", "/main")
        assert c.getresponse().status == 302  # to the login page
        for p in served.tree():
            line = " ".join(_cmd(p))
            assert password not in line and cookie not in line, line
    finally:
        _stop(served, signal.SIGTERM)
        served.cleanup()
    out = served.output()
    assert "basic auth on" in out
    assert password not in out and cookie not in out


def test_missing_cookie_secret_file_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "linkacq", "serve", "--cookie-secret-file",
                        str(tmp_path / "nope")], capture_output=True, text=True, timeout=60,
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=ROOT)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "not found" in r.stderr, r.stderr


# --- the supervisor alone (no Panel): a child that ignores SIGTERM and has a child of its own --
STUBBORN = ("import signal, subprocess, sys, time\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "subprocess.Popen([sys.executable, '-c', 'import signal, time; "
            "signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(120)'])\n"
            "print('ready', flush=True)\n"
            "time.sleep(120)\n")


def _supervised(grace: float) -> subprocess.Popen:
    code = ("import os, sys\n"
            "from linkacq.commands.serve import supervise\n"
            f"sys.exit(supervise([sys.executable, '-c', {STUBBORN!r}], dict(os.environ), "
            f"grace={grace}))\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=ROOT)
    assert p.stdout.readline().strip() == "ready"
    _wait(lambda: len(psutil.Process(p.pid).children(recursive=True)) == 2, what="two children")
    return p


@pytest.mark.parametrize("signals, grace", [((signal.SIGTERM,), 1.0),
                                            ((signal.SIGINT, signal.SIGINT), 60.0)],
                         ids=["grace-expires", "second-signal"])
def test_supervisor_kills_a_server_that_ignores_the_signal(signals, grace):
    p = _supervised(grace)
    tree = [psutil.Process(p.pid), *psutil.Process(p.pid).children(recursive=True)]
    try:
        for sig in signals:
            p.send_signal(sig)
            time.sleep(0.2)
        assert p.wait(timeout=30) == 128 + signals[0]  # killed: the stop signal's status
        _wait(lambda: not any(_running(q) for q in tree), timeout=10, what="the tree gone")
    finally:
        for q in tree:
            try:
                q.kill()
            except psutil.NoSuchProcess:
                pass
