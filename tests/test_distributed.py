"""Executors from a spec string: identical counts on serial, process pool and a real Dask cluster."""

import distributed as dask_distributed  # noqa: F401  a declared test dependency: missing = failure
import pytest

from linkacq import distributed, mc, scenario

TRIALS, SEED = 3500, 11  # 4 blocks, the last one partial


@pytest.fixture(scope="module")
def cheap():
    return scenario.preset("M2")  # HSM, Lorentzian: ~0.1 s per 1000 trials


@pytest.fixture(scope="module")
def reference(cheap):
    return mc.run(cheap, TRIALS, SEED, executor="serial")


def _counts(r):
    return (r.trials, r.failures, r.outside_scan, r.detected, list(r.detection_time_hist))


@pytest.mark.timeout(120)
def test_same_counts_on_serial_process_and_local_cluster(cheap, reference):
    with distributed.make_executor("serial") as ex:
        assert _counts(mc.run(cheap, TRIALS, SEED, executor=ex)) == _counts(reference)
    with distributed.make_executor("process", workers=2) as ex:
        assert _counts(mc.run(cheap, TRIALS, SEED, executor=ex)) == _counts(reference)
    with distributed.make_executor("dask://local", workers=2) as ex:
        assert isinstance(ex, distributed.DaskExecutor) and ex.workers == 2
        assert _counts(mc.run(cheap, TRIALS, SEED, executor=ex)) == _counts(reference)
        ex.blocks_per_task = 3  # batching changes the shipping, never the counts
        assert _counts(mc.run(cheap, TRIALS, SEED, executor=ex)) == _counts(reference)
        cluster = ex.cluster
    assert cluster.status.name == "closed"


@pytest.mark.timeout(120)
def test_existing_scheduler_by_address(cheap, reference):
    import distributed as dd

    with dd.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                         dashboard_address=None) as cluster:
        with distributed.make_executor(cluster.scheduler_address, timeout=20) as ex:
            assert ex.cluster is None and ex.workers == 2
            r = mc.run(cheap, TRIALS, SEED, executor=ex)
        assert _counts(r) == _counts(reference)
        assert len(cluster.scheduler_info["workers"]) == 2  # a remote cluster is left running


@pytest.mark.parametrize("spec", ["", "dask", "gpu", "tcp://host", "tcp://:8786", "tcp://h:0",
                                  "tcp://h:70000", "http://h:8786", "local:4", None, 3])
def test_malformed_spec_is_a_clear_value_error(spec):
    with pytest.raises(ValueError, match="executor spec"):
        distributed.make_executor(spec)


def test_bad_workers_and_timeout():
    with pytest.raises(ValueError, match="workers"):
        distributed.make_executor("process", workers=0)
    with pytest.raises(ValueError, match="timeout"):
        distributed.make_executor("tcp://127.0.0.1:8786", timeout=0)


@pytest.mark.timeout(30)  # the hang bound: the 1 s timeout must end the wait
def test_unreachable_scheduler_fails_within_the_timeout():
    import socket

    with socket.socket() as s:  # a free port that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ValueError, match=r"cannot reach a Dask scheduler .* within 1 s"):
        distributed.make_executor(f"tcp://127.0.0.1:{port}", timeout=1.0)


def test_missing_dask_gives_an_install_hint(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_dask(name, *a, **k):
        if name == "distributed" or name.startswith("distributed."):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    with pytest.raises(ValueError, match=r"pip install"):
        distributed.make_executor("local", workers=1)


def test_worker_environment_mismatch_is_refused():
    class FakeClient:
        def run(self, fn):
            return {"tcp://w1:1": {"linkacq": "0.0.0", "numpy": "1.0"}}

    with pytest.raises(ValueError, match="different environment"):
        distributed._check_environment(FakeClient())
