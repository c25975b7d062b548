# A learner and two actors, each in its own container on a private network. Build the image
# first: `deploy/build-image.sh`; then `docker-compose -f deploy/compose.yaml up`.
# Checkpoints and metrics land in the `runs` volume. To add actors on other hosts, run
# `csr actor --connect tcp/<this host>:7447 --run-id compose` there (the port is published).
services:
  learner:
    image: csr:latest
    command: ["learner", "--config", "configs/antmaze-u.toml", "--run-id", "compose",
              "--listen", "tcp/0.0.0.0:7447", "--run-dir", "/runs/compose"]
    ports: ["7447:7447"]
    volumes: ["runs:/runs"]
    stop_grace_period: 60s
  actor-1:
    image: csr:latest
    command: ["actor", "--connect", "tcp/learner:7447", "--run-id", "compose", "--id", "actor-1"]
    depends_on: [learner]
  actor-2:
    image: csr:latest
    command: ["actor", "--connect", "tcp/learner:7447", "--run-id", "compose", "--id", "actor-2"]
    depends_on: [learner]
volumes:
  runs: {}
