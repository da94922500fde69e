# DigiTact as a fleet: replicas behind HAProxy, events through Redis Streams (docs/deployment.md).
#
#   scripts/container/build-wheelhouse && scripts/container/make-secrets     # as for compose.yaml
#   docker compose -f compose.fleet.yaml up --build       # or: podman-compose -f compose.fleet.yaml up --build
#
# `digitact` is HAProxy (the certificate of make-secrets names it, and localhost): it routes each robot's
# StreamRobotState by a consistent hash of the x-robot-id header to one replica (deploy/haproxy.cfg, the
# file tests/test_fleet.py runs on loopback), and spreads the other calls. Every replica adds the events
# of its robots to one Redis stream and serves any subscription from it, so a subscriber may reach any
# replica and resume after its last event id when one dies. From the host, as with compose.yaml:
#   .venv/bin/digitact events --server localhost:50051 --tls-ca out/container/secrets/client/ca.crt \
#       --token-file out/container/secrets/client/token
# More replicas: copy digitact-2 as digitact-3 (and so on) here, and add its `server` line in deploy/haproxy.cfg.
name: digitact-fleet

x-image: &image
  build:
    context: .
    args:
      BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim}
  image: ${DIGITACT_IMAGE:-localhost/digitact:latest}

x-replica: &replica
  <<: *image
  command:
    - digitact
    - serve
    - --config
    - /etc/digitact/fleet.yaml
    - --address
    - 0.0.0.0
    - --port
    - "50051"
    - --tls-cert
    - /run/secrets/tls.crt
    - --tls-key
    - /run/secrets/tls.key
    - --token-file
    - /run/secrets/token
  configs:
    - source: replica_config
      target: /etc/digitact/fleet.yaml
  secrets:
    - source: tls_cert
      target: tls.crt
    - source: tls_key
      target: tls.key
    - source: token
      target: token
    - source: ca_cert
      target: ca.crt
  healthcheck:
    test: ["CMD", "digitact-healthcheck"]
    interval: 10s
    timeout: 5s
    retries: 3
    start_period: 60s
  depends_on:
    redis:
      condition: service_healthy
  restart: unless-stopped

services:
  redis:
    build:
      context: deploy
      dockerfile: Containerfile
      target: redis
    image: localhost/digitact-fleet-redis:latest
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 5
    restart: unless-stopped

  digitact-1: *replica
  digitact-2: *replica

  # HAProxy, under the name clients and the certificate use.
  digitact:
    build:
      context: deploy
      dockerfile: Containerfile
      target: haproxy
    image: localhost/digitact-fleet-haproxy:latest
    ports:
      - "127.0.0.1:${DIGITACT_HOST_PORT:-50051}:50051"
    configs:
      - source: haproxy_config
        target: /usr/local/etc/haproxy/haproxy.cfg
    secrets:
      - source: tls_cert
        target: tls.crt
      # HAProxy finds a certificate's key beside it, as <certificate>.key.
      - source: tls_key
        target: tls.crt.key
      - source: ca_cert
        target: ca.crt
    # HAProxy checks the replicas itself (deploy/haproxy.cfg) and starts before they resolve.
    restart: unless-stopped

  sim-robot:
    <<: *image
    environment:
      DIGITACT_HEALTH_SERVER: digitact:50051
      SIM_ROBOT_SCENARIO: ${SIM_ROBOT_SCENARIO:-draw_digits}
    # Through HAProxy; the client sends x-robot-id, so the robot stays on one replica.
    command:
      - sh
      - -c
      - >-
        i=0; until digitact-healthcheck >/dev/null 2>&1; do
        i=$$((i + 1)); [ $$i -lt 120 ] || { echo "digitact:50051 is not SERVING" >&2; exit 1; }; sleep 1; done;
        exec digitact sim-robot --server digitact:50051 --tls-ca /run/secrets/ca.crt
        --token-file /run/secrets/token --scenario "$$SIM_ROBOT_SCENARIO"
    healthcheck:
      disable: true
    secrets:
      - source: ca_cert
        target: ca.crt
      - source: token
        target: token
    depends_on:
      - digitact
      - digitact-1
      - digitact-2
    restart: "no"

configs:
  replica_config:
    file: ./deploy/fleet.yaml
  haproxy_config:
    file: ./deploy/haproxy.cfg

secrets:
  tls_cert:
    file: ${DIGITACT_SECRETS:-./out/container/secrets}/tls.crt
  tls_key:
    file: ${DIGITACT_SECRETS:-./out/container/secrets}/tls.key
  token:
    file: ${DIGITACT_SECRETS:-./out/container/secrets}/token
  ca_cert:
    file: ${DIGITACT_SECRETS:-./out/container/secrets}/ca.crt
