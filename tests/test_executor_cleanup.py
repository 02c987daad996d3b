"""A killed owner leaves no Monte Carlo pool workers behind (linkacq.runtime.watch_parent)."""

import json
import os
import subprocess
import sys
import time

import psutil


def _worker_pids_of_killed_owner(tmp_path):
    script = tmp_path / "owner.py"
    script.write_text(
        "import json, os, signal\n"
        "from linkacq import mc, runtime\n"
        "from linkacq.scenario import preset\n"
        "if __name__ == '__main__':\n"
        "    pool = runtime.ProcessExecutor(2)\n"
        "    sc = preset('M1', model='lim').to_spec()\n"
        "    list(pool.imap(mc.simulate_block, [(sc, i, 10, 0) for i in range(4)]))\n"
        "    with open(os.environ['PIDS_FILE'], 'w') as fh:\n"
        "        json.dump([p.pid for p in pool.submitter._processes.values()], fh)\n"
        "    os.kill(os.getpid(), signal.SIGKILL)  # no clean-up of any kind\n")
    # output to files, not pipes: the fork server and its workers inherit the owner's
    # descriptors, and a pipe would stay open for as long as any of them lives
    pids_file, log = tmp_path / "pids.json", tmp_path / "owner.log"
    with open(log, "w") as fh:
        r = subprocess.run([sys.executable, str(script)], stdout=fh, stderr=subprocess.STDOUT,
                           env=dict(os.environ, PIDS_FILE=str(pids_file)), timeout=120)
    assert r.returncode == -9, log.read_text()[-2000:]
    return json.loads(pids_file.read_text())


def _alive(pid):
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def test_workers_exit_when_their_owner_is_killed(tmp_path):
    pids = _worker_pids_of_killed_owner(tmp_path)
    assert len(pids) == 2
    deadline = time.monotonic() + 30.0  # a liveness condition, polled: not a timing assertion
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids), pids
