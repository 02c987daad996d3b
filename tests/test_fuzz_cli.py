"""Fuzz tests of the command line (issue #12, part 9): ``python -m linkacq.cli analytic |
scales | tolerance | mc | sweep`` with fuzzed flag values, scenario files and PSD files.

Every run must exit 0 with output, or exit 2 with exactly one line on stderr that starts with
``linkacq: error:`` and names a parameter; never a traceback or a warning, never more than
``fuzzing.CLI_SECONDS`` of wall time or ``fuzzing.CLI_PEAK_RSS`` of peak RSS (measured with
``wait4``; the address space is capped at ``fuzzing.CLI_ADDRESS_SPACE`` so that a runaway run
cannot take the host down).  Flag values are generated from the scenario declaration.  Each
example runs a batch of commands, two at a time (one per core); few examples, since every run
is a fresh interpreter.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

from hypothesis import example, given
from hypothesis import strategies as st

import fuzzing as fz
from fuzzing import fuzz_settings

CLI_NAMES = [n for n in fz.NAMES if getattr(fz.decl(n), "cli", None)]
#: Flags of the sub-commands (not scenario parameters): an error may name them instead.
COMMAND_FLAGS = ("--sigma", "--windows", "--trials", "--seed", "--executor", "--param",
                 "--values", "--linspace", "--logspace", "--scenario", "--psd-file", "--preset",
                 "--workers", "--estimator", "sweep", "preset")
TEXTS = ["", " ", "abc", "nan", "inf", "-inf", "1e308", "1e-300", "1e999", "-1", "0", "-0",
         "0x10", "1_000", "１２", "1,2", "1e", "--", "None", "auto", "9" * 5000, "<b>x</b>"]


def flag_text(name):
    """The text of a scenario flag: a valid value, a bound or a value beyond it, junk."""

    def text(v):
        if isinstance(v, float):
            return repr(v)
        return str(v)

    valid = fz.valid_value(name).map(text)  # mostly valid, so that the commands run
    return st.one_of(valid, valid, valid, fz.hostile_value(name).map(text), st.sampled_from(TEXTS))


@st.composite
def scenario_flags(draw, max_size=3):
    names = draw(st.lists(st.sampled_from(CLI_NAMES), min_size=0, max_size=max_size, unique=True))
    argv, given_ = [], {}
    if draw(st.integers(0, 3)) == 0:
        argv.append("--preset=" + draw(st.sampled_from(["M1", "M2", "fig2", "sec5.3", "m2",
                                                        "nope", ""])))
    for n in names:
        t = draw(flag_text(n))
        given_[n] = t
        argv.append(f"{fz.decl(n).cli}={t}")
    return argv, given_


sigma_lists = st.one_of(st.lists(st.floats(0, 1e4).map(repr), min_size=1, max_size=4).map(",".join),
                        st.sampled_from(["", ",", "1e4,1e5,1e6", "-1", "nan", "inf", "40",
                                         "0", "1e308", "abc", "1," * 2000 + "1"]))
trials = st.one_of(st.integers(1, 300).map(str), st.sampled_from(["0", "-1", "abc", "1e3", ""]))
spaces = st.one_of(
    st.tuples(st.floats(1e-3, 1e3), st.floats(1e-3, 1e3), st.integers(1, 4)).map(
        lambda t: f"{t[0]!r}:{t[1]!r}:{t[2]}"),
    st.sampled_from(["0.1:1:100000000", "0:1:3", "1:1:0", "a:b:c", "1:2", "-1:1:3",
                     "1e-300:1e300:3", "nan:1:2", "1:inf:2"]))
sweep_params = st.one_of(st.sampled_from(CLI_NAMES), st.sampled_from(
    ["dt", "t-int", "sigma", "rms", "bogus", "", "psd_shape", "model", "preset"]))


@st.composite
def commands(draw):
    cmd = draw(st.sampled_from(["analytic", "scales", "tolerance", "mc", "sweep"]))
    argv, given_ = draw(scenario_flags())
    extra = []
    if cmd == "analytic":
        if draw(st.booleans()):
            extra.append("--sigma=" + draw(sigma_lists))
        if draw(st.integers(0, 2)) == 0:
            extra.append("--windows=" + draw(st.sampled_from(
                ["1", "2", "auto", "0", "-3", "abc", "1000000000", "101"])))
    elif cmd == "tolerance":
        if draw(st.booleans()):
            extra.append("--sigma=" + draw(sigma_lists))
    elif cmd == "mc":
        extra += ["--executor=serial", "--trials=" + draw(trials)]
        if draw(st.integers(0, 3)) == 0:
            extra.append("--seed=" + draw(st.sampled_from(["0", "-1", "abc", "9" * 5000])))
        if draw(st.integers(0, 3)) == 0:
            extra.append("--estimator=conditional")
    elif cmd == "sweep":
        extra += ["--executor=serial", "--trials=" + draw(st.sampled_from(["0", "0", "20"])),
                  "--param=" + draw(sweep_params)]
        how = draw(st.sampled_from(["values", "linspace", "logspace"]))
        if how == "values":
            extra.append("--values=" + draw(st.one_of(sigma_lists, st.sampled_from(TEXTS))))
        else:
            extra.append(f"--{how}=" + draw(spaces))
    if draw(st.booleans()):
        extra.append("--json")
    return [cmd, *argv, *extra], given_


def _empty_value_problem(run, argv) -> list[str]:
    """An empty flag value (``--rd=``, ``--preset=``) is an error (6e), except for a parameter
    whose empty value is declared to mean "automatic" (``allow_None``: ``--waist=``)."""
    auto = {fz.decl(n).cli for n in CLI_NAMES if fz.decl(n).allow_None}
    empty = [a.split("=", 1)[0] for a in argv if a.startswith("--") and "=" in a
             and not a.split("=", 1)[1].strip() and a.split("=", 1)[0] not in auto]
    if empty and run.code == 0:
        return [f"empty value of {', '.join(empty)} accepted"]
    return []


def run_batch(cases):
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda c: fz.run_cli(c[0]), cases))
    bad = []
    for (argv, given_), run in zip(cases, runs):
        # an error about a file may name the file instead of a parameter
        files = [a.split("=", 1)[1] for a in argv if a.startswith(("--scenario=", "--psd-file="))]
        problems = (fz.cli_problems(run, COMMAND_FLAGS + tuple(files))
                    + _empty_value_problem(run, argv))
        if problems:
            bad.append(f"{'; '.join(problems)}:\n{run.describe()}")
    return bad


@fuzz_settings(12)
@given(cases=st.lists(commands(), min_size=2, max_size=2))
# the commands: > 60 s, MemoryError, ZeroDivisionError, '--rd ""' silently defaulted
@example(cases=[(["scales", "--t-int=1e-4"], {"integration_time": "1e-4"}),
                (["analytic", "--windows=1000000000"], {})])
@example(cases=[(["mc", "--waist=1e-3", "--executor=serial", "--trials=50"],
                 {"beam_waist": "1e-3"}),
                (["analytic", "--rd="], {"detection_radius": ""})])
def test_cli_commands(cases):
    bad = run_batch(cases)
    assert not bad, "\n\n".join(bad)


# --- scenario files and PSD files through the CLI --------------------------------------------
def _file_cases(draw, kind):
    if kind == "scenario":
        data = draw(st.one_of(
            fz.scenario_values(fz.hostile_value, max_size=3).map(_dumps),
            st.binary(max_size=40),
            st.integers(100, 100000).map(lambda d: b"[" * d + b"]" * d),
            st.sampled_from([b'{"psd_table": "abc", "psd_shape": "table"}', b'{"dof": true}',
                             b'{"detection_radius": 135}', b'{"detection_radius": "135"}',
                             b'{"detection_radius": ' + b"9" * 400 + b"}", b"\xff\xfe",
                             b'{"preset": "M2", "detection_radius": 135}'])))
        return "--scenario", data, ".json"
    data = draw(st.one_of(
        st.lists(st.tuples(st.floats(), st.floats()), min_size=0, max_size=6).map(
            lambda rows: "\n".join(f"{a!r}, {b!r}" for a, b in rows).encode()),
        st.binary(max_size=40),
        st.sampled_from([b"1e-300, 1\n2e-300, 1\n3e-300, 1", b"1, 1e308\n2, 1e308",
                         b"2, 1\n1, 1", b"1, 1", b"", b"f, psd\n0.01, 100\n1, 1\n10, 0.01\n",
                         b"\xef\xbb\xbff, psd\n0.01, 100\n1, 1\n"])))
    return "--psd-file", data, ".csv"


def _dumps(d) -> bytes:
    try:
        return json.dumps(d).encode()
    except (TypeError, ValueError):
        return b"{}"


@st.composite
def file_commands(draw):
    kind = draw(st.sampled_from(["scenario", "psd"]))
    flag, data, suffix = _file_cases(draw, kind)
    cmd = draw(st.sampled_from(["analytic", "scales", "mc"]))
    name = draw(st.sampled_from(["f", "a, b", "ü n"])) + suffix
    missing = draw(st.integers(0, 5)) == 0
    extra = ["--executor=serial", "--trials=50"] if cmd == "mc" else []
    return cmd, flag, name, data, missing, extra


@fuzz_settings(6)
@given(cases=st.lists(file_commands(), min_size=2, max_size=2))
def test_cli_files(cases, tmp_path_factory):
    """``--scenario FILE`` / ``--psd-file CSV`` with fuzzed content (wrong JSON types, binary,
    deep nesting, huge numbers, garbage CSV) and names with commas; missing files."""
    built = []
    for cmd, flag, name, data, missing, extra in cases:
        d = tmp_path_factory.mktemp("cli")
        path = d / name
        if not missing:
            path.write_bytes(data)
        built.append(([cmd, f"{flag}={path}", *extra], {}))
    bad = run_batch(built)
    assert not bad, "\n\n".join(bad)


def test_cli_missing_files_are_not_found(tmp_path):
    """A missing --psd-file / --scenario path is 'not found', also with a comma in it (6f)."""
    cases = []
    for flag in ("--psd-file", "--scenario"):
        for name in ("missing.csv", "missing, with comma.csv"):
            cases.append((["scales", f"{flag}={tmp_path / name}"], {}))
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda c: fz.run_cli(c[0]), cases))
    for run in runs:
        assert run.code == 2 and not fz.cli_problems(run, COMMAND_FLAGS), run.describe()
        assert "not found" in run.err.lower() or "no such file" in run.err.lower(), run.describe()

