# A learner and any number of actors, each in its own container on a private network, over
# mutual TLS with Zenoh access control. First build the image and the certificates:
#   deploy/build-image.sh
#   CSR_LEARNER_HOSTS=learner,localhost CSR_CERT_DIR=/run/secrets deploy/make-certs.sh deploy/certs --replicas 4
# then `docker-compose -f deploy/compose.yaml -f deploy/certs/compose-actors.yaml up`: the second
# file, made by make-certs.sh, has one service per actor (actor-1 ... actor-4, ids compose-1 ...
# compose-4), each with a certificate of its own, so access control holds each actor to its own
# keys. Checkpoints and metrics land in the `runs` volume. To add actors on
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
secrets:
  ca.pem: {file: "${CSR_CERTS:-./certs}/ca.pem"}
  learner.pem: {file: "${CSR_CERTS:-./certs}/learner.pem"}
  learner.key: {file: "${CSR_CERTS:-./certs}/learner.key"}
  learner.json5: {file: "${CSR_CERTS:-./certs}/learner.json5"}
  operator.pem: {file: "${CSR_CERTS:-./certs}/operator.pem"}
  operator.key: {file: "${CSR_CERTS:-./certs}/operator.key"}
  operator.json5: {file: "${CSR_CERTS:-./certs}/operator.json5"}
volumes:
  runs: {}
