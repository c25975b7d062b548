# The two commands of the README: `make run` trains CSR (a learner and two local actors),
# `make test` runs the whole test suite. Both set up MuJoCo 3.17.0 first (idempotent).

CARGO ?= cargo

.PHONY: setup run test lint bench docker

setup:
	./scripts/setup-mujoco.sh

run: setup
	$(CARGO) run --release -- train --config configs/antmaze-u.toml --actors 2

test: setup
	$(CARGO) test --workspace

lint: setup
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings
