"""``linkacq serve``: the dashboard, as ``panel serve app/main.py`` in a supervised subprocess.

linkacq itself never imports panel; this command only builds the ``panel serve`` command line
(run through :mod:`app.launch`).
Options: ``--port`` (5006), ``--address`` (127.0.0.1), ``--allow-websocket-origin`` (repeatable;
also from ``LINKACQ_ALLOW_WEBSOCKET_ORIGIN``, comma-separated, for containers), ``--dask ADDR``
(Monte Carlo on a Dask scheduler; passed to the app as ``LINKACQ_DASK``), basic auth (Panel's
login page: one password, or a JSON file of users; ``LINKACQ_BASIC_AUTH`` or ``--basic-auth``)
and the secret that signs its cookie (``LINKACQ_COOKIE_SECRET``, ``--cookie-secret-file`` or
``--cookie-secret``), and ``--unused-session-lifetime`` / ``--check-unused-sessions`` [ms] (how
soon a closed tab's session — and its Monte Carlo work — is released).  ``/liveness``
answers 200 when the server is up; ``/stats`` shows the Monte Carlo scheduler's counts.

Secrets never appear in the server's command line or in anything printed: they reach the server
process in its environment, which :mod:`app.launch` clears (see there).

Stopping: SIGTERM, SIGINT (Ctrl-C) or SIGHUP to ``linkacq serve`` is passed on to the server,
which runs in its own process group (with its Monte Carlo fork server and pool workers); what is
still running :data:`STOP_GRACE_S` seconds later (a server busy in a long callback) is killed
with SIGKILL (exit status 128 + the stop signal: 143, 130), and the whole group is killed when
the server exits — so nothing is left behind.
If ``linkacq serve`` itself is killed (SIGKILL), the server gets SIGKILL too (Linux
``PR_SET_PDEATHSIG``) and its pool workers exit within a second (they watch their owner).
"""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

#: Seconds the server has to shut down by itself after a stop signal before its process group
#: is killed (the whole stop stays well within 5 s).
STOP_GRACE_S = 2.5
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


def app_dir() -> Path:
    """Folder of the dashboard's ``main.py`` (installed package ``app`` or the source tree)."""
    spec = importlib.util.find_spec("app.main")
    if spec is not None and spec.origin:
        return Path(spec.origin).parent
    return Path(__file__).resolve().parents[2] / "app"


def origins(args) -> list[str]:
    out = list(getattr(args, "allow_websocket_origin", None) or [])
    env = os.environ.get("LINKACQ_ALLOW_WEBSOCKET_ORIGIN", "")
    out += [o.strip() for o in env.split(",") if o.strip()]
    if not out:
        out = [f"{args.address}:{args.port}"]
        if args.address in ("127.0.0.1", "localhost"):
            out.append(f"localhost:{args.port}")
    return list(dict.fromkeys(out))


def build_command(args) -> list[str]:
    """The server's command line: no secret in it (those go by :func:`environment`)."""
    d = app_dir()
    cmd = [sys.executable, "-m", "app.launch", str(d / "main.py"), str(d / "stats.py"),
           "--port", str(args.port), "--address", args.address, "--liveness",
           "--index", "main"]
    for o in origins(args):
        cmd += ["--allow-websocket-origin", o]
    if getattr(args, "unused_session_lifetime", None) is not None:
        cmd += ["--unused-session-lifetime", str(args.unused_session_lifetime)]
    if getattr(args, "check_unused_sessions", None) is not None:
        cmd += ["--check-unused-sessions", str(args.check_unused_sessions)]
    return cmd


def exit_code(rc: int) -> int:
    """The child's exit status as a shell reports it: killed by signal n → 128 + n."""
    return 128 - rc if rc < 0 else rc


def _read_secret_file(flag: str, path: str) -> str:
    from ..cli import CLIError

    try:
        text = Path(path).read_text(encoding="utf-8").strip()
    except FileNotFoundError:
        raise CLIError(f"{flag} {path}: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CLIError(f"{flag} {path}: cannot read "
                       f"({getattr(exc, 'strerror', None) or 'not UTF-8 text'})") from None
    if not text:
        raise CLIError(f"{flag} {path}: the file is empty")
    return text


def secrets(args) -> dict:
    """``{"basic_auth": …, "cookie_secret": …}`` (None where off), from flags or environment.

    Basic auth: ``--basic-auth``, else ``LINKACQ_BASIC_AUTH`` (a password, or the path of a
    JSON file of users). Cookie secret: ``--cookie-secret``, ``--cookie-secret-file``, else
    ``LINKACQ_COOKIE_SECRET``, else the file named by ``LINKACQ_COOKIE_SECRET_FILE``. Empty
    values count as unset.
    """
    from ..cli import CLIError

    auth = getattr(args, "basic_auth", None) or os.environ.get("LINKACQ_BASIC_AUTH") or None
    if auth and auth.lower().endswith(".json") and not os.path.isfile(auth):
        # Panel would take a mistyped path for the password itself
        raise CLIError(f"basic auth users file {auth}: not found")
    flag = getattr(args, "cookie_secret", None)
    flag_file = getattr(args, "cookie_secret_file", None)
    if flag and flag_file:
        raise CLIError("--cookie-secret and --cookie-secret-file: give one of them, not both")
    if flag:
        cookie = flag
    elif flag_file:
        cookie = _read_secret_file("--cookie-secret-file", flag_file)
    elif os.environ.get("LINKACQ_COOKIE_SECRET"):
        cookie = os.environ["LINKACQ_COOKIE_SECRET"]
    elif os.environ.get("LINKACQ_COOKIE_SECRET_FILE"):
        cookie = _read_secret_file("LINKACQ_COOKIE_SECRET_FILE",
                                   os.environ["LINKACQ_COOKIE_SECRET_FILE"])
    else:
        cookie = None
    return {"basic_auth": auth, "cookie_secret": cookie}


def environment(args) -> dict:
    env = dict(os.environ)
    # Bokeh/Panel JS and CSS from the server's own /static, never a CDN (offline, air-gapped)
    env["BOKEH_RESOURCES"] = "server"
    if getattr(args, "dask", None):
        env["LINKACQ_DASK"] = args.dask
    # the app folder's parent must be importable for `from app import ...` in the served script
    root = str(app_dir().parent)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    # the secrets travel in the server's environment only (app.launch takes them out of it)
    for k in ("LINKACQ_BASIC_AUTH", "LINKACQ_COOKIE_SECRET", "LINKACQ_COOKIE_SECRET_FILE"):
        env.pop(k, None)
    sec = secrets(args)
    for key, var in (("basic_auth", "LINKACQ_SERVE_BASIC_AUTH"),
                     ("cookie_secret", "LINKACQ_SERVE_COOKIE_SECRET")):
        env.pop(var, None)
        if sec[key]:
            env[var] = sec[key]
    return env


def _die_with_parent() -> None:
    """In the child, before exec: SIGKILL when ``linkacq serve`` dies (Linux; else nothing)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    except Exception:
        pass


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass  # nobody left in the group


def supervise(cmd: list[str], env: dict, grace: float = STOP_GRACE_S) -> int:
    """Run the server in its own process group until it exits or a stop signal arrives.

    The first SIGTERM / SIGINT / SIGHUP is passed on to the server (SIGHUP as SIGTERM); if the
    server has not exited `grace` seconds later, or at a second signal (Ctrl-C twice), its
    process group is killed. When the server has exited, whatever is left of its group (fork
    server, pool workers) is killed too. Returns the server's exit status as a shell reports it,
    or 128 + n for the stop signal n if the server had to be killed.
    """
    received: list[int] = []

    def on_signal(signum, frame):
        received.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    proc = None
    try:
        proc = subprocess.Popen(cmd, env=env, start_new_session=True,
                                preexec_fn=_die_with_parent if sys.platform == "linux" else None)
        deadline = None
        while True:
            try:
                rc = proc.wait(timeout=0.05)
                break
            except subprocess.TimeoutExpired:
                pass
            if received and deadline is None:
                sig = signal.SIGTERM if received[0] == signal.SIGHUP else received[0]
                try:
                    proc.send_signal(sig)
                except ProcessLookupError:
                    pass
                deadline = time.monotonic() + grace
            if deadline is not None and (time.monotonic() >= deadline or len(received) > 1):
                _kill_group(proc.pid)
                proc.wait()
                # stopped as asked, if not by itself: the shell's status of that signal, not
                # 137, which a container manager reads as "ignored the stop signal"
                rc = -received[0]
                break
    finally:
        if proc is not None:
            if proc.poll() is None:  # an exception in this loop: never leave the server behind
                _kill_group(proc.pid)
                proc.wait()
            _kill_group(proc.pid)  # the server's fork server and pool workers
        for s, h in previous.items():
            signal.signal(s, h)
    return exit_code(rc)


def _run(args) -> int:
    cmd = build_command(args)
    env = environment(args)
    if getattr(args, "basic_auth", None) and not os.path.isfile(args.basic_auth):
        print("linkacq serve: warning: a password given as --basic-auth is visible to every user "
              "of this machine (ps); prefer LINKACQ_BASIC_AUTH or a JSON file of users",
              file=sys.stderr)
    if getattr(args, "cookie_secret", None):
        print("linkacq serve: warning: --cookie-secret is visible to every user of this machine "
              "(ps); prefer LINKACQ_COOKIE_SECRET or --cookie-secret-file", file=sys.stderr)
    auth = " (basic auth on)" if env.get("LINKACQ_SERVE_BASIC_AUTH") else ""
    print(f"linkacq serve: http://{args.address}:{args.port}/{auth}: " + " ".join(cmd),
          file=sys.stderr, flush=True)
    rc = supervise(cmd, env)
    sys.stdout.flush()
    sys.stderr.flush()
    # nothing is left to clean up: skip the interpreter's teardown of numpy, param & co., which
    # takes up to a second on a loaded machine, so that the stop is over when the server is
    os._exit(rc)


def register(subparsers) -> None:
    p = subparsers.add_parser("serve", help="serve the interactive dashboard (Panel)",
                              description=__doc__.split("\n\n")[0])
    from ..cli import int_arg

    p.add_argument("--port", type=int_arg("--port", 1, 65535), default=5006,
                   help="TCP port, 1–65535 (default 5006)")
    p.add_argument("--address", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--allow-websocket-origin", action="append", metavar="HOST[:PORT]",
                   help="allowed websocket origin (repeatable); default ADDRESS:PORT; also "
                        "LINKACQ_ALLOW_WEBSOCKET_ORIGIN (comma-separated)")
    p.add_argument("--dask", metavar="ADDR",
                   help="run Monte Carlo batches on this Dask scheduler (tcp://host:8786)")
    p.add_argument("--basic-auth", metavar="PASSWORD|FILE",
                   help="turn on Panel's login page: one password, or a JSON file "
                        "{\"user\": \"password\", ...}; default LINKACQ_BASIC_AUTH (prefer the "
                        "variable or a file: a command line is visible in ps)")
    p.add_argument("--cookie-secret", metavar="SECRET",
                   help="secret that signs the login cookie; set one whenever basic auth is on; "
                        "default LINKACQ_COOKIE_SECRET (prefer it, or --cookie-secret-file)")
    p.add_argument("--cookie-secret-file", metavar="FILE",
                   help="read the cookie secret from FILE (also LINKACQ_COOKIE_SECRET_FILE)")
    p.add_argument("--unused-session-lifetime", type=int, metavar="MS",
                   help="how long a closed tab's session lingers before it is destroyed "
                        "(Bokeh default 15000 ms)")
    p.add_argument("--check-unused-sessions", type=int, metavar="MS",
                   help="how often unused sessions are looked for (Bokeh default 17000 ms)")
    p.set_defaults(func=_run)
