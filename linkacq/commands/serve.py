"""``linkacq serve``: the dashboard, as ``python -m panel serve app/main.py`` in a subprocess.

linkacq itself never imports panel; this command only builds the ``panel serve`` command line.
Options: ``--port`` (5006), ``--address`` (127.0.0.1), ``--allow-websocket-origin`` (repeatable;
also from ``LINKACQ_ALLOW_WEBSOCKET_ORIGIN``, comma-separated, for containers), ``--dask ADDR``
(Monte Carlo on a Dask scheduler; passed to the app as ``LINKACQ_DASK``), ``--basic-auth``
(a password or a JSON file of users; Panel's login page) and ``--cookie-secret`` (signs the login
cookie), and ``--unused-session-lifetime`` / ``--check-unused-sessions`` [ms] (how soon a closed
tab's session — and its Monte Carlo work — is released).  ``/liveness``
answers 200 when the server is up; ``/stats`` shows the Monte Carlo scheduler's counts.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path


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
    d = app_dir()
    cmd = [sys.executable, "-m", "panel", "serve", str(d / "main.py"), str(d / "stats.py"),
           "--port", str(args.port), "--address", args.address, "--liveness",
           "--index", "main"]
    for o in origins(args):
        cmd += ["--allow-websocket-origin", o]
    if getattr(args, "basic_auth", None):
        cmd += ["--basic-auth", args.basic_auth]
    if getattr(args, "cookie_secret", None):
        cmd += ["--cookie-secret", args.cookie_secret]
    if getattr(args, "unused_session_lifetime", None) is not None:
        cmd += ["--unused-session-lifetime", str(args.unused_session_lifetime)]
    if getattr(args, "check_unused_sessions", None) is not None:
        cmd += ["--check-unused-sessions", str(args.check_unused_sessions)]
    return cmd


def exit_code(rc: int) -> int:
    """The child's exit status as a shell reports it: killed by signal n → 128 + n."""
    return 128 - rc if rc < 0 else rc


def environment(args) -> dict:
    env = dict(os.environ)
    # Bokeh/Panel JS and CSS from the server's own /static, never a CDN (offline, air-gapped)
    env["BOKEH_RESOURCES"] = "server"
    if getattr(args, "dask", None):
        env["LINKACQ_DASK"] = args.dask
    # the app folder's parent must be importable for `from app import ...` in the served script
    root = str(app_dir().parent)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _run(args) -> int:
    cmd = build_command(args)
    print("linkacq serve: " + " ".join(cmd), file=sys.stderr, flush=True)
    proc = subprocess.Popen(cmd, env=environment(args))
    try:
        return exit_code(proc.wait())
    except KeyboardInterrupt:
        proc.terminate()
        try:
            return exit_code(proc.wait(timeout=10))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return 130


def register(subparsers) -> None:
    p = subparsers.add_parser("serve", help="serve the interactive dashboard (Panel)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--port", type=int, default=5006, help="port (default 5006)")
    p.add_argument("--address", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--allow-websocket-origin", action="append", metavar="HOST[:PORT]",
                   help="allowed websocket origin (repeatable); default ADDRESS:PORT; also "
                        "LINKACQ_ALLOW_WEBSOCKET_ORIGIN (comma-separated)")
    p.add_argument("--dask", metavar="ADDR",
                   help="run Monte Carlo batches on this Dask scheduler (tcp://host:8786)")
    p.add_argument("--basic-auth", metavar="PASSWORD|FILE",
                   help="turn on Panel's login page: one password, or a JSON file "
                        "{\"user\": \"password\", ...} (the image sets it from LINKACQ_BASIC_AUTH)")
    p.add_argument("--cookie-secret", metavar="SECRET",
                   help="secret that signs the login cookie; set it whenever --basic-auth is on "
                        "(the image sets it from LINKACQ_COOKIE_SECRET)")
    p.add_argument("--unused-session-lifetime", type=int, metavar="MS",
                   help="how long a closed tab's session lingers before it is destroyed "
                        "(Bokeh default 15000 ms)")
    p.add_argument("--check-unused-sessions", type=int, metavar="MS",
                   help="how often unused sessions are looked for (Bokeh default 17000 ms)")
    p.set_defaults(func=_run)
