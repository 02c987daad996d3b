"""Golden counts: a refactor changes no Monte Carlo count and no analytic value.

The expected values in ``tests/data/golden_counts.json`` are REGRESSION values, recorded by
``scripts/golden_counts.py`` from the code at commit 426f18c — not physics truth (the physics
is tested elsewhere against closed forms and the paper).  For the same scenario, trials and
seed the counts (failures, targets outside the scan, detections and the detection-time
histogram) must stay exactly the same, and the analytic scales (:func:`linkacq.analytic.scales`)
the same to 1e-12 relative.  Regenerate the file only when the random streams are changed on
purpose (``linkacq.montecarlo.STREAM_VERSION`` bumped) or a physics fix is meant to change the
numbers, and name that in the commit: ``PYTHONPATH=. python scripts/golden_counts.py``.
"""

import importlib.util
import json
import math
import pathlib

import pytest

from linkacq import montecarlo as mc

ROOT = pathlib.Path(__file__).resolve().parents[1]
FIXTURE = json.loads((ROOT / "tests" / "data" / "golden_counts.json").read_text(encoding="utf-8"))


def _recorder():
    path = ROOT / "scripts" / "golden_counts.py"
    spec = importlib.util.spec_from_file_location("golden_counts", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


RECORDER = _recorder()


def test_fixture_matches_the_recorder_and_the_stream_version():
    assert FIXTURE["stream_version"] == mc.STREAM_VERSION, (
        "STREAM_VERSION changed: regenerate tests/data/golden_counts.json deliberately")
    assert sorted(FIXTURE["scenarios"]) == sorted(RECORDER.SCENARIOS)
    for name, (spec, trials, seed) in RECORDER.SCENARIOS.items():
        old = FIXTURE["scenarios"][name]
        assert (old["spec"], old["trials"], old["seed"]) == (spec, trials, seed), name


def test_the_scenarios_cover_every_model_dof_and_spectrum():
    from linkacq.scenario import Scenario

    seen = set()
    for spec, _, _ in RECORDER.SCENARIOS.values():
        sc = Scenario.from_spec(spec)
        seen |= {("model", sc.model), ("dof", sc.dof), ("psd", sc.psd_shape),
                 ("mode", sc.detection_mode)}
    expected = ({("model", m) for m in Scenario.param.model.objects}
                | {("dof", d) for d in Scenario.param.dof.objects}
                | {("psd", p) for p in Scenario.param.psd_shape.objects}
                | {("mode", m) for m in Scenario.param.detection_mode.objects})
    assert expected <= seen, sorted(expected - seen)
    counts = FIXTURE["scenarios"].values()
    assert any(0 < c["failures"] < c["inside"] for c in counts)
    assert any(c["outside_scan"] > 0 for c in counts)


def _same(a, b):
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, str) or isinstance(b, str):  # non-finite values are stored as repr
        return a == b
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-300)


@pytest.mark.parametrize("name", sorted(RECORDER.SCENARIOS))
def test_counts_and_analytic_values_are_unchanged(name):
    old = FIXTURE["scenarios"][name]
    new = RECORDER.record_one(name)
    for key in ("failures", "outside_scan", "inside", "detected", "detection_time_hist"):
        assert new[key] == old[key], f"{name}: {key} {old[key]} -> {new[key]}"
    assert sorted(new["analytic"]) == sorted(old["analytic"]), name
    changed = {k: (old["analytic"][k], v) for k, v in new["analytic"].items()
               if not _same(v, old["analytic"][k])}
    assert not changed, f"{name}: analytic values changed (old, new): {changed}"
