# A learner, a Zenoh router and any number of actors, each in its own container, over mutual
# TLS with Zenoh access control. Two networks: `backend` holds the learner and the router,
# `frontend` the router and the actors, so an actor reaches the learner only through the
# router, which checks every actor's certificate and holds the access rules; the learner opens
# no port. This is the multi-host topology: the router's port is published, and actors on other
# hosts connect to it as these do. First build the image and the certificates:
#   deploy/build-image.sh
#   CSR_ROUTER_HOSTS=router,localhost CSR_CERT_DIR=/run/secrets deploy/make-certs.sh deploy/certs --replicas 4
# then `docker-compose -f deploy/compose-router.yaml -f deploy/certs/compose-actors.yaml up`: the second
# file, made by make-certs.sh, has one service per actor (actor-1 ... actor-4, ids compose-1 ...
# compose-4), each with a certificate of its own, so access control holds each actor to its own
# keys. Checkpoints and metrics land in the `runs` volume. To add actors on
# other hosts, make them certificates of the same CA (docs/deployment.md, "Actors on other hosts") and
# connect them to tls/<this host>:7447.
# Environment: CSR_IMAGE (default csr:latest), CSR_CONFIG (default configs/antmaze-u.toml),
# CSR_CERTS (default ./certs, next to this file), CSR_PORT (the router's published port,
# default 7447).
x-learner-certs: &learner-certs
  - source: ca.pem
  - source: learner.pem
  - source: learner.key
  - source: learner.json5
  - source: operator.pem
  - source: operator.key
  - source: operator.json5
x-router-certs: &router-certs
  - source: ca.pem
  - source: router.pem
  - source: router.key
  - source: router.json5
services:
  router:
    image: ${CSR_IMAGE:-csr:latest}
    command: ["router", "--zenoh-config", "/run/secrets/router.json5"]
    ports: ["${CSR_PORT:-7447}:7447"]
    networks: [backend, frontend]
    secrets: *router-certs
    restart: unless-stopped
  learner:
    image: ${CSR_IMAGE:-csr:latest}
    # --resume-existing: a restarted container goes on from the checkpoint in the volume.
    command: ["learner", "--config", "${CSR_CONFIG:-configs/antmaze-u.toml}", "--run-id", "compose",
              "--run-dir", "/runs/compose", "--resume-existing",
              "--zenoh-config", "/run/secrets/learner.json5"]
    networks: [backend]
    volumes: ["runs:/runs"]
    secrets: *learner-certs
    depends_on: [router]
    stop_grace_period: 60s
    restart: on-failure
    healthcheck:
      # The learner answers its own run-info query through the router (the operator's
      # certificate), so a healthy learner is also a router that carries the run.
      test: ["CMD", "/usr/local/bin/csr", "probe", "--run-id", "compose", "--timeout", "5",
             "--zenoh-config", "/run/secrets/operator.json5"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 20s
networks:
  backend: {}
  frontend: {}
secrets:
  ca.pem: {file: "${CSR_CERTS:-./certs}/ca.pem"}
  learner.pem: {file: "${CSR_CERTS:-./certs}/learner.pem"}
  learner.key: {file: "${CSR_CERTS:-./certs}/learner.key"}
  learner.json5: {file: "${CSR_CERTS:-./certs}/learner.json5"}
  router.pem: {file: "${CSR_CERTS:-./certs}/router.pem"}
  router.key: {file: "${CSR_CERTS:-./certs}/router.key"}
  router.json5: {file: "${CSR_CERTS:-./certs}/router.json5"}
  operator.pem: {file: "${CSR_CERTS:-./certs}/operator.pem"}
  operator.key: {file: "${CSR_CERTS:-./certs}/operator.key"}
  operator.json5: {file: "${CSR_CERTS:-./certs}/operator.json5"}
volumes:
  runs: {}
