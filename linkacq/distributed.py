"""Dask executors for :func:`linkacq.mc.run` (and every runner of :mod:`linkacq.runtime`).

    with make_executor("tcp://scheduler:8786") as ex:
        res = mc.run(scenario, 1_000_000, seed=1, executor=ex)

:func:`make_executor` is :func:`linkacq.runtime.make_executor`, the one factory of executors;
this module holds its Dask part: :class:`DaskExecutor`, :func:`connect` (a client with its
connect timeout and worker-version check: also the dashboard's, see ``app/scheduler.py``) and
:func:`local_cluster`.

Specs
-----
``"serial"``
    This process (:class:`linkacq.runtime.SerialExecutor`).
``"process"``
    A local process pool of ``workers`` processes (:class:`linkacq.runtime.ProcessExecutor`).
``"local"`` or ``"dask://local"``
    A fresh ``distributed.LocalCluster`` of ``workers`` worker processes (one thread each, no
    dashboard), closed with the executor.
``"tcp://host:port"`` (or ``"tls://host:port"``)
    An existing Dask scheduler, through ``distributed.Client``; the cluster is left running.

Dask is an optional extra (``pip install "linkacq[dask]"``) and is imported only for the Dask
specs.  Work is shipped as the Monte Carlo's own blocks of ``BLOCK_TRIALS`` trials (optionally
several consecutive blocks per Dask task); each block is seeded from (seed, block index) and the
counts are reduced in block order by :func:`~linkacq.mc.run`, so (scenario, trials, seed)
gives identical counts on every executor, local or distributed (docs/conventions.md,
"Reproducibility").  Workers of a remote cluster must run the same linkacq and numpy versions as
the client (the random streams depend on both); :class:`DaskExecutor` checks that on connect.
"""

from __future__ import annotations

import re
from collections import deque
from typing import Callable, Iterable, Iterator

from . import runtime
from .runtime import Managed, make_executor

__all__ = ["DaskExecutor", "DEFAULT_CONNECT_TIMEOUT_S", "connect", "local_cluster",
           "make_executor", "parse_spec"]

#: Seconds to wait for a remote scheduler (and for its first worker) before giving up.
DEFAULT_CONNECT_TIMEOUT_S = 10.0

_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")
_LOCAL = ("local", "dask://local")
_SPEC_HELP = ("'serial', 'process', 'local' (or 'dask://local', a LocalCluster) or "
              "'tcp://host:port' (an existing Dask scheduler)")


def parse_spec(spec: str) -> tuple[str, str | None]:
    """Kind and address of an executor spec: ``("serial"|"process"|"local"|"remote", address)``.

    Raises
    ------
    ValueError
        For anything but the forms listed in the module docstring.
    """
    if not isinstance(spec, str):
        raise ValueError(f"executor spec = {spec!r} is not allowed: choose {_SPEC_HELP}")
    s = spec.strip()
    if s in ("serial", "process"):
        return s, None
    if s.lower() in _LOCAL:
        return "local", None
    m = _ADDRESS.match(s)
    if m:
        port = int(m.group(3))
        if not 1 <= port <= 65535:
            raise ValueError(f"executor spec = {spec!r}: port {port} is out of range 1–65535")
        return "remote", s
    raise ValueError(f"executor spec = {spec!r} is not allowed: choose {_SPEC_HELP}")


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise ValueError("the Dask executors need dask.distributed, which is not installed: "
                         "pip install \"linkacq[dask]\" (or \"dask[distributed]\")") from None
    return distributed


def _run_blocks(fn: Callable, tasks: list) -> list:
    """Worker side of a Dask task: ``fn(*args)`` for consecutive blocks, in order."""
    return [fn(*args) for args in tasks]


def _environment() -> dict:
    """Versions that fix the random streams; compared between client and workers."""
    import numpy

    from . import __version__

    return {"linkacq": __version__, "numpy": numpy.__version__}


class DaskExecutor(Managed):
    """Runs Monte Carlo blocks on a Dask cluster; results in block order.

    Parameters
    ----------
    client : distributed.Client
    cluster : distributed.LocalCluster, optional
        Closed with the executor (the executor owns it); None for a remote scheduler.
    window : int, optional
        Most Dask tasks in flight; default twice the cluster's worker threads (at least 2).
    blocks_per_task : int, optional
        Consecutive blocks run by one Dask task (default 1).  Raise it when blocks are so
        short that the scheduler's per-task overhead (~1 ms) matters; it never changes counts.
    owns_client : bool, optional
        Whether :meth:`close` closes ``client`` (default True).
    """

    def __init__(self, client, cluster=None, window: int | None = None, blocks_per_task: int = 1,
                 owns_client: bool = True):
        if isinstance(blocks_per_task, bool) or not isinstance(blocks_per_task, int) \
                or blocks_per_task < 1:
            raise ValueError(f"blocks_per_task = {blocks_per_task!r} is out of range: must be an "
                             "integer >= 1")
        self.client = client
        self.cluster = cluster
        self.blocks_per_task = blocks_per_task
        self.owns_client = owns_client
        self.spec = "local" if cluster is not None else str(getattr(client.scheduler, "address", ""))
        self._window = window

    @property
    def workers(self) -> int:
        """Worker threads of the cluster now (Dask clusters may grow or shrink)."""
        return int(sum(self.client.nthreads().values()))

    @property
    def window(self) -> int:
        if self._window is not None:
            return max(1, int(self._window))
        return max(2, 2 * self.workers)

    def imap(self, fn: Callable, tasks: Iterable[tuple]) -> Iterator:
        """Yield ``fn(*args)`` for each task, in task order, with a bounded number in flight."""
        pending: deque = deque()
        it = iter(tasks)
        window = self.window
        k = self.blocks_per_task
        try:
            exhausted = False
            while not exhausted or pending:
                while not exhausted and len(pending) < window:
                    batch = []
                    for args in it:
                        batch.append(args)
                        if len(batch) >= k:
                            break
                    if len(batch) < k:
                        exhausted = True
                    if batch:
                        # pure=False: a cancelled run must not cancel a shared key of another
                        pending.append(self.client.submit(_run_blocks, fn, batch, pure=False))
                if pending:
                    yield from pending.popleft().result()
        finally:
            for f in pending:
                f.cancel()

    def futures(self):
        """A :class:`concurrent.futures.Executor` on the same client (``submit`` → Future)."""
        return self.client.get_executor()

    def close(self) -> None:
        if self.owns_client:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __repr__(self):
        return f"DaskExecutor({self.spec!r}, blocks_per_task={self.blocks_per_task})"


def _check_environment(client) -> None:
    mine = _environment()
    try:
        theirs = client.run(_environment)
    except Exception as exc:  # a worker without linkacq fails to unpickle the function
        raise ValueError(f"Dask workers cannot run linkacq ({type(exc).__name__}: {exc}); "
                         f"install linkacq {mine['linkacq']} on every worker") from None
    bad = {w: env for w, env in theirs.items() if env != mine}
    if bad:
        w, env = next(iter(bad.items()))
        raise ValueError(
            f"{len(bad)} Dask worker(s) run a different environment than this client "
            f"(e.g. {w}: {env}; here: {mine}): results would not be reproducible; install the "
            "same linkacq and numpy versions on every worker")


def local_cluster(workers: int, *, blocks_per_task: int = 1) -> DaskExecutor:
    """A :class:`DaskExecutor` on a fresh ``LocalCluster`` of ``workers`` processes (one thread
    and one BLAS thread each, no dashboard), closed with the executor."""
    distributed = _import_distributed()
    blas = {k: "1" for k in runtime.BLAS_THREAD_VARS}  # the workers fill the cores
    cluster = distributed.LocalCluster(n_workers=workers, processes=True, threads_per_worker=1,
                                       dashboard_address=None, env=blas)
    try:
        client = distributed.Client(cluster)
        return DaskExecutor(client, cluster=cluster, blocks_per_task=blocks_per_task)
    except BaseException:
        cluster.close()
        raise


def connect(address: str, *, timeout: float = DEFAULT_CONNECT_TIMEOUT_S,
            check_versions: bool = True):
    """A ``distributed.Client`` of the Dask scheduler at ``address``, with at least one worker
    within ``timeout`` seconds and (``check_versions``) workers running this process's linkacq
    and numpy versions; else ValueError naming what is wrong."""
    distributed = _import_distributed()
    try:
        client = distributed.Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"cannot reach a Dask scheduler at {address} within {timeout:g} s "
                         f"({type(exc).__name__}: {exc})") from None
    try:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except (OSError, TimeoutError):
            raise ValueError(f"the Dask scheduler at {address} has no workers (waited "
                             f"{timeout:g} s)") from None
        if check_versions:
            _check_environment(client)
        return client
    except BaseException:
        client.close()
        raise
