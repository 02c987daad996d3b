"""The dashboard's analytic computations, off the Bokeh event loop (no GUI import).

A view, its key-number card and the tolerance solvers behind it (:func:`compute_view`: the
work of :func:`app.curves.view_data`, :func:`app.curves.scales` and :func:`app.curves.mc_points`)
can take seconds for some scenarios; run on the server's event loop they would stall every
session and ``/liveness``.  :class:`ComputePool` runs them in a few worker processes instead:

* **Bounded.** One pool per server process (:func:`get_pool`) with ``LINKACQ_VIEW_WORKERS``
  (default 2) general slots plus one *quick* slot that only takes jobs of sessions whose last
  computation finished within :data:`QUICK_S`: however many sessions open heavy links, a session
  with light work still gets a worker at once (three heavy sessions cannot starve a fourth).
* **One job per session, latest wins.** :meth:`ComputePool.submit` with a session's key replaces
  that session's queued (not yet started) job; a session never has two jobs running.  A result
  that a newer change has superseded is dropped by the caller (it compares a generation counter
  before applying it, see :class:`Latest`).
* **A time budget.** A job still running after ``LINKACQ_VIEW_BUDGET_S`` seconds (default 20)
  is stopped: its worker process is killed (a fresh one starts for the next job) and the
  callback gets a :class:`Outcome` with the budget message.  Worker processes also end when the
  server process is gone (end of their input pipe, and a watch on the parent's pid).
* **Errors are results.** An exception in a job (a ``ScenarioError`` from the cost model, or
  anything else) comes back as an :class:`Outcome` with its message; it never reaches the loop.

A worker is ``python -m app.compute``: requests and replies are pickles over its stdin/stdout
(a private pipe between the server and its own child; nothing from a browser is unpickled).
"""

from __future__ import annotations

import copy
import importlib
import logging
import os
import pickle
import select
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable

import numpy as np

log = logging.getLogger("linkacq.app")

#: A session whose last computation took at most this long [s] may use the quick slot.
QUICK_S = 0.5
DEFAULT_WORKERS = 2
DEFAULT_BUDGET_S = 20.0
#: Nice increment of the general slots' worker processes (the quick slot's stays at 0).
GENERAL_NICE = 5


# --------------------------------------------------------------------------------------------
# the work itself (runs in a worker process; also callable in-process)
# --------------------------------------------------------------------------------------------
def compute_view(spec_json: str, view: str, seed: int) -> dict:
    """Everything the page shows for one scenario and view: ``{"vd", "scales", "mc_points"}``.

    ``vd``: :class:`app.curves.ViewData` of ``view``; ``scales``: :func:`app.curves.scales` (the
    key-number card); ``mc_points``: the Monte Carlo sweep points of the view.
    """
    from linkacq.scenario import Scenario

    from app import curves

    sc = Scenario.from_spec(spec_json)
    scales = curves.scales(sc)
    vd = curves.view_data(view, sc, seed)
    pts = curves.mc_points(view, sc, vd) if view in curves.MC_VIEWS else []
    return {"vd": vd, "scales": scales, "mc_points": pts}


@lru_cache(maxsize=None)
def placeholder(view: str):
    """What a view shows before its first result: the default scenario's view with every curve,
    mark and point blank (NaN) — the same structure as any result, so the plots can be patched."""
    from linkacq.scenario import Scenario

    from app import curves

    vd = copy.copy(curves.view_data(view, Scenario(), 0))
    vd.curves = {k: (x, np.full(np.shape(y), np.nan)) for k, (x, y) in vd.curves.items()}
    if view in curves.MC_VIEWS:
        vd.vlines = {k: float("nan") for k in vd.vlines}
    vd.points = {k: (float("nan"), float("nan")) for k in vd.points}
    vd.note = ""
    return vd


def error_message(exc: BaseException) -> str:
    """One line for the page: a scenario's own message as it is, anything else with its kind."""
    from linkacq.scenario import ScenarioError

    if isinstance(exc, ScenarioError):
        return str(exc)
    if isinstance(exc, MemoryError):
        return "the computation needs more memory than this server allows"
    return f"the computation failed ({type(exc).__name__}: {exc})"


def _resolve(path: str) -> Callable:
    mod, _, name = path.partition(":")
    return getattr(importlib.import_module(mod), name)


def _worker_main() -> None:
    """``python -m app.compute``: answer pickled (job id, "module:function", args) requests."""
    inp = sys.stdin.buffer
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # stray prints (ours or a library's) go to stderr, never into the replies
    sys.stdout = sys.stderr
    from linkacq.runtime import watch_parent

    watch_parent(os.getppid())
    nice = int(os.environ.get("LINKACQ_COMPUTE_NICE", "0") or 0)
    if nice:
        try:
            os.nice(nice)
        except OSError:
            pass
    import app.curves  # noqa: F401 -- imported before the first job, not during it
    while True:
        try:
            job_id, path, args = pickle.load(inp)
        except (EOFError, OSError):
            return
        t0 = time.monotonic()
        try:
            reply = (job_id, True, _resolve(path)(*args))
        except Exception as exc:  # noqa: BLE001 -- every failure becomes a message
            if not _expected(exc):
                log.exception("dashboard computation failed")
            reply = (job_id, False, error_message(exc))
        reply += (time.monotonic() - t0,)
        try:
            pickle.dump(reply, out)
            out.flush()
        except (BrokenPipeError, OSError):
            return


def _expected(exc: BaseException) -> bool:
    from linkacq.scenario import ScenarioError

    return isinstance(exc, (ScenarioError, MemoryError))


# --------------------------------------------------------------------------------------------
# the pool (server side)
# --------------------------------------------------------------------------------------------
@dataclass
class Outcome:
    """What a job's callback gets: the value, or an error message (``ok`` False)."""

    ok: bool
    value: Any = None
    error: str = ""
    seconds: float = 0.0


@dataclass
class _Job:
    key: Any
    path: str
    args: tuple
    callback: Callable[[Outcome], None]
    submitted: float = field(default_factory=time.monotonic)


class _Worker:
    """One worker process, started on first use and again after a kill."""

    def __init__(self, env: dict, nice: int = 0):
        self._env = {**env, "LINKACQ_COMPUTE_NICE": str(nice)}
        self._lock = threading.Lock()  # warm_up's thread and the slot's may both start it
        self.proc: subprocess.Popen | None = None

    def _start(self):
        self.proc = subprocess.Popen([sys.executable, "-m", "app.compute"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=self._env, bufsize=-1)

    def ensure(self):
        with self._lock:
            if self.proc is None or self.proc.poll() is not None:
                self._start()

    def run(self, job_id: int, path: str, args: tuple, budget: float):
        """(ok, value-or-message, seconds of work in the worker); kills the process when
        ``budget`` [s] runs out (the budget starts once the worker is up)."""
        self.ensure()
        p = self.proc
        try:
            pickle.dump((job_id, path, args), p.stdin)
            p.stdin.flush()
            deadline = time.monotonic() + budget
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    self.kill()
                    return False, None, budget
                ready, _, _ = select.select([p.stdout], [], [], min(left, 1.0))
                if ready:
                    rid, ok, value, seconds = pickle.load(p.stdout)
                    if rid == job_id:
                        return ok, value, seconds
                elif p.poll() is not None:
                    raise EOFError(f"worker exited with {p.returncode}")
        except (EOFError, OSError, pickle.UnpicklingError) as exc:
            log.warning("dashboard worker lost: %s", exc)
            self.kill()
            return False, "the computation's worker process stopped unexpectedly", 0.0

    def kill(self):
        with self._lock:
            p, self.proc = self.proc, None
        if p is not None and p.poll() is None:
            p.kill()
        if p is not None:
            p.wait()
            for f in (p.stdin, p.stdout):
                try:
                    f.close()
                except OSError:
                    pass

    def pid(self):
        return self.proc.pid if self.proc is not None and self.proc.poll() is None else None


def _worker_env() -> dict:
    env = dict(os.environ)
    # the app package must be importable in the worker exactly as in the server
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = env.get("PYTHONPATH", "")
    if root not in path.split(os.pathsep):
        env["PYTHONPATH"] = root + (os.pathsep + path if path else "")
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")  # one core per computation; the pool bounds the number of them
    return env


class ComputePool:
    """Worker processes for the dashboard's computations (see the module docstring).

    ``workers``: general slots; ``quick``: whether one more slot serves only sessions whose
    last job was quick; ``budget_s``: the time budget of one job [s].  ``path`` names the
    function a job runs (``"module:function"``, imported in the worker).
    """

    def __init__(self, workers: int = DEFAULT_WORKERS, budget_s: float = DEFAULT_BUDGET_S,
                 quick: bool = True):
        self.budget_s = float(budget_s)
        self._cond = threading.Condition()
        self._queue: dict[Any, _Job] = {}  # per key: the latest job not yet started (insertion order)
        self._running: set = set()  # keys with a job in a worker
        self._last: dict[Any, float] = {}  # key -> seconds of its last job (a weak hint)
        self._forgotten: set = set()  # keys forgotten while their job ran: no hint kept
        self._closed = False
        self._warm = False
        self._quick_idle = False  # the quick slot waits for a job
        self._ids = 0
        env = _worker_env()
        # general slots run at a lower priority than the quick one: on a loaded machine a light
        # session's job gets the CPU before the heavy ones (the server itself stays at 0)
        self._slots = [(_Worker(env, nice=GENERAL_NICE), False)
                       for _ in range(max(1, int(workers)))]
        if quick:
            self._slots.append((_Worker(env), True))
        self._threads = [threading.Thread(target=self._serve, args=(w, q), daemon=True,
                                          name=f"linkacq-compute-{i}")
                         for i, (w, q) in enumerate(self._slots)]
        for t in self._threads:
            t.start()

    # -- public ------------------------------------------------------------------------------
    def submit(self, key, path: str, args: tuple, callback: Callable[[Outcome], None]) -> None:
        """Queue a job for ``key`` (a session), replacing its queued one; ``callback(Outcome)``
        is called from a pool thread when it ends (never for a replaced job)."""
        with self._cond:
            if self._closed:
                raise RuntimeError("the compute pool is shut down")
            self._queue.pop(key, None)  # re-inserted last: FIFO among sessions
            self._queue[key] = _Job(key, path, tuple(args), callback)
            self._cond.notify_all()

    def forget(self, key) -> None:
        """Drop a session's queued job and its timing hint (a closed session)."""
        with self._cond:
            self._queue.pop(key, None)
            self._last.pop(key, None)
            if key in self._running:
                self._forgotten.add(key)

    def warm_up(self) -> None:
        """Start the worker processes now (in the background), not on the first job."""
        if self._warm:
            return
        self._warm = True
        for w, _ in self._slots:
            threading.Thread(target=w.ensure, daemon=True).start()

    def stats(self) -> dict:
        with self._cond:
            return {"compute_queued": len(self._queue), "compute_running": len(self._running),
                    "compute_workers": len(self._slots), "compute_hints": len(self._last)}

    def pids(self) -> list[int]:
        return [p for w, _ in self._slots if (p := w.pid()) is not None]

    def shutdown(self) -> None:
        with self._cond:
            self._closed = True
            self._queue.clear()
            self._cond.notify_all()
        for w, _ in self._slots:
            w.kill()

    # -- slots -------------------------------------------------------------------------------
    def _take(self, quick_only: bool) -> _Job | None:
        """The oldest queued job whose session has nothing running (quick slot: and whose last
        job was quick; a general slot leaves such a job to the quick slot while that is idle);
        None if there is none."""
        for key, job in self._queue.items():
            if key in self._running:
                continue
            quick = self._last.get(key, float("inf")) <= QUICK_S
            if quick_only and not quick:
                continue
            if not quick_only and quick and self._quick_idle:
                continue
            del self._queue[key]
            self._running.add(key)
            return job
        return None

    def _serve(self, worker: _Worker, quick_only: bool) -> None:
        while True:
            with self._cond:
                job = None
                while not self._closed and (job := self._take(quick_only)) is None:
                    if quick_only:
                        self._quick_idle = True
                    self._cond.wait()
                if quick_only:
                    self._quick_idle = False
                if self._closed:
                    return
                self._ids += 1
                job_id = self._ids
            ok, value, dt = worker.run(job_id, job.path, job.args, self.budget_s)
            if ok:
                out = Outcome(True, value, seconds=dt)
            elif value is None:
                out = Outcome(False, error=(f"the computation took longer than the time budget "
                                            f"of {self.budget_s:g} s and was stopped"), seconds=dt)
            else:
                out = Outcome(False, error=str(value), seconds=dt)
            with self._cond:
                self._running.discard(job.key)
                if job.key in self._forgotten:
                    self._forgotten.discard(job.key)
                elif not self._closed:
                    self._last[job.key] = dt  # work only: a worker's start-up does not count
                self._cond.notify_all()
            try:
                job.callback(out)
            except Exception:  # noqa: BLE001 -- a session's callback never stops the slot
                log.exception("compute callback failed")


class Latest:
    """Generation counter of one session: only the result of its latest request is applied.

    ``g = latest.next()`` before submitting; ``latest.is_current(g)`` when the result comes.
    """

    def __init__(self):
        self._gen = 0
        self._lock = threading.Lock()

    def next(self) -> int:
        with self._lock:
            self._gen += 1
            return self._gen

    @property
    def current(self) -> int:
        return self._gen

    def is_current(self, gen: int) -> bool:
        return gen == self._gen


_POOL: ComputePool | None = None
_POOL_LOCK = threading.Lock()
_BACKGROUND = None


def in_background(fn: Callable, *args) -> None:
    """Run ``fn(*args)`` on the server's one background thread, in submission order (for calls
    that may wait on another thread's lock, e.g. restarting a session's Monte Carlo: not on
    the event loop). Exceptions are logged."""
    global _BACKGROUND
    with _POOL_LOCK:
        if _BACKGROUND is None:
            from concurrent.futures import ThreadPoolExecutor

            _BACKGROUND = ThreadPoolExecutor(1, thread_name_prefix="linkacq-background")

    def call():
        try:
            fn(*args)
        except Exception:  # noqa: BLE001
            log.exception("background call failed")

    _BACKGROUND.submit(call)


def pool_stats() -> dict:
    """:meth:`ComputePool.stats` of the server's pool, or ``{}`` if it has not started."""
    pool = _POOL
    return pool.stats() if pool is not None else {}


def get_pool() -> ComputePool:
    """The server's one pool (settings from ``LINKACQ_VIEW_WORKERS`` / ``LINKACQ_VIEW_BUDGET_S``)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ComputePool(workers=_env_number("LINKACQ_VIEW_WORKERS", DEFAULT_WORKERS, int),
                                budget_s=_env_number("LINKACQ_VIEW_BUDGET_S", DEFAULT_BUDGET_S,
                                                     float))
            import atexit

            atexit.register(_POOL.shutdown)
        return _POOL


def _env_number(name: str, default, kind):
    raw = os.environ.get(name, "")
    try:
        v = kind(raw) if raw.strip() else default
    except ValueError:
        log.warning("%s=%r is not a number; using %s", name, raw, default)
        return default
    return v if v > 0 else default


if __name__ == "__main__":
    _worker_main()
