# The csr image, by default FROM scratch: this machine has no registry to pull a base image from.
# `deploy/build-image.sh` stages the rootfs: the csr binary, libmujoco.so.3.17.0, the shared
# libraries the binary links (found with ldd), the dynamic loader and the task configs (TLS
# files and Zenoh configs are mounted, e.g. as compose secrets). One image runs every role:
# `csr learner ...`, `csr actor ...`, `csr probe ...`, `csr eval ...`.
# `--build-arg BASE=debian:bookworm-slim` builds on a stock Debian slim base instead, where a
# registry is reachable (the staged libraries then sit over the base's own).
ARG BASE=scratch
FROM ${BASE}
COPY rootfs/ /
ENV LD_LIBRARY_PATH=/usr/local/lib RUST_LOG=info
WORKDIR /csr
ENTRYPOINT ["/usr/local/bin/csr"]
CMD ["--help"]
