"""``python -m app.launch ARGS``: ``panel serve ARGS``, with the login secrets from the environment.

``linkacq serve`` starts this module instead of ``python -m panel serve`` so that the basic-auth
password and the cookie secret never appear on a command line (``/proc/PID/cmdline``, which
every user can read with ``ps``): they arrive in ``LINKACQ_SERVE_BASIC_AUTH`` /
``LINKACQ_SERVE_COOKIE_SECRET``, are removed from this process's environment (so that the Monte
Carlo workers never inherit them) and reach Panel's argument parser as ``--basic-auth`` /
``--cookie-secret`` in this process's ``sys.argv`` only.  (Panel's own ``PANEL_BASIC_AUTH``
variable is not used: Panel 1.9 lower-cases its value, which breaks passwords and file paths.)
"""

from __future__ import annotations

import os
import sys

SECRET_ENV = (("LINKACQ_SERVE_BASIC_AUTH", "--basic-auth"),
              ("LINKACQ_SERVE_COOKIE_SECRET", "--cookie-secret"))


def panel_argv(args: list[str]) -> list[str]:
    """``panel serve`` arguments: `args` plus the secrets taken (and removed) from the environment."""
    out = ["panel", "serve", *args]
    for var, flag in SECRET_ENV:
        value = os.environ.pop(var, "")
        if value:
            out += [flag, value]
    return out


def main() -> None:
    sys.argv = panel_argv(sys.argv[1:])
    from panel.command import main as panel_main

    panel_main(sys.argv)


if __name__ == "__main__":
    main()
