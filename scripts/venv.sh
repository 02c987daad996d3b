# Sourced by scripts/test and scripts/serve: the Python environment both use.
# Sets PY to the active virtual environment's python ($VIRTUAL_ENV) if there is one, else to
# .venv/bin/python in the repository, creating .venv with `python3 -m venv` (if that fails because
# Debian/Ubuntu's python3-venv is missing, it is installed with apt-get: as root, or with sudo).
# Never pip-installs into the system Python (PEP 668). Defines say, die and apt_install.
say() { echo "${0##*/}: $*" >&2; }
die() { say "$*"; exit 1; }

# apt-get as root, or through sudo; fails (returns 1) if neither is possible
apt_install() {
    command -v apt-get >/dev/null 2>&1 || return 1
    local sudo=""
    if [ "$(id -u)" -ne 0 ]; then
        command -v sudo >/dev/null 2>&1 || return 1
        sudo="sudo"
    fi
    say "installing $* with apt-get${sudo:+ (sudo)}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "$@" >/dev/null
}

# --- 1. the virtual environment -----------------------------------------------------------------
if [ -n "${VIRTUAL_ENV:-}" ] && [ -x "$VIRTUAL_ENV/bin/python" ]; then
    PY="$VIRTUAL_ENV/bin/python"
    say "using the active virtual environment $VIRTUAL_ENV"
else
    command -v python3 >/dev/null 2>&1 || die "python3 not found: install Python >= 3.11"
    python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
        || die "python3 is $(python3 -V 2>&1 | cut -d' ' -f2); linkacq needs Python >= 3.11"
    if [ ! -x .venv/bin/python ] || ! .venv/bin/python -m pip --version >/dev/null 2>&1; then
        say "creating the virtual environment .venv"
        if ! python3 -m venv .venv >/dev/null 2>&1; then
            rm -rf .venv  # a half-made one (no ensurepip) would stay broken
            apt_install python3-venv \
                || die "'python3 -m venv' fails and python3-venv cannot be installed here" \
                       "(needs apt-get and root or sudo): install python3-venv, or activate" \
                       "a virtual environment, and run scripts/test again"
            python3 -m venv .venv || die "'python3 -m venv .venv' failed"
        fi
    fi
    PY=.venv/bin/python
fi
