# DigiTact's gRPC service (and its command line: the same image runs `digitact sim-robot` and the rest).
#
#   scripts/container/build-wheelhouse          # out/container/wheels: every dependency, torch's CPU build
#   podman build -t digitact .                  # or docker build; see docs/container.md
#
# Without a registry (as on the project's machines), build the base image locally and pass it:
#   scripts/container/build-base-image && podman build --build-arg BASE_IMAGE=localhost/digitact-base:bookworm -t digitact .
#
# The base must have CPython 3.11 with venv on PATH as python3 (the wheelhouse is cp311).
ARG BASE_IMAGE=python:3.11-slim

# The dependencies, in a venv of their own: rebuilt only when the wheelhouse changes. pip sees only
# the wheelhouse (scripts/container/build-wheelhouse), never an index: so no multi-GB CUDA torch from
# PyPI, and no network needed. torch's C++ headers and test binaries (150 MB) are not needed to run.
FROM ${BASE_IMAGE} AS deps
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1 PIP_ROOT_USER_ACTION=ignore
COPY out/container/wheels /wheels
RUN python3 -m venv /opt/digitact \
    && /opt/digitact/bin/pip install --quiet --no-index --find-links /wheels /wheels/*.whl \
    && rm -rf /opt/digitact/lib/python3*/site-packages/torch/include /opt/digitact/lib/python3*/site-packages/torch/test

# The project's own wheels, from the sources: the light client (client/, digitact-client, which the
# main package depends on) and the main package (.dockerignore lets in only the packages, their
# metadata and the wheelhouse, for the build requirements).
FROM deps AS project
COPY . /src
RUN /opt/digitact/bin/pip wheel --quiet --no-deps --no-index --find-links /wheels --wheel-dir /dist /src/client /src

FROM ${BASE_IMAGE}
LABEL org.opencontainers.image.title="DigiTact" \
      org.opencontainers.image.description="Digits drawn on a touchpad, read through a cobot's joint torque sensing: gRPC service" \
      org.opencontainers.image.licenses="Apache-2.0"
# pydrake needs GLib, which its wheel does not bundle; a slim base lacks it (the local base has it).
RUN if ! ldconfig -p | grep -q 'libglib-2\.0\.so\.0 '; then \
        apt-get update && apt-get install -y --no-install-recommends libglib2.0-0 && rm -rf /var/lib/apt/lists/*; \
    fi
RUN groupadd --gid 10001 digitact \
    && useradd --no-log-init --uid 10001 --gid 10001 --home-dir /var/lib/digitact --create-home --shell /usr/sbin/nologin digitact
COPY --from=deps /opt/digitact /opt/digitact
COPY --from=project /dist /tmp/dist
RUN /opt/digitact/bin/pip install --quiet --no-deps --no-index --no-cache-dir --disable-pip-version-check /tmp/dist/*.whl \
    && rm -rf /tmp/dist \
    && /opt/digitact/bin/pip check --disable-pip-version-check \
    && /opt/digitact/bin/digitact --help >/dev/null
COPY scripts/container/healthcheck /usr/local/bin/digitact-healthcheck
ENV PATH=/opt/digitact/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    DIGITACT_SECRETS_DIR=/run/secrets \
    DIGITACT_PORT=50051 \
    NUMBA_CACHE_DIR=/var/lib/digitact/numba-cache
USER digitact
WORKDIR /var/lib/digitact
# The chain's compiled loops (numba, service/compiled.py), compiled into the image as the user that runs
# it: a container then loads them at startup (~0.4 s) instead of compiling them (seconds). Should that
# fail, the image still works: the loops then compile on the server's first start.
RUN python3 -c "import digitact.service.core.core; from digitact.service import compiled; compiled.warm_up()" \
    || echo "the compiled loops were not compiled into the image: they compile at the first start"
EXPOSE 50051
# Non-loopback addresses need TLS and a token: mount them at /run/secrets/ (tls.crt, tls.key, token,
# optionally ca.crt), readable by uid 10001. See docs/container.md.
CMD ["digitact", "serve", "--address", "0.0.0.0", "--port", "50051", \
     "--tls-cert", "/run/secrets/tls.crt", "--tls-key", "/run/secrets/tls.key", "--token-file", "/run/secrets/token"]
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 CMD ["digitact-healthcheck"]
