# linkacq dashboard image: `linkacq serve` (Panel) on port 5006.
#
#   docker build -t linkacq .
#   docker run --rm -p 5006:5006 linkacq            # -> http://localhost:5006/ (the app: /main)
#
# Behind a reverse proxy or on another host name, set the origin the browser sees:
#   -e LINKACQ_ALLOW_WEBSOCKET_ORIGIN=dash.example.org     (comma-separated list allowed)
# Optional basic auth (see docs/deploy.md):
#   -e LINKACQ_BASIC_AUTH=/run/secrets/credentials.json -e LINKACQ_COOKIE_SECRET_FILE=/run/secrets/cookie
#
# Behind a TLS-re-signing proxy, pass its CA bundle as a build secret (nothing is stored in the
# image):  --secret id=ca,src=/etc/ssl/certs/ca-certificates.crt
FROM debian:bookworm-slim

ENV DEBIAN_FRONTEND=noninteractive \
    LANG=C.UTF-8 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_DEFAULT_TIMEOUT=120 \
    VIRTUAL_ENV=/opt/linkacq \
    PATH=/opt/linkacq/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

# python3 (3.11, as pyproject requires) and venv; tini as PID 1 forwards signals and reaps.
# No compilers: every dependency ships manylinux wheels for CPython 3.11.
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3 python3-venv tini \
 && rm -rf /var/lib/apt/lists/* \
 && python3 -m venv "$VIRTUAL_ENV" \
 && useradd --system --uid 10001 --user-group --create-home --home-dir /home/linkacq \
        --shell /usr/sbin/nologin linkacq

# Dependencies first, from pyproject.toml alone, so a source change rebuilds only the layer below.
# The bundled test suites of the big dependencies (~115 MB) are never imported at run time.
COPY pyproject.toml /tmp/deps/
RUN --mount=type=secret,id=ca,required=false \
    if [ -s /run/secrets/ca ]; then export PIP_CERT=/run/secrets/ca; fi \
 && python3 -c 'import tomllib; print("\n".join(tomllib.load(open("/tmp/deps/pyproject.toml", "rb"))["project"]["dependencies"]))' \
        >/tmp/deps/requirements.txt \
 && pip install --no-cache-dir -r /tmp/deps/requirements.txt \
 && rm -rf /tmp/deps \
 && for pkg in pandas scipy numpy matplotlib holoviews panel; do \
        find "$VIRTUAL_ENV"/lib/python3*/site-packages/$pkg -depth -type d -name tests -exec rm -rf {} +; \
    done

# The project itself (.dockerignore lets only the package sources through). Optional extras,
# e.g. --build-arg LINKACQ_EXTRAS=dask for `linkacq serve --dask ADDR`.
ARG LINKACQ_EXTRAS=
COPY . /tmp/src
RUN --mount=type=secret,id=ca,required=false \
    if [ -s /run/secrets/ca ]; then export PIP_CERT=/run/secrets/ca; fi \
 && pip install --no-cache-dir "/tmp/src${LINKACQ_EXTRAS:+[$LINKACQ_EXTRAS]}" \
 && rm -rf /tmp/src \
 && linkacq --help >/dev/null

ENV LINKACQ_ALLOW_WEBSOCKET_ORIGIN=localhost:5006 \
    LINKACQ_BASIC_AUTH= \
    LINKACQ_COOKIE_SECRET= \
    LINKACQ_COOKIE_SECRET_FILE=

USER linkacq
WORKDIR /home/linkacq
EXPOSE 5006

HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python3", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:5006/liveness', timeout=4).status != 200)"]

# `linkacq serve` passes a stop signal (SIGINT here; SIGTERM and SIGHUP too) to its server, which
# runs in its own process group with the Monte Carlo workers, and kills that group if the server
# has not exited 2.5 s later (exit 130, not 137): the container stops within seconds, busy or idle.
# tini as PID 1 forwards the signal and reaps zombies.
STOPSIGNAL SIGINT

# linkacq serve reads LINKACQ_ALLOW_WEBSOCKET_ORIGIN, LINKACQ_BASIC_AUTH and LINKACQ_COOKIE_SECRET
# (or LINKACQ_COOKIE_SECRET_FILE) itself: the secrets are never on a command line (`ps`) or in
# the log. Extra arguments after the image name are appended to `linkacq serve`.
ENTRYPOINT ["/usr/bin/tini", "--", "linkacq", "serve", "--address", "0.0.0.0", "--port", "5006"]
CMD []
