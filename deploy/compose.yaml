# A learner and any number of actors, each in its own container on a private network, over
# mutual TLS with Zenoh access control. First build the image and the certificates:
#   deploy/build-image.sh
#   CSR_LEARNER_HOSTS=learner,localhost CSR_CERT_DIR=/run/secrets deploy/make-certs.sh deploy/certs --group compose-actor
# then `docker-compose -f deploy/compose.yaml up --scale actor=4` (default: one actor).
# Each actor's id is `actor-<container host name>-1`, unique per container. The actors share
# the group certificate `compose-actor` (replicas of one service are one principal; see
# deploy/make-certs.sh). Checkpoints and metrics land in the `runs` volume. To add actors on
# other hosts, make them certificates of the same CA (docs/deployment.md, "Zenoh configuration, TLS and
# access control") and connect them to tls/<this host>:7447 (the port is published).
# Environment: CSR_IMAGE (default csr:latest), CSR_CONFIG (default configs/antmaze-u.toml),
# CSR_CERTS (default ./certs, next to this file), CSR_PORT (the published port, default 7447).
x-certs: &certs
  - source: ca.pem
  - source: learner.pem
  - source: learner.key
  - source: learner.json5
  - source: operator.pem
  - source: operator.key
  - source: operator.json5
x-actor-certs: &actor-certs
  - source: ca.pem
  - source: actor-compose-actor.pem
  - source: actor-compose-actor.key
  - source: actor-compose-actor.json5
services:
  learner:
    image: ${CSR_IMAGE:-csr:latest}
    # --resume-existing: a restarted container goes on from the checkpoint in the volume.
    command: ["learner", "--config", "${CSR_CONFIG:-configs/antmaze-u.toml}", "--run-id", "compose",
              "--run-dir", "/runs/compose", "--resume-existing",
              "--zenoh-config", "/run/secrets/learner.json5"]
    ports: ["${CSR_PORT:-7447}:7447"]
    volumes: ["runs:/runs"]
    secrets: *certs
    stop_grace_period: 60s
    restart: on-failure
    healthcheck:
      # The learner answers its own run-info query over TLS (the operator's certificate).
      test: ["CMD", "/usr/local/bin/csr", "probe", "--run-id", "compose", "--timeout", "5",
             "--connect", "tls/localhost:7447", "--zenoh-config", "/run/secrets/operator.json5"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 20s
  actor:
    image: ${CSR_IMAGE:-csr:latest}
    command: ["actor", "--run-id", "compose", "--connect", "tls/learner:7447",
              "--zenoh-config", "/run/secrets/actor-compose-actor.json5"]
    secrets: *actor-certs
    depends_on:
      learner: {condition: service_healthy}
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "/usr/local/bin/csr", "probe", "--run-id", "compose", "--timeout", "5",
             "--connect", "tls/learner:7447", "--zenoh-config", "/run/secrets/actor-compose-actor.json5"]
      interval: 15s
      timeout: 10s
      retries: 3
secrets:
  ca.pem: {file: "${CSR_CERTS:-./certs}/ca.pem"}
  learner.pem: {file: "${CSR_CERTS:-./certs}/learner.pem"}
  learner.key: {file: "${CSR_CERTS:-./certs}/learner.key"}
  learner.json5: {file: "${CSR_CERTS:-./certs}/learner.json5"}
  operator.pem: {file: "${CSR_CERTS:-./certs}/operator.pem"}
  operator.key: {file: "${CSR_CERTS:-./certs}/operator.key"}
  operator.json5: {file: "${CSR_CERTS:-./certs}/operator.json5"}
  actor-compose-actor.pem: {file: "${CSR_CERTS:-./certs}/actor-compose-actor.pem"}
  actor-compose-actor.key: {file: "${CSR_CERTS:-./certs}/actor-compose-actor.key"}
  actor-compose-actor.json5: {file: "${CSR_CERTS:-./certs}/actor-compose-actor.json5"}
volumes:
  runs: {}
