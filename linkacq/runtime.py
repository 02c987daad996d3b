"""How Monte Carlo work runs: executors, worker pools, seeds, cancel, BLAS limits.

One module shared by every caller that runs blocks of trials — :func:`linkacq.mc.run`,
:func:`linkacq.rare.conditional_lim`, sweeps (:mod:`linkacq.sweep`), figures
(:mod:`linkacq.figures`), the CLI and the dashboard's scheduler (``app/scheduler.py``):

* **Executors** map a block function over block tasks and yield the results *in block order*:
  :class:`SerialExecutor` (this process), :class:`FuturesExecutor` (anything with ``submit``,
  at most ``window`` blocks in flight), :class:`ProcessExecutor` (a local pool), and the Dask
  executor of :mod:`linkacq.distributed`.  :func:`make_executor` makes any of them from a spec
  string (``"serial"``, ``"process"``, ``"local"``, ``"tcp://host:port"``), Dask clients
  included (with their connect timeout and worker-version check); :func:`resolve_executor`
  turns a run's ``executor=`` argument into one.
* **Worker processes** come from ONE builder, :func:`process_pool`: a fork server (safe with
  the threads of a dashboard) started with one BLAS thread per process and heap-allocating
  malloc settings, and workers that exit when their owner is gone (:func:`watch_parent`).
* **Seeds** come from ONE rule, :func:`seed_sequence`: ``SeedSequence(seed, spawn_key=key)``.
  Block b of a run draws from :func:`block_rng` ``(seed, b)``; integer counts are summed in
  block order, so (scenario, trials, seed) gives identical counts on every executor
  (docs/conventions.md, "Reproducibility").  Sweep points and QMC scrambles use the same rule;
  the older derivation of figure points and dashboard batches is kept as the documented
  ``mix="entropy"`` variant (and :func:`derived_seed`'s ``form``) so that their stored and
  shared numbers do not change.
* **Cancel**: a callable or a :class:`threading.Event`, checked between blocks
  (:func:`is_cancelled`).
* **BLAS**: :func:`deterministic_blas` runs a block with one BLAS thread (LAPACK rounds
  differently with other thread counts).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import multiprocessing
import os
import threading
import time
import zlib
from collections import deque
from typing import Callable, Iterable, Iterator

import numpy as np
import threadpoolctl

__all__ = [
    "BLAS_THREAD_VARS", "BLOCK_TRIALS", "ENTROPY", "FuturesExecutor", "MALLOC_VARS", "Managed",
    "PARENT_POLL_S", "ProcessExecutor", "SPAWN", "SerialExecutor", "block_rng", "check_run_args",
    "check_workers", "derived_seed", "deterministic_blas", "generator", "is_cancelled",
    "make_executor", "one_blas_thread", "pool_context", "process_pool", "resolve_executor",
    "run_blocks", "seed_sequence", "watch_parent",
]

#: Trials per block: the unit of seeding and of work shipped to a worker (part of the
#: reproducibility contract: changing it changes the random streams).
BLOCK_TRIALS = 1000


# ---------------------------------------------------------------------------------------------
# seeds: one rule
# ---------------------------------------------------------------------------------------------
#: ``SeedSequence(seed, spawn_key=key)``: the rule (Monte Carlo blocks, rare-event blocks, the
#: whole-scan reference, sweep points, QMC scrambles).
SPAWN = "spawn"
#: ``SeedSequence([seed, *key])``: the derivation of the figure points' and the dashboard
#: batches' seeds (and of the dashboard's display-only draws: app/geometry.py, app/fakemc.py),
#: older than the rule; kept so that stored points (``linkacq figures`` resumes from them) and
#: shared dashboard links keep their numbers.
ENTROPY = "entropy"


def _key_word(k) -> int:
    if isinstance(k, str):
        return zlib.crc32(k.encode())
    return int(k)


def seed_sequence(seed: int, *key: int | str, mix: str = SPAWN) -> np.random.SeedSequence:
    """The seed sequence of ``key`` under run seed ``seed``: every random stream of linkacq.

    Parameters
    ----------
    seed : int
        The run seed (non-negative).
    *key : int or str
        Where in the run: a block index, grid indices, ...; a str stands for its CRC-32
        (``zlib.crc32`` of its UTF-8 bytes: a scenario's spec JSON).
    mix : {"spawn", "entropy"}
        :data:`SPAWN` (the rule): ``SeedSequence(seed, spawn_key=key)`` — the same sequence as
        ``SeedSequence(seed).spawn(...)`` gives for child ``key``.  :data:`ENTROPY`:
        ``SeedSequence([seed, *key])`` (figure points, dashboard batches; see above).
    """
    words = tuple(_key_word(k) for k in key)
    if mix == SPAWN:
        return np.random.SeedSequence(int(seed), spawn_key=words)
    if mix == ENTROPY:
        return np.random.SeedSequence([int(seed), *words])
    raise ValueError(f"mix = {mix!r} is not allowed: choose {SPAWN!r} or {ENTROPY!r}")


def generator(seed: int, *key: int | str, mix: str = SPAWN) -> np.random.Generator:
    """``np.random.default_rng(seed_sequence(seed, *key, mix=mix))``."""
    return np.random.default_rng(seed_sequence(seed, *key, mix=mix))


def block_rng(seed: int, block_index: int) -> np.random.Generator:
    """The generator of block ``block_index`` of a run:
    ``default_rng(SeedSequence(seed, spawn_key=(block_index,)))``."""
    return generator(int(seed), int(block_index))


def derived_seed(seed: int, *key: int | str, mix: str = SPAWN, form: str = "63") -> int:
    """An integer seed derived from ``seed`` and ``key`` (a sweep point's, a figure point's, a
    dashboard batch's own run seed), from the state of :func:`seed_sequence`.

    ``form`` fixes how state words become the integer (each caller's numbers are kept):
    ``"63"``: one uint64 word shifted right by one (63 bits; sweeps); ``"32"``: one uint32
    word (figure points); ``"63-fold"``: two uint32 words a, b as ``(a << 31) ^ b`` (dashboard
    batches).
    """
    ss = seed_sequence(seed, *key, mix=mix)
    if form == "63":
        return int(ss.generate_state(1, dtype=np.uint64)[0]) >> 1
    if form == "32":
        return int(ss.generate_state(1, dtype=np.uint32)[0])
    if form == "63-fold":
        a, b = ss.generate_state(2, dtype=np.uint32)
        return int((int(a) << 31) ^ int(b))
    raise ValueError(f"form = {form!r} is not allowed: choose '63', '32' or '63-fold'")


# ---------------------------------------------------------------------------------------------
# arguments and cancel
# ---------------------------------------------------------------------------------------------
def check_workers(workers) -> int:
    """``workers`` as an int >= 1 (None: ``os.cpu_count()``), else a ValueError naming it."""
    if workers is None:
        return os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers <= 0:
        raise ValueError(f"workers = {workers!r} is out of range: must be an integer >= 1 "
                         f"(or None for os.cpu_count())")
    return int(workers)


def check_run_args(trials, seed) -> None:
    """ValueError unless ``trials`` is an integer >= 1 and ``seed`` an integer >= 0."""
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials <= 0:
        raise ValueError(f"trials = {trials!r} is out of range: must be an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r} is out of range: must be an integer >= 0")


def is_cancelled(cancel) -> bool:
    """Whether ``cancel`` (None, a :class:`threading.Event` or a callable) says stop."""
    if cancel is None:
        return False
    if isinstance(cancel, threading.Event):
        return cancel.is_set()
    return bool(cancel())


# ---------------------------------------------------------------------------------------------
# BLAS limits
# ---------------------------------------------------------------------------------------------
#: Environment variables that fix the BLAS threads of a new process.
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: glibc malloc settings of the pool workers: arrays of a few MB are allocated and freed for
#: every bucket; with the default (dynamic) mmap threshold many of them were fresh mmaps, so
#: every block paid page faults and kernel page zeroing (BM1: 103k minor faults and 0.22 s system
#: time per 3000 trials -> 7k and 0.05 s; BM2 0.11 -> 0.02 s).  Keeping them on the heap costs
#: a flat, bounded RSS (freed memory above 512 MB is still returned).
MALLOC_VARS = {"MALLOC_MMAP_THRESHOLD_": str(256 << 20), "MALLOC_TRIM_THRESHOLD_": str(512 << 20),
               "MALLOC_TOP_PAD_": str(64 << 20)}

_BLAS_LOCK = threading.Lock()
_BLAS_STATE = {"users": 0, "limiter": None}


def _one_blas_thread(delta: int) -> None:
    """Reference-counted process-wide BLAS limit: blocks running concurrently in threads of
    one process share it, and the first to leave does not lift it under the others."""
    with _BLAS_LOCK:
        if delta > 0 and _BLAS_STATE["users"] == 0:
            _BLAS_STATE["limiter"] = threadpoolctl.threadpool_limits(limits=1, user_api="blas")
        _BLAS_STATE["users"] += delta
        if _BLAS_STATE["users"] == 0:
            _BLAS_STATE["limiter"].restore_original_limits()
            _BLAS_STATE["limiter"] = None


@contextlib.contextmanager
def one_blas_thread():
    """One BLAS thread in this process inside the ``with`` (reference-counted, thread-safe)."""
    _one_blas_thread(+1)
    try:
        yield
    finally:
        _one_blas_thread(-1)


def deterministic_blas(fn):
    """Run ``fn`` with one BLAS thread (:func:`one_blas_thread`).

    LAPACK's blocked factorisations (the Cholesky of window-mean covariances) round
    differently with different thread counts, so without this a block computed in-process
    (multi-threaded BLAS) and in a worker (one thread) could differ in the last bits —
    docs/conventions.md wants the same numbers whatever runs them.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with one_blas_thread():
            return fn(*args, **kwargs)

    return wrapper


@contextlib.contextmanager
def _worker_environment():
    """BLAS_THREAD_VARS = 1 and MALLOC_VARS in ``os.environ`` (where not set already) while a
    fork server starts, then the environment as it was."""
    saved = {k: os.environ.get(k) for k in (*BLAS_THREAD_VARS, *MALLOC_VARS)}
    for k in BLAS_THREAD_VARS:
        os.environ.setdefault(k, "1")
    for k, v in MALLOC_VARS.items():
        os.environ.setdefault(k, v)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# ---------------------------------------------------------------------------------------------
# worker processes: one builder
# ---------------------------------------------------------------------------------------------
#: Seconds between a pool worker's checks that the process owning the pool still exists.
PARENT_POLL_S = 1.0
#: Modules the fork server imports once (its children start with them).
POOL_PRELOAD = ("linkacq.mc",)


def watch_parent(owner_pid: int) -> None:
    """Worker start-up: exit when the process that owns the worker is gone.

    Workers come from a fork server, not from the owner, and a killed owner (SIGKILL, a lost
    terminal) never tells them: they would go on computing blocks nobody collects, for as long
    as their queue lasts (seen: an hour of two cores after a killed ``linkacq figures``).  A
    daemon thread polls the owner's pid every :data:`PARENT_POLL_S` s and ends the worker.
    """

    def poll():
        while True:
            time.sleep(PARENT_POLL_S)
            try:
                os.kill(owner_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # pid reused by another user's process: owner is gone
                os._exit(1)

    threading.Thread(target=poll, name="linkacq-watch-parent", daemon=True).start()


def pool_context(preload: Iterable[str] = ()):
    """The multiprocessing context of every linkacq worker pool: a fork server (``spawn`` where
    there is none), started now with one BLAS thread per process and :data:`MALLOC_VARS`
    unless the environment already says otherwise.  ``preload``: modules the fork server
    imports (with :data:`POOL_PRELOAD`; ignored once the fork server runs)."""
    if "forkserver" not in multiprocessing.get_all_start_methods():  # pragma: no cover
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(dict.fromkeys([*POOL_PRELOAD, *preload])))
    from multiprocessing import forkserver

    with _worker_environment():
        forkserver.ensure_running()  # inherits the environment set here
    return ctx


def _start_worker(owner_pid: int, initializer, initargs) -> None:
    watch_parent(owner_pid)
    if initializer is not None:
        initializer(*initargs)


def process_pool(workers: int, *, initializer: Callable | None = None, initargs: tuple = (),
                 preload: Iterable[str] = ()) -> cf.ProcessPoolExecutor:
    """The one builder of worker-process pools (Monte Carlo runs, the dashboard's scheduler).

    ``workers`` processes from :func:`pool_context` (``preload`` passed on); each worker
    first starts :func:`watch_parent` on this process, then runs ``initializer(*initargs)``.
    """
    ctx = pool_context(preload)
    return cf.ProcessPoolExecutor(max_workers=check_workers(workers), mp_context=ctx,
                                  initializer=_start_worker,
                                  initargs=(os.getpid(), initializer, tuple(initargs)))


# ---------------------------------------------------------------------------------------------
# executors: map blocks -> results, in block order, lazily
# ---------------------------------------------------------------------------------------------
class Managed:
    """Context-manager protocol on top of ``close()``."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class SerialExecutor(Managed):
    """Runs blocks one after another in this process."""

    spec = "serial"
    workers = 1

    def imap(self, fn: Callable, tasks: Iterable[tuple]) -> Iterator:
        for args in tasks:
            yield fn(*args)

    def close(self) -> None:
        pass


class FuturesExecutor(Managed):
    """Runs blocks on anything with ``submit(fn, *args) -> future`` (``future.result()``).

    That covers :class:`concurrent.futures.Executor` and ``dask.distributed.Client`` alike.
    At most ``window`` blocks are in flight; results are yielded in block order, so progress
    is ordered and a cancel stops after the block being yielded.

    Parameters
    ----------
    submitter : object with ``submit``
    window : int
        Largest number of blocks submitted but not yet yielded.
    owns : bool
        Whether :meth:`close` shuts the submitter down.
    """

    def __init__(self, submitter, window: int = 4, owns: bool = False):
        self.submitter = submitter
        self.window = max(1, int(window))
        self.owns = owns

    def imap(self, fn: Callable, tasks: Iterable[tuple]) -> Iterator:
        pending: deque = deque()
        it = iter(tasks)
        try:
            for args in it:
                pending.append(self.submitter.submit(fn, *args))
                if len(pending) >= self.window:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            for f in pending:
                f.cancel()

    def close(self) -> None:
        if self.owns:
            self.submitter.shutdown(wait=True, cancel_futures=True)


class ProcessExecutor(FuturesExecutor):
    """A local process pool (``workers`` processes, default ``os.cpu_count()``) from
    :func:`process_pool`.

    Create one and pass it to several runs to keep the workers (and their cached scenario
    plans) alive; ``executor="process"`` makes a fresh pool per run.
    """

    spec = "process"

    def __init__(self, workers: int | None = None):
        workers = check_workers(workers)
        self.workers = workers
        # one BLAS thread per worker: the workers already fill the cores, and oversubscribed
        # BLAS threads halved the throughput of two workers on two cores (benchmarks/bench_mc.py)
        super().__init__(process_pool(workers), window=2 * workers, owns=True)


def resolve_executor(executor, workers, n_blocks: int):
    """The executor for a run of ``n_blocks`` blocks, and whether the run owns (closes) it.

    ``executor`` is "serial", "process" (a local pool of ``workers``, serial when one worker
    or one block suffices), an object with ``imap`` (used as is) or with ``submit``
    (a concurrent.futures executor or a Dask client).
    """
    if isinstance(executor, str):
        if executor == "serial":
            return SerialExecutor(), False
        if executor == "process":
            n_work = check_workers(workers)
            if n_work == 1 or n_blocks == 1:
                return SerialExecutor(), True
            return ProcessExecutor(min(n_work, n_blocks)), True
        raise ValueError(f"executor = {executor!r} is not allowed: choose 'process', "
                         "'serial' or an executor object")
    if hasattr(executor, "imap"):
        return executor, False
    if hasattr(executor, "submit"):
        return FuturesExecutor(executor, window=2 * check_workers(workers)), False
    raise ValueError(f"executor = {executor!r} is not allowed: choose 'process', 'serial' "
                     "or an object with imap() or submit()")


def run_blocks(fn: Callable, task: Callable[[int], tuple], n_blocks: int, *, executor="process",
               workers=None, cancel=None) -> Iterator:
    """``fn(*task(b))`` for the blocks b = 0 … n_blocks − 1, yielded in block order.

    The executor is resolved now (:func:`resolve_executor`); no block is submitted once
    ``cancel`` says stop, and an executor made here is closed when the iterator is closed or
    exhausted — use it as ``with contextlib.closing(run_blocks(...)) as blocks:``.
    """
    ex, owned = resolve_executor(executor, workers, n_blocks)

    def tasks():
        for b in range(n_blocks):
            if is_cancelled(cancel):
                return
            yield task(b)

    def results():
        gen = ex.imap(fn, tasks())
        try:
            yield from gen
        finally:
            gen.close()
            if owned:
                ex.close()

    return results()


def make_executor(spec: str = "process", workers: int | None = None, *,
                  timeout: float | None = None, blocks_per_task: int = 1,
                  check_versions: bool = True):
    """An executor from a spec string; a context manager.  The one factory of executors (and
    of Dask clients: :func:`linkacq.distributed.connect`).

    Parameters
    ----------
    spec : str
        ``"serial"``, ``"process"``, ``"local"`` / ``"dask://local"`` or ``"tcp://host:port"``
        (see :mod:`linkacq.distributed`).
    workers : int, optional
        Processes of the local pool or LocalCluster (default ``os.cpu_count()``); ignored for
        ``"serial"`` and for a remote scheduler (its workers are what they are).
    timeout : float, optional
        Seconds to wait for a remote scheduler and for at least one of its workers (default
        :data:`linkacq.distributed.DEFAULT_CONNECT_TIMEOUT_S`).
    blocks_per_task : int, optional
        Consecutive blocks per Dask task (Dask specs only; never changes the counts).
    check_versions : bool, optional
        Refuse Dask workers whose linkacq or numpy version differs from this process's.

    Returns
    -------
    executor
        An object with ``imap(fn, tasks)``, ``close()``, ``spec``, ``workers`` and the
        context-manager protocol; pass it as ``executor=`` to as many runs as you like.

    Raises
    ------
    ValueError
        Malformed spec, bad ``workers``, Dask not installed, scheduler unreachable within
        ``timeout``, no worker within ``timeout``, or mismatched worker environments.
    """
    from . import distributed

    kind, address = distributed.parse_spec(spec)
    if kind == "serial":
        return SerialExecutor()
    n = check_workers(workers) if kind != "remote" else None
    if kind == "process":
        return ProcessExecutor(n)
    if timeout is None:
        timeout = distributed.DEFAULT_CONNECT_TIMEOUT_S
    if not (isinstance(timeout, (int, float)) and timeout > 0):
        raise ValueError(f"timeout = {timeout!r} is out of range: must be > 0 s")
    if kind == "local":
        return distributed.local_cluster(n, blocks_per_task=blocks_per_task)
    client = distributed.connect(address, timeout=timeout, check_versions=check_versions)
    return distributed.DaskExecutor(client, blocks_per_task=blocks_per_task)
