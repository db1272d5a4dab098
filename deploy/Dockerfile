# sweep: one image with both programs (`coordinator`, `worker`).
#
# Two ways to build it (deploy/README.md):
#
#  * With a registry (the ordinary way): a multi-stage build.
#      docker build -f deploy/Dockerfile -t sweep:local .
#
#  * Without a registry (CI, air-gapped machines): deploy/build-image.sh builds
#    the binaries on the host, imports a Debian root file system made by
#    debootstrap as the base, and builds deploy/Dockerfile.runtime on it (no
#    image is pulled; the legacy builder would try to pull this file's
#    build stage, hence a file of its own).
ARG BASE=debian:bookworm-slim
ARG BUILDER=rust:1-bookworm

FROM ${BUILDER} AS build
WORKDIR /src
COPY . .
RUN cargo build --release -p sweep-coordinator -p sweep-worker --bins \
 && cp target/release/coordinator target/release/worker /usr/local/bin/

FROM ${BASE} AS full
COPY --from=build /usr/local/bin/coordinator /usr/local/bin/worker /usr/local/bin/
COPY scenes /scenes
ENV SWEEP_CACHE=/var/cache/sweep
EXPOSE 7878
ENTRYPOINT []
CMD ["coordinator", "--help"]
