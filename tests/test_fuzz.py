"""Fuzz tests of the Python API, scenario JSON, PSD CSV and share-link queries (issue #12,
part 9): every case gives a result or a clear error (a ScenarioError / ValueError naming the
parameter), within a time and memory budget — never another exception, a hang or GBs.

Strategies come from the scenario declaration (:mod:`fuzzing`); each case runs in a forked
child with ``fuzzing.CASE_SECONDS`` of wall time and ``fuzzing.CASE_MEMORY`` of extra address
space, so a runaway case fails its test instead of taking the machine down.  Examples are
derandomized (reproducible in CI) and not shrunk (see ``fuzzing.FUZZ``).  The CLI is fuzzed in
``test_fuzz_cli.py``.
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

import fuzzing as fz
from fuzzing import bounded, fuzz_settings
from linkacq import analytic, mc, spectra
from linkacq.scenario import Scenario, ScenarioError


def assert_ok_or_refused(out: fz.Outcome, case) -> None:
    assert out.kind in ("ok", "refused"), f"{fz.short(case, 600)}\n-> {out.describe()}"
    if out.kind == "refused":
        msg = out.error
        assert msg.strip() and "\n" not in msg.strip(), f"{fz.short(case)}: message {msg!r}"
        assert "Traceback" not in msg and len(msg) <= 2000, f"{fz.short(case)}: {msg[:300]!r}"
        assert fz.names_a_parameter(msg), f"{fz.short(case)}: the message names no parameter: {msg!r}"
        assert not fz.unclean(msg), f"{fz.short(case)}: internal names in the message: {msg!r}"


# --- 1. the Python API -----------------------------------------------------------------------
def build(values: dict):
    """Scenario(**values), and its JSON form read back by from_spec: the same scenario."""
    sc = Scenario(**values)
    bad = {n: fz.short(getattr(sc, n)) for n in fz.NAMES
           if not fz.declared_type_ok(n, getattr(sc, n))}
    text = sc.to_json()
    try:  # a refusal here is a failure of the round trip, not a refusal of the input
        same = json.loads(Scenario.from_spec(json.loads(text)).to_json()) == json.loads(text)
    except ScenarioError as exc:
        same = False
        text += f" (from_spec refused it: {exc})"
    return {"bad_types": bad, "round_trip": same, "spec": fz.short(text, 400)}


def assert_built_well(out, case):
    assert_ok_or_refused(out, case)
    if out.kind == "ok":
        assert not out.value["bad_types"], (
            f"{fz.short(case)} was accepted with values of the wrong type: {out.value['bad_types']}")
        assert out.value["round_trip"], (
            f"{fz.short(case)}: to_json/from_spec changed it: {out.value['spec']}")


@pytest.mark.parametrize("name", fz.NAMES)
@fuzz_settings(25)
@given(data=st.data())
def test_api_one_parameter(name, data):
    """Scenario(name=v) for v within and beyond the declared bounds and of every wrong type."""
    v = data.draw(fz.hostile_value(name), label=name)
    values = {name: v}
    if name == "psd_table" and data.draw(st.booleans(), label="psd_shape=table"):
        values["psd_shape"] = "table"
    assert_built_well(bounded(build, values), values)


@fuzz_settings(150)
@given(values=fz.scenario_values(fz.hostile_value, max_size=5))
def test_api_combinations(values):
    assert_built_well(bounded(build, values), values)


@fuzz_settings(60)
@given(spec=fz.scenario_values(fz.hostile_value, max_size=4),
       preset=st.sampled_from([None, "M1", "m2", "fig2", "nope", "", 1, None]))
@example(spec={"detection_radius": 10**400}, preset=None)  # OverflowError (FUZZ_FINDINGS 1)
@example(spec={"psd_table": "abc", "psd_shape": "table"}, preset=None)  # issue 12: raw param error
def test_api_from_spec(spec, preset):
    """Scenario.from_spec with a dict, and with its JSON text (json.dumps may write NaN)."""
    if preset is not None:
        spec = dict(spec, preset=preset)

    def both(spec):
        Scenario.from_spec(dict(spec))
        try:
            text = json.dumps(spec)
        except (TypeError, ValueError):
            return "not JSON-serialisable"
        Scenario.from_spec(text)
        return "ok"

    assert_ok_or_refused(bounded(both, spec), spec)


def _scalar_ok(key, v) -> bool:
    if v is None or isinstance(v, (str, bool)):
        return True
    if isinstance(v, int):
        return v >= 0
    if isinstance(v, float):
        return math.isfinite(v) or analytic.undefined_note(key, v) is not None
    if isinstance(v, list):
        return all(isinstance(x, float) and math.isfinite(x) for x in v)
    return False


def scales_and_mc(values: dict, trials: int):
    """analytic.scales and a tiny serial Monte Carlo run, each refused (ScenarioError) or not on
    its own: what is wrong with their values, and their refusals."""
    sc = Scenario(**values)
    problems, refusals = [], []
    try:
        s = analytic.scales(sc)
    except ScenarioError as exc:
        refusals.append(str(exc))
        s = {}
    for k, v in s.items():
        if not _scalar_ok(k, v):
            problems.append(f"scales[{k!r}] = {v!r}")
    for k in ("p_fail", "p_fail_window_asymptote", "p_fail_track_correlated"):
        v = s.get(k)
        if isinstance(v, float) and math.isfinite(v) and not 0.0 <= v <= 1.0:
            problems.append(f"scales[{k!r}] = {v!r} is not a probability")
    try:
        r = mc.run(sc, trials=trials, seed=0, executor="serial")
    except ScenarioError as exc:
        refusals.append(str(exc))
        return problems, refusals
    if r.trials != trials or not 0 <= r.failures <= r.inside or r.outside_scan > r.trials:
        problems.append(f"mc counts {r.trials}, {r.failures}, {r.outside_scan}")
    if r.inside > 0:
        lo, hi = r.ci95
        if not (0.0 <= lo <= r.p_fail <= hi <= 1.0):
            problems.append(f"mc p_fail {r.p_fail} outside its interval [{lo}, {hi}]")
    elif not math.isnan(r.p_fail):
        problems.append(f"mc p_fail {r.p_fail} with no trial inside the scan")
    if r.detection_times is not None and r.detection_times.size:
        t = r.detection_times
        if not (t.min() >= 0 and math.isfinite(float(t.max()))):
            problems.append(f"detection times [{t.min()}, {t.max()}]")
    return problems, refusals


@fuzz_settings(60)
@given(values=fz.scenario_values(fz.valid_value, max_size=6))
@example(values={"integration_time": 1e-9})  # issue 12: "mc --t-int 1e-9" (cost)
@example(values={"sigma_uc": 1e7})  # issue 12: "mc --sigma-uc 1e7" (cost)
@example(values={"beam_waist": 1e-3})  # issue 12: "mc --waist 1e-3" ZeroDivisionError
@example(values={"f_cut": 1e-9})  # FUZZ_FINDINGS C1: 1e9 polyphase lattice phases (7.45 GiB)
def test_api_scales_and_monte_carlo(values):
    """Scenarios whose every value is in bounds: scales() and mc.run() give defined
    values or a ScenarioError (e.g. a cost refusal), within the budget."""
    out = bounded(scales_and_mc, values, 40)
    assert_ok_or_refused(out, values)  # refused here: the scenario itself
    if out.kind == "ok":
        problems, refusals = out.value
        assert not problems, f"{fz.short(values)}: {problems}"
        for msg in refusals:  # scales or the Monte Carlo refused (e.g. by the cost model)
            assert_ok_or_refused(fz.Outcome("refused", error=msg), values)


# --- 3. scenario JSON files ------------------------------------------------------------------
def _scenario_file(path, data: bytes):
    """What ``--scenario FILE`` does (linkacq.cli.scenario_from_args), without a subprocess."""
    import argparse

    from linkacq import cli

    with open(path, "wb") as fh:
        fh.write(data)
    ns = argparse.Namespace(preset=None, scenario=str(path), psd_file=None)
    for n in fz.NAMES:
        setattr(ns, n, None)
    sc = cli.scenario_from_args(ns)
    return {n: fz.short(getattr(sc, n)) for n in fz.NAMES if not fz.declared_type_ok(n, getattr(sc, n))}


def _json_text(obj) -> bytes:
    return json.dumps(obj).encode()


json_leaves = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(),
                        st.text(max_size=10), st.sampled_from([10**400, 1e308, -1e308, 1e-300]))
json_values = st.recursive(json_leaves, lambda c: st.one_of(st.lists(c, max_size=4),
                                                            st.dictionaries(st.text(max_size=6), c,
                                                                            max_size=4)),
                           max_leaves=12)


def _json_bytes(obj) -> bytes:
    # json.dumps writes NaN / Infinity (as a hand-written file may); 10**400 as digits
    return json.dumps(obj, allow_nan=True).encode()


scenario_files = st.one_of(
    fz.scenario_values(fz.hostile_value, max_size=4).map(
        lambda d: _json_bytes(d) if _dumps_ok(d) else b"{}"),
    st.dictionaries(st.sampled_from(fz.NAMES + ["preset", "bogus"]), json_values,
                    max_size=4).map(_json_bytes),
    json_values.map(_json_bytes),
    st.binary(max_size=64),
    st.integers(1, 200000).map(lambda d: b"[" * d + b"]" * d),
    st.integers(1, 200000).map(lambda d: b'{"psd_table": ' + b"[" * d + b"]" * d + b"}"),
    st.sampled_from([b"", b"\xff\xfe\x00", b'{"detection_radius": 135}\xff',
                     b'{"psd_table": "abc", "psd_shape": "table"}', b'{"dof": true}',
                     b'{"detection_radius": "135"}', b'{"detection_radius": 1e999}',
                     b'{"detection_radius": NaN}', b'{"seed": 1}', b'{"preset": "M2"}',
                     b'{"preset": ["M2"]}', b'{"preset": null}', b'{"a": 1, "a": 2}',
                     b'{"detection_radius": ' + b"1" * 5000 + b"}",
                     b'\xef\xbb\xbf{"model": "lim"}', b'"M1"', b"[]", b"null"]),
)


def _dumps_ok(d) -> bool:
    try:
        json.dumps(d)
        return True
    except (TypeError, ValueError):
        return False


@fuzz_settings(60)
@given(data=scenario_files)
def test_scenario_json_files(data, tmp_path_factory):
    """``--scenario FILE`` with fuzzed JSON, binary garbage and deep nesting: a scenario or a
    ScenarioError / CLI error (readable), never another exception."""
    from linkacq.cli import CLIError

    path = tmp_path_factory.mktemp("sc") / "scenario, fuzz.json"
    out = bounded(_scenario_file, path, data, allowed=(ScenarioError, CLIError))
    assert out.kind in ("ok", "refused"), f"{fz.short(data)}\n-> {out.describe()}"
    if out.kind == "refused":
        assert out.error.strip() and "\n" not in out.error.strip() and len(out.error) <= 2000, (
            f"{fz.short(data)}: {out.error[:400]!r}")
        assert not fz.unclean(out.error), f"{fz.short(data)}: internal names in {out.error!r}"
    else:
        assert not out.value, f"{fz.short(data)} was accepted with values of the wrong type: {out.value}"


# --- 4. PSD CSV ------------------------------------------------------------------------------
csv_numbers = st.one_of(
    st.floats(1e-6, 1e3).map(repr), st.floats().map(repr),
    st.sampled_from(["0", "-1", "nan", "inf", "-inf", "1e308", "1e-300", "5e-324", "1e999",
                     "", "abc", "1,5", "0x10", "1_000", "١", "１", "+1", ".5", "5.", "1e",
                     "9" * 400]))
csv_lines = st.lists(st.tuples(csv_numbers, csv_numbers, st.sampled_from([", ", ";", "\t", " ",
                                                                        ",", ",,"])),
                     max_size=8).map(lambda rows: "\n".join(a + s + b for a, b, s in rows))


def _rows(n, f0=1e-3, step=1.0, psd=1.0):
    return "\n".join(f"{f0 + step * i!r}, {psd!r}" for i in range(n))


csv_texts = st.one_of(
    csv_lines,
    st.text(max_size=200),
    st.lists(st.tuples(st.floats(1e-6, 1e3), st.floats(1e-6, 1e6)), min_size=2, max_size=10).map(
        lambda rs: "f, psd\n" + "\n".join(f"{a!r}, {b!r}" for a, b in rs)),
    st.sampled_from([
        "1, 1", "f,psd\n", "", "#only a comment\n", "1, 1\n1, 1", "2, 1\n1, 1",
        "1e-300, 1\n2e-300, 1\n3e-300, 1", "1, 1e308\n2, 1e308", "1, 1e-300\n2, 1e-300",
        "0, 1\n1, 1", "1, 0\n2, 0", "1, -1\n2, 1", "1, nan\n2, 1", "1, inf\n2, 1",
        "1, 1, 1\n2, 2, 2", "1\n2", "\x00\x01\x02", "1;1\n2;1", "1\t1\n2\t1",
        "1e-9, 1e6\n1e9, 1e-6", "5e-324, 1\n1e-323, 1", "1, 1\r\n2, 1\r\n",
    ]),
    st.integers(2, 50000).map(_rows),
    st.integers(2, 2000).map(lambda n: _rows(n, f0=1e-300, step=1e-300)),
    st.integers(2, 2000).map(lambda n: _rows(n, psd=1e308)),
)


def _parse_and_load(text):
    """Parse, load, and use the table as --psd-file does (scales of M1 with it)."""
    f, p = spectra.parse_psd_csv(text, "fuzz.csv")
    s = spectra.load_psd_csv(text if ("\n" in text or "," in text) else text + "\n", sided="one")
    rms = float(s.rms())
    sc = Scenario(psd_shape="table", sided="one", psd_table=[[float(a), float(b)]
                                                              for a, b in zip(s.f, s.psd_table)])
    bad = [k for k, v in analytic.scales(sc).items() if not _scalar_ok(k, v)]
    return {"rows": len(f), "rms_ok": math.isfinite(rms) and rms >= 0, "bad_scales": bad}


@pytest.mark.filterwarnings("ignore:Generating overly large repr")
@fuzz_settings(80)
@given(text=csv_texts)
@example(text="1e-300, 1\n2e-300, 1\n3e-300, 1")  # issue 12: "Failed to converge" (brentq)
def test_psd_csv_text(text):
    """parse_psd_csv / load_psd_csv: arrays and a spectrum with a finite RMS, or a ValueError
    naming the line or the value."""
    out = bounded(_parse_and_load, text, allowed=(ValueError,))
    assert out.kind in ("ok", "refused"), f"{fz.short(text)}\n-> {out.describe()}"
    if out.kind == "ok":
        assert out.value["rms_ok"] and not out.value["bad_scales"], f"{fz.short(text)}: {out.value}"
    else:
        assert out.error.strip() and "\n" not in out.error.strip(), (
            f"{fz.short(text)}: {out.error[:300]!r}")


def _load_path(path):
    s = spectra.load_psd_csv(path)
    return float(s.rms())


@pytest.mark.parametrize("name", ["psd.csv", "a,b.csv", "with space.csv", "ünï.csv",
                                  "missing, with comma.csv", "missing.csv", "dir"])
def test_psd_csv_paths(tmp_path, name):
    """Files named with commas / spaces / unicode load; a missing path (comma or not) is
    'not found' (FileNotFoundError), not parsed as inline CSV."""
    path = tmp_path / name
    if name == "dir":
        path.mkdir()
    elif not name.startswith("missing"):
        path.write_text("f, psd\n0.01, 100\n1, 1\n10, 0.01\n")
    out = bounded(_load_path, str(path), allowed=(OSError, ValueError))
    if name.startswith("missing") or name == "dir":
        assert out.kind == "refused" and out.type in ("FileNotFoundError", "IsADirectoryError",
                                                      "OSError"), out.describe()
    else:
        assert out.kind == "ok" and out.value > 0, out.describe()


# --- 5. URL queries --------------------------------------------------------------------------
PAYLOADS = ["<script>alert(1)</script>", "<img src=x onerror=alert(1)>", "<svg onload=alert(1)>",
            "\"><b onmouseover=alert(1)>", "javascript:alert(1)", "{{7*7}}", "${7*7}", "%3Cscript%3E",
            "\u202e\u0000\ufeff", "😀", "'; DROP TABLE x; --", "\\", "\r\n", "[" * 5000,
            "[" * 100 + "]" * 100, "1" * 5000, "1e-9", "1e309", "-0", "NaN", "Infinity", "none",
            "null", "auto", "true", "[[1, 2], [0.5, 1]]", '{"a": 1}']


def query_values(name):
    p_text = fz.hostile_value(name).map(lambda v: v if isinstance(v, str) else (
        json.dumps(v) if fz.kind(name) == "list" and _dumps_ok(v) else str(v)))
    return st.one_of(p_text, st.sampled_from(PAYLOADS), st.text(max_size=30),
                     st.integers(1, 200000).map(lambda n: "9" * n))


@st.composite
def queries(draw):
    if draw(st.integers(0, 3)) == 0:  # parsed values (pn.state.location.query_params)
        q = draw(fz.scenario_values(fz.hostile_value, min_size=0, max_size=5))
    else:
        q = draw(fz.scenario_values(query_values, min_size=0, max_size=5))
    for app_field, values in (("view", st.one_of(st.sampled_from(["rms", "gamma", "psd"]),
                                                  st.sampled_from(PAYLOADS))),
                              ("seed", st.one_of(st.integers(-5, 2**60).map(str),
                                                 st.sampled_from(PAYLOADS))),
                              ("preset", st.one_of(st.sampled_from(["M1", "M2", "sec5.3"]),
                                                   st.sampled_from(PAYLOADS)))):
        if draw(st.booleans()):
            q[app_field] = draw(values)
    if draw(st.integers(0, 4)) == 0:
        q[draw(st.one_of(st.sampled_from(PAYLOADS), st.text(max_size=20)))] = draw(
            st.sampled_from(PAYLOADS))
    if draw(st.integers(0, 9)) == 0:
        for i in range(draw(st.integers(100, 5000))):
            q[f"k{i}<b>"] = "1"
    form = draw(st.sampled_from(["str", "bytes", "list"]))
    if not all(isinstance(v, str) for v in q.values()):
        form = "str"
    if form == "bytes":
        q = {k: [v.encode("utf-8", "surrogatepass")] for k, v in q.items()}
    elif form == "list":
        q = {k: [v, v] for k, v in q.items()}
    return q


def _parse(q):
    from app import state

    st_ = state.parse_query(q)
    assert isinstance(st_.scenario, Scenario)
    st_.scenario.check()
    Scenario(**{n: getattr(st_.scenario, n) for n in fz.NAMES})  # the values are valid
    assert isinstance(st_.view, str) and isinstance(st_.seed, int)
    assert all(isinstance(e, str) for e in st_.errors)
    return {"errors": st_.errors, "n_fields": len(q), "markup": _foreign_markup(st_.errors)}


def _foreign_markup(errors) -> list[str]:
    """Markup in the notice as the dashboard renders it (app.safe.message_html) other than the
    notice's own tags: any is a payload that reached the page unescaped."""
    import re

    from app import safe

    html = safe.message_html("The link had problems; those fields use their defaults:", errors)
    rest = re.sub(r"</?(p|b|ul|li)( style='[^'<>]*')?>", "", html)
    return re.findall(r"<[^>]{0,40}", rest)


def assert_query_ok(out, q):
    assert out.kind == "ok", f"{fz.short(q)}\n-> {out.describe()}"
    errors = out.value["errors"]
    assert len(errors) <= 50, f"{len(errors)} messages for {fz.short(q)}"
    for e in errors:
        assert e.strip() and "\n" not in e and len(e) <= 600, f"{fz.short(q)}: message {e[:700]!r}"
        assert not fz.unclean(e), f"{fz.short(q)}: internal names in the message {e!r}"
    assert not out.value["markup"], f"{fz.short(q)}: unescaped markup {out.value['markup']}"


@fuzz_settings(120)
@given(q=queries())
# the links: "dashboard failed to start" (MemoryError / RecursionError), injection
@example(q={"integration_time": "1e-9"})
@example(q={"psd_shape": "table", "psd_table": "[" * 100000 + "]" * 100000})
@example(q={"seed": "1" * 5000})
@example(q={"<img src=x onerror=alert(1)>": "1", "model": "<script>alert(1)</script>"})
def test_share_link_query(q):
    """parse_query never raises: a valid scenario, and one short message per bad field."""
    assert_query_ok(bounded(_parse, q, allowed=()), q)


def _round_trip(values):
    from app import state

    sc = Scenario(**values)
    try:
        state._cost_check(sc, state.DEFAULT_VIEW)
    except ScenarioError:
        return "too costly for the dashboard"
    back = state.parse_query(state.to_query(sc, view="gamma", seed=7))
    return {"errors": back.errors, "same": back.scenario.to_json() == sc.to_json(),
            "view": back.view, "seed": back.seed}


@fuzz_settings(40)
@given(values=fz.scenario_values(fz.valid_value, max_size=6))
def test_share_link_round_trip(values):
    """A valid scenario's share link restores exactly that scenario, with no message."""
    out = bounded(_round_trip, values)
    if out.kind == "refused":  # not a scenario (e.g. R_max <= D_t): nothing to share
        return
    assert out.kind == "ok", f"{fz.short(values)}\n-> {out.describe()}"
    if out.value != "too costly for the dashboard":
        assert out.value == {"errors": [], "same": True, "view": "gamma", "seed": 7}, (
            f"{fz.short(values)}: {out.value}")


def test_share_link_payload_falls_back_per_field():
    """The issue's links: that one field falls back to its default with a message, the others
    are kept."""
    from app import state

    for field_, value in [("psd_table", "[" * 100000 + "]" * 100000), ("seed", "1" * 5000),
                          ("detection_radius", "<img src=x onerror=alert(1)>"),
                          ("track_pitch", "9" * 5000)]:
        q = {field_: value, "model": "lim"}
        if field_ == "psd_table":
            q["psd_shape"] = "table"
        out = bounded(lambda q: state.parse_query(q), q, allowed=())
        assert out.kind == "ok", out.describe()
        st_ = out.value
        assert st_.scenario.model == "lim", st_.errors
        assert any(field_ in e for e in st_.errors), st_.errors
        assert all(len(e) <= 600 for e in st_.errors), st_.errors


def test_share_link_sizes_are_bounded():
    """A link with thousands of fields / a huge table is read up to stated limits."""
    from app import state

    q = {f"junk{i}": "x" * 100 for i in range(20000)}
    q["detection_radius"] = "200"
    rows = [[1e-3 * (i + 1), 1.0] for i in range(200000)]
    q["psd_shape"] = "table"
    q["psd_table"] = json.dumps(rows)
    out = bounded(lambda q: state.parse_query(q), q, allowed=())
    assert out.kind == "ok", out.describe()
    st_ = out.value
    assert 1 <= len(st_.errors) <= 50, len(st_.errors)
    assert any("psd_table" in e for e in st_.errors), st_.errors
    assert st_.scenario.psd_shape == "blwgn"  # the table fell back, and with it the shape
    assert st_.scenario.detection_radius == 200.0  # a known field after 20000 unknown ones



def test_share_link_costly_field_falls_back():
    """?integration_time=1e-9 (inside the declared bounds, 4e9 windows per passage) is refused
    by the cost model: that field falls back with a message, the others are kept."""
    from app import state

    out = bounded(lambda q: state.parse_query(q), {"integration_time": "1e-9", "model": "lim"},
                  allowed=())
    assert out.kind == "ok", out.describe()
    st_ = out.value
    assert st_.scenario.integration_time == Scenario().integration_time, st_.errors
    assert st_.scenario.model == "lim"
    assert any("integration_time" in e for e in st_.errors), st_.errors


def test_share_link_parsed_table_is_kept_whole():
    """A parsed list value (pn.state.location.query_params) is the table, not its last row."""
    from app import state

    table = [[0.01, 100.0], [1.0, 1.0], [10.0, 0.01]]
    st_ = state.parse_query({"psd_shape": "table", "psd_table": table})
    assert st_.errors == [] and [list(r) for r in st_.scenario.psd_table] == table
