"""The Dockerfile builds, and the image serves the dashboard (buildah + podman, no Docker engine).

Runs ``scripts/container-check``, which needs root and apt-get (CI: root on Debian 12). On any other
machine this test fails and says why; set ``LINKACQ_SKIP_CONTAINER=1`` to skip it on purpose.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "container-check"

#: Cold run: debootstrap (~30 s) + pip install of the dependencies (~1 min) + start; 10x margin.
TIMEOUT_S = 1800


@pytest.mark.container
def test_image_builds_serves_and_stops():
    if os.environ.get("LINKACQ_SKIP_CONTAINER") == "1":
        pytest.skip("LINKACQ_SKIP_CONTAINER=1: container build/run check skipped on request")
    missing = []
    if os.geteuid() != 0:
        missing.append("root (buildah/podman/debootstrap run as root)")
    if shutil.which("apt-get") is None:
        missing.append("apt-get (installs debootstrap, buildah, podman, runc, slirp4netns)")
    if missing:
        pytest.fail("scripts/container-check needs " + " and ".join(missing) + "; run the suite "
                    "as root on Debian 12 (as CI does), or set LINKACQ_SKIP_CONTAINER=1 to skip "
                    "this check deliberately", pytrace=False)

    # own process group: on timeout SIGTERM reaches buildah/podman too, and the script's trap
    # still stops and removes its container
    proc = subprocess.Popen([str(SCRIPT)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            out, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
        pytest.fail(f"scripts/container-check ran past {TIMEOUT_S}s:\n{out[-6000:]}",
                    pytrace=False)
    print(out)  # the timings; shown with -s, or on failure
    if proc.returncode != 0:
        pytest.fail(f"scripts/container-check exited {proc.returncode}:\n{out[-6000:]}",
                    pytrace=False)
    assert "container-check: OK" in out
