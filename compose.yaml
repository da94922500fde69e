# DigiTact's gRPC service and a simulated robot streaming to it (docs/container.md).
#
#   scripts/container/build-wheelhouse        # the wheels the image is built from (torch's CPU build)
#   scripts/container/make-secrets            # out/container/secrets: a self-signed certificate, a token
#   docker compose up --build                 # or: podman-compose up --build
#
# Without a registry, build the base locally first and pass it (scripts/container/build-base-image):
#   BASE_IMAGE=localhost/digitact-base:bookworm podman-compose up --build
#
# The service listens on 127.0.0.1:50051 of the host, with TLS and the token; from the host:
#   .venv/bin/digitact events --server localhost:50051 --tls-ca out/container/secrets/client/ca.crt \
#       --token-file out/container/secrets/client/token
# The robot runs the scenario SIM_ROBOT_SCENARIO (a shipped one by name, default draw_digits) and ends.
name: digitact

x-image: &image
  build:
    context: .
    args:
      BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim}
  image: ${DIGITACT_IMAGE:-localhost/digitact:latest}

services:
  digitact:
    <<: *image
    # The image's default command: digitact serve on 0.0.0.0:50051 with /run/secrets/{tls.crt,tls.key,token}.
    ports:
      - "127.0.0.1:${DIGITACT_HOST_PORT:-50051}:50051"
    secrets:
      - source: tls_cert
        target: tls.crt
      - source: tls_key
        target: tls.key
      - source: token
        target: token
      - source: ca_cert
        target: ca.crt
    # The image's HEALTHCHECK, spelled out for engines that do not take it from the image.
    healthcheck:
      test: ["CMD", "digitact-healthcheck"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 60s
    restart: unless-stopped

  sim-robot:
    <<: *image
    environment:
      DIGITACT_HEALTH_SERVER: digitact:50051
      SIM_ROBOT_SCENARIO: ${SIM_ROBOT_SCENARIO:-draw_digits}
    # It also waits for the service itself (up to 2 min): podman-compose on podman < 4.6 cannot wait
    # for depends_on's service_healthy, and starts both containers at once.
    command:
      - sh
      - -c
      - >-
        i=0; until digitact-healthcheck >/dev/null 2>&1; do
        i=$$((i + 1)); [ $$i -lt 120 ] || { echo "digitact:50051 is not SERVING" >&2; exit 1; }; sleep 1; done;
        exec digitact sim-robot --server digitact:50051 --tls-ca /run/secrets/ca.crt
        --token-file /run/secrets/token --scenario "$$SIM_ROBOT_SCENARIO"
    # The image's HEALTHCHECK is the service's, not the robot's.
    healthcheck:
      disable: true
    secrets:
      - source: ca_cert
        target: ca.crt
      - source: token
        target: token
    depends_on:
      digitact:
        condition: service_healthy
    restart: "no"

# Files on the host (scripts/container/make-secrets writes them), readable by the image's user, uid 10001.
secrets:
  tls_cert:
    file: ${DIGITACT_SECRETS:-./out/container/secrets}/tls.crt
  tls_key:
    file: ${DIGITACT_SECRETS:-./out/container/secrets}/tls.key
  token:
    file: ${DIGITACT_SECRETS:-./out/container/secrets}/token
  ca_cert:
    file: ${DIGITACT_SECRETS:-./out/container/secrets}/ca.crt
