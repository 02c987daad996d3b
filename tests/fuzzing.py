"""Helpers of the fuzz tests (``test_fuzz*.py``): strategies generated from the scenario
declaration, and a sandbox that runs one case in a forked child under a time and memory limit.

Strategies are derived from :mod:`linkacq.scenario` — every parameter of ``parameter_names()``,
by its declared kind (``Quantity``, ``Count``, ``Choice``, ``param.List``), bounds, softbounds,
``allow_None`` and log scale — so a parameter added there is fuzzed without touching the tests.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import re
import resource
import signal
import subprocess
import sys
import threading
import time
import traceback
from dataclasses import dataclass

import param
from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st

from linkacq.scenario import Choice, Count, Quantity, Scenario, ScenarioError, parameter_names

# --- settings ------------------------------------------------------------------------------
#: Reproducible in CI (derandomize), no example database, no shrinking: a case that runs out of
#: time costs the whole time budget, and shrinking would repeat it hundreds of times; the
#: failing example is printed as generated.
FUZZ = dict(deadline=None, derandomize=True, database=None,
            phases=(Phase.explicit, Phase.generate), print_blob=False,
            suppress_health_check=list(HealthCheck))


def fuzz_settings(max_examples: int):
    return settings(max_examples=max_examples, **FUZZ)


#: Budget of one Python-API case (a forked child): wall time [s] and extra address space [B].
CASE_SECONDS = 20.0
CASE_MEMORY = 1 << 30

NAMES = parameter_names()


def decl(name):
    return Scenario.param[name]


def kind(name) -> str:
    p = decl(name)
    if isinstance(p, Quantity):
        return "quantity"
    if isinstance(p, Count):
        return "count"
    if isinstance(p, Choice):
        return "choice"
    if isinstance(p, param.List):
        return "list"
    raise AssertionError(f"fuzzing has no strategy for {name}: {type(p).__name__}")


# --- values --------------------------------------------------------------------------------
#: Values that are wrong for every numeric parameter (or right only by accident).
HOSTILE_SCALARS = [0.0, -0.0, -1.0, math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-300,
                   5e-324, -1e-300, 0, 1, -1, 10**20, 10**400, True, False, "", " ", "1", "abc",
                   "nan", None, [], [1.0], [[1.0, 2.0]], {}, {"a": 1}, b"1"]


def _edges(lo, hi):
    """Bounds, their neighbours just outside and inside, and the points that overflow them."""
    out = []
    for b in (lo, hi):
        if b is None:
            continue
        b = float(b)
        out += [b, math.nextafter(b, -math.inf), math.nextafter(b, math.inf), b * 10.0,
                b / 10.0, -b, b * (1 + 1e-9), b * (1 - 1e-9)]
    return out


def _in_range(lo, hi, log_scale):
    lo = -1e300 if lo is None else float(lo)
    hi = 1e300 if hi is None else float(hi)
    lin = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
    if lo > 0 and (log_scale or hi / lo > 1e3):
        return st.one_of(lin, st.floats(math.log10(lo), math.log10(hi)).map(
            lambda e: min(max(10.0 ** e, lo), hi)))
    return lin


def valid_value(name):
    """A value inside the declared bounds (softbounds more often), of the declared type."""
    p = decl(name)
    k = kind(name)
    if k == "quantity":
        lo, hi = p.bounds
        opts = [_in_range(lo, hi, p.log_scale), st.sampled_from(
            [float(b) for b in (lo, hi) if b is not None])]
        if p.softbounds:
            opts.append(_in_range(*p.softbounds, p.log_scale))
            opts.append(_in_range(*p.softbounds, p.log_scale))
        if p.allow_None:
            opts.append(st.none())
        return st.one_of(opts)
    if k == "count":
        lo, hi = p.bounds
        return st.integers(lo, hi)
    if k == "choice":
        return st.sampled_from(list(p.objects))
    return psd_tables(valid=True)


def hostile_value(name):
    """Anything: in range, on and just beyond the bounds, and of every wrong type."""
    p = decl(name)
    k = kind(name)
    common = st.sampled_from(HOSTILE_SCALARS)
    if k == "quantity":
        lo, hi = p.bounds
        edges = _edges(lo, hi) + (_edges(*p.softbounds) if p.softbounds else [])
        return st.one_of(valid_value(name), st.sampled_from(edges), common,
                         st.floats(), st.integers(-10**6, 10**6), st.text(max_size=8))
    if k == "count":
        lo, hi = p.bounds
        return st.one_of(valid_value(name),
                         st.sampled_from([lo - 1, hi + 1, lo + 1, hi - 1, -1, 10**9, 10**100,
                                          float(lo), float(lo) + 0.5, 2.0, 2.5]),
                         common, st.integers())
    if k == "choice":
        objs = list(p.objects)
        wrong = [str(o).upper() for o in objs] + [f" {o}" for o in objs] + \
                [str(o) for o in objs if not isinstance(o, str)] + \
                [float(o) for o in objs if isinstance(o, int)]
        return st.one_of(valid_value(name), st.sampled_from(wrong), common, st.text(max_size=8))
    return psd_tables(valid=False)


def _increasing(xs):
    return sorted(set(xs))


def psd_tables(valid: bool):
    """``psd_table`` values: valid tables; without ``valid`` also non-monotonic f, negative,
    zero, NaN, ±inf, 1e308, 1e-300 entries, one row, ragged rows, strings, deep nesting and
    (bounded) long tables."""
    f = st.floats(1e-6, 1e3, allow_nan=False)
    s = st.floats(1e-6, 1e6, allow_nan=False)
    good = st.lists(st.tuples(f, s), min_size=2, max_size=12).map(
        lambda rows: [[a, b] for a, b in zip(_increasing([r[0] for r in rows]), [r[1] for r in rows])]
    ).filter(lambda t: len(t) >= 2)
    if valid:
        return good
    num = st.one_of(st.floats(), st.sampled_from([0.0, -1.0, 1e308, 1e-300, 5e-324, 0, 10**400,
                                                 True, "1", None]))
    junk = st.lists(st.lists(num, min_size=0, max_size=3), max_size=6)
    # deeper nesting goes in as text (JSON files, queries): Python's repr and hypothesis's
    # printer of a failing example recurse on nested lists
    deep = st.integers(2, 150).map(lambda d: _nest(d))
    long = st.integers(1000, 20000).map(
        lambda n: [[1e-3 * (i + 1), 1.0] for i in range(n)])
    return st.one_of(good, junk, deep, long,
                     st.sampled_from([None, [], "abc", [[1.0, 2.0]], [[2.0, 1.0], [1.0, 1.0]],
                                      [[0.0, 1.0], [1.0, 1.0]], [[1e-300, 1.0], [2e-300, 1.0]],
                                      [[1.0, 1e308], [2.0, 1e308]], [[1.0, 0.0], [2.0, 0.0]],
                                      [(1.0, 1.0), (2.0, 1.0)], {"f": [1, 2]}, 5.0]))


def _nest(depth: int):
    v: list = [1.0, 1.0]
    for _ in range(depth):
        v = [v]
    return v


def scenario_values(value=hostile_value, min_size=1, max_size=4):
    """A dict of several parameters, each drawn by ``value(name)``; a table-shaped spectrum is
    often paired with a table, so that the table is used."""

    @st.composite
    def build(draw):
        keys = draw(st.lists(st.sampled_from(NAMES), min_size=min_size, max_size=max_size,
                             unique=True))
        out = {k: draw(value(k)) for k in keys}
        if "psd_table" in out and draw(st.booleans()):
            out["psd_shape"] = "table"
        return out

    return build()


def declared_type_ok(name, v) -> bool:
    """Whether ``v`` has the declared type (a bool is not a number, "1" is not 1)."""
    p = decl(name)
    if v is None:
        return bool(p.allow_None)
    k = kind(name)
    if k == "quantity":
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if k == "count":
        return isinstance(v, int) and not isinstance(v, bool)
    if k == "choice":
        return any(type(v) is type(o) and v == o for o in p.objects)
    return isinstance(v, (list, tuple)) and all(
        isinstance(r, (list, tuple)) and len(r) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            for x in r) for r in v)


def names_a_parameter(message: str, extra=()) -> bool:
    """Whether an error message names some parameter (name, symbol or flag) or an extra word."""
    words = list(extra)
    for n in NAMES:
        p = decl(n)
        words += [n, getattr(p, "cli", None) or n]
        sym = getattr(p, "symbol", "")
        if sym:
            words.append(sym)
    return any(w and w in message for w in words)


_INTERNAL = re.compile(r"(?<![\w.])_[A-Za-z]\w*|\bnumpy\b|\bnp\.|\barray\(|\bdtype\b|"
                       r"Scenario\.\w+|<class ")


def unclean(message: str) -> list[str]:
    """Internal names (``_float_or_none``, ``Scenario.psd_table``) or raw numpy / Python type
    text in a user-facing message (issue 12, part 7)."""
    return _INTERNAL.findall(message)


def short(v, n=200) -> str:
    try:
        r = repr(v)
    except RecursionError:
        return "<too deeply nested to print>"
    return r if len(r) <= n else r[:n] + f"… ({len(r)} chars)"


# --- sandbox -------------------------------------------------------------------------------
@dataclass
class Outcome:
    """How one bounded case ended: ``ok`` (with ``value``), ``refused`` (a ScenarioError, or
    one of ``allowed``), ``crash`` (any other exception), ``timeout`` or ``killed``."""

    kind: str
    value: object = None
    error: str = ""
    type: str = ""
    trace: str = ""
    seconds: float = 0.0

    def describe(self) -> str:
        if self.kind == "ok":
            return f"ok: {short(self.value, 400)}"
        return f"{self.kind}: {self.type}: {self.error[:600]}\n{self.trace[-2500:]}"


def _vm_size() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def bounded(fn, *args, allowed=(ScenarioError,), seconds=CASE_SECONDS, memory=CASE_MEMORY,
            env=None, **kwargs) -> Outcome:
    """Run ``fn(*args, **kwargs)`` in a forked child with at most ``memory`` bytes of address
    space beyond this process's and ``seconds`` of wall time; the return value must pickle.

    Exceptions of the ``allowed`` types are ``refused``; a MemoryError (the limit) or any other
    exception is a ``crash``; a child past its time is killed (``timeout``).  ``env``:
    environment variables set in the child only.
    """
    r, w = os.pipe()
    limit = _vm_size() + int(memory)
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:  # child: never returns into pytest
        code = 0
        try:
            os.close(r)
            os.environ.update(env or {})
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
            cpu = int(seconds) + 5
            resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 5))
            try:
                res = ("ok", fn(*args, **kwargs), "", "", "")
            except allowed as exc:
                res = ("refused", None, str(exc), type(exc).__name__, "")
            except BaseException as exc:  # noqa: BLE001 - reported, not swallowed
                res = ("crash", None, str(exc)[:5000], type(exc).__name__,
                       traceback.format_exc()[-8000:])
            try:
                data = pickle.dumps(res)
            except Exception as exc:  # noqa: BLE001
                data = pickle.dumps(("crash", None, f"result does not pickle: {exc}",
                                     "PicklingError", ""))
            with os.fdopen(w, "wb") as fh:
                fh.write(data)
        except BaseException:  # noqa: BLE001
            code = 3
        finally:
            os._exit(code)
    os.close(w)
    chunks = []
    done = threading.Event()

    def reader():
        with os.fdopen(r, "rb") as fh:
            while True:
                b = fh.read(1 << 16)
                if not b:
                    break
                chunks.append(b)
        done.set()

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    timed_out = not done.wait(seconds)
    if timed_out:
        os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    th.join(5)
    dt = time.monotonic() - t0
    if timed_out:
        return Outcome("timeout", error=f"no result within {seconds:.0f} s", type="timeout",
                       seconds=dt)
    if not chunks:
        sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) else None
        return Outcome("killed", error=f"child died (status {status}, signal {sig})",
                       type="killed", seconds=dt)
    k, value, err, typ, tr = pickle.loads(b"".join(chunks))
    return Outcome(k, value, err, typ, tr, dt)


# --- CLI subprocesses ----------------------------------------------------------------------
#: Budget of one CLI subprocess: wall time [s], address-space cap [B] (a safety net that keeps
#: the host alive) and the peak RSS that the issue allows [B].
CLI_SECONDS = 40.0
CLI_ADDRESS_SPACE = 3 << 30
CLI_PEAK_RSS = 1 << 30


@dataclass
class CLIRun:
    argv: list
    code: int | None
    out: str
    err: str
    seconds: float
    max_rss: int  # bytes
    timed_out: bool

    def describe(self) -> str:
        cmd = " ".join(self.argv)
        files = ""
        for a in self.argv:  # the content of a file argument, to reproduce the case
            if a.startswith(("--scenario=", "--psd-file=")):
                path = a.split("=", 1)[1]
                try:
                    with open(path, "rb") as fh:
                        files += f"\n  {path}: {fh.read(600)!r}"
                except OSError:
                    files += f"\n  {path}: (missing)"
        return (f"linkacq {cmd}\n  exit {self.code}, {self.seconds:.1f} s, peak RSS "
                f"{self.max_rss / 2**20:.0f} MiB{' (TIMED OUT)' if self.timed_out else ''}\n"
                f"  stdout: {self.out[:300]!r}\n  stderr: {self.err[-1500:]!r}{files}")


def _limit_child():
    resource.setrlimit(resource.RLIMIT_AS, (CLI_ADDRESS_SPACE, CLI_ADDRESS_SPACE))
    os.setsid()


def run_cli(argv, seconds=CLI_SECONDS, cwd=None) -> CLIRun:
    """``python -m linkacq.cli *argv`` under the CLI budget; peak RSS from ``wait4``."""
    import tempfile

    env = dict(os.environ, PYTHONWARNINGS="default", OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.monotonic()
        # arguments as bytes: a shell passes any bytes but NUL (lone surrogates → invalid UTF-8)
        args = [str(a).replace("\x00", "").encode("utf-8", "surrogatepass") for a in argv]
        proc = subprocess.Popen([sys.executable, "-m", "linkacq.cli", *args],
                                stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env,
                                cwd=cwd, preexec_fn=_limit_child)
        killed = threading.Event()

        def kill():
            killed.set()
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

        timer = threading.Timer(seconds, kill)
        timer.start()
        try:
            _, status, ru = os.wait4(proc.pid, 0)
        finally:
            timer.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)
        dt = time.monotonic() - t0
        out.seek(0)
        err.seek(0)
        return CLIRun(list(map(str, argv)), proc.returncode,
                      out.read().decode("utf-8", "replace"), err.read().decode("utf-8", "replace"),
                      dt, ru.ru_maxrss * 1024, killed.is_set())


def _no_constant(name):
    raise ValueError(f"{name} in the output")


def cli_problems(run: CLIRun, names=()) -> list[str]:
    """What is wrong with one CLI run (empty: a result, or one clean error line)."""
    problems = []
    if run.timed_out:
        problems.append(f"no answer within {CLI_SECONDS:.0f} s")
    if run.max_rss > CLI_PEAK_RSS:
        problems.append(f"peak RSS {run.max_rss / 2**20:.0f} MiB > {CLI_PEAK_RSS >> 20} MiB")
    if "Traceback" in run.err or "Traceback" in run.out:
        problems.append("traceback")
    if run.code == 0:
        if not run.out.strip():
            problems.append("exit 0 without output")
        elif "--json" in run.argv:
            try:
                json.loads(run.out.strip().splitlines()[-1], parse_constant=_no_constant)
            except ValueError as exc:
                problems.append(f"--json output is not strict JSON ({exc})")
        if "Warning" in run.err:
            problems.append("warning on stderr")
    elif run.code == 2:
        lines = run.err.strip("\n").split("\n")
        if len(lines) != 1 or not lines[0].startswith("linkacq: error:"):
            problems.append("exit 2 without exactly one 'linkacq: error:' line on stderr")
        elif not names_a_parameter(lines[0], names):
            problems.append("the error names no parameter")
        elif unclean(lines[0]):
            problems.append(f"internal names in the error: {unclean(lines[0])}")
    elif not run.timed_out:
        problems.append(f"exit status {run.code}")
    return problems
